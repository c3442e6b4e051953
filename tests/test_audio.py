"""Audio input: formats, rates, channels, blocks, chunk sources, bad files."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import soundfile as sf

from ser import audio
from ser.errors import InputError


def tone(sr: int, seconds: float, f: float = 440.0, amp: float = 0.5) -> np.ndarray:
    t = np.arange(int(sr * seconds)) / sr
    return (amp * np.sin(2 * np.pi * f * t)).astype(np.float32)


def expected_16k(n: int, f: float = 440.0, amp: float = 0.5) -> np.ndarray:
    t = np.arange(n) / audio.SR
    return amp * np.sin(2 * np.pi * f * t)


@pytest.mark.parametrize("fmt,subtype", [("WAV", "PCM_16"), ("WAV", "PCM_24"), ("WAV", "PCM_32"),
                                         ("WAV", "FLOAT"), ("WAV", "PCM_U8"), ("FLAC", "PCM_16"),
                                         ("FLAC", "PCM_24"), ("OGG", "VORBIS")])
def test_formats_read_as_16k_mono(tmp_path, fmt, subtype):
    y = tone(16000, 0.5)
    p = tmp_path / f"x.{fmt.lower()}"
    sf.write(p, y, 16000, format=fmt, subtype=subtype)
    out = audio.load(p)
    assert out.dtype == np.float32 and out.ndim == 1 and len(out) == len(y)
    tol = {"PCM_U8": 0.02, "VORBIS": 0.05}.get(subtype, 1e-3)
    assert np.abs(out[100:-100] - y[100:-100]).max() < tol


@pytest.mark.parametrize("sr", [8000, 11025, 22050, 44100, 48000, 96000])
def test_any_rate_resampled_to_16k(tmp_path, sr):
    y = tone(sr, 0.5)
    p = tmp_path / "x.wav"
    sf.write(p, y, sr, subtype="FLOAT")
    out = audio.load(p)
    assert len(out) == (2 * len(y) * 16000 + sr) // (2 * sr)  # the nearest whole number
    ref = expected_16k(len(out))
    assert np.abs(out[200:-200] - ref[200:-200]).max() < 2e-3


def test_channels_averaged(tmp_path):
    y = tone(44100, 0.3)
    stereo = np.stack([y, -0.5 * y, 0.5 * y], axis=1)  # mean is y / 3
    p = tmp_path / "x.wav"
    sf.write(p, stereo, 44100, subtype="FLOAT")
    out = audio.load(p)
    ref = expected_16k(len(out), amp=0.5 / 3)
    assert np.abs(out[200:-200] - ref[200:-200]).max() < 1e-3


def test_resampler_removes_aliases_and_keeps_passband():
    sr = 48000
    high = audio.resample(tone(sr, 1.0, f=11000), sr)
    low = audio.resample(tone(sr, 1.0, f=3000), sr)
    assert np.sqrt(np.mean(high[500:-500] ** 2)) < 1e-3
    assert abs(np.sqrt(np.mean(low[500:-500] ** 2)) - 0.5 / np.sqrt(2)) < 0.01


@pytest.mark.parametrize("sr", [8000, 22050, 44100])
def test_resampler_chunking_is_bit_exact(sr):
    rng = np.random.default_rng(sr)
    x = rng.standard_normal(sr).astype(np.float32) * 0.1
    whole = audio.resample(x, sr)
    r = audio.Resampler(sr)
    parts, i = [], 0
    while i < len(x):
        k = int(rng.integers(1, 700))
        parts.append(r.push(x[i:i + k]))
        i += k
    parts.append(r.flush())
    assert np.array_equal(np.concatenate(parts), whole)


def test_iter_blocks_equal_load_and_have_fixed_size(tmp_path):
    y = tone(22050, 3.3)
    p = tmp_path / "x.wav"
    sf.write(p, y, 22050)
    blocks = list(audio.iter_blocks(p, block_seconds=1.0))
    assert [len(b) for b in blocks[:-1]] == [16000] * (len(blocks) - 1)
    assert np.array_equal(np.concatenate(blocks), audio.load(p))


def test_info(tmp_path):
    p = tmp_path / "x.flac"
    sf.write(p, np.zeros((44100, 2), np.float32), 44100, format="FLAC")
    i = audio.info(p)
    assert (i.samplerate, i.channels, i.frames, i.format) == (44100, 2, 44100, "FLAC")
    assert i.duration == pytest.approx(1.0)


def test_file_source_replays_like_a_microphone(tmp_path, monkeypatch):
    y = tone(16000, 0.55)
    p = tmp_path / "x.wav"
    sf.write(p, y, 16000, subtype="FLOAT")
    chunks = list(audio.FileSource(p, chunk_seconds=0.1))
    assert [len(c) for c in chunks] == [1600] * 5 + [800]
    assert np.array_equal(np.concatenate(chunks), audio.load(p))
    # paced replay on a fake clock (no real time in tests): each chunk leaves once its last
    # sample would have been recorded, at speed x real time
    for speed in (1.0, 2.0):
        clock = _FakeTime()
        monkeypatch.setattr(audio, "time", clock)
        paced, released = [], []
        for c in audio.FileSource(p, chunk_seconds=0.1, speed=speed):
            paced.append(c)
            released.append(clock.now - 1000.0)
        expected = [0.1, 0.2, 0.3, 0.4, 0.5, 0.55]
        assert released == pytest.approx([t / speed for t in expected])
        assert np.array_equal(np.concatenate(paced), np.concatenate(chunks))


class _FakeTime:
    """Stands in for the ``time`` module: only sleeping moves the clock."""

    def __init__(self):
        self.now = 1000.0

    def monotonic(self):
        return self.now

    def sleep(self, seconds):
        assert seconds >= 0
        self.now += seconds


def test_array_source_matches_file_path(tmp_path):
    y = tone(48000, 0.7)
    chunks = list(audio.ArraySource(y, 48000, chunk_seconds=0.05))
    assert all(len(c) == 800 for c in chunks[:-1])
    assert np.array_equal(np.concatenate(chunks), audio.resample(y, 48000))
    p = tmp_path / "x.wav"
    sf.write(p, y, 48000, subtype="FLOAT")
    assert np.array_equal(np.concatenate(chunks), audio.load(p))


def test_array_source_rejects_nan():
    y = np.zeros(1000, np.float32)
    y[500] = np.nan
    with pytest.raises(InputError, match="NaN"):
        audio.ArraySource(y, 16000)


def test_corpus_file_loads(corpora_root):
    p = next((corpora_root / "emodb" / "wav").glob("*.wav"))  # 22.05 kHz
    y = audio.load(p)
    assert y.dtype == np.float32 and abs(len(y) - 32000) <= 1
    assert 0.01 < np.abs(y).max() <= 1.0


# ------------------------------------------------------------------ bad input


def _problem(path) -> str:
    with pytest.raises(InputError) as err:
        audio.load(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)
    return err.value.problem


def test_missing_directory_empty(tmp_path):
    assert "no such file" in _problem(tmp_path / "nope.wav")
    assert "directory" in _problem(tmp_path)
    (tmp_path / "empty.wav").write_bytes(b"")
    assert "empty" in _problem(tmp_path / "empty.wav")


def test_zero_frames_and_one_sample(tmp_path):
    sf.write(tmp_path / "zero.wav", np.zeros(0, np.float32), 16000)
    assert "0 frames" in _problem(tmp_path / "zero.wav")
    sf.write(tmp_path / "one.wav", np.zeros(1, np.float32), 16000)
    assert "too short" in _problem(tmp_path / "one.wav")


def test_not_audio_and_truncated_header(tmp_path):
    (tmp_path / "text.wav").write_text("hello, I am not a sound\n" * 10)
    assert "not an audio file" in _problem(tmp_path / "text.wav")
    sf.write(tmp_path / "good.wav", tone(16000, 0.5), 16000)
    (tmp_path / "cut.wav").write_bytes((tmp_path / "good.wav").read_bytes()[:20])
    assert "truncated or corrupt WAV header" in _problem(tmp_path / "cut.wav")


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_samples(tmp_path, bad):
    y = tone(16000, 0.5)
    y[4000] = bad
    sf.write(tmp_path / "x.wav", y, 16000, subtype="FLOAT")
    assert "NaN or infinite sample at 0.250 s" in _problem(tmp_path / "x.wav")


def test_corruption_midway_raises_after_good_blocks(tmp_path):
    y = tone(16000, 25.0)
    y[16000 * 22] = np.nan
    sf.write(tmp_path / "x.wav", y, 16000, subtype="FLOAT")
    got = []
    with pytest.raises(InputError, match="22.000 s"):
        for b in audio.iter_blocks(tmp_path / "x.wav", block_seconds=5.0):
            got.append(b)
    assert sum(len(b) for b in got) >= 16000 * 15  # the blocks before the bad one came out


def test_clipped_audio_is_processed_with_a_warning(tmp_path):
    y = np.clip(tone(16000, 0.5, amp=2.0), -1, 1)
    sf.write(tmp_path / "x.wav", y, 16000)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = audio.load(tmp_path / "x.wav")
    assert len(out) == 8000
    assert any(issubclass(w.category, audio.ClippingWarning) for w in caught)


def test_all_silent_file_is_valid(tmp_path):
    sf.write(tmp_path / "x.wav", np.zeros(16000, np.float32), 16000)
    assert not audio.load(tmp_path / "x.wav").any()
