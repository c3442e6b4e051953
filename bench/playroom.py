"""Playroom scenes for wearer detection: a lapel microphone that hears other children.

Shared by ``bench/bench_wearer.py`` (which reports) and the tuning of the
wearer gate, so both use one definition of ground truth and one speaker split:

* **Wearer.** One speaker's utterance files with 0.2-3 s pauses (``vad_testset.
  build_session``), about 200 s; ground truth from the clean signal, per file,
  as the VAD's (``vad_testset.energy_labels``).
* **Background talkers.** Speakers of the *other* corpora, never the wearer's,
  two to three at once (training rooms also draw from the wearer's corpus).  ``continuous``: each talker's files follow one another
  with their silences cut (no pause anywhere); ``intermittent``: each talker
  pauses 1-6 s between files, so the background comes and goes.  Scaled so the
  background's active level is ``below_db`` under the wearer's active level,
  plus pink noise 25 dB under the wearer.
* **Cross-talk scenes.** Three children, each with a microphone, each pausing
  1-8 s between utterances (turns, with overlaps); every child's voice leaks
  into the other two microphones 10-20 dB down with a 1-5 ms delay, plus pink
  noise.  Ground truth per microphone is its wearer's frames.
* **Speaker split.** ``TUNE`` and ``REPORT`` partition the speakers of
  RAVDESS, EmoDB and EMOVO; a scene draws wearer and background from one
  partition only, so no speaker is in both the data tuned on and the data
  reported.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench import vad_testset as vt
from ser import audio

FRAME = vt.FRAME

# speaker partitions: (corpus, speaker id)
TUNE = ([("ravdess", a) for a in range(8, 13)] + [("emodb", s) for s in ("03", "08", "09", "10")]
        + [("emovo", s) for s in ("f1", "m1")])
REPORT = ([("ravdess", a) for a in range(13, 25)]
          + [("emodb", s) for s in ("11", "12", "13", "14", "15", "16")]
          + [("emovo", s) for s in ("f2", "f3", "m2", "m3")])


def speaker_files(root: Path, corpus: str, spk) -> list[Path]:
    if corpus == "ravdess":
        return vt.ravdess_files(root, int(spk))
    if corpus == "emodb":
        return vt.emodb_files(root, [str(spk)])
    return vt.emovo_files(root, str(spk))


@dataclass
class Scene:
    """One microphone's signal and its wearer's frames."""

    name: str
    wearer: str  # "corpus/speaker"
    y: np.ndarray  # float32, 16 kHz
    labels: np.ndarray  # bool per 20 ms frame: the wearer speaks


def _active_power(y: np.ndarray, labels: np.ndarray | None = None) -> float:
    """Mean power over active frames (labelled, or within 40 dB of the loudest)."""
    n = len(y) // FRAME
    e = (y[:n * FRAME].astype(np.float64).reshape(n, FRAME) ** 2).mean(axis=1)
    if labels is not None:
        act = labels[:n]
    else:
        act = e > e.max() * 1e-4
    return float(e[act].mean()) if act.any() else float(e.mean() + 1e-12)


def _load_cut(f: Path, cache: dict) -> np.ndarray:
    """A file with its leading, trailing and inner silences cut (frames 40 dB down)."""
    if f not in cache:
        y = audio.load(f)
        e = vt.frame_energy_db(y)
        keep = np.repeat(e > e.max() - 40, FRAME)[:len(y)]
        cache[f] = y[keep].astype(np.float32)
    return cache[f]


def talker(n: int, rng: np.random.Generator, files: list[Path], intermittent: bool,
           cache: dict) -> np.ndarray:
    """One background talker: a stream of their files, with or without pauses."""
    out = np.zeros(n, np.float32)
    pos = -int(rng.integers(0, audio.SR * 2))
    while pos < n:
        y = _load_cut(files[int(rng.integers(len(files)))], cache)
        y = y / (np.sqrt(np.mean(y.astype(np.float64) ** 2)) + 1e-9)
        a, b = max(pos, 0), min(pos + len(y), n)
        if b > a:
            out[a:b] += y[a - pos:b - pos]
        pos += len(y)
        if intermittent:
            pos += int(rng.uniform(1.0, 6.0) * audio.SR)
    return out


def background(n: int, rng: np.random.Generator, pools: list[list[Path]], intermittent: bool,
               cache: dict, talkers: int = 3) -> np.ndarray:
    """Two to ``talkers`` other speakers at once, each from their own files."""
    k = int(rng.integers(2, talkers + 1))
    idx = rng.choice(len(pools), size=min(k, len(pools)), replace=False)
    return sum(talker(n, rng, pools[i], intermittent, cache) for i in idx)


def _fft_convolve(x: np.ndarray, h: np.ndarray) -> np.ndarray:
    m = len(x) + len(h) - 1
    nfft = 1 << (m - 1).bit_length()
    return np.fft.irfft(np.fft.rfft(x, nfft) * np.fft.rfft(h, nfft), nfft)[:m].astype(np.float32)


def _scale_to(x: np.ndarray, power: float, ref_power: float, below_db: float) -> np.ndarray:
    return (x * np.sqrt(ref_power / max(power, 1e-20) / 10 ** (below_db / 10))).astype(np.float32)


def child_like(steps: float):
    """A file transform that raises pitch and formants together by ``steps`` semitones
    (librosa's resampling pitch shift: a shorter vocal tract, roughly a child's);
    none for 0."""
    if not steps:
        return None
    import librosa  # bench-only (the dev extra)

    def shift(y: np.ndarray) -> np.ndarray:
        return librosa.effects.pitch_shift(np.asarray(y, np.float32), sr=audio.SR,
                                           n_steps=steps).astype(np.float32)
    return shift


def room_response(rt60: float, rng: np.random.Generator, drr_db: float = -5.0) -> np.ndarray:
    """A far talker's room: a direct path, then an exponentially decaying noise tail
    (-60 dB at ``rt60`` s) carrying ``-drr_db`` dB more energy than the direct path
    (a few metres away); unit energy in all."""
    n = max(2, int(rt60 * audio.SR))
    t = np.arange(1, n) / audio.SR
    tail = rng.standard_normal(n - 1) * np.exp(-3 * np.log(10) * t / rt60)
    tail *= np.sqrt(10 ** (-drr_db / 10) / np.sum(tail ** 2))
    h = np.concatenate([[1.0], tail])
    return (h / np.sqrt(np.sum(h ** 2))).astype(np.float32)


def wearer_session(root: Path, corpus: str, spk, rng: np.random.Generator,
                   seconds: float = 200.0, gaps: tuple[float, float] = (0.2, 3.0),
                   pitch_steps: float = 0.0) -> vt.Session:
    files = speaker_files(root, corpus, spk)
    files = [files[i] for i in rng.permutation(len(files))]
    # about `seconds` of speech and pauses: files average their length + the mean pause
    mean_len = np.mean([audio.info(f).duration for f in files[:10]]) + np.mean(gaps)
    k = max(5, min(len(files), int(seconds / mean_len)))
    return vt.build_session(files[:k], rng, gaps, transform=child_like(pitch_steps))


def _pools(root: Path, partition, wearer: tuple, other_corpora: bool) -> list[list[Path]]:
    """Background talkers' files: the other speakers of ``partition``, of the other
    corpora only where ``other_corpora`` (the report), of any corpus otherwise."""
    return [fs for c, s in partition
            if (c, s) != wearer and (c != wearer[0] or not other_corpora)
            for fs in [speaker_files(root, c, s)] if fs]


@dataclass(frozen=True)
class Condition:
    """A microphone's room: background talkers and noise, in dB below the wearer."""

    name: str
    talkers: str = "none"  # none | continuous | intermittent
    talkers_db: float = 15.0
    noise: str = "pink"  # pink | white
    noise_db: float = 45.0  # a quiet room still has a little noise
    reverb: float = 0.0  # RT60 (s) of the room the background talkers are heard through


def report_conditions() -> list[Condition]:
    """The single-microphone conditions the bench reports."""
    return [Condition("quiet"), Condition("pink 20 dB", noise_db=20.0),
            Condition("pink 10 dB", noise_db=10.0),
            Condition("talkers 20 dB", "continuous", 20.0, noise_db=25.0),
            Condition("talkers 15 dB", "continuous", 15.0, noise_db=25.0),
            Condition("talkers 10 dB", "continuous", 10.0, noise_db=25.0),
            Condition("intermittent 15 dB", "intermittent", 15.0, noise_db=25.0)]


def training_conditions(rng: np.random.Generator, k: int) -> list[Condition]:
    """``k`` rooms drawn at random, wider than the report's: no talkers, continuous or
    intermittent ones 6-25 dB down; pink or white noise 8-50 dB down."""
    out = []
    for i in range(k):
        talkers = ("none", "continuous", "intermittent")[int(rng.choice(3, p=[0.3, 0.4, 0.3]))]
        out.append(Condition(f"train {i}", talkers, float(rng.uniform(6, 25)),
                             ("pink", "white")[int(rng.random() < 0.3)],
                             float(rng.uniform(8, 50))))
    return out


def _wearer_order(partition, n_wearers: int, rng: np.random.Generator) -> list[tuple]:
    """Round-robin over the corpora, so every corpus wears the microphone."""
    by_corpus: dict[str, list] = {}
    for c, s in partition:
        by_corpus.setdefault(c, []).append(s)
    order = []
    while len(order) < n_wearers and any(by_corpus.values()):
        for c in list(by_corpus):
            if by_corpus[c] and len(order) < n_wearers:
                order.append((c, by_corpus[c].pop(int(rng.integers(len(by_corpus[c]))))))
    return order


def build_scenes(root: Path, partition, n_wearers: int, seed: int = 7,
                 seconds: float = 200.0, conditions=None, per_wearer: int = 0,
                 other_corpora: bool = True, pitch_steps: float = 0.0) -> list[Scene]:
    """Every condition for ``n_wearers`` wearers drawn in turn from ``partition``
    (``conditions``, default the report's; or ``per_wearer`` random training rooms);
    ``pitch_steps``: every wearer's voice made child-like (:func:`child_like`)."""
    rng = np.random.default_rng(seed)
    cache: dict = {}
    scenes = []
    for corpus, spk in _wearer_order(partition, n_wearers, rng):
        sess = wearer_session(root, corpus, spk, rng, seconds, pitch_steps=pitch_steps)
        n = len(sess.y)
        p_w = _active_power(sess.y, sess.labels)
        pools = _pools(root, partition, (corpus, spk), other_corpora)
        rooms = (training_conditions(rng, per_wearer) if per_wearer
                 else conditions or report_conditions())
        for ci, room in enumerate(rooms):
            crng = np.random.default_rng([seed, ci, len(scenes)])
            y = sess.y.astype(np.float32).copy()
            if room.talkers != "none":
                b = background(n, crng, pools, room.talkers == "intermittent", cache)
                if room.reverb > 0:
                    h = room_response(room.reverb, crng)
                    b = _fft_convolve(b, h)[:n]
                y = y + _scale_to(b, _active_power(b), p_w, room.talkers_db)
            z = vt.pink(n, crng) if room.noise == "pink" else vt.white(n, crng)
            y = y + _scale_to(z, _active_power(z), p_w, room.noise_db)
            peak = float(np.abs(y).max())
            if peak > 0.99:
                y = y * (0.99 / peak)
            scenes.append(Scene(room.name, f"{corpus}/{spk}", y.astype(np.float32), sess.labels))
    return scenes


# ------------------------------------------------------------------ cross-talk


@dataclass
class CrossTalkScene:
    """Several microphones recorded together; ``labels[i]``: child i speaks."""

    wearers: list[str]
    mics: list[np.ndarray]
    labels: list[np.ndarray]


def build_crosstalk(root: Path, partition, n_scenes: int, seed: int = 11,
                    seconds: float = 120.0, children: int = 3) -> list[CrossTalkScene]:
    """Scenes of ``children`` microphones; every voice leaks 10-20 dB down, 1-5 ms late."""
    rng = np.random.default_rng(seed)
    speakers = list(partition)
    out = []
    for _ in range(n_scenes):
        pick = [speakers[i] for i in rng.choice(len(speakers), size=children, replace=False)]
        # children take turns, with overlaps: each pauses 1-8 s, so talks about a third
        # of the time, and two often talk at once
        sess = [wearer_session(root, c, s, rng, seconds, (1.0, 8.0)) for c, s in pick]
        n = max(len(s.y) for s in sess)
        clean = [np.pad(s.y, (0, n - len(s.y))) for s in sess]
        labels = [np.pad(s.labels, (0, n // FRAME - len(s.labels))) for s in sess]
        # every child speaks at their own level on their own microphone
        gains = [1.0 / np.sqrt(_active_power(s.y, s.labels)) * 10 ** (rng.uniform(-20, -14) / 20)
                 for s in sess]
        mics = []
        for i in range(children):
            y = clean[i] * gains[i]
            for j in range(children):
                if j == i:
                    continue
                delay = int(round(rng.uniform(0.001, 0.005) * audio.SR))
                leak = 10 ** (-rng.uniform(10, 20) / 20)
                y = y + np.concatenate([np.zeros(delay), clean[j][:n - delay]]) * gains[j] * leak
            z = vt.pink(n, rng)
            p = _active_power(clean[i] * gains[i], labels[i])
            y = y + _scale_to(z, _active_power(z), p, 30.0)
            mics.append(y.astype(np.float32))
        out.append(CrossTalkScene([f"{c}/{s}" for c, s in pick], mics, labels))
    return out
