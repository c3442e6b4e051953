"""Frame descriptors: shapes, determinism, pitch against known tones and librosa's YIN."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import need_extra

from ser import features as F

SR = F.SR


def tone(f0: float, seconds: float = 1.0, amp: float = 0.3) -> np.ndarray:
    t = np.arange(int(seconds * SR)) / SR
    y = sum(np.sin(2 * np.pi * k * f0 * t) / k for k in range(1, 6))
    return (amp * y / np.max(np.abs(y))).astype(np.float32)


def test_shape_names_and_determinism():
    y = tone(200.0, 1.23)
    x = F.extract(y)
    assert x.dtype == np.float32
    assert x.shape == (F.n_frames_for(len(y)), F.N_FEATURES)
    assert len(F.FEATURE_NAMES) == F.N_FEATURES == 54
    assert np.array_equal(x, F.extract(y.copy()))
    assert np.all(np.isfinite(x))


def reference_signal() -> np.ndarray:
    """2.5 s that exercise every descriptor: a gliding harmonic voice with vibrato,
    breath noise, a pause of digital silence and a noise burst."""
    rng = np.random.default_rng(7)
    t = np.arange(int(1.2 * SR)) / SR
    f0 = 140.0 + 60.0 * t + 8.0 * np.sin(2 * np.pi * 5.0 * t)
    phase = 2 * np.pi * np.cumsum(f0) / SR
    voice = sum(np.sin(k * phase) * k**-1.3 for k in range(1, 25))
    voice = 0.3 * voice / np.max(np.abs(voice)) + 0.01 * rng.standard_normal(len(t))
    burst = 0.05 * rng.standard_normal(int(0.8 * SR))
    return np.concatenate([voice, np.zeros(int(0.5 * SR)), burst]).astype(np.float32)


def harmonic_tone(f0: float, tilt: float, n_harmonics: int, seconds: float = 1.0) -> np.ndarray:
    """Harmonic k at amplitude k**-tilt: tilt 1 is a -6 dB/octave source, 2 a breathier one."""
    t = np.arange(int(seconds * SR)) / SR
    y = sum(np.sin(2 * np.pi * k * f0 * t) * k**-tilt for k in range(1, n_harmonics + 1))
    return (0.3 * y / np.max(np.abs(y))).astype(np.float32)


@pytest.mark.parametrize("f0", [120.0, 200.0])
def test_voice_quality_of_known_spectra(f0):
    h1_h2 = F.FEATURE_NAMES.index("h1_h2")
    x = F.extract(harmonic_tone(f0, tilt=1.0, n_harmonics=int(3400 // f0)))[10:-10]
    assert abs(np.median(x[:, h1_h2]) - 6.02) < 1.0  # H2 is half of H1
    breathy = F.extract(harmonic_tone(f0, tilt=2.0, n_harmonics=int(3400 // f0)))[10:-10]
    assert abs(np.median(breathy[:, h1_h2]) - 12.04) < 1.5


def test_voice_quality_is_zero_where_unvoiced():
    rng = np.random.default_rng(1)
    x = F.extract((0.1 * rng.standard_normal(SR)).astype(np.float32))
    unvoiced = x[:, F.FEATURE_NAMES.index("voicing")] < F.VOICING_THRESHOLD
    assert unvoiced.sum() > 50
    assert np.all(x[unvoiced, F.FEATURE_NAMES.index("h1_h2")] == 0.0)


@pytest.mark.parametrize("n", [0, 1, 100, 399, 401])
def test_short_inputs(n):
    x = F.extract(np.zeros(n, np.float32) + 0.01)
    assert x.shape[0] == F.n_frames_for(n) >= 1
    assert np.all(np.isfinite(x))


def test_rejects_wrong_rate_and_stereo():
    with pytest.raises(ValueError):
        F.extract(np.zeros(1000, np.float32), sr=22050)
    with pytest.raises(ValueError):
        F.extract(np.zeros((1000, 2), np.float32))


@pytest.mark.parametrize("f0", [70.0, 120.0, 220.0, 450.0])
def test_pitch_of_harmonic_tone(f0):
    x = F.extract(tone(f0))
    est = 27.5 * 2 ** (x[10:-10, F.FEATURE_NAMES.index("f0_semitone")] / 12)
    assert np.median(np.abs(est - f0) / f0) < 0.01
    assert np.median(x[10:-10, F.FEATURE_NAMES.index("voicing")]) > 0.9


def test_noise_is_unvoiced_and_silence_quiet():
    rng = np.random.default_rng(0)
    noise = (0.1 * rng.standard_normal(SR)).astype(np.float32)
    x = F.extract(noise)
    assert np.median(x[:, F.FEATURE_NAMES.index("voicing")]) < F.VOICING_THRESHOLD
    loud = F.extract(tone(150.0, amp=0.5))[:, 0].mean()
    soft = F.extract(tone(150.0, amp=0.05))[:, 0].mean()
    assert loud - soft == pytest.approx(20.0, abs=0.5)  # log energy is in dB


def test_mfcc_and_centroid_agree_with_librosa():
    librosa = need_extra("librosa", "dev")
    rng = np.random.default_rng(1)
    y = (tone(180.0) + 0.02 * rng.standard_normal(SR)).astype(np.float32)
    x = F.extract(y)
    ref = librosa.feature.spectral_centroid(y=y, sr=SR, n_fft=F.N_FFT, hop_length=F.HOP_LENGTH,
                                            win_length=F.FRAME_LENGTH, center=True)[0] / 1000
    n = min(len(ref), len(x))
    mine = x[5 : n - 5, F.FEATURE_NAMES.index("centroid")]
    assert np.median(np.abs(mine - ref[5 : n - 5])) < 0.05  # kHz


def test_pitch_tracks_yin_on_speech(corpora_root):
    librosa = need_extra("librosa", "dev")
    import soundfile as sf
    y, sr = sf.read(corpora_root / "ravdess/Actor_01/03-01-05-02-01-01-01.flac", dtype="float32")
    x = F.extract(y)
    yin = librosa.yin(y, fmin=60, fmax=500, sr=sr, frame_length=640, hop_length=F.HOP_LENGTH)
    n = min(len(yin), len(x))
    est = 27.5 * 2 ** (x[:n, F.FEATURE_NAMES.index("f0_semitone")] / 12)
    voiced = x[:n, F.FEATURE_NAMES.index("voicing")] > 0.7
    assert voiced.mean() > 0.2
    rel = np.abs(est[voiced] - yin[:n][voiced]) / yin[:n][voiced]
    assert np.median(rel) < 0.02 and np.mean(rel < 0.05) > 0.85


def test_descriptors_match_the_version_the_model_was_trained_on():
    """The shipped model was trained on these descriptors (VERSION 4); faster code
    must reproduce them up to float rounding, or bump VERSION and retrain.
    tests/data/features_v4.npz is ``extract(reference_signal())`` at commit bda6225."""
    with np.load(Path(__file__).parent / "data" / "features_v4.npz") as ref:
        expected, version = ref["features"], int(ref["version"])
    assert version == F.VERSION
    got = F.extract(reference_signal())
    assert got.shape == expected.shape
    scale = expected.std(axis=0) + 1e-6
    worst = np.max(np.abs(got - expected) / scale, axis=0)
    assert worst.max() < 1e-3, dict(zip(F.FEATURE_NAMES, worst.round(6)))


def test_zero_crossing_rate_counts_each_frames_sign_changes():
    rng = np.random.default_rng(3)
    y = (rng.standard_normal(4321) * (rng.random(4321) > 0.3)).astype(np.float32)
    n = F.n_frames_for(len(y))
    signs = np.signbit(F._frames(y, F.FRAME_LENGTH, F.HOP_LENGTH, n))
    by_frame = np.mean(signs[:, 1:] != signs[:, :-1], axis=1)
    assert np.array_equal(F._zero_crossing_rate(y, n), by_frame)
    assert np.array_equal(F.extract(y)[:, F.FEATURE_NAMES.index("zcr")],
                          by_frame.astype(np.float32))


@pytest.mark.parametrize("n", [0, 1, 2, 11, 12, 1001, 1002])
def test_decimation_keeps_every_other_sample_of_the_low_pass(n):
    y = np.random.default_rng(n).standard_normal(n).astype(np.float32)
    half = len(F._HALFBAND) // 2
    taps = F._HALFBAND.astype(np.float64)  # symmetric: convolution is correlation
    full = np.convolve(y.astype(np.float64), taps) if n else np.zeros(0)
    expected = full[half::2][: (n + 1) // 2]
    got = F._decimate2(y)
    assert got.shape == ((n + 1) // 2,)
    assert np.allclose(got, expected, atol=1e-6)


def test_bands_are_the_bins_of_their_frequency_range():
    bands = {(0.0, 500.0): F._B_0_500, (500.0, 1500.0): F._B_500_1500,
             (50.0, 1000.0): F._B_ALPHA_LO, (1000.0, 5000.0): F._B_ALPHA_HI,
             (0.0, 2000.0): F._B_HAM_LO, (2000.0, 5000.0): F._B_HAM_HI}
    bins = np.arange(len(F._FREQS))
    for (lo, hi), band in bands.items():
        inside = (F._FREQS >= lo) & (F._FREQS < hi)
        assert np.array_equal(bins[band], np.flatnonzero(inside)), (lo, hi)


def test_deltas_of_a_ramp_are_its_slope():
    ramp = np.arange(20, dtype=np.float32)[:, None] * np.array([[1.0, -2.0]], np.float32)
    d = F.deltas(ramp)
    assert np.allclose(d[3:-3], [[1.0, -2.0]])


def test_import_is_numpy_only():
    code = ("import sys, ser.features, ser.runtime; "
            "bad = [m for m in ('torch', 'scipy', 'librosa', 'sklearn') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_cache_roundtrip_and_errors(tmp_path):
    import soundfile as sf
    good = tmp_path / "a.wav"
    sf.write(good, tone(150.0, 0.5), SR)
    bad = tmp_path / "b.wav"
    bad.write_bytes(b"not audio")
    cache = F.FeatureCache(tmp_path / "cache")
    feats, errors = cache.get([good, bad], name="t")
    assert feats[0].shape == (F.n_frames_for(SR // 2), F.N_FEATURES)
    assert feats[1] is None and errors[0] is None and "b.wav" in errors[1]
    again, errors2 = cache.get([good, bad], name="t")
    assert np.array_equal(again[0], feats[0]) and errors2 == errors
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 1
