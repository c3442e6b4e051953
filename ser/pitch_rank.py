"""Where an utterance's pitch falls among its stream's: a causal, untrained arousal cue.

Why: within one child's session, excited utterances sit higher in that child's
pitch range than calm ones, whatever the language or voice. Splitting a
recording's utterances at the median of their mean F0 is an untrained baseline
the model must beat (``bench/bench_sessions.py``), and it beats the model where
a language or voice moves the model's absolute cues (Korean speakers heard as
high). :class:`PitchRank` gives the same cue causally: the rank of the
utterance's mean F0 among the utterances heard so far, itself included, shrunk
towards 0.5 by ``prior`` pseudo-utterances so that a young stream says little.
A stream fuses it with the model's P(high) (``normalization.f0_rank_weight``;
:class:`ser.recognize.StreamRecognizer`). It assumes a session holds both
arousal classes; a child who stays calm throughout is ranked half high.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ser import features
from ser.normalize import active_mask

_VOICING = features.FEATURE_NAMES.index("voicing")
_F0 = features.FEATURE_NAMES.index("f0_semitone")


def mean_f0(x: np.ndarray) -> float:
    """Mean F0 (semitones) over an utterance's voiced active frames (nan if none)."""
    voiced = active_mask(x) & (x[:, _VOICING] >= features.VOICING_THRESHOLD)
    f0 = x[voiced, _F0]
    return float(f0.mean()) if len(f0) else float("nan")


class PitchRank:
    """The stream's last ``window`` utterance pitches; :meth:`update` ranks a new one."""

    def __init__(self, prior: float = 2.0, window: int = 300):
        if prior < 0 or window < 1:
            raise ValueError("PitchRank needs prior >= 0 and window >= 1")
        self.prior = float(prior)
        self.heard: deque[float] = deque(maxlen=int(window))

    def update(self, f0: float) -> float:
        """Add one utterance's mean F0 and return its rank in [0, 1] (0.5: no evidence,
        an unvoiced utterance included, which is not added)."""
        if not np.isfinite(f0):
            return 0.5
        self.heard.append(float(f0))
        others = len(self.heard) - 1
        if others == 0:
            return 0.5
        past = np.fromiter(self.heard, float)
        below = np.sum(past < f0) + 0.5 * (np.sum(past == f0) - 1)
        return 0.5 + others / (others + self.prior) * (below / others - 0.5)
