"""Frame-level acoustic descriptors in the spirit of eGeMAPS, in numpy alone.

One implementation serves training and inference: :func:`extract` turns 16 kHz
float32 samples into a ``(n_frames, n_features)`` float32 matrix, one row per
10 ms hop. It imports only numpy so the recogniser cold-starts fast; everything
is vectorised over frames (one batched FFT per window size) so extraction runs
far faster than real time.

Descriptors (names in :data:`FEATURE_NAMES`), each followed by its delta:

- ``log_energy`` (dB of the 25 ms Hann-windowed frame) and ``loudness`` (sum of
  mel band powers raised to 0.3, a Stevens-law auditory loudness proxy);
- ``f0_semitone`` (F0 in semitones above 27.5 Hz; unvoiced frames are filled by
  linear interpolation between voiced ones so the sequence has no jumps to 0),
  ``voicing`` (peak of the window-corrected normalised autocorrelation, as in
  Boersma 1993) and ``hnr_db`` derived from it;
- ``mfcc1`` .. ``mfcc12`` (26 mel bands, DCT-II, c0 left out since energy is
  already there);
- spectral ``centroid`` (magnitude-weighted, as librosa's) and ``rolloff85``
  (of power; both kHz), ``flux``, ``flatness``,
  eGeMAPS ``slope_0_500`` / ``slope_500_1500`` (dB/kHz), ``alpha_ratio``
  (dB, 50-1000 Hz against 1-5 kHz), ``hammarberg`` (dB, peak 0-2 kHz against
  2-5 kHz) and the zero-crossing rate ``zcr``;
- voice quality as in eGeMAPS: ``h1_h2`` (dB, first against second F0
  harmonic), read off the pitch tracker's 8 kHz spectrum and 0 in unvoiced
  frames. Breathy, lax voice has a strong first harmonic; tense, loud voice a
  weak one. (eGeMAPS's H1-A3 was tried beside it and cost RAVDESS; see the
  model card.)

This module also holds the on-disk feature cache that training, protocols and
evaluation share (:class:`FeatureCache`); it loads audio lazily so importing
this module stays numpy-only.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

SR = 16000
HOP_SECONDS = 0.01
HOP_LENGTH = 160
FRAME_LENGTH = 400  # 25 ms analysis window for spectral descriptors
N_FFT = 512
PITCH_SR = 8000  # pitch is searched on a 2x decimated signal: half the FFT work
PITCH_HOP = HOP_LENGTH // 2
PITCH_FRAME_LENGTH = 320  # 40 ms: two periods of the lowest F0 searched
PITCH_N_FFT = 512  # >= frame + max lag, so the FFT autocorrelation does not wrap
F0_MIN = 60.0
F0_MAX = 500.0
VOICING_THRESHOLD = 0.45
N_MELS = 26
N_MFCC = 12
VERSION = 4  # bump when the descriptors change: it keys the feature cache

BASE_NAMES = (
    ["log_energy", "loudness", "f0_semitone", "voicing", "hnr_db"]
    + [f"mfcc{i}" for i in range(1, N_MFCC + 1)]
    + [
        "centroid",
        "rolloff85",
        "flux",
        "flatness",
        "slope_0_500",
        "slope_500_1500",
        "alpha_ratio",
        "hammarberg",
        "zcr",
        "h1_h2",
    ]
)
FEATURE_NAMES = tuple(BASE_NAMES + [f"d_{n}" for n in BASE_NAMES])
N_FEATURES = len(FEATURE_NAMES)

_EPS = 1e-10


def _mel_filterbank(n_mels: int, n_fft: int, sr: int) -> np.ndarray:
    """Triangular filters on the HTK mel scale, shape (n_mels, n_fft // 2 + 1)."""

    def hz_to_mel(f):
        return 2595.0 * np.log10(1.0 + np.asarray(f) / 700.0)

    def mel_to_hz(m):
        return 700.0 * (10.0 ** (np.asarray(m) / 2595.0) - 1.0)

    freqs = np.linspace(0.0, sr / 2.0, n_fft // 2 + 1)
    edges = mel_to_hz(np.linspace(hz_to_mel(20.0), hz_to_mel(sr / 2.0), n_mels + 2))
    lower, centre, upper = edges[:-2, None], edges[1:-1, None], edges[2:, None]
    up = (freqs[None, :] - lower) / (centre - lower)
    down = (upper - freqs[None, :]) / (upper - centre)
    return np.maximum(0.0, np.minimum(up, down))


def _dct_matrix(n_out: int, n_in: int) -> np.ndarray:
    """Orthonormal DCT-II rows 1..n_out (c0 dropped), shape (n_in, n_out)."""
    k = np.arange(1, n_out + 1)[None, :]
    n = np.arange(n_in)[:, None]
    return np.sqrt(2.0 / n_in) * np.cos(np.pi * k * (2 * n + 1) / (2 * n_in))


def _padded(y: np.ndarray, frame_length: int, hop: int, n_frames: int) -> np.ndarray:
    """``y`` zero-padded so that frame ``i`` starts at sample ``i * hop`` and is centred."""
    pad = frame_length // 2
    need = (n_frames - 1) * hop + frame_length
    padded = np.zeros(need, dtype=np.float32)
    take = min(len(y), need - pad)
    padded[pad : pad + take] = y[:take]
    return padded


def _frames(y: np.ndarray, frame_length: int, hop: int, n_frames: int) -> np.ndarray:
    """Centred frames (zero-padded ends) as a strided view, shape (n_frames, frame_length)."""
    padded = _padded(y, frame_length, hop, n_frames)
    return np.lib.stride_tricks.sliding_window_view(padded, frame_length)[::hop][:n_frames]


_FREQS = np.linspace(0.0, SR / 2.0, N_FFT // 2 + 1)
_WINDOW = np.hanning(FRAME_LENGTH + 2)[1:-1].astype(np.float32)
_MEL = _mel_filterbank(N_MELS, N_FFT, SR).astype(np.float32)
_DCT = _dct_matrix(N_MFCC, N_MELS).astype(np.float32)
_PITCH_WINDOW = np.hanning(PITCH_FRAME_LENGTH + 2)[1:-1].astype(np.float32)
_WINDOW_64 = _WINDOW.astype(np.float64)
_PITCH_WINDOW_64 = _PITCH_WINDOW.astype(np.float64)
_LAG_MIN = int(np.floor(PITCH_SR / F0_MAX))
_LAG_MAX = int(np.ceil(PITCH_SR / F0_MIN))


def _halfband(taps: int = 11) -> np.ndarray:
    """Hann-windowed sinc low-pass at 3.6 kHz for the 16 -> 8 kHz decimation."""
    n = np.arange(taps) - (taps - 1) / 2
    h = 0.45 * np.sinc(0.45 * n) * np.hanning(taps + 2)[1:-1]
    return (h / h.sum()).astype(np.float32)


_HALFBAND = _halfband()


def _decimate2(y: np.ndarray) -> np.ndarray:
    """Low-pass and keep every other sample, computing only the kept outputs: the
    even and odd taps run over the even and odd samples (polyphase)."""
    taps = len(_HALFBAND)
    half = taps // 2
    padded = np.concatenate([np.zeros(half, np.float32), y, np.zeros(half + 1, np.float32)])
    n_out = (len(y) + 1) // 2
    even = np.correlate(padded[0::2], _HALFBAND[0::2], "valid")[:n_out]
    odd = np.correlate(padded[1::2], _HALFBAND[1::2], "valid")[:n_out]
    return even + odd


def _window_autocorrelation() -> np.ndarray:
    spec = np.fft.rfft(_PITCH_WINDOW.astype(np.float64), PITCH_N_FFT)
    r = np.fft.irfft(np.abs(spec) ** 2, PITCH_N_FFT)[: _LAG_MAX + 2]
    return (r / r[0]).astype(np.float32)


_WINDOW_AC = _window_autocorrelation()


def _power_spectrum(frames: np.ndarray, window: np.ndarray, n_fft: int) -> np.ndarray:
    """|rfft|^2 of each windowed row, in float64: numpy's float64 transform is
    2-3x faster than its float32 one, and a float64 window makes the product
    float64 in the same pass instead of a separate conversion."""
    spec = np.fft.rfft(frames * window, n_fft, axis=1)
    return spec.real**2 + spec.imag**2


def _band(lo: float, hi: float) -> slice:
    """The FFT bins in [lo, hi) Hz, as a slice (a view, not a gathered copy)."""
    inside = np.flatnonzero((_FREQS >= lo) & (_FREQS < hi))
    return slice(int(inside[0]), int(inside[-1]) + 1)


_B_0_500 = _band(0.0, 500.0)
_B_500_1500 = _band(500.0, 1500.0)
_B_ALPHA_LO = _band(50.0, 1000.0)
_B_ALPHA_HI = _band(1000.0, 5000.0)
_B_HAM_LO = _band(0.0, 2000.0)
_B_HAM_HI = _band(2000.0, 5000.0)


def _slope_weights(band: slice) -> np.ndarray:
    f = _FREQS[band] / 1000.0
    fc = f - f.mean()
    return fc / np.sum(fc * fc)


_SLOPE_0_500 = _slope_weights(_B_0_500)
_SLOPE_500_1500 = _slope_weights(_B_500_1500)


def _slope(db: np.ndarray, band: slice, weights: np.ndarray) -> np.ndarray:
    """Least-squares slope of the dB spectrum over the band's bins, in dB/kHz."""
    part = db[:, band]
    return (part - part.mean(axis=1, keepdims=True)) @ weights


def _pitch(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """F0 (Hz, 0 where unvoiced), voicing strength in [0, 1] and the power
    spectrum (for the harmonic descriptors) of each 8 kHz pitch frame."""
    n_frames = len(frames)
    frames = frames - frames.mean(axis=1, keepdims=True)
    power = _power_spectrum(frames, _PITCH_WINDOW_64, PITCH_N_FFT)
    ac = np.fft.irfft(power, PITCH_N_FFT, axis=1)[:, : _LAG_MAX + 2].astype(np.float32)
    energy = ac[:, :1]
    nac = ac / np.maximum(energy, _EPS) / _WINDOW_AC
    search = nac[:, _LAG_MIN : _LAG_MAX + 1]
    best = search.max(axis=1)
    # Prefer the shortest lag whose peak is nearly as strong as the best one:
    # multiples of the period score almost as high and would halve F0.
    left = search[:, 1:-1] > search[:, :-2]
    right = search[:, 1:-1] >= search[:, 2:]
    peaks = left & right & (search[:, 1:-1] >= 0.9 * best[:, None])
    has_peak = peaks.any(axis=1)
    first = np.where(has_peak, peaks.argmax(axis=1) + 1, search.argmax(axis=1))
    first = np.clip(first, 1, search.shape[1] - 2)
    rows = np.arange(n_frames)
    a, b, c = search[rows, first - 1], search[rows, first], search[rows, first + 1]
    denom = a - 2.0 * b + c
    shift = np.where(np.abs(denom) > _EPS, 0.5 * (a - c) / np.where(denom == 0, 1, denom), 0.0)
    shift = np.clip(shift, -0.5, 0.5)
    lag = _LAG_MIN + first + shift
    voicing = np.clip(b, 0.0, 1.0)
    silent = energy[:, 0] < _EPS * PITCH_FRAME_LENGTH
    voiced = (voicing >= VOICING_THRESHOLD) & has_peak & ~silent
    voicing = np.where(silent, 0.0, voicing)
    f0 = np.where(voiced, PITCH_SR / lag, 0.0)
    return f0.astype(np.float32), voicing.astype(np.float32), power


_PITCH_BIN_HZ = PITCH_SR / PITCH_N_FFT


def _harmonic_level(power: np.ndarray, rows: np.ndarray, f0: np.ndarray, k: int) -> np.ndarray:
    """dB of the k-th harmonic in the given rows: the strongest bin within one bin
    of k * F0 (only that bin's power goes through the root and the logarithm)."""
    centre = np.round(k * f0 / _PITCH_BIN_HZ).astype(int)
    bins = np.clip(centre[:, None] + np.arange(-1, 2), 0, power.shape[1] - 1)
    peak = power[rows[:, None], bins].max(axis=1)
    return (20.0 * np.log10(np.sqrt(peak) + 1e-8)).astype(np.float32)


def _h1_h2(power: np.ndarray, f0: np.ndarray) -> np.ndarray:
    """H1-H2 in dB where ``f0`` > 0, else 0; ``power`` is the pitch tracker's spectrum."""
    out = np.zeros(len(f0), dtype=np.float32)
    rows = np.flatnonzero(f0 > 0)
    if len(rows):
        out[rows] = _harmonic_level(power, rows, f0[rows], 1) - _harmonic_level(
            power, rows, f0[rows], 2
        )
    return out


def _interpolate_unvoiced(semitones: np.ndarray, voiced: np.ndarray) -> np.ndarray:
    if not voiced.any():
        return np.zeros_like(semitones)
    idx = np.arange(len(semitones))
    return np.interp(idx, idx[voiced], semitones[voiced]).astype(np.float32)


def deltas(x: np.ndarray, width: int = 2) -> np.ndarray:
    """Regression deltas over +-width frames (edges repeated), like HTK's."""
    n = len(x)
    padded = np.concatenate([np.repeat(x[:1], width, 0), x, np.repeat(x[-1:], width, 0)])
    out = np.zeros_like(x)
    for k in range(1, width + 1):
        out += k * (padded[width + k : width + k + n] - padded[width - k : width - k + n])
    return out / (2.0 * sum(k * k for k in range(1, width + 1)))


def _zero_crossing_rate(y: np.ndarray, n_frames: int) -> np.ndarray:
    """Share of sign changes between neighbouring samples of each centred frame:
    the changes are found once over the signal and counted per frame by bisection."""
    signs = np.signbit(_padded(y, FRAME_LENGTH, HOP_LENGTH, n_frames))
    changes = np.flatnonzero(signs[1:] != signs[:-1])
    start = np.arange(n_frames) * HOP_LENGTH
    counts = np.searchsorted(changes, start + FRAME_LENGTH - 1) - np.searchsorted(changes, start)
    return counts / (FRAME_LENGTH - 1)


def n_frames_for(n_samples: int) -> int:
    """Frames :func:`extract` returns for ``n_samples`` samples (at least one)."""
    return 1 + max(0, int(n_samples)) // HOP_LENGTH


_COLUMN = {name: i for i, name in enumerate(BASE_NAMES)}
_MFCC_COLUMNS = slice(_COLUMN["mfcc1"], _COLUMN[f"mfcc{N_MFCC}"] + 1)


def _spectral(frames: np.ndarray, out: np.ndarray) -> None:
    """Writes the descriptors of the 16 kHz spectrum into ``out`` (the base matrix)."""
    power = _power_spectrum(frames, _WINDOW_64, N_FFT).astype(np.float32)
    mag = np.sqrt(power)
    total = power.sum(axis=1) + _EPS
    out[:, _COLUMN["log_energy"]] = 10.0 * np.log10(total)
    mel = power @ _MEL.T + _EPS
    log_mel = np.log(mel)
    out[:, _COLUMN["loudness"]] = np.exp(0.3 * log_mel).sum(axis=1)
    out[:, _MFCC_COLUMNS] = log_mel @ _DCT
    mag_sum = mag.sum(axis=1) + _EPS
    out[:, _COLUMN["centroid"]] = (mag @ _FREQS) / mag_sum / 1000.0
    cumulative = np.cumsum(power, axis=1)
    rolloff = np.argmax(cumulative >= 0.85 * cumulative[:, -1:], axis=1)
    out[:, _COLUMN["rolloff85"]] = _FREQS[rolloff] / 1000.0
    log_power = np.log(power + _EPS)
    out[:, _COLUMN["flatness"]] = np.exp(log_power.mean(axis=1)) / (power.mean(axis=1) + _EPS)
    db = log_power * np.float32(10.0 / np.log(10.0))
    out[:, _COLUMN["slope_0_500"]] = _slope(db, _B_0_500, _SLOPE_0_500)
    out[:, _COLUMN["slope_500_1500"]] = _slope(db, _B_500_1500, _SLOPE_500_1500)
    out[:, _COLUMN["alpha_ratio"]] = 10.0 * np.log10(
        (power[:, _B_ALPHA_LO].sum(axis=1) + _EPS) / (power[:, _B_ALPHA_HI].sum(axis=1) + _EPS)
    )
    out[:, _COLUMN["hammarberg"]] = db[:, _B_HAM_LO].max(axis=1) - db[:, _B_HAM_HI].max(axis=1)
    norm_mag = mag / mag_sum[:, None]
    out[0, _COLUMN["flux"]] = 0.0
    out[1:, _COLUMN["flux"]] = np.sqrt(np.sum(np.diff(norm_mag, axis=0) ** 2, axis=1))


def extract(y: np.ndarray, sr: int = SR) -> np.ndarray:
    """Descriptors of ``y`` (mono samples at 16 kHz), shape (n_frames, N_FEATURES), float32.

    Frame ``i`` is centred on sample ``i * HOP_LENGTH``; the result is
    deterministic and depends only on the samples.
    """
    if sr != SR:
        raise ValueError(f"features are defined at {SR} Hz, got sr={sr}; resample first")
    y = np.asarray(y, dtype=np.float32)
    if y.ndim != 1:
        raise ValueError(f"expected mono samples (1-D), got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        y = np.nan_to_num(y, nan=0.0, posinf=0.0, neginf=0.0)
    n = n_frames_for(len(y))
    frames = _frames(y, FRAME_LENGTH, HOP_LENGTH, n)
    pitch_frames = _frames(_decimate2(y), PITCH_FRAME_LENGTH, PITCH_HOP, n)

    base = np.full((n, len(BASE_NAMES)), np.nan, dtype=np.float32)  # a column left out shows
    _spectral(frames, base)
    f0, voicing, pitch_power = _pitch(pitch_frames)
    base[:, _COLUMN["voicing"]] = voicing
    base[:, _COLUMN["h1_h2"]] = _h1_h2(pitch_power, f0)
    voiced = f0 > 0
    semitones = np.where(voiced, 12.0 * np.log2(np.maximum(f0, 1.0) / 27.5), 0.0)
    base[:, _COLUMN["f0_semitone"]] = _interpolate_unvoiced(semitones.astype(np.float32), voiced)
    v = np.clip(voicing, 1e-3, 1.0 - 1e-3)
    base[:, _COLUMN["hnr_db"]] = np.clip(10.0 * np.log10(v / (1.0 - v)), -20.0, 30.0)
    base[:, _COLUMN["zcr"]] = _zero_crossing_rate(y, n)
    return np.concatenate([base, deltas(base)], axis=1)


# ---------------------------------------------------------------------------
# Feature cache shared by training, protocols and evaluation.


def default_cache_dir() -> Path:
    """``$SER_CACHE`` or ``~/.cache/ser``: outside the repository, reused across runs."""
    return Path(os.environ.get("SER_CACHE", Path.home() / ".cache" / "ser"))


def _load_audio(path: Path) -> np.ndarray:
    """Samples at :data:`SR` through the project's loader (lazy import: soundfile)."""
    try:
        from ser import audio  # lazy: keeps this module numpy-only at import
    except ImportError:  # the front end is not installed: read and resample here
        import soundfile as sf
        from scipy.signal import resample_poly

        y, sr = sf.read(str(path), dtype="float32", always_2d=True)
        y = y.mean(axis=1)
        if sr != SR:
            g = np.gcd(int(sr), SR)
            y = resample_poly(y, SR // g, int(sr) // g).astype(np.float32)
        return y
    return audio.load(path, sr=SR)


class FeatureCache:
    """Features of many files, computed once and kept in one ``.npz`` per key.

    The key hashes the feature version, the augmentation name and the files'
    resolved paths, sizes and mtimes, so a changed corpus or a new descriptor
    set is re-extracted instead of silently reused.
    """

    def __init__(self, cache_dir: Path | str | None = None):
        self.dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()

    def key(self, paths: list[Path], variant: str = "clean") -> str:
        # the resampler is part of what made the features (libsoxr since it replaced the
        # hand-written one: files not at 16 kHz changed slightly)
        h = hashlib.sha1(f"v{VERSION}:{variant}:{N_FEATURES}:soxr-hq".encode())
        for p in paths:
            try:
                st = os.stat(p)
                h.update(f"{Path(p).resolve()}:{st.st_size}:{int(st.st_mtime)}\n".encode())
            except OSError:
                h.update(f"{p}:missing\n".encode())
        return h.hexdigest()[:16]

    def get(
        self,
        paths: list[Path],
        name: str = "features",
        variant: str = "clean",
        transform=None,
        progress: bool = False,
    ) -> tuple[list[np.ndarray | None], list[str | None]]:
        """Features per path (None where unreadable) and an error message per path.

        ``transform(y, index) -> y`` (e.g. augmentation) runs on the samples
        before extraction; ``variant`` must name it so caches do not mix.
        """
        paths = [Path(p) for p in paths]
        file = self.dir / f"{name}-{variant}-{self.key(paths, variant)}.npz"
        if file.exists():
            with np.load(file, allow_pickle=False) as z:
                data, offsets = z["data"], z["offsets"]
                errors = json.loads(str(z["errors"]))
            feats = [
                None if errors[i] is not None else data[offsets[i] : offsets[i + 1]]
                for i in range(len(paths))
            ]
            return feats, errors
        feats: list[np.ndarray | None] = []
        errors: list[str | None] = []
        iterator = paths
        if progress:
            from tqdm import tqdm

            iterator = tqdm(paths, desc=f"features {name}/{variant}", unit="file", leave=False,
                            mininterval=1.0)
        for i, p in enumerate(iterator):
            try:
                y = _load_audio(p)
                if transform is not None:
                    y = transform(y, i)
                feats.append(extract(y))
                errors.append(None)
            except Exception as exc:  # noqa: BLE001 (reported per file, never silently)
                feats.append(None)
                # an InputError names the file already; anything else gets its name here
                errors.append(str(exc) if str(exc).startswith(str(p)) else f"{p}: {exc}")
        lengths = [0 if f is None else len(f) for f in feats]
        offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        good = [f for f in feats if f is not None]
        data = np.concatenate(good) if good else np.zeros((0, N_FEATURES), np.float32)
        self.dir.mkdir(parents=True, exist_ok=True)
        tmp = file.with_suffix(f".tmp{os.getpid()}.npz")
        np.savez(tmp, data=data, offsets=offsets, errors=np.array(json.dumps(errors)))
        os.replace(tmp, file)
        return feats, errors
