"""The wearer gate: does the microphone's wearer speak in this 20 ms frame?

A one-hidden-layer network over the level descriptors of
``ser.listen.levels`` (standardised, ReLU, logistic output), for the frame
and for the frames ``lags`` before it (the last 0.8 s: the shape of the level
over time tells a voice in front from talk behind), gives P(wearer | frame); a frame is the wearer's when the VAD calls it speech and
that probability passes ``threshold``.  The network is small on purpose: the
descriptors carry the physics (near talker loud against the room's own
running levels), the network only learns how they combine across quiet
rooms, stationary noise and background talk.  Its parameters live in
``ser/assets/wearer_gate.npz`` (arrays only), trained by
``recipes/wearer/train_gate.py`` on playroom scenes of the TUNE speakers
(``bench/playroom.py``); the bench reports on speakers it never saw.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ser.errors import InputError, npz_problem
from ser.listen.levels import NAMES

DEFAULT_MODEL = Path(__file__).resolve().parent.parent / "assets" / "wearer_gate.npz"
_VAD = NAMES.index("vad")


def with_lags(rows: np.ndarray, lags: tuple[int, ...], history: np.ndarray | None = None
              ) -> np.ndarray:
    """Each row followed by the rows ``lags`` frames before it.

    ``history`` holds the ``max(lags)`` rows before ``rows`` (a stream's past);
    without it the first row stands in for the frames before the start.
    """
    if not lags or len(rows) == 0:
        return rows
    m = max(lags)
    if history is None:
        history = np.repeat(rows[:1], m, axis=0)
    ext = np.concatenate([history[-m:], rows])
    return np.concatenate([rows] + [ext[m - lag:m - lag + len(rows)] for lag in lags], axis=1)


@dataclass
class WearerGate:
    """Standardisation, hidden layer and output of the gate network."""

    mean: np.ndarray  # (D,)
    scale: np.ndarray  # (D,)
    w1: np.ndarray  # (D, H)
    b1: np.ndarray  # (H,)
    w2: np.ndarray  # (H,)
    b2: float
    lags: tuple[int, ...] = ()
    threshold: float = 0.5
    source: str = "<memory>"

    def __post_init__(self):
        # standardisation folded into the first layer: one product per block of frames
        inv = 1.0 / np.asarray(self.scale, np.float64)
        self._w = (np.asarray(self.w1, np.float64) * inv[:, None]).astype(np.float32)
        self._b = (np.asarray(self.b1, np.float64)
                   - (np.asarray(self.mean, np.float64) * inv) @ self.w1).astype(np.float32)
        self._w2 = np.asarray(self.w2, np.float32)
        # P > threshold  <=>  the hidden layer's output > log(t / (1 - t)) - b2
        t = min(max(float(self.threshold), 1e-6), 1 - 1e-6)
        self._logit_thr = np.float32(np.log(t / (1 - t)) - float(self.b2))

    def decide(self, x: np.ndarray) -> np.ndarray:
        """The wearer's frames among rows stacked with their lags (:func:`with_lags`):
        VAD speech (the ``vad`` column) and P(wearer) over the threshold."""
        if len(x) == 0:
            return np.zeros(0, bool)
        h = np.maximum(x @ self._w + self._b, 0.0)
        return (h @ self._w2 > self._logit_thr) & (x[:, _VAD] > 0.5)

    def stream(self) -> GateStream:
        return GateStream(self)

    # ------------------------------------------------------------------ io
    @classmethod
    def load(cls, path: str | os.PathLike) -> WearerGate:
        p = os.fspath(path)
        try:
            z = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputError(p, f"not a wearer-gate file: {npz_problem(exc)}") from None
        with z:
            try:
                names = tuple(str(s) for s in z["feature_names"])
                if names != NAMES:
                    raise InputError(p, "wearer gate was trained on other descriptors")
                return cls(z["mean"], z["scale"], z["w1"], z["b1"], z["w2"], float(z["b2"]),
                           tuple(int(v) for v in z["lags"]), float(z["threshold"]), source=p)
            except KeyError as exc:
                raise InputError(p, f"wearer-gate file lacks {exc}") from None

    @classmethod
    def default(cls) -> WearerGate:
        return cls.load(DEFAULT_MODEL)

    def save(self, path: str | os.PathLike, **extra) -> None:
        np.savez_compressed(path, feature_names=np.array(NAMES), mean=self.mean,
                            scale=self.scale, w1=self.w1, b1=self.b1, w2=self.w2,
                            b2=np.float64(self.b2), lags=np.array(self.lags, np.int64),
                            threshold=np.float64(self.threshold),
                            **extra)


class GateStream:
    """Decisions row by row, keeping the rows the lags look back to."""

    def __init__(self, gate: WearerGate):
        self.gate = gate
        self._hist: np.ndarray | None = None

    def push(self, rows: np.ndarray) -> np.ndarray:
        if len(rows) == 0:
            return np.zeros(0, bool)
        lags = self.gate.lags
        if not lags:
            return self.gate.decide(rows)
        if self._hist is None:  # the first row stands in for the frames before the start
            self._hist = np.repeat(rows[:1], max(lags), axis=0)
        x = with_lags(rows, lags, self._hist)
        self._hist = np.concatenate([self._hist, rows])[-max(lags):]
        return self.gate.decide(x)
