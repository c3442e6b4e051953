"""Cross-talk between the children's microphones: whose utterance is it?

Every lapel microphone also hears the other children, 10-20 dB down and a
few milliseconds late.  The wearer gate (``ser.listen.wearer``) already
rejects most of that, but a loud neighbour, or one heard while the wearer is
silent, can pass it.  When several microphones stream together, each pair's
leak is learnt from the recording itself: the level of microphone A under
microphone B while B's wearer speaks (B active and louder than A), at its low
end (5th percentile over the last ``keep_seconds``), is how much of B's voice
reaches A.  A frame is a microphone's own voice when its level is
``OWN_MARGIN_DB`` above what the other microphones' leaks explain.  An
utterance on A whose sound (the frames louder than A's median, not its room
tone) has too few of A's own frames (``OWN_SHARE``) is another child's: the
one whose own voice, tested the same way on their own microphone, fills most
of its frames (two others talking at once: the one who talks longest), and A's
stream drops it before it is classified.  ``OWN_SHARE`` is low on purpose:
when two children talk at once, the wearer's frames above the other's leak
are few but real (tuned on the TUNE speakers' scenes).

Compared as recorded: microphones of one kind (the leak estimate absorbs
fixed gain differences); a delay of a few ms is far inside a 20 ms frame.
Memory is flat: ``keep_seconds`` of frame energies per microphone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ser.listen.levels import FrameEnergies
from ser.vad import FRAME_SECONDS

KEEP_SECONDS = 120.0
OWN_MARGIN_DB = 6.0  # own voice: this far above the leaks' sum
OWN_SHARE = 0.15  # an utterance with fewer own frames is another child's
LEAK_PERCENTILE = 5.0
DEFAULT_LEAK_DB = -10.0  # until a pair has 1 s of the other microphone active


@dataclass(frozen=True)
class Attribution:
    """Who an utterance heard on ``mic`` belongs to, and how clearly."""

    mic: str
    owner: str
    start: float
    end: float
    share: float  # of the utterance's frames that are ``mic``'s own voice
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
        self._energies = FrameEnergies()

    @property
    def frames(self) -> int:
        """Complete frames heard so far."""
        return self._first + len(self._e)

    def push(self, chunk: np.ndarray) -> None:
        self._e = np.concatenate([self._e, self._energies.push(chunk)])
        drop = len(self._e) - self.keep
        if drop > 0:
            self._e = self._e[drop:]
            self._first += drop

    def window(self, a: int, b: int) -> np.ndarray | None:
        """Energies of frames [a, b), or None where they are not all held."""
        if a < self._first or b > self.frames or b <= a:
            return None
        return self._e[a - self._first:b - self._first]

    @property
    def first(self) -> int:
        """The oldest frame still held."""
        return self._first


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

        Only microphones that have heard the whole utterance are compared; with
        none, it stays with ``mic``.
        """
        a = int(round(start / FRAME_SECONDS))
        b = max(a + 1, int(round(end / FRAME_SECONDS)))
        own = self.mics[mic]
        b = min(b, own.frames)
        others = [n for n, lv in self.mics.items()
                  if n != mic and lv.window(a, b) is not None]
        if b <= a or own.window(a, b) is None or not others:
            return Attribution(mic, mic, start, end, 1.0, {})
        lo = max(own.first, *(self.mics[n].first for n in others))
        hist = {n: _db(self.mics[n].window(lo, b)) for n in [mic, *others]}
        u = slice(a - lo, b - lo)
        heard = hist[mic][u] > np.median(hist[mic])  # the utterance's sound, not its room tone
        own_frames = _own_voice(hist, mic, u)
        share = float(own_frames[heard].mean() if heard.any() else own_frames.mean())
        owner = mic
        if share < OWN_SHARE:  # the other child whose own voice fills most of it
            owner = max(others, key=lambda n: (int(_own_voice(hist, n, u).sum()),
                                               float(np.sum(10.0 ** (hist[n][u] / 10.0)))))
        level = {n: float(10.0 * np.log10(np.mean(10.0 ** (hist[n][u] / 10.0))))
                 for n in hist}
        return Attribution(mic, owner, start, end, share, level)


def _leak_db(hist: dict, src: str, dst: str) -> float:
    """How far ``src``'s wearer is down on ``dst``: the low end of the level ratio
    while ``src`` is active and louder than ``dst`` (``src`` merely hearing
    ``dst``'s wearer is quieter than ``dst``, and would make the leak look like a gain)."""
    active = (hist[src] > np.median(hist[src])) & (hist[src] > hist[dst])
    if active.sum() < 50:
        return DEFAULT_LEAK_DB
    return float(np.percentile(hist[dst][active] - hist[src][active], LEAK_PERCENTILE))


def _own_voice(hist: dict, mic: str, u: slice) -> np.ndarray:
    """Frames of ``u`` where ``mic`` is ``OWN_MARGIN_DB`` above the others' leaks onto it."""
    explained = sum(10.0 ** ((hist[n][u] + _leak_db(hist, n, mic)) / 10.0)
                    for n in hist if n != mic)
    return 10.0 ** (hist[mic][u] / 10.0) > 10.0 ** (OWN_MARGIN_DB / 10.0) * explained


def _db(e: np.ndarray) -> np.ndarray:
    return 10.0 * np.log10(e + 1e-30)


__all__ = ["Attribution", "CrossTalk", "MicLevels"]
