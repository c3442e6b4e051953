"""The loop's view of a ground PDDL task (:mod:`planner.task`): checks, effects, plans.

Conditions and effects are evaluated with the task's own happening semantics
(:func:`planner.task.apply`, :meth:`planner.task.Condition.test`), so the loop
executes exactly the model the planner planned with. Plans come from
:func:`planner.search.plan` started from the believed mid-execution state.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from planner import task as T
from planner.loop.model import END, OVER_ALL, START, NoPlan, Step, WorldState

_OPS = {"<": "<", "<=": "<=", ">": ">", ">=": ">=", "=": "="}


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

    def check(self, state: WorldState, step: Step, when: str) -> str | None:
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
        act = self.action(step)
        snap = act.start if when == START else act.end
        atoms, values = self._ids(state)
        atoms, values = T.apply(snap.effect, atoms, values, step.duration)
        self._store(state, atoms, values)

    def plan(self, state: WorldState, running: Sequence[Step], goal: object,
             now: float) -> list[Step]:
        from planner import search

        task = self.task if goal is self.task.goal else dataclasses.replace(self.task, goal=goal)
        atoms, values = self._ids(state)
        mid = search.State.mid_execution(
            task, atoms, values, now,
            [(self.action(r), r.start, r.duration) for r in running])
        result = search.plan(task, state=mid, time_limit=self.time_limit,
                             anytime=not self.first_plan)
        if result is None or getattr(result, "status", "solved") != "solved":
            raise NoPlan(getattr(result, "status", "unsolvable") if result else "unsolvable")
        return [Step(float(s.start), s.action.name, tuple(s.action.args), float(s.duration))
                for s in result.steps]

    def safe_steps(self, state: WorldState, now: float) -> list[Step]:
        atoms, values = self._ids(state)
        out = []
        for name in self.safe_actions:
            for act in self.task.actions:
                if act.name != name:
                    continue
                lo, hi = self.task.duration_bounds(act, values)
                if lo > hi:
                    continue
                d = min(hi, max(lo, self.safe_duration))
                if act.start.condition.test(atoms, values, d) and act.invariant.test(
                        *T.apply(act.start.effect, atoms, values, d), d):
                    out.append(Step(now, act.name, act.args, d))
        return out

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
                return f"({_OPS.get(c[0], c[0])} {self._expr(c[1], values, duration)} 0)"
        return "condition"

    def _expr(self, e, values, duration) -> str:
        kind = e[0]
        if kind == "c":
            return f"{e[1]:g}"
        if kind == "f":
            name = "(" + " ".join(self.task.fluents[e[1]]) + ")"
            return f"{name}={values[e[1]]:.3g}"
        if kind == "d":
            return "?duration" if math.isnan(duration) else f"{duration:g}"
        if kind == "neg":
            return f"(- {self._expr(e[1], values, duration)})"
        return f"({kind} {self._expr(e[1], values, duration)} {self._expr(e[2], values, duration)})"
