"""GMM VAD: shipped model, accuracy on held-out speech, online behaviour, batch == stream."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from ser import audio, vad
from ser.errors import InputError

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench import vad_testset as vt  # noqa: E402


@pytest.fixture(scope="module")
def model() -> vad.GMMVad:
    return vad.GMMVad.default()


@pytest.fixture(scope="module")
def session(corpora_root):
    """Ten utterances of the benchmark speaker (never used to fit the GMMs)."""
    files = vt.ravdess_files(corpora_root, vt.TEST_SPEAKER)[::6]
    return vt.build_session(files, np.random.default_rng(0))


def f1(pred, truth):
    tp = np.sum(pred & truth)
    return 2 * tp / (2 * tp + np.sum(pred & ~truth) + np.sum(~pred & truth))


def test_shipped_model_loads_with_a_small_lookahead(model):
    assert model.lookahead_seconds <= 0.11  # 5 frames + 6 ms at most
    assert model.speech.means.shape[1] == len(vad.FEATURE_NAMES)
    z = np.load(vad.DEFAULT_MODEL, allow_pickle=False)
    held_out = set(z["held_out_ravdess_actors"].tolist())
    assert {vt.TEST_SPEAKER, *vt.BABBLE_SPEAKERS} <= held_out


@pytest.mark.parametrize("n", [1, 319, 320, 321, 16000])
def test_one_decision_per_started_frame(model, n):
    d = model.decide(np.zeros(n, np.float32))
    assert d.dtype == bool and len(d) == vad.n_frames(n) == -(-n // 320)


def test_silence_and_steady_noise_are_not_speech(model):
    rng = np.random.default_rng(1)
    assert not model.decide(np.zeros(16000 * 3, np.float32)).any()
    noise = vt.pink(16000 * 10, rng) * 0.05
    assert model.decide(noise)[100:].mean() < 0.1  # after the floor tracker has settled


def test_clean_speech_frame_f1(model, session):
    d = model.decide(session.y)
    assert f1(d, session.labels[:len(d)]) > 0.9


@pytest.mark.parametrize("kind,snr,floor", [("white", 10, 0.85), ("pink", 5, 0.8)])
def test_noisy_speech_frame_f1(model, session, kind, snr, floor):
    rng = np.random.default_rng(2)
    noise = {"white": vt.white, "pink": vt.pink}[kind](len(session.y), rng)
    y = vt.mix(session, noise, snr)
    d = model.decide(y)
    assert f1(d, session.labels[:len(d)]) > floor


@pytest.mark.parametrize("gain_db", [-30.0, -12.0, 30.0])
def test_gain_changes_no_decision(model, session, gain_db):
    """A quiet room (pink noise 45 dB down) at -30 .. +30 dB: every decision the same,
    even where the quietest bins fall below any fixed silence floor."""
    y = vt.mix(session, vt.pink(len(session.y), np.random.default_rng(3)), 45.0)
    d = model.decide(y)
    assert 0.2 < d.mean() < 0.8
    assert np.array_equal(model.decide(y * np.float32(10 ** (gain_db / 20))), d)


@pytest.mark.parametrize("seed", [0, 1])
def test_stream_equals_batch_frame_for_frame(model, session, seed):
    rng = np.random.default_rng(seed)
    y = vt.mix(session, vt.white(len(session.y), rng), 10)[:16000 * 20]
    batch = model.decide(y)
    s = model.stream()
    parts, i = [], 0
    while i < len(y):
        k = int(rng.choice([1, 7, 160, 333, 1600, 9000]))
        parts.append(s.push(y[i:i + k]))
        i += k
    parts.append(s.flush())
    assert np.array_equal(np.concatenate(parts), batch)


def test_decisions_are_final_after_the_lookahead(model, session):
    """Changing audio after frame t + look-ahead never changes frame t's decision."""
    y = session.y[:16000 * 12].copy()
    d = model.decide(y)
    cut = 16000 * 6
    y2 = y.copy()
    y2[cut:] = np.random.default_rng(3).standard_normal(len(y) - cut).astype(np.float32) * 0.3
    d2 = model.decide(y2)
    look = int(np.ceil(model.lookahead_seconds * 16000))
    final = (cut - look) // vad.FRAME  # frames whose end + look-ahead <= cut
    assert np.array_equal(d[:final], d2[:final])
    assert not np.array_equal(d[final + 10:], d2[final + 10:])  # the change did matter later
    s = model.stream()
    assert len(s.push(y[:cut])) == final


def test_features_stream_equals_batch(session):
    y = session.y[:16000 * 5]
    fs = vad.FeatureStream()
    parts = [fs.push(y[i:i + 999]) for i in range(0, len(y), 999)] + [fs.flush()]
    assert np.array_equal(np.concatenate(parts), vad.features(y))


def test_stream_rejects_nan(model):
    with pytest.raises(InputError):
        model.stream().push(np.array([0.0, np.nan], np.float32))


def test_bad_model_files(tmp_path):
    (tmp_path / "junk.npz").write_text("not numpy")
    with pytest.raises(InputError, match="not a VAD model"):
        vad.GMMVad.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "partial.npz", feature_names=np.array(vad.FEATURE_NAMES))
    with pytest.raises(InputError, match="lacks"):
        vad.GMMVad.load(tmp_path / "partial.npz")


def test_save_load_round_trip(model, tmp_path, session):
    model.save(tmp_path / "m.npz")
    again = vad.GMMVad.load(tmp_path / "m.npz")
    y = session.y[:16000 * 5]
    assert np.array_equal(again.decide(y), model.decide(y))


def test_resampled_file_gives_same_decisions_as_array_source(model, corpora_root):
    p = next((corpora_root / "emodb" / "wav").glob("*.wav"))
    y = audio.load(p)
    s = model.stream()
    streamed = np.concatenate([s.push(c) for c in audio.FileSource(p)] + [s.flush()])
    assert np.array_equal(streamed, model.decide(y))
    assert 0.3 < streamed.mean() < 0.95  # EmoDB files are mostly speech
