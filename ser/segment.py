"""Utterances from per-frame speech decisions.

The rule (the paper's): speech frames bridged by silences shorter than
``min_silence`` form one utterance; a silence of ``min_silence`` or longer
ends it; only utterances at least ``min_utterance`` long are kept.

:class:`StreamSegmenter` applies the same rule online and emits an utterance
as soon as it is closed, that is once ``min_silence`` of non-speech follows
it, or at ``flush()``.  :func:`segment` is the streaming form fed all at once,
so batch and stream agree exactly.  Times are ``frame index * frame_seconds``
in the stream's clock; an utterance ends at the end of its last speech frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FRAME_SECONDS = 0.02


@dataclass(frozen=True)
class Utterance:
    """A stretch of speech, in seconds from the start of the stream."""

    start: float
    end: float

    @property
    def duration(self) -> float:
        return self.end - self.start


def _frames(seconds: float, frame_seconds: float) -> int:
    # round, not floor, so 0.5 s at 20 ms is exactly 25 frames despite float error
    return max(1, int(math.floor(seconds / frame_seconds + 0.5)))


class StreamSegmenter:
    """Online segmenter: ``push(decisions)`` returns the utterances closed so far."""

    def __init__(self, frame_seconds: float = FRAME_SECONDS, min_silence: float = 0.5,
                 min_utterance: float = 1.0):
        self.frame_seconds = float(frame_seconds)
        self.min_silence_frames = _frames(min_silence, frame_seconds)
        self.min_utterance_frames = _frames(min_utterance, frame_seconds) if min_utterance > 0 else 0
        self._t = 0  # frames seen
        self._start: int | None = None  # first speech frame of the open utterance
        self._last: int = -1  # last speech frame of the open utterance

    def _close(self) -> list[Utterance]:
        out = []
        if self._start is not None:
            n = self._last + 1 - self._start
            if n >= self.min_utterance_frames:
                fs = self.frame_seconds
                out.append(Utterance(round(self._start * fs, 6), round((self._last + 1) * fs, 6)))
        self._start = None
        return out

    def push(self, decisions: np.ndarray) -> list[Utterance]:
        d = np.asarray(decisions, dtype=bool).reshape(-1)
        out: list[Utterance] = []
        # runs of speech as [first, last] frame indices, in stream time
        edges = np.diff(np.concatenate([[False], d, [False]]).astype(np.int8))
        firsts = np.flatnonzero(edges == 1) + self._t
        lasts = np.flatnonzero(edges == -1) - 1 + self._t
        end_t = self._t + len(d)
        gap = self.min_silence_frames
        for first, last in zip(firsts.tolist(), lasts.tolist()):
            if self._start is not None and first - self._last - 1 >= gap:
                out += self._close()
            if self._start is None:
                self._start = first
            self._last = last
        self._t = end_t
        if self._start is not None and end_t - self._last - 1 >= gap:
            out += self._close()
        return out

    def flush(self) -> list[Utterance]:
        return self._close()

    @property
    def frames_seen(self) -> int:
        return self._t

    @property
    def open_start_frame(self) -> int | None:
        """First speech frame of the utterance still open (None when none is):
        a recogniser keeps audio from here on and may drop what came before."""
        return self._start

    @property
    def open_end_frame(self) -> int | None:
        """One past the last speech frame of the open utterance (None when none is):
        the utterance will end there or later."""
        return None if self._start is None else self._last + 1


def segment(decisions: np.ndarray, frame_seconds: float = FRAME_SECONDS,
            min_silence: float = 0.5, min_utterance: float = 1.0) -> list[Utterance]:
    """All utterances of a whole decision sequence (the stream, fed at once)."""
    seg = StreamSegmenter(frame_seconds, min_silence, min_utterance)
    return seg.push(decisions) + seg.flush()


def speech_ratio(decisions: np.ndarray) -> float:
    """Fraction of frames marked speech (0 for an empty sequence)."""
    d = np.asarray(decisions, dtype=bool)
    return float(d.mean()) if d.size else 0.0
