"""Labelled noisy speech for the VAD: built from the real corpora plus synthetic noise.

Shared by the benchmark (``bench/bench_vad.py``) and the training recipe
(``recipes/vad/train_vad.py``), so both use one definition of ground truth:

* A *session* is one speaker's utterance files, each zero-padded to whole
  20 ms frames, concatenated with silences of 0.2 to 3 s (digital zero).
* Ground truth comes from the clean signal, per file: a frame is speech when
  its energy is within ``LABEL_RANGE_DB`` of the file's loudest frame and at
  least ``LABEL_ABOVE_FLOOR_DB`` above the file's quiet floor (10th
  percentile, but at most ``LABEL_FLOOR_DB`` under the loudest frame: a file
  with no silence of its own does not count its quiet speech as floor); gaps of up to 2 frames are closed (stop closures are speech)
  and single-frame blips removed.
* Noise is scaled to an SNR over the speech frames (active speech level vs
  mean noise power).  Noises: white, pink (1/f), brown (1/f^2), babble
  (6 overlapped talkers not in the session), motor (whine with harmonics,
  switching on and off) and fan (broadband hum with blade tones).
* The benchmark: RAVDESS Actor_01 (all 60 files; 20 with ``quick``), clean,
  white / pink / babble at 20, 10, 5, 0 dB, and motor / fan at 10 and 5 dB.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ser import audio

FRAME = 320
LABEL_RANGE_DB = 35.0
LABEL_ABOVE_FLOOR_DB = 12.0
LABEL_FLOOR_DB = 45.0


def data_root() -> Path:
    default = Path(__file__).resolve().parent.parent.parent / "shared" / "corpora"
    return Path(os.environ.get("SER_DATA_ROOT", default))


def ravdess_files(root: Path, actor: int) -> list[Path]:
    return sorted((root / "ravdess" / f"Actor_{actor:02d}").glob("*.flac"))


def emodb_files(root: Path, speakers: list[str] | None = None) -> list[Path]:
    files = sorted((root / "emodb" / "wav").glob("*.wav"))
    return [f for f in files if speakers is None or f.name[:2] in speakers]


def emovo_files(root: Path, speaker: str) -> list[Path]:
    return sorted((root / "emovo" / speaker).glob("*.flac"))


# ------------------------------------------------------------------ labels


def frame_energy_db(y: np.ndarray) -> np.ndarray:
    n = -(-len(y) // FRAME)
    pad = np.zeros(n * FRAME, dtype=np.float64)
    pad[:len(y)] = y
    return 10 * np.log10((pad.reshape(n, FRAME) ** 2).mean(axis=1) + 1e-12)


def _close_gaps(lab: np.ndarray, max_gap: int, min_run: int) -> np.ndarray:
    lab = lab.copy()
    idx = np.flatnonzero(lab)
    if len(idx) == 0:
        return lab
    for a, b in zip(idx[:-1], idx[1:]):
        if 1 < b - a <= max_gap + 1:
            lab[a:b] = True
    edges = np.diff(np.concatenate([[0], lab.astype(np.int8), [0]]))
    for s, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        if e - s < min_run:
            lab[s:e] = False
    return lab


def energy_labels(y: np.ndarray) -> np.ndarray:
    """Ground-truth speech frames of one clean utterance file.

    The floor is the file's 10th percentile but at most ``LABEL_FLOOR_DB`` under
    its loudest frame: a file that is speech throughout (EmoDB's trimmed clips)
    has no silence of its own, and its quiet speech is not its floor."""
    e = frame_energy_db(y)
    floor = min(np.percentile(e, 10), e.max() - LABEL_FLOOR_DB)
    thr = max(e.max() - LABEL_RANGE_DB, floor + LABEL_ABOVE_FLOOR_DB)
    return _close_gaps(e > thr, max_gap=2, min_run=2)


# ------------------------------------------------------------------ sessions


@dataclass
class Session:
    y: np.ndarray  # clean float32 at 16 kHz
    labels: np.ndarray  # bool per 20 ms frame


def _padded(y: np.ndarray) -> np.ndarray:
    n = -(-len(y) // FRAME) * FRAME
    out = np.zeros(n, dtype=np.float32)
    out[:len(y)] = y
    return out


def build_session(files: list[Path], rng: np.random.Generator,
                  gap_range: tuple[float, float] = (0.2, 3.0), lead: float = 1.0,
                  transform=None) -> Session:
    """Concatenate files with random silences; labels per file from its clean energy
    (:func:`energy_labels`), after ``transform`` (a function of one file's samples),
    if given."""
    ys, labs = [np.zeros(int(lead * 50) * FRAME, np.float32)], [np.zeros(int(lead * 50), bool)]
    for f in files:
        y = audio.load(f)
        y = _padded(transform(y) if transform is not None else y)
        ys.append(y)
        labs.append(energy_labels(y))
        g = int(round(rng.uniform(*gap_range) * 50))
        ys.append(np.zeros(g * FRAME, np.float32))
        labs.append(np.zeros(g, bool))
    return Session(np.concatenate(ys), np.concatenate(labs))


# ------------------------------------------------------------------ noises


def _shaped(n: int, rng: np.random.Generator, exponent: float) -> np.ndarray:
    """Gaussian noise with power spectrum ~ 1/f^exponent."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / audio.SR)
    spec *= np.maximum(f, 20.0) ** (-exponent / 2)
    x = np.fft.irfft(spec, n=n)
    return (x / x.std()).astype(np.float32)


def white(n, rng):
    return rng.standard_normal(n).astype(np.float32)


def pink(n, rng):
    return _shaped(n, rng, 1.0)


def brown(n, rng):
    return _shaped(n, rng, 2.0)


def babble(n: int, rng: np.random.Generator, files: list[Path], talkers: int = 6) -> np.ndarray:
    """Several talkers at once, each a stream of random files, summed."""
    out = np.zeros(n, np.float64)
    cache: dict[Path, np.ndarray] = {}
    for _ in range(talkers):
        pos = -int(rng.integers(0, audio.SR * 2))
        while pos < n:
            f = files[int(rng.integers(len(files)))]
            if f not in cache:
                y = audio.load(f)
                e = frame_energy_db(y)
                keep = np.repeat(e > e.max() - 40, FRAME)[:len(y)]  # drop the files' silences
                cache[f] = y[keep] / (np.sqrt(np.mean(y[keep] ** 2)) + 1e-9)
            y = cache[f]
            a, b = max(pos, 0), min(pos + len(y), n)
            if b > a:
                out[a:b] += y[a - pos:b - pos]
            pos += len(y)
    return (out / out.std()).astype(np.float32)


def motor(n: int, rng: np.random.Generator) -> np.ndarray:
    """Robot servo: a gliding whine with harmonics and hiss, switching on and off."""
    t = np.arange(n) / audio.SR
    f0 = rng.uniform(80, 500) * (1 + 0.15 * np.sin(2 * np.pi * rng.uniform(0.1, 1.0) * t))
    phase = 2 * np.pi * np.cumsum(f0) / audio.SR
    x = sum(np.sin(k * phase + rng.uniform(0, 6.3)) / k ** rng.uniform(0.5, 1.5)
            for k in range(1, 12))
    x = x / np.std(x) + 0.5 * brown(n, rng) + 0.3 * white(n, rng)
    env = np.zeros(n)
    pos = 0
    on = rng.random() < 0.5
    while pos < n:
        d = int(rng.uniform(0.3, 4.0) * audio.SR)
        env[pos:pos + d] = 1.0 if on else 0.05
        pos += d
        on = not on
    ramp = np.ones(400) / 400  # 25 ms attack/release
    env = np.convolve(env, ramp, mode="same")
    x = x * env
    return (x / (x.std() + 1e-9)).astype(np.float32)


def fan(n: int, rng: np.random.Generator) -> np.ndarray:
    """A fan: coloured broadband noise plus a blade-pass tone and harmonics."""
    t = np.arange(n) / audio.SR
    f = rng.uniform(40, 200)
    tone = sum(np.sin(2 * np.pi * k * f * t + rng.uniform(0, 6.3)) / k for k in range(1, 6))
    x = _shaped(n, rng, rng.uniform(0.5, 1.5)) + rng.uniform(0.1, 0.6) * tone / np.std(tone)
    return (x / x.std()).astype(np.float32)


def band_limit(y: np.ndarray, kind: str, rng: np.random.Generator | None = None
               ) -> np.ndarray:
    """``"8k"``: through an 8 kHz recorder (resampled down and back up);
    ``"telephone"``: 300-3400 Hz, as a phone line or a cheap microphone passes it;
    ``"lowpass"``: nothing above a cutoff drawn in 3.3-4 kHz (``rng``), as recorders
    with other anti-alias filters leave it."""
    if kind == "8k":
        return audio.resample(audio.resample(y, audio.SR, 8000), 8000, audio.SR)[:len(y)]
    if kind in ("telephone", "lowpass"):
        lo, hi = (300.0, 3400.0) if kind == "telephone" else (0.0, rng.uniform(3300, 4000))
        spec = np.fft.rfft(y.astype(np.float64))
        f = np.fft.rfftfreq(len(y), 1 / audio.SR)
        spec[(f < lo) | (f > hi)] = 0
        return np.fft.irfft(spec, n=len(y)).astype(np.float32)
    raise ValueError(f"band limit {kind!r}: expected 8k, telephone or lowpass")


def mix(session: Session, noise: np.ndarray, snr_db: float) -> np.ndarray:
    """Clean speech plus ``noise`` scaled to ``snr_db`` over the speech frames."""
    y = session.y.astype(np.float64)
    speech = np.repeat(session.labels, FRAME)[:len(y)]
    ps = np.mean(y[speech] ** 2) if speech.any() else np.mean(y ** 2)
    pn = np.mean(noise.astype(np.float64) ** 2)
    out = y + noise * np.sqrt(ps / pn / 10 ** (snr_db / 10))
    peak = np.abs(out).max()
    if peak > 0.99:
        out *= 0.99 / peak
    return out.astype(np.float32)


# ------------------------------------------------------------------ the benchmark set

TEST_SPEAKER = 1  # RAVDESS Actor_01: the benchmark's speaker
BABBLE_SPEAKERS = (2, 3, 4, 5, 6)  # RAVDESS actors whose voices make the test babble
DEV_SPEAKER = 7  # RAVDESS Actor_07: tunes the threshold in the recipe
HELD_OUT = (TEST_SPEAKER, *BABBLE_SPEAKERS, DEV_SPEAKER)  # never used to fit the GMMs


def conditions(quick: bool = False) -> list[tuple[str, str, float | None]]:
    """(name, noise, snr) of every benchmark condition."""
    snrs = (20, 10, 5, 0)
    out = [("clean", "none", None)]
    for kind in ("white", "pink", "babble"):
        for s in snrs:
            if quick and s == 20:
                continue
            out.append((f"{kind} {s} dB", kind, float(s)))
    # robot-room noises, reported only: synthetic, from the same generators as the
    # VAD's training noise (other random draws), so in-domain for the GMM VAD
    for kind in ("motor", "fan"):
        for s in (10, 5):
            if quick and s == 10:
                continue
            out.append((f"{kind} {s} dB", kind, float(s)))
    return out


def build_testset(root: Path, speaker: int = TEST_SPEAKER, quick: bool = False,
                  seed: int = 1234) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """[(condition, noisy signal, ground-truth frames)] for one RAVDESS speaker."""
    rng = np.random.default_rng(seed)
    files = ravdess_files(root, speaker)
    if not files:
        raise FileNotFoundError(f"no RAVDESS files for actor {speaker} under {root}")
    if quick:
        files = [files[i] for i in rng.choice(len(files), 20, replace=False)]
    else:
        files = [files[i] for i in rng.permutation(len(files))]
    sess = build_session(files, rng)
    n = len(sess.y)
    bab_files = [f for a in BABBLE_SPEAKERS for f in ravdess_files(root, a)]
    out = []
    for name, kind, snr in conditions(quick):
        nrng = np.random.default_rng([seed, len(kind)])  # one noise draw per kind
        if kind == "none":
            out.append((name, sess.y, sess.labels))
            continue
        noise = {"white": white, "pink": pink, "motor": motor, "fan": fan}.get(kind)
        z = noise(n, nrng) if noise else babble(n, nrng, bab_files)
        out.append((name, mix(sess, z, snr), sess.labels))
    return out
