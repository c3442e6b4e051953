"""A mid-execution world state, by name, for replanning and for predicting a plan's effects.

``State`` is what the execution loop knows at time ``time``: the true atoms, the
numeric fluent values, and the actions still running (name, arguments, start
time, duration). Their pending end effects and over-all conditions are those of
the ground action with that name and arguments (``Task.action_index``).
Atoms are tuples ``("robot_at", "kenny", "kenny_wp")``; fluents
``("pleasure", "c1") -> 0.4``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from .task import Task, apply


@dataclass(frozen=True)
class Running:
    name: str
    args: tuple[str, ...]
    start: float
    duration: float

    @property
    def end(self) -> float:
        return self.start + self.duration


@dataclass(frozen=True)
class State:
    time: float = 0.0
    atoms: frozenset[tuple[str, ...]] = frozenset()
    fluents: dict[tuple[str, ...], float] = field(default_factory=dict)
    running: tuple[Running, ...] = ()

    @classmethod
    def initial(cls, task: Task, time: float = 0.0) -> State:
        """The task's initial state (only fluent atoms and non-static fluents)."""
        return cls(time, frozenset(task.atoms[i] for i in task.init_atoms),
                   {f: v for f, v in zip(task.fluents, task.init_values) if v == v})

    def set_fluent(self, key: tuple[str, ...], value: float) -> State:
        return replace(self, fluents={**self.fluents, tuple(key): float(value)})

    # ------------------------------------------------------------- execution
    def start(self, task: Task, name: str, args, duration: float, time: float | None = None) -> State:
        """Apply the start happening of (name args) at ``time`` (default: now)."""
        action = task.action_index[(name, tuple(args))]
        t = self.time if time is None else time
        atoms, values = _ids(task, self)
        atoms, values = apply(action.start.effect, atoms, values, duration)
        running = self.running + ((Running(name, tuple(args), t, duration),) if action.durative else ())
        return _named(task, t, atoms, values, running, self)

    def finish(self, task: Task, running: Running) -> State:
        """Apply the end happening of a running action (at its end time)."""
        action = task.action_index[(running.name, running.args)]
        atoms, values = _ids(task, self)
        atoms, values = apply(action.end.effect, atoms, values, running.duration)
        rest = tuple(r for r in self.running if r != running)
        return _named(task, max(self.time, running.end), atoms, values, rest, self)

    def advance(self, task: Task, time: float) -> State:
        """Let time pass to ``time``, finishing every running action that ends by then.

        Discrete effects only: timed initial literals and continuous change are not
        simulated here (the loop's ``PddlModel`` applies both)."""
        state = self
        while True:
            due = sorted((r for r in state.running if r.end <= time + 1e-9), key=lambda r: r.end)
            if not due:
                return replace(state, time=max(state.time, time))
            state = state.finish(task, due[0])


def _ids(task: Task, state: State):
    atoms = frozenset(task.atom_index[a] for a in state.atoms if a in task.atom_index)
    values = tuple(state.fluents.get(f, math.nan) for f in task.fluents)
    return atoms, values


def _named(task: Task, t, atoms, values, running, old: State) -> State:
    known = {a for a in old.atoms if a not in task.atom_index}  # atoms the task does not track
    fluents = dict(old.fluents)
    fluents.update({f: v for f, v in zip(task.fluents, values) if v == v})
    return State(t, frozenset(task.atoms[i] for i in atoms) | known, fluents, running)
