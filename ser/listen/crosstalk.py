"""Cross-talk between the children's microphones: whose utterance is it?

Every lapel microphone also hears the other children, 10-20 dB down and a
few milliseconds late.  The wearer gate (``ser.listen.wearer``) already
rejects most of that, but a loud neighbour can pass it.  When several
microphones stream together, the microphone a voice reaches first and
loudest is its wearer's, so an utterance found on microphone A is A's only
if A is the loudest microphone in most of its 20 ms frames; otherwise it is
attributed to the microphone that is, and A's stream drops it.

Assumes microphones of one kind at one gain (the levels are compared as
recorded); a delay of a few ms is far inside a 20 ms frame.  Each
microphone keeps ``keep_seconds`` of frame energies, so memory is flat.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ser.listen.levels import frame_energy
from ser.vad import FRAME, FRAME_SECONDS

KEEP_SECONDS = 120.0


@dataclass(frozen=True)
class Attribution:
    """Who an utterance heard on ``mic`` belongs to, and how clearly."""

    mic: str
    owner: str
    start: float
    end: float
    share: float  # of the utterance's frames in which ``owner``'s microphone is loudest
    level_db: dict  # each microphone's mean level over the utterance, dB re full scale

    @property
    def crosstalk(self) -> bool:
        return self.owner != self.mic

    def to_dict(self) -> dict:
        return {"mic": self.mic, "owner": self.owner, "start": round(self.start, 3),
                "end": round(self.end, 3), "share": round(self.share, 3),
                "level_db": {k: round(v, 1) for k, v in self.level_db.items()}}


class MicLevels:
    """One microphone's frame energies on the stream's clock, the last ``keep`` frames."""

    def __init__(self, keep_frames: int):
        self.keep = int(keep_frames)
        self._e = np.zeros(0)
        self._first = 0  # stream frame index of _e[0]
        self._tail = np.zeros(0, np.float32)

    @property
    def frames(self) -> int:
        """Complete frames heard so far."""
        return self._first + len(self._e)

    def push(self, chunk: np.ndarray) -> None:
        buf = np.concatenate([self._tail, np.asarray(chunk, np.float32).reshape(-1)])
        whole = len(buf) // FRAME * FRAME
        self._tail = buf[whole:]
        self._e = np.concatenate([self._e, frame_energy(buf[:whole])])
        drop = len(self._e) - self.keep
        if drop > 0:
            self._e = self._e[drop:]
            self._first += drop

    def window(self, a: int, b: int) -> np.ndarray | None:
        """Energies of frames [a, b), or None where they are not all held."""
        if a < self._first or b > self.frames or b <= a:
            return None
        return self._e[a - self._first:b - self._first]


class CrossTalk:
    """The frame levels of every microphone of a session, and the attribution rule."""

    def __init__(self, keep_seconds: float = KEEP_SECONDS):
        self._keep = int(round(keep_seconds / FRAME_SECONDS))
        self.mics: dict[str, MicLevels] = {}

    def add(self, mic: str) -> MicLevels:
        self.mics[mic] = MicLevels(self._keep)
        return self.mics[mic]

    def push(self, mic: str, chunk: np.ndarray) -> None:
        self.mics[mic].push(chunk)

    def attribute(self, mic: str, start: float, end: float) -> Attribution:
        """Whose is the utterance ``[start, end)`` found on ``mic``?

        Only the frames every microphone has heard are compared; where no other
        microphone covers the utterance, it stays with ``mic``.
        """
        a = int(round(start / FRAME_SECONDS))
        b = max(a + 1, int(round(end / FRAME_SECONDS)))
        own = self.mics[mic].window(a, b)
        if own is None:
            b = min(b, self.mics[mic].frames)
            own = self.mics[mic].window(a, b)
        others = {}
        for name, levels in self.mics.items():
            if name != mic and own is not None:
                w = levels.window(a, b)
                if w is None:  # that microphone is behind: compare what both have
                    b2 = min(b, levels.frames)
                    w = levels.window(a, b2)
                    if w is not None:
                        w = np.concatenate([w, np.full(b - b2, np.nan)])
                if w is not None:
                    others[name] = w
        if own is None or not others:
            db = {mic: _db(own) if own is not None else float("nan")}
            return Attribution(mic, mic, start, end, 1.0, db)
        names = [mic, *others]
        stack = np.stack([own, *others.values()])  # (mics, frames)
        valid = ~np.isnan(stack).any(axis=0)
        if not valid.any():
            return Attribution(mic, mic, start, end, 1.0, {mic: _db(own)})
        loudest = np.argmax(stack[:, valid], axis=0)
        votes = np.bincount(loudest, minlength=len(names))
        k = int(np.argmax(votes))  # ties go to the microphone itself (index 0)
        if votes[k] == votes[0]:
            k = 0
        level = {n: _db(stack[i, valid]) for i, n in enumerate(names)}
        return Attribution(mic, names[k], start, end, float(votes[k] / valid.sum()), level)


def _db(e: np.ndarray) -> float:
    return float(10.0 * np.log10(np.mean(e) + 1e-12)) if len(e) else float("nan")


__all__ = ["Attribution", "CrossTalk", "MicLevels", "FRAME"]
