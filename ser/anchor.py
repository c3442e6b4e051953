"""The linear anchor: speaker-z-normalised utterance functionals and a linear SVM.

This is the issue's baseline recipe (eGeMAPS-style functionals, per-speaker
z-normalisation, linear SVM) on this project's descriptors. Within a corpus it
ties the LSTM but errs on other files, so where the speaker is known the
runtime averages the two (late fusion, ``anchor.weight`` in the model's config;
:meth:`ser.runtime.ArousalModel.predict`). A stream does not have all of a
speaker's utterances: it z-normalises each utterance's functionals with those
heard so far, shrunk towards the training utterances' statistics by
``prior_utterances`` (:class:`ser.normalize.StreamNormalizer`).

Numpy at run time; fitting uses scikit-learn's ``LinearSVC`` (liblinear), the
standard solver for this model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ser.normalize import RunningStats, Stats, functionals

Z_CLIP = 10.0  # |z| of a functional; guards a descriptor that barely varies in training


@dataclass(frozen=True)
class LinearAnchor:
    """``P(high) = sigmoid(scale * (w . z + b))`` over z-normalised functionals."""

    w: np.ndarray        # (5 D,)
    b: float
    prior: Stats         # the training utterances' functional statistics
    prior_utterances: float = 1.0
    scale: float = 2.0   # the SVM margin's squashing into a probability (its margin is +-1)

    def z(self, x: np.ndarray, speaker: Stats) -> np.ndarray:
        """One utterance's functionals z-normalised with its speaker's statistics."""
        return np.clip((functionals(x) - speaker.mean) / speaker.std, -Z_CLIP, Z_CLIP)

    def p_high(self, features_list: Sequence[np.ndarray],
               speakers: Sequence[Stats]) -> np.ndarray:
        """P(high) per utterance from its frames and its speaker's functional statistics."""
        if len(features_list) == 0:
            return np.zeros(0)
        z = np.stack([self.z(x, s) for x, s in zip(features_list, speakers, strict=True)])
        return 1.0 / (1.0 + np.exp(-self.scale * (z @ self.w + self.b)))


def speaker_z(f: np.ndarray, groups: Sequence) -> np.ndarray:
    """Functionals (n, 5 D) z-normalised over each group's utterances (whole-speaker
    statistics, no prior): the training input of the anchor."""
    groups = np.asarray(groups)
    z = np.zeros_like(f)
    for g in np.unique(groups):
        sel = groups == g
        mu, sd = f[sel].mean(0), f[sel].std(0)
        z[sel] = (f[sel] - mu) / np.maximum(sd, 1e-6)
    return np.clip(np.nan_to_num(z), -Z_CLIP, Z_CLIP)


def fit(features_list: Sequence[np.ndarray], speakers: Sequence, labels: Sequence[int],
        c: float = 0.01, prior_utterances: float = 1.0) -> LinearAnchor:
    """Train on utterances (frames), their speakers and arousal labels (0 low, 1 high).
    Balanced class weights; ``c`` is the SVM's inverse regularisation."""
    from sklearn.svm import LinearSVC

    f = np.stack([functionals(x) for x in features_list])
    clf = LinearSVC(C=float(c), class_weight="balanced", max_iter=20000, random_state=0)
    clf.fit(speaker_z(f, speakers), np.asarray(labels))
    pooled = RunningStats(f.shape[1]).update(f, active_only=False).stats()
    return LinearAnchor(clf.coef_[0].astype(np.float64), float(clf.intercept_[0]), pooled,
                        float(prior_utterances))
