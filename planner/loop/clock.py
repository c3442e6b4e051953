"""The loop's clocks: simulated (``--speed 0``, deterministic) or wall time scaled by a speed.

The loop never reads the time of day; it asks its clock to advance to the next
moment something is due. A simulated clock jumps there at once, so a whole
session replays in milliseconds and the same inputs give the same log.
"""

from __future__ import annotations

import time


class SimClock:
    """Jumps to each requested time immediately."""

    wall = False

    def __init__(self) -> None:
        self._now = 0.0

    def now(self) -> float:
        return self._now

    def advance_to(self, t: float) -> None:
        self._now = max(self._now, t)


class WallClock:
    """Loop seconds pass ``speed`` times faster than real seconds (1 = real time)."""

    wall = True

    def __init__(self, speed: float = 1.0):
        if speed <= 0:
            raise ValueError("a wall clock needs a speed above 0 (use SimClock for 0)")
        self.speed = speed
        self._t0: float | None = None

    def _origin(self) -> float:
        if self._t0 is None:
            self._t0 = time.monotonic()
        return self._t0

    def now(self) -> float:
        return (time.monotonic() - self._origin()) * self.speed

    def advance_to(self, t: float) -> None:
        delay = self._origin() + t / self.speed - time.monotonic()
        if delay > 0:
            time.sleep(delay)


def make_clock(speed: float) -> SimClock | WallClock:
    return SimClock() if speed == 0 else WallClock(speed)
