"""What the loop needs from a planning model, and the state it executes on.

The loop does not parse PDDL itself. It asks a :class:`Model` four things:
whether a step's conditions hold in a state, what a step's effects do, whether
the goal holds, and for a new plan from a mid-execution state. The real model
is :class:`planner.loop.pddl_model.PddlModel`; tests use small fakes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

Atom = tuple[str, ...]
FluentKey = tuple[str, ...]

START, OVER_ALL, END = "start", "over_all", "end"


@dataclass(frozen=True)
class Step:
    """One action of a plan at its time on the loop's clock."""

    start: float
    name: str
    args: tuple[str, ...]
    duration: float

    @property
    def end(self) -> float:
        return self.start + self.duration

    @property
    def label(self) -> str:
        return "(" + " ".join((self.name, *self.args)) + ")"

    def shifted(self, dt: float) -> Step:
        return Step(self.start + dt, self.name, self.args, self.duration)

    def ipc(self) -> str:
        return f"{self.start:.3f}: {self.label} [{self.duration:.3f}]"


@dataclass
class WorldState:
    """True atoms and numeric fluent values, e.g. ``("arousal", "c1") -> 0.4``;
    ``timed_done``: how many of the model's timed literals this state has seen happen."""

    atoms: set[Atom] = field(default_factory=set)
    fluents: dict[FluentKey, float] = field(default_factory=dict)
    timed_done: int = 0

    def copy(self) -> WorldState:
        return WorldState(set(self.atoms), dict(self.fluents), self.timed_done)


class NoPlan(Exception):
    """The planner found no plan (``reason``: ``unsolvable``, ``timeout``, ...)."""

    def __init__(self, reason: str, detail: str = ""):
        self.reason = reason
        super().__init__(f"{reason}: {detail}" if detail else reason)


class Model(Protocol):
    """The planning model the loop executes."""

    def initial_state(self) -> WorldState: ...

    def goal(self) -> object: ...

    def check(self, state: WorldState, step: Step, when: str) -> str | None:
        """The first condition of ``step`` at ``when`` that fails in ``state``, or None."""

    def apply(self, state: WorldState, step: Step, when: str) -> None:
        """Apply ``step``'s effects at ``when`` (``start`` or ``end``) to ``state``."""

    def goal_reached(self, state: WorldState, goal: object) -> bool: ...

    def plan(self, state: WorldState, running: Sequence[Step], goal: object,
             now: float) -> list[Step]:
        """Steps starting at or after ``now``, given actions still ``running``; raises NoPlan."""

    def safe_steps(self, state: WorldState, now: float) -> list[Step]:
        """Safe social actions applicable now (for when no plan is found), best first."""
