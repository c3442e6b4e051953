"""Ask the model for a new plan from the current state, and what to do when there is none.

A new plan starts from the believed state at the current time, with the
actions still running handed to the planner (their end effects are still to
come). If the planner finds nothing, the robot does something safe: the first
applicable safe social action the model offers, or it waits; either way it
tries again later, waiting twice as long after each failure in a row. That is
for a planner that ran out of time: when it has proved that no plan exists from
the current state (reason ``unsolvable``), retrying cannot help, so the result
says ``unsolvable`` and the loop stops.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

from planner.loop.model import Model, NoPlan, Step, WorldState


@dataclass
class ReplanResult:
    """``kind``: ``plan`` (a real plan), ``fallback`` (one safe action), ``wait``, or
    ``unsolvable`` (the planner proved that no plan exists: stop)."""

    kind: str
    steps: list[Step]
    compute_s: float
    no_plan_reason: str | None = None
    retry_at: float | None = None


class Replanner:
    """Calls the model's planner and applies the no-plan policy."""

    def __init__(self, model: Model, retry: float = 5.0, max_backoff: int = 8):
        self.model = model
        self.retry = retry
        self.max_backoff = max_backoff
        self.failures_in_a_row = 0
        self.last_cpu = 0.0  # CPU seconds of the last call (wall time is in the result)

    def replan(self, state: WorldState, running: Sequence[Step], goal: object,
               now: float) -> ReplanResult:
        started, cpu0 = time.perf_counter(), time.process_time()
        self.last_cpu = 0.0
        try:
            steps = self.model.plan(state.copy(), list(running), goal, now)
            if not steps and not self.model.goal_reached(state, goal) and not running:
                raise NoPlan("empty", "the planner returned no steps")
            steps = [s if s.start >= now else s.shifted(now - s.start) for s in steps]
            self.failures_in_a_row = 0
            self.last_cpu = time.process_time() - cpu0
            return ReplanResult("plan", steps, time.perf_counter() - started)
        except NoPlan as exc:
            reason = exc.reason
            self.last_cpu = time.process_time() - cpu0
        if reason == "unsolvable":
            return ReplanResult("unsolvable", [], time.perf_counter() - started,
                                no_plan_reason=reason)
        # wait longer after each failure in a row (retry, 2x, 4x, ... up to max_backoff x)
        wait = self.retry * min(self.max_backoff, 2 ** self.failures_in_a_row)
        self.failures_in_a_row += 1
        busy_until = max((r.end for r in running), default=now)
        for step in self.model.safe_steps(state, max(now, busy_until)):
            return ReplanResult("fallback", [step], time.perf_counter() - started,
                                no_plan_reason=reason, retry_at=max(step.end, now + wait))
        return ReplanResult("wait", [], time.perf_counter() - started,
                            no_plan_reason=reason, retry_at=max(now, busy_until) + wait)
