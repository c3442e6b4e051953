"""Feature statistics: global, per corpus, per speaker and per stream (numpy only).

Across corpora and microphones the same emotion lands in very different
feature ranges, so every feature is z-normalised before the model sees it.
The statistics come from one of four groupings:

- ``global``: one mean/std over all training frames (stored in the model);
- ``corpus``: one per corpus (training and evaluation on labelled corpora);
- ``speaker``: one per speaker, unsupervised (no labels used), grouped on the
  manifest's ``speaker`` column;
- per stream: :class:`StreamNormalizer` keeps running statistics of one
  microphone (one child) in deployment, the online form of ``speaker``.

Only active frames count (those within :data:`ACTIVE_RANGE_DB` of the
utterance's loud frames), so leading silence does not shift the statistics.

The same groupings also give statistics of utterance *functionals* (mean, std and
percentiles of each descriptor over an utterance, :func:`functionals`), counted in
utterances: the linear anchor (:mod:`ser.anchor`) z-normalises functionals with
its speaker's, and a :class:`Stats` carries them beside the frame statistics.

Speakers who only ever show one arousal class are the trap of per-speaker
normalisation: subtracting their own mean erases part of what sets them apart.
Three guards, all configurable: group statistics are shrunk towards the global
ones with a prior of ``prior_frames`` frames (so small groups and young
streams stay close to the global scale); ``mean_weight`` < 1 removes only
part of the group's mean offset from the global mean while still equalising
scale (the group's std is always used); and with a *session* (speakers recorded
together: the children of one game, a corpus's speakers) the reference is the
session's pooled statistics instead of the global ones
(:func:`fit_session_groups`, :class:`Session`). A session shares the
microphones and the room, so a child's offset from the other children is
mostly the child, where an offset from the training corpora is mostly the
channel.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ser.features import FEATURE_NAMES

ACTIVE_RANGE_DB = 35.0
STD_FLOOR = 1e-3
_ENERGY = FEATURE_NAMES.index("log_energy")


def active_mask(x: np.ndarray) -> np.ndarray:
    """Frames whose energy is within ACTIVE_RANGE_DB of the 95th-percentile frame."""
    if len(x) == 0:
        return np.zeros(0, dtype=bool)
    energy = x[:, _ENERGY]
    return energy >= np.percentile(energy, 95) - ACTIVE_RANGE_DB


def functionals(x: np.ndarray) -> np.ndarray:
    """One utterance's descriptors summarised over its active frames (all frames when
    fewer than two are active): mean, std, 20th, 50th and 80th percentile, (5 D,);
    zeros for an utterance without frames."""
    if len(x) == 0:
        return np.zeros(5 * x.shape[1])
    a = x[active_mask(x)]
    if len(a) < 2:
        a = x
    return np.nan_to_num(np.concatenate([a.mean(0), a.std(0), _quantiles(a, (0.2, 0.5, 0.8))]))


def _quantiles(a: np.ndarray, qs) -> np.ndarray:
    """``np.percentile(a, 100 * qs, axis=0).ravel()`` (linear interpolation) from one sort:
    several times faster on an utterance, which the stream latency budget feels."""
    a = np.sort(a, axis=0)
    out = []
    for q in qs:
        pos = q * (len(a) - 1)
        lo = int(np.floor(pos))
        hi = min(lo + 1, len(a) - 1)
        out.append(a[lo] + (pos - lo) * (a[hi] - a[lo]))
    return np.concatenate(out)


@dataclass(frozen=True)
class Stats:
    """Per-feature mean and standard deviation (float64) and the frames behind them;
    ``functionals``: the same group's statistics of utterance functionals, where known."""

    mean: np.ndarray
    std: np.ndarray
    count: float
    functionals: Stats | None = None

    def apply(self, x: np.ndarray) -> np.ndarray:
        """z-normalised float32 copy of ``x``."""
        return ((x - self.mean) / self.std).astype(np.float32)


class RunningStats:
    """Count, sum and sum of squares in float64: exact, mergeable, streamable."""

    def __init__(self, dim: int):
        self.n = 0.0
        self.s = np.zeros(dim, dtype=np.float64)
        self.ss = np.zeros(dim, dtype=np.float64)

    def update(self, x: np.ndarray, active_only: bool = True) -> RunningStats:
        x = np.asarray(x, dtype=np.float64)
        if active_only:
            x = x[active_mask(x)]
        self.n += len(x)
        self.s += x.sum(axis=0)
        self.ss += np.einsum("ij,ij->j", x, x)
        return self

    def merge(self, other: RunningStats) -> RunningStats:
        self.n += other.n
        self.s += other.s
        self.ss += other.ss
        return self

    def stats(self, prior: Stats | None = None, prior_frames: float = 0.0,
              mean_weight: float = 1.0) -> Stats:
        """Mean/std, shrunk towards ``prior`` by ``prior_frames`` pseudo-frames."""
        n, s, ss = self.n, self.s.copy(), self.ss.copy()
        if prior is not None and prior_frames > 0:
            s += prior_frames * prior.mean
            ss += prior_frames * (prior.std**2 + prior.mean**2)
            n += prior_frames
        if n <= 0:
            if prior is None:
                raise ValueError("no frames and no prior: cannot compute statistics")
            return prior
        mean = s / n
        std = np.sqrt(np.maximum(ss / n - mean**2, 0.0))
        std = np.maximum(std, STD_FLOOR)
        if prior is not None and mean_weight < 1.0:
            mean = prior.mean + mean_weight * (mean - prior.mean)
        return Stats(mean, std, float(self.n))


def fit(features: Iterable[np.ndarray]) -> Stats:
    """Global statistics of many utterances' frames."""
    features = list(features)
    rs = RunningStats(features[0].shape[1])
    for x in features:
        rs.update(x)
    return rs.stats()


def fit_groups(features: Sequence[np.ndarray], groups: Sequence[Hashable],
               prior: Stats | None = None, prior_frames: float = 0.0,
               mean_weight: float = 1.0) -> dict[Hashable, Stats]:
    """Statistics per group (speaker or corpus), unsupervised: labels are never read."""
    running: dict[Hashable, RunningStats] = {}
    for x, g in zip(features, groups, strict=True):
        running.setdefault(g, RunningStats(x.shape[1])).update(x)
    return {g: r.stats(prior, prior_frames, mean_weight) for g, r in running.items()}


def fit_session_groups(features: Sequence[np.ndarray], groups: Sequence[Hashable],
                       sessions: Sequence[Hashable], prior: Stats, prior_frames: float = 0.0,
                       mean_weight: float = 1.0) -> dict[Hashable, Stats]:
    """Statistics per group, each shrunk towards (and its mean kept ``1 - mean_weight``
    of the way from) its session's pooled statistics, which are shrunk towards ``prior``.

    A group must lie in one session. With ``mean_weight`` 1 only the shrinkage differs
    from :func:`fit_groups` (towards the session, not the prior)."""
    refs = fit_groups(features, sessions, prior=prior, prior_frames=prior_frames)
    running: dict[Hashable, RunningStats] = {}
    home: dict[Hashable, Hashable] = {}
    for x, g, s in zip(features, groups, sessions, strict=True):
        if home.setdefault(g, s) != s:
            raise ValueError(f"group {g!r} lies in two sessions ({home[g]!r}, {s!r})")
        running.setdefault(g, RunningStats(x.shape[1])).update(x)
    return {g: r.stats(refs[home[g]], prior_frames, mean_weight) for g, r in running.items()}


def fit_functional_groups(features: Sequence[np.ndarray], groups: Sequence[Hashable],
                          prior: Stats, prior_count: float) -> dict[Hashable, Stats]:
    """Statistics of utterance functionals per group, shrunk towards ``prior`` (the
    training utterances') by ``prior_count`` pseudo-utterances."""
    running: dict[Hashable, RunningStats] = {}
    for x, g in zip(features, groups, strict=True):
        running.setdefault(g, RunningStats(len(prior.mean))).update(
            functionals(x)[None], active_only=False)
    return {g: r.stats(prior, prior_count) for g, r in running.items()}


def normalize_grouped(features: Sequence[np.ndarray], groups: Sequence[Hashable],
                      prior: Stats | None = None, prior_frames: float = 0.0,
                      mean_weight: float = 1.0) -> list[np.ndarray]:
    """Each utterance z-normalised with its group's statistics."""
    table = fit_groups(features, groups, prior, prior_frames, mean_weight)
    return [table[g].apply(x) for x, g in zip(features, groups, strict=True)]


class Session:
    """Pooled running statistics of the streams recorded together (one per child of a
    game): the reference a :class:`StreamNormalizer` keeps part of its offset from."""

    def __init__(self, prior: Stats, prior_frames: float = 3000.0):
        self.prior = prior
        self.prior_frames = float(prior_frames)
        self.running = RunningStats(len(prior.mean))

    def stats(self) -> Stats:
        return self.running.stats(self.prior, self.prior_frames)


class StreamNormalizer:
    """Running statistics of one stream (one child's microphone), primed by a prior.

    ``push(x)`` adds the utterance's frames to the stream's statistics and
    returns it normalised with them, so even the first utterance is scaled by
    (mostly) the prior and the stream adapts as it speaks. With a ``session`` the
    stream's frames also feed the session's, and the stream is shrunk towards the
    session's statistics, ``mean_weight`` then keeping part of its offset from them.
    With a ``functional_prior`` (Stats of utterance functionals) the stream also keeps
    its utterances' functional statistics, shrunk towards it by
    ``functional_prior_count`` utterances (the linear anchor's input; no session).
    """

    def __init__(self, prior: Stats, prior_frames: float = 3000.0, mean_weight: float = 1.0,
                 session: Session | None = None, functional_prior: Stats | None = None,
                 functional_prior_count: float = 1.0):
        self.prior = prior
        self.prior_frames = float(prior_frames)
        self.mean_weight = float(mean_weight)
        self.session = session
        self.running = RunningStats(len(prior.mean))
        self.functional_prior = functional_prior
        self.functional_prior_count = float(functional_prior_count)
        self.heard = None if functional_prior is None else RunningStats(len(functional_prior.mean))

    def update(self, x: np.ndarray) -> None:
        """Add one utterance's frames (active ones only) to the stream and its session."""
        self.running.update(x)
        if self.session is not None:
            self.session.running.update(x)
        if self.heard is not None:
            self.heard.update(functionals(x)[None], active_only=False)

    def stats(self) -> Stats:
        ref = self.prior if self.session is None else self.session.stats()
        out = self.running.stats(ref, self.prior_frames, self.mean_weight)
        if self.heard is None:
            return out
        return replace(out, functionals=self.heard.stats(self.functional_prior,
                                                         self.functional_prior_count))

    def push(self, x: np.ndarray) -> np.ndarray:
        self.update(x)
        return self.stats().apply(x)
