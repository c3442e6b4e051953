"""Compare what is observed with what the plan predicted.

:func:`simulate` runs the rest of a plan forward on the model from a state
(the same semantics the dispatcher uses), giving the predicted trajectory of
every fluent and the first condition that would fail. :class:`Monitor` keeps
that prediction for the current plan, fuses observations into the believed
state, and tracks how much each estimate can still be trusted (its confidence
halves every ``half_life`` seconds without a new observation).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from planner.loop.model import END, OVER_ALL, START, FluentKey, Model, Step, WorldState


@dataclass(frozen=True)
class Failure:
    """Where a plan stops being executable: ``step``'s ``condition`` at ``when``, time ``t``."""

    t: float
    step: Step
    when: str
    condition: str
    running: bool  # the step had already started when the failure was found


@dataclass
class Prediction:
    """Piecewise-constant fluent values over time, from a plan simulated on the model."""

    times: list[float] = field(default_factory=list)
    values: list[dict[FluentKey, float]] = field(default_factory=list)
    failure: Failure | None = None
    end_state: WorldState | None = None

    def at(self, key: FluentKey, t: float) -> float | None:
        i = bisect.bisect_right(self.times, t) - 1
        if i < 0:
            return None
        return self.values[i].get(key)


def simulate(model: Model, state: WorldState, running: Sequence[Step],
             pending: Sequence[Step], now: float) -> Prediction:
    """Execute ``running`` (already started) and ``pending`` steps forward from ``state``."""
    sim = state.copy()
    prediction = Prediction(times=[now], values=[dict(sim.fluents)])
    # (time, 0 = end before 1 = start, order, step)
    happenings = [(r.end, 0, i, r) for i, r in enumerate(running)]
    happenings += [(p.start, 1, i, p) for i, p in enumerate(pending)]
    happenings += [(p.end, 0, len(running) + i, p) for i, p in enumerate(pending)]
    happenings.sort(key=lambda h: (h[0], h[1], h[2]))
    active: list[Step] = list(running)
    for step in running:
        problem = model.check(sim, step, OVER_ALL)
        if problem:
            prediction.failure = Failure(now, step, OVER_ALL, problem, running=True)
            prediction.end_state = sim
            return prediction
    for t, kind, _, step in happenings:
        if kind == 1:
            for when in (START, OVER_ALL):
                problem = model.check(sim, step, when)
                if problem:
                    prediction.failure = Failure(t, step, when, problem, running=False)
                    prediction.end_state = sim
                    return prediction
            model.apply(sim, step, START)
            active.append(step)
        else:
            problem = model.check(sim, step, END)
            if problem:
                prediction.failure = Failure(t, step, END, problem, step in running)
                prediction.end_state = sim
                return prediction
            model.apply(sim, step, END)
            if step in active:
                active.remove(step)
        for other in active:
            problem = model.check(sim, other, OVER_ALL)
            if problem:
                prediction.failure = Failure(t, other, OVER_ALL, problem,
                                             running=other in running)
                prediction.end_state = sim
                return prediction
        prediction.times.append(t)
        prediction.values.append(dict(sim.fluents))
    prediction.end_state = sim
    return prediction


@dataclass
class Estimate:
    """The last observation of one fluent: its time and confidence when it arrived."""

    t: float
    value: float
    confidence: float


class Monitor:
    """Holds the current plan's prediction and the trust in each observed fluent."""

    def __init__(self, half_life: float = 60.0, bounds: tuple[float, float] = (-1.0, 1.0)):
        self.half_life = half_life
        self.bounds = bounds
        self.prediction = Prediction()
        self.estimates: dict[FluentKey, Estimate] = {}

    def predicted(self, key: FluentKey, t: float) -> float | None:
        return self.prediction.at(key, t)

    def fuse(self, state: WorldState, key: FluentKey, value: float, confidence: float,
             t: float) -> tuple[float, float]:
        """Move the believed value toward the observation by its confidence; returns (old, new).

        A confidence of 1 replaces the belief, 0 leaves it alone; in between this
        is the update of a scalar Kalman filter whose gain is the confidence.
        """
        old = state.fluents[key]
        low, high = self.bounds
        new = min(high, max(low, old + confidence * (value - old)))
        state.fluents[key] = new
        self.estimates[key] = Estimate(t, new, confidence)
        return old, new

    def decay(self, key: FluentKey, t: float) -> float:
        """How much of an observation's weight is left at ``t``: halves every ``half_life``."""
        est = self.estimates.get(key)
        if est is None:
            return 0.0
        return math.pow(0.5, max(0.0, t - est.t) / self.half_life)

    def confidence(self, key: FluentKey, t: float) -> float:
        """Trust in the last observed value now: its confidence times :meth:`decay`."""
        est = self.estimates.get(key)
        return 0.0 if est is None else est.confidence * self.decay(key, t)
