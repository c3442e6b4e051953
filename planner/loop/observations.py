"""What the loop is told about the world: observations of fluents, and sensor status.

The loop knows no audio. A speech recogniser, a face tracker or a pose sensor
all speak to it the same way: an :class:`Observation` says "at time ``t`` the
fluent ``fluent`` of object ``child`` looked like ``value``, and I am this sure
(``confidence`` in [0, 1])". A :class:`Sensor` is polled once per tick of the
loop's clock and returns what it saw up to that time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol


@dataclass(frozen=True)
class Observation:
    """One estimate of a numeric fluent, e.g. ``(arousal c1)`` = -0.4 with confidence 0.6.

    ``detail`` carries sensor-specific facts (an utterance's span and p_high)
    that the loop logs but never interprets.
    """

    t: float
    child: str
    fluent: str
    value: float
    confidence: float
    detail: Mapping[str, object] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t) and math.isfinite(self.value)):
            raise ValueError(f"observation needs finite t and value, got {self.t}, {self.value}")
        if not 0.0 <= self.confidence <= 1.0:
            raise ValueError(f"confidence must lie in [0, 1], got {self.confidence}")

    @property
    def args(self) -> tuple[str, ...]:
        """The fluent's arguments (the architecture's ``Observation(t, fluent, args, ...)`` view)."""
        return (self.child,)

    @property
    def key(self) -> tuple[str, ...]:
        """The fluent as the loop's state indexes it: ``("arousal", "c1")``."""
        return (self.fluent, self.child)


@dataclass(frozen=True)
class StreamLost:
    """A sensor stopped delivering: its file ended early or turned out corrupt."""

    t: float
    child: str
    reason: str


@dataclass(frozen=True)
class SensorNote:
    """A decision of a sensor's own that the log should show (e.g. whose an utterance
    was); the loop logs it as an event of type ``kind`` and acts on nothing in it."""

    t: float
    child: str
    kind: str
    detail: Mapping[str, object] = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class StreamEnded:
    """A sensor's recording ended normally (nothing more will come from it)."""

    t: float
    child: str


SensorItem = Observation | StreamLost | StreamEnded


class Sensor(Protocol):
    """Anything the loop can poll: returns what it perceived up to loop time ``t``."""

    child: str

    def poll(self, t: float) -> list[SensorItem]: ...

    @property
    def done(self) -> bool: ...


class ObservationFile:
    """A recorded sensor: observations of one child from a JSON Lines file, replayed on time.

    Each line is ``{"t": 12.5, "fluent": "arousal", "value": -0.4, "confidence": 0.3}``
    (``child`` optional; when present it must match). This is how another sensor, a
    face or pose tracker, feeds the loop without touching it. Bad lines raise
    ``ValueError("path:line: ...")`` before the run starts.
    """

    def __init__(self, child: str, path: str):
        import json

        self.child = child
        self.items: list[Observation] = []
        with open(path, encoding="utf-8") as handle:
            for number, line in enumerate(handle, 1):
                if not line.strip():
                    continue
                try:
                    row = json.loads(line)
                    if not isinstance(row, dict):
                        raise ValueError("expected a JSON object")
                    if row.get("child", child) != child:
                        raise ValueError(f"observation of {row['child']!r}, not {child!r}")
                    self.items.append(Observation(
                        float(row["t"]), child, str(row["fluent"]), float(row["value"]),
                        float(row.get("confidence", 1.0)),
                        {k: v for k, v in row.items()
                         if k not in ("t", "child", "fluent", "value", "confidence")}))
                except (ValueError, KeyError, TypeError) as exc:
                    what = f"missing {exc}" if isinstance(exc, KeyError) else str(exc)
                    raise ValueError(f"{path}:{number}: {what}") from None
        self.items.sort(key=lambda o: o.t)
        self.end = self.items[-1].t if self.items else 0.0
        self._t = -1.0

    @property
    def done(self) -> bool:
        return self._t >= self.end

    def poll(self, t: float) -> list[SensorItem]:
        self._t = t
        out: list[SensorItem] = []
        while self.items and self.items[0].t <= t + 1e-9:
            out.append(self.items.pop(0))
        if self.done:
            out.append(StreamLost(t, self.child, "observation file ended"))
        return out
