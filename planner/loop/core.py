"""The execution loop: dispatch the plan, watch the children, replan when reality drifts.

On each tick of its clock the loop carries out the plan's happenings that are
due, polls its sensors, fuses their observations into the believed state and
compares that state with what the current plan predicted. It replans, from
the believed state with the actions still running, when

- ``conditions``: an upcoming action (or a running one's invariant) no longer
  holds in the believed state;
- ``arousal_deviation``: an observed fluent (``watched``) differs from its
  predicted value by more than ``threshold``;
- ``action_failed``: an action failed (``--fail``);
- ``goal_changed``: someone changed the goal;
- ``retry``: the last attempt found no plan.

Everything goes to the event log as it happens; :meth:`Loop.run` ends when the
goal holds and nothing is running, when the planner has proved that no plan
reaches the goal from the believed state (retrying cannot change a proof; only a
timeout is retried), at ``max_time``, or on Ctrl-C / SIGTERM
(a KeyboardInterrupt, or ``should_stop()`` turning true: a signal handler
that only sets a flag, which the loop checks between happenings, cannot be
swallowed the way an exception raised at an arbitrary point in library code
can), and returns the summary in every case.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

from planner.loop.dispatch import Dispatcher, FailureSpec, Outcome
from planner.loop.events import EventLog
from planner.loop.model import Model
from planner.loop.monitor import Monitor, simulate
from planner.loop.observations import Observation, Sensor, StreamEnded, StreamLost
from planner.loop.replan import Replanner


@dataclass
class LoopConfig:
    """Knobs of the loop; the defaults suit the paper's domain (PAD in [-1, 1])."""

    tick: float = 0.1               # seconds of loop clock per sensor poll
    threshold: float = 0.3          # |observed - predicted| that triggers a replan
    watched: tuple[str, ...] = ("arousal",)
    half_life: float = 60.0         # an estimate's confidence halves per this many seconds
    stale_fraction: float = 0.25    # an estimate is reported stale (once) when its confidence
                                    # has decayed below this fraction of its value when observed
    retry: float = 5.0              # wait this long before retrying after no plan
    max_time: float = 3600.0        # stop here whatever happens
    bounds: tuple[float, float] = (-1.0, 1.0)
    max_replans_per_instant: int = 3


class Loop:
    """Executes a model's plans on a clock, fed by sensors; see the module docstring."""

    def __init__(self, model: Model, clock, log: EventLog, sensors: Sequence[Sensor] = (),
                 config: LoopConfig | None = None, failures: Sequence[FailureSpec] = (),
                 meta: dict | None = None, should_stop=None):
        self.model = model
        self.should_stop = should_stop or (lambda: False)
        self.meta = dict(meta or {})
        self.clock = clock
        self.log = log
        self.sensors = list(sensors)
        self.config = config or LoopConfig()
        self.state = model.initial_state()
        self.goal = model.goal()
        self.dispatcher = Dispatcher(model, failures)
        self.monitor = Monitor(self.config.half_life, self.config.bounds)
        self.replanner = Replanner(model, self.config.retry)
        self.now = 0.0
        self.version = 0
        self.replans: Counter[str] = Counter()
        self.latencies: list[float] = []   # wall seconds, trigger -> new plan dispatched
        self.latencies_cpu: list[float] = []  # the same in CPU seconds of this process
        self.compute: list[float] = []     # wall seconds inside the planner
        self.compute_cpu: list[float] = []  # the same in CPU seconds
        self.sensor_cpu = 0.0              # CPU seconds inside the sensors (e.g. recognisers)
        self.completed_at: float | None = None
        self.interrupted = False
        self.unsolvable_at: float | None = None  # when the planner proved there is no plan
        self.dispatched = 0
        self.failed = 0
        self._retry_at: float | None = None
        self._goal_changes: list[tuple[float, object]] = []
        self._triggers: list[tuple[str, dict]] = []
        self._trigger_wall: float | None = None
        self._trigger_cpu = 0.0
        self._instant: tuple[float, int] = (-1.0, 0)
        self._tick_index = 0
        self._stale: set = set()
        self._lost: set[str] = set()
        self._obs_count: Counter[str] = Counter()

    # -- public API ---------------------------------------------------------
    def change_goal(self, goal: object, at: float) -> None:
        """Replace the goal at loop time ``at`` (replans with reason ``goal_changed``)."""
        self._goal_changes.append((at, goal))
        self._goal_changes.sort(key=lambda g: g[0])

    def observe(self, obs: Observation) -> None:
        """Take one observation at the current time (sensors call this through ``poll``)."""
        if self._trigger_wall is None:
            self._trigger_wall, self._trigger_cpu = time.perf_counter(), time.process_time()
        key = obs.key
        predicted = self.monitor.predicted(key, obs.t)
        if key not in self.state.fluents:
            self.log.emit(obs.t, "observation_ignored", obs.child, fluent=obs.fluent,
                          value=obs.value, why="the model has no such fluent")
            return
        old, new = self.monitor.fuse(self.state, key, obs.value, obs.confidence, obs.t)
        self._obs_count[obs.child] += 1
        self._stale.discard(key)
        self.log.emit(obs.t, "observation", obs.child, fluent=obs.fluent, value=obs.value,
                      confidence=obs.confidence, before=old, belief=new, predicted=predicted,
                      **dict(obs.detail))
        if self.completed_at is not None or self.dispatcher.idle:
            return
        if obs.fluent in self.config.watched and predicted is not None:
            error = abs(new - predicted)
            if error > self.config.threshold:
                self.log.emit(obs.t, "prediction_error", obs.child, fluent=obs.fluent,
                              belief=new, predicted=predicted, error=error)
                self._trigger("arousal_deviation", child=obs.child, error=error)
        self._check_plan(obs.t)

    def run(self) -> dict:
        """Execute until done, ``max_time`` or interruption; returns the summary."""
        try:
            self.log.emit(0.0, "start", **self.meta, children=[s.child for s in self.sensors],
                          threshold=self.config.threshold, tick=self.config.tick,
                          fluents={" ".join(k): v for k, v in sorted(self.state.fluents.items())})
            self._replan(0.0, "initial")
            self._drain(0.0)
            while self.completed_at is None:
                if self.should_stop():
                    raise KeyboardInterrupt
                if self.unsolvable_at is not None:
                    self.log.emit(self.now, "stopped", why="the planner proved that no plan "
                                  f"reaches the goal from the state at {self.unsolvable_at:g} s")
                    break
                t_next = self._next_time()
                if t_next is None or t_next > self.config.max_time:
                    self.log.emit(self.now, "stopped", why="nothing left to do"
                                  if t_next is None else "max_time reached")
                    break
                self._advance(t_next)
        except KeyboardInterrupt:
            self.interrupted = True
            self.log.emit(self.now, "interrupted")
            self._close_sensors()
        summary = self.summary()
        self.log.emit(self.now, "summary", **summary)
        return summary

    def _close_sensors(self) -> None:
        """Log what the sensors still hold (a half-heard utterance), without acting on it."""
        for sensor in self.sensors:
            close = getattr(sensor, "close", None)
            if close is None or sensor.done:
                continue
            try:
                items = close(self.now)
            except KeyboardInterrupt:
                return
            for item in items:
                if isinstance(item, Observation) and item.key in self.state.fluents:
                    self.log.emit(item.t, "observation", item.child, fluent=item.fluent,
                                  value=item.value, confidence=item.confidence,
                                  acted_on=False, **dict(item.detail))

    def summary(self) -> dict:
        children = {}
        for sensor in self.sensors:
            child = sensor.child
            extra = sensor.summary() if hasattr(sensor, "summary") else {}
            children[child] = {
                **extra,
                "observations": self._obs_count[child],
                "lost": child in self._lost,
                **{f: self.state.fluents.get((f, child)) for f in ("pleasure", "arousal",
                                                                     "dominance")
                   if (f, child) in self.state.fluents},
            }
        out = {
            "completed": self.completed_at is not None,
            "completion_time": self.completed_at,
            "interrupted": self.interrupted,
            "unsolvable": self.unsolvable_at is not None,
            "replans": dict(sorted(self.replans.items())),
            "replan_count": sum(v for k, v in self.replans.items() if k != "initial"),
            "plan_versions": self.version,
            "dispatched": self.dispatched,
            "failed": self.failed,
            "children": children,
        }
        if self.log.timing and self.latencies:
            out["latency_ms_p95"] = percentile(self.latencies, 95) * 1000
        return out

    # -- the main cycle -----------------------------------------------------
    def _sensors_live(self) -> bool:
        return any(not s.done for s in self.sensors)

    def _next_time(self) -> float | None:
        candidates = []
        if self._sensors_live():
            candidates.append((self._tick_index + 1) * self.config.tick)
        nxt = self.dispatcher.next_time()
        if nxt is not None:
            candidates.append(nxt)
        if self._retry_at is not None:
            candidates.append(self._retry_at)
        if self._goal_changes:
            candidates.append(self._goal_changes[0][0])
        stale_after = self.config.half_life * math.log2(1.0 / self.config.stale_fraction)
        pending_stale = [e.t + stale_after for k, e in self.monitor.estimates.items()
                         if k not in self._stale]
        if pending_stale and candidates:
            candidates.append(min(pending_stale))
        return max(self.now, min(candidates)) if candidates else None

    def _advance(self, t: float) -> None:
        self._drain(t)
        self._set_now(t)
        while self._goal_changes and self._goal_changes[0][0] <= t:
            _, self.goal = self._goal_changes.pop(0)
            self.log.emit(t, "goal_change", goal=str(self.goal))
            self._completed_check_reset()
            self._trigger("goal_changed")
        if self._retry_at is not None and self._retry_at <= t:
            self._retry_at = None
            self._trigger("retry")
        tick_t = (self._tick_index + 1) * self.config.tick
        if self._sensors_live() and tick_t <= t + 1e-9:
            self._tick_index += 1
            for sensor in self.sensors:
                if sensor.done:
                    continue
                cpu0 = time.process_time()
                items = sensor.poll(t)
                self.sensor_cpu += time.process_time() - cpu0
                for item in items:
                    self._sensor_item(item)
        self._decay(t)
        self._settle(t)

    def _settle(self, t: float) -> None:
        """Replan for any triggers raised at ``t``, then dispatch what is due now."""
        if self._triggers:
            reasons = [r for r, _ in self._triggers]
            detail = self._triggers[0][1]
            self._triggers = []
            self._replan(t, reasons[0], also=reasons[1:] or None, **detail)
            self._drain(t)
            if self._trigger_wall is not None:
                self.latencies.append(time.perf_counter() - self._trigger_wall)
                self.latencies_cpu.append(time.process_time() - self._trigger_cpu)
        self._trigger_wall = None
        self._completion(t)

    def _drain(self, t: float) -> None:
        """Carry out every happening due at or before ``t``, in order."""
        while True:
            nxt = self.dispatcher.next_time()
            if nxt is None or nxt > t + 1e-9:
                return
            self._set_now(max(self.now, nxt))
            before = dict(self.state.fluents)
            outcome = self.dispatcher.execute(self.state)
            self._outcome(outcome, _changes(before, self.state.fluents))
            if self._triggers:
                self._settle(self.now)
            self._completion(self.now)
            if self.completed_at is not None:
                return

    def _set_now(self, t: float) -> None:
        self.clock.advance_to(t)
        self.now = t

    def _outcome(self, out: Outcome, changed: dict | None = None) -> None:
        step = out.step
        fields = {"action": step.label, "version": self.version, "changed": changed or None}
        if out.kind == "dispatch":
            self.dispatched += 1
            self.log.emit(out.t, "dispatch", start=step.start, duration=step.duration, **fields)
        elif out.kind == "end":
            self.log.emit(out.t, "action_end", **fields)
        elif out.kind == "failed":
            self.failed += 1
            self.log.emit(out.t, "action_failed", why=out.condition, **fields)
            self._trigger("action_failed", action=step.label)
        else:
            self.log.emit(out.t, "blocked", condition=out.condition, **fields)
            self._trigger("conditions", action=step.label, condition=out.condition)

    def _sensor_item(self, item) -> None:
        if isinstance(item, Observation):
            self.observe(item)
        elif isinstance(item, StreamLost):
            self._lost.add(item.child)
            self.log.emit(item.t, "stream_lost", item.child, why=item.reason)
        elif isinstance(item, StreamEnded):
            self.log.emit(item.t, "stream_end", item.child)

    def _decay(self, t: float) -> None:
        """Report each observed estimate once when its confidence has decayed below the bar."""
        for key in sorted(self.monitor.estimates):
            if key in self._stale:
                continue
            if self.monitor.decay(key, t) < self.config.stale_fraction + 1e-9:
                self._stale.add(key)
                self.log.emit(t, "estimate_stale", key[1], fluent=key[0],
                              belief=self.state.fluents.get(key),
                              confidence=self.monitor.confidence(key, t))

    def _check_plan(self, t: float) -> None:
        """Replan if the rest of the plan no longer runs from the believed state."""
        pred = simulate(self.model, self.state, self.dispatcher.running,
                        self.dispatcher.pending, t)
        if pred.failure is None:
            return
        fail = pred.failure
        self.log.emit(t, "plan_broken", action=fail.step.label, when=fail.when,
                      condition=fail.condition, at=fail.t, version=self.version)
        if fail.running and fail.t <= t + 1e-9 and fail.when != "end":
            before = dict(self.state.fluents)
            self.dispatcher.abort(self.state, fail.step)
            self.log.emit(t, "action_aborted", action=fail.step.label, why=fail.condition,
                          changed=_changes(before, self.state.fluents) or None)
        self._trigger("conditions", action=fail.step.label, condition=fail.condition)

    def _trigger(self, reason: str, **detail) -> None:
        self._triggers.append((reason, detail))

    def _completed_check_reset(self) -> None:
        self.completed_at = None

    def _completion(self, t: float) -> None:
        if (self.completed_at is None and self.dispatcher.idle and not self._triggers
                and self._retry_at is None and self.model.goal_reached(self.state, self.goal)
                and not self._goal_changes_due(t)):
            self.completed_at = t
            self.log.emit(t, "goal_reached", version=self.version)

    def _goal_changes_due(self, t: float) -> bool:
        return bool(self._goal_changes) and self._goal_changes[0][0] <= t

    # -- replanning ---------------------------------------------------------
    def _replan(self, t: float, reason: str, also=None, **detail) -> None:
        stamp, count = self._instant
        count = count + 1 if stamp == t else 1
        self._instant = (t, count)
        self.replans[reason] += 1
        running = list(self.dispatcher.running)
        if count > self.config.max_replans_per_instant:
            self.log.emit(t, "replan_storm", why=f"{count} replans at one instant; waiting")
            self.dispatcher.install([])
            self._retry_at = t + self.config.retry
            return
        result = self.replanner.replan(self.state, running, self.goal, t)
        self.compute.append(result.compute_s)
        self.compute_cpu.append(self.replanner.last_cpu)
        steps = result.steps
        # on a wall clock the world went on while the planner thought: start the plan that
        # much later (the planner's own time only; a loop running behind its clock is
        # already late for everything, and shifting by that would leave the robot idle)
        lag = result.compute_s * self.clock.speed if self.clock.wall else 0.0
        if lag and steps:
            steps = [s.shifted(lag) for s in steps]
        if result.kind == "unsolvable":
            self.unsolvable_at = t
            self.log.emit(t, "no_plan", why=result.no_plan_reason, then="stop", action=None,
                          retry_at=None)
        elif result.kind != "plan":
            self.log.emit(t, "no_plan", why=result.no_plan_reason, then=result.kind,
                          action=steps[0].label if steps else None, retry_at=result.retry_at)
        self._retry_at = result.retry_at
        self.dispatcher.install(steps)
        self.version += 1
        pred = simulate(self.model, self.state, running, steps, t)
        self.monitor.prediction = pred
        latency = lag
        fields = dict(reason=reason, also=also, version=self.version, kind=result.kind,
                      latency=latency, steps=len(steps),
                      makespan=max((s.end for s in steps), default=t), **detail)
        if self.log.timing:
            fields["compute_ms"] = result.compute_s * 1000
        self.log.emit(t, "replan", **fields)
        self.log.emit(t, "plan", version=self.version, steps=[s.ipc() for s in steps])
        if pred.failure is not None:
            self.log.emit(t, "plan_unverified", version=self.version,
                          action=pred.failure.step.label, condition=pred.failure.condition)


def _changes(before: dict, after: dict) -> dict:
    """Fluents whose value a happening changed, keyed ``"pleasure c1"`` for the log."""
    return {" ".join(k): v for k, v in sorted(after.items()) if before.get(k) != v}


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile by linear interpolation (numpy's default), without numpy."""
    if not values:
        return math.nan
    data = sorted(values)
    pos = (len(data) - 1) * q / 100.0
    lo, hi = math.floor(pos), math.ceil(pos)
    return data[lo] + (data[hi] - data[lo]) * (pos - lo)
