"""The event log: one JSON object per line, flushed as each event happens.

Every event has ``t`` (seconds on the loop's clock) and ``type``; events about
one child carry ``child``. Floats are rounded to microseconds and keys keep
their insertion order, so a run on the simulated clock writes the same bytes
every time (the determinism the loop promises). Wall-clock measurements are
only written when asked for (``timing=True``), because they differ run to run.

Event types (besides ``t``, ``type`` and ``child``):

- ``start``: run metadata (seed, files), ``children``, ``threshold``, ``tick``,
  ``fluents`` (every numeric fluent's initial value, keyed ``"arousal c1"``);
- ``observation``: ``fluent``, ``value`` (the sensor's estimate), ``confidence``,
  ``before`` / ``belief`` (the believed value before and after fusing it),
  ``predicted`` (what the current plan expected), plus the sensor's detail
  (speech: utterance ``start``, ``end``, ``p_high``, ``label``);
- ``prediction_error``: ``belief``, ``predicted``, ``error`` above the threshold;
- ``plan_broken``: the ``action`` whose ``condition`` (``when``: start, over_all,
  end) fails at time ``at`` if the plan goes on from the believed state;
- ``replan``: ``reason`` (initial, conditions, arousal_deviation, action_failed,
  goal_changed, retry), ``also`` (other reasons at that instant), ``version``,
  ``kind`` (plan, fallback, wait), ``latency`` (loop seconds from trigger to the
  new plan; 0 on the simulated clock), ``steps``, ``makespan``, and with timing
  ``compute_ms``; followed by ``plan``: ``version`` and ``steps`` (IPC lines);
- ``dispatch`` / ``action_end``: ``action``, ``version``, ``changed`` (fluents the
  happening changed); ``action_failed``, ``action_aborted``, ``blocked``;
- ``no_plan``: ``why`` (unsolvable, timeout, ...), ``then`` (fallback, wait),
  ``action``, ``retry_at``; ``replan_storm``;
- a sensor's own notes (``SensorNote``), e.g. speech's ``crosstalk``: an utterance
  heard on ``mic`` that belongs to ``owner`` (``share`` of its frames loudest there,
  ``level_db`` per microphone), so it was not observed for ``mic``'s child;
- ``stream_lost``: ``why``; ``estimate_stale``: ``fluent``, ``belief``, ``confidence``;
- ``goal_change``, ``goal_reached``, ``stopped``, ``interrupted``;
- ``summary`` (last): ``completed``, ``completion_time``, ``replans`` by reason,
  ``replan_count``, ``plan_versions``, ``dispatched``, ``failed``, ``children``
  (per child: utterances, high_pct, low_pct, observations, lost, final P/A/D).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import IO


def _clean(value: object) -> object:
    """Round floats (and floats inside lists/dicts) so the text is stable and short."""
    if isinstance(value, float):
        if not math.isfinite(value):
            return None
        rounded = round(value, 6)
        return 0.0 if rounded == 0 else rounded
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


class EventLog:
    """Collects events in memory and, given a path or stream, writes them as JSON Lines."""

    def __init__(self, path: str | Path | None = None, stream: IO[str] | None = None,
                 timing: bool = False):
        self.events: list[dict] = []
        self.timing = timing
        self._owned = path is not None
        self._out: IO[str] | None = open(path, "w", encoding="utf-8") if path else stream  # noqa: SIM115
        self._listeners: list = []

    def subscribe(self, listener) -> None:
        """Call ``listener(event)`` after each event (e.g. to print a narrative)."""
        self._listeners.append(listener)

    def emit(self, t: float, type_: str, child: str | None = None, **fields: object) -> dict:
        """Record one event; it is on disk when this returns."""
        event: dict = {"t": _clean(float(t)), "type": type_}
        if child is not None:
            event["child"] = child
        for key, value in fields.items():
            if value is not None:
                event[key] = _clean(value)
        self.events.append(event)
        if self._out is not None:
            self._out.write(json.dumps(event, separators=(",", ":")) + "\n")
            self._out.flush()
        for listener in self._listeners:
            listener(event)
        return event

    def of_type(self, *types: str) -> Iterator[dict]:
        return (e for e in self.events if e["type"] in types)

    def close(self) -> None:
        if self._out is not None and self._owned:
            self._out.close()
        self._out = None


def read_events(path: str | Path) -> list[dict]:
    """Read a JSON Lines event log back (a truncated last line is dropped)."""
    events = []
    with open(path, encoding="utf-8") as handle:
        for line in handle:
            line = line.strip()
            if not line:
                continue
            try:
                events.append(json.loads(line))
            except json.JSONDecodeError:
                break
    return events
