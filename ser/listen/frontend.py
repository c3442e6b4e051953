"""VAD and wearer gate as one stream of 20 ms decisions.

:class:`Listener` is what the segmenter, the recogniser and ``ser-segment``
consume: ``stream().push(chunk)`` returns the decisions of the frames now
final, ``flush()`` the rest, and batch equals stream frame for frame.  With
``wearer=True`` (the default) a frame is speech only where the microphone's
wearer speaks (``ser.listen.wearer``); with ``wearer=False`` it is the VAD's
"anyone speaks" (a table microphone, or one child alone in a quiet room).
``narrow=True`` takes the narrow-band VAD, for 8 kHz or telephone-band input
(``ser.listen.bandwidth`` tells them apart).

Look-ahead: the larger of the VAD's (106 ms) and the level descriptors'
(200 ms); a frame's decision is final once that much audio after it is in.
"""

from __future__ import annotations

import numpy as np

from ser.listen.levels import LOOKAHEAD_FRAMES, FrameEnergies, LevelStream
from ser.listen.wearer import WearerGate
from ser.vad import FRAME_SECONDS, GMMVad


class Listener:
    """A VAD and, unless ``wearer`` is off, the wearer gate; cheap to make streams from."""

    def __init__(self, vad: GMMVad | None = None, gate: WearerGate | None = None,
                 wearer: bool = True, narrow: bool = False):
        self.vad = vad or GMMVad.default(narrow)
        self.gate = (gate or WearerGate.default()) if wearer else None

    @property
    def lookahead_seconds(self) -> float:
        if self.gate is None:
            return self.vad.lookahead_seconds
        return max(self.vad.lookahead_seconds, (LOOKAHEAD_FRAMES + 1) * FRAME_SECONDS)

    def stream(self) -> ListenerStream:
        return ListenerStream(self)

    def decide(self, y: np.ndarray) -> np.ndarray:
        """One bool per 20 ms frame of a whole 16 kHz signal."""
        s = self.stream()
        return np.concatenate([s.push(y), s.flush()])


class ListenerStream:
    """``push(chunk)`` -> decisions of the frames now final; ``flush()`` the rest."""

    def __init__(self, listener: Listener):
        self.listener = listener
        self._vad = listener.vad.stream()
        self._gate = listener.gate.stream() if listener.gate is not None else None
        self._levels = LevelStream() if self._gate is not None else None
        self._energies = FrameEnergies()

    def push(self, chunk: np.ndarray) -> np.ndarray:
        chunk = np.asarray(chunk, dtype=np.float32).reshape(-1)
        d = self._vad.push(chunk)
        if self._gate is None:
            return d
        return self._gate.push(self._levels.push(self._energies.push(chunk), d))

    def flush(self) -> np.ndarray:
        d = self._vad.flush()
        if self._gate is None:
            return d
        rows = self._levels.push(self._energies.flush(), np.zeros(0, bool))
        return self._gate.push(np.concatenate([rows, self._levels.flush(d)]))


__all__ = ["Listener", "ListenerStream"]
