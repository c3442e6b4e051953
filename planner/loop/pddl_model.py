"""The loop's view of a ground PDDL task (:mod:`planner.task`): checks, effects, plans.

Conditions and effects are evaluated with the task's own happening semantics
(:func:`planner.task.apply`, :meth:`planner.task.Condition.test`), so the loop
executes exactly the model the planner planned with. Plans come from
:func:`planner.search.plan` started from the believed mid-execution state.

Timed initial literals happen to a state when a step at or after their time is
checked or applied, or when planning from a later time. Continuous change is
believed at the end of the action that causes it (rate x duration), so a
replan from mid-action first adds what has accrued so far, the state the
planner's continuous semantics expects.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from planner import task as T
from planner.loop.model import END, OVER_ALL, START, NoPlan, Step, WorldState


class PddlModel:
    """A :class:`planner.loop.model.Model` over a :class:`planner.task.Task`.

    ``safe_actions`` names the actions the robot may take on its own when the
    planner finds nothing (for the paper's domain: the social strategies).
    ``time_limit`` bounds each replan; ``first_plan`` asks the planner for its
    first solution only, which keeps a simulated run deterministic.
    """

    def __init__(self, task: T.Task, safe_actions: Sequence[str] = (), time_limit: float = 1.0,
                 safe_duration: float = 10.0, first_plan: bool = True):
        self.task = task
        self.safe_actions = tuple(safe_actions)
        self.time_limit = time_limit
        self.safe_duration = safe_duration
        self.first_plan = first_plan
        self.last_stats: dict = {}
        self._goal = task.goal

    @classmethod
    def from_files(cls, domain_path, problem_path, **kwargs) -> PddlModel:
        from planner.ground import ground
        from planner.pddl import load

        domain, problem = load(domain_path, problem_path)
        return cls(ground(domain, problem), **kwargs)

    # -- conversions ----------------------------------------------------------
    def _ids(self, state: WorldState) -> tuple[frozenset[int], tuple[float, ...]]:
        index = self.task.atom_index
        atoms = frozenset(index[a] for a in state.atoms if a in index)
        values = list(self.task.init_values)
        findex = self.task.fluent_index
        for key, v in state.fluents.items():
            i = findex.get(key)
            if i is not None:
                values[i] = v
        return atoms, tuple(values)

    def _store(self, state: WorldState, atoms: frozenset[int], values: tuple) -> None:
        state.atoms = {self.task.atoms[i] for i in atoms}
        for i, v in enumerate(values):
            if v == v:
                state.fluents[self.task.fluents[i]] = v

    def action(self, step: Step) -> T.GroundAction:
        try:
            return self.task.action_index[(step.name, step.args)]
        except KeyError:
            raise KeyError(f"no ground action {step.label}") from None

    # -- Model protocol -------------------------------------------------------
    def initial_state(self) -> WorldState:
        state = WorldState()
        self._store(state, self.task.init_atoms, self.task.init_values)
        return state

    def goal(self) -> object:
        return self._goal

    def goal_reached(self, state: WorldState, goal: object) -> bool:
        atoms, values = self._ids(state)
        return goal.test(atoms, values)

    def _catch_up(self, state: WorldState, t: float) -> None:
        """Apply the timed literals due by ``t`` that ``state`` has not seen yet."""
        tils = self.task.tils
        while state.timed_done < len(tils) and tils[state.timed_done][0] <= t + 1e-9:
            atoms, values = self._ids(state)
            self._store(state, *T.apply(tils[state.timed_done][1], atoms, values))
            state.timed_done += 1

    @staticmethod
    def _time(step: Step, when: str) -> float | None:
        return {START: step.start, END: step.start + step.duration}.get(when)

    def check(self, state: WorldState, step: Step, when: str) -> str | None:
        if self.task.tils and self._time(step, when) is not None:
            self._catch_up(state, self._time(step, when))
        act = self.action(step)
        cond = {START: act.start.condition, OVER_ALL: act.invariant, END: act.end.condition}[when]
        atoms, values = self._ids(state)
        if cond.test(atoms, values, step.duration):
            return None
        if when == START:
            lo, hi = self.task.duration_bounds(act, values)
            if not lo - 1e-6 <= step.duration <= hi + 1e-6:
                return f"duration {step.duration:g} outside [{lo:g}, {hi:g}]"
        return self.describe_failure(cond, atoms, values, step.duration)

    def apply(self, state: WorldState, step: Step, when: str) -> None:
        if self.task.tils:
            self._catch_up(state, self._time(step, when))
        act = self.action(step)
        snap = act.start if when == START else act.end
        atoms, values = self._ids(state)
        if when == END and act.rates:  # the continuous change, all of it, at the end
            values = T.advance_values(values, [(f, T.evaluate(r, values, step.duration))
                                               for f, r in act.rates], step.duration)
        atoms, values = T.apply(snap.effect, atoms, values, step.duration)
        self._store(state, atoms, values)

    def plan(self, state: WorldState, running: Sequence[Step], goal: object,
             now: float) -> list[Step]:
        from planner import search
        from planner.state import Running, State

        task = self.task if goal is self.task.goal else dataclasses.replace(self.task, goal=goal)
        if task.tils:
            self._catch_up(state, now - 2e-9)  # the planner takes those before ``now`` as seen
        fluents = dict(state.fluents)
        for r in running:  # continuous change accrued so far (believed only at the end)
            act = self.action(r)
            for f, rate in act.rates:
                key = task.fluents[f]
                if key in fluents:
                    values = self._ids(state)[1]
                    fluents[key] += T.evaluate(rate, values, r.duration) * max(0.0, now - r.start)
        mid = State(now, frozenset(state.atoms), fluents,
                    tuple(Running(r.name, r.args, r.start, r.duration) for r in running))
        try:
            result = search.plan(task, state=mid, time_limit=self.time_limit,
                                 anytime=not self.first_plan)
        except search.NoPlanError as exc:
            raise NoPlan(getattr(exc, "reason", "no plan"), str(exc)) from None
        self.last_stats = dict(getattr(result, "stats", {}) or {})
        return [Step(float(s.time), s.name, tuple(s.args), float(s.duration or 0.0))
                for s in result.steps]

    def safe_steps(self, state: WorldState, now: float) -> list[Step]:
        atoms, values = self._ids(state)
        out = []
        for rank, name in enumerate(self.safe_actions):
            for act in self.task.actions:
                if act.name != name:
                    continue
                lo, hi = self.task.duration_bounds(act, values)
                if lo > hi:
                    continue
                d = min(hi, max(lo, self.safe_duration))
                if act.start.condition.test(atoms, values, d) and act.invariant.test(
                        *T.apply(act.start.effect, atoms, values, d), d):
                    out.append((self._neediness(state, act.args), rank,
                                Step(now, act.name, act.args, d)))
        # the child worst off first (lowest P + A + D), then the order of ``safe_actions``
        return [step for *_, step in sorted(out, key=lambda o: (o[0], o[1], o[2].label))]

    @staticmethod
    def _neediness(state: WorldState, args: tuple[str, ...]) -> float:
        pad = [v for (name, *rest), v in state.fluents.items()
               if tuple(rest) == args[:1] and name in ("pleasure", "arousal", "dominance")]
        return sum(pad) if pad else float("inf")

    # -- messages ---------------------------------------------------------------
    def describe_failure(self, cond: T.Condition, atoms, values, duration: float) -> str:
        """The first part of ``cond`` that fails, in PDDL-like text."""
        for i in sorted(cond.pos):
            if i not in atoms:
                return self.task.describe_atom(i)
        for i in sorted(cond.neg):
            if i in atoms:
                return f"(not {self.task.describe_atom(i)})"
        for c in cond.num:
            if not T.holds(c, values, duration):
                op, e = c
                left, right = (e[1], e[2]) if e[0] == "-" else (e, ("c", 0.0))
                text = f"({op} {self._expr(left, None, duration)} {self._expr(right, None, duration)})"
                now = [f"{' '.join(self.task.fluents[i])} = {values[i]:.3g}"
                       for i in sorted(T.fluents_of(e, set()))]
                return text + (f" [{', '.join(now)}]" if now else "")
        if cond.formula is not None and not T.satisfied(cond.formula, atoms, values, duration):
            return "a disjunctive or quantified condition (or, imply, exists, forall)"
        return "condition"

    def _expr(self, e, values, duration) -> str:
        kind = e[0]
        if kind == "c":
            return f"{e[1]:g}"
        if kind == "f":
            return "(" + " ".join(self.task.fluents[e[1]]) + ")"
        if kind == "d":
            return "?duration" if math.isnan(duration) else f"{duration:g}"
        if kind == "neg":
            return f"(- {self._expr(e[1], values, duration)})"
        return f"({kind} {self._expr(e[1], values, duration)} {self._expr(e[2], values, duration)})"
