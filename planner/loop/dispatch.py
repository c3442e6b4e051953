"""Start and end plan actions at their times, and inject failures.

The dispatcher owns the steps still to start (``pending``, the current plan)
and those started and not yet ended (``running``). A new plan replaces
``pending`` only: running actions go on and end as modelled. An injected
failure (``--fail ACTION@TIME``) aborts the first matching action running at
or starting after TIME: its start effects are undone, its end effects never
happen, and the loop replans.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from planner.loop.model import END, OVER_ALL, START, Model, Step, WorldState


@dataclass
class FailureSpec:
    """``pattern@t``: the action named ``pattern`` (or with that exact label) fails."""

    pattern: str
    t: float
    used: bool = False

    @classmethod
    def parse(cls, text: str) -> FailureSpec:
        pattern, sep, when = text.rpartition("@")
        if not sep or not pattern.strip():
            raise ValueError(f"expected ACTION@TIME, got {text!r}")
        try:
            t = float(when)
        except ValueError:
            raise ValueError(f"time in {text!r} is not a number") from None
        if t < 0:
            raise ValueError(f"time in {text!r} is negative")
        return cls(" ".join(pattern.lower().split()), t)

    def matches(self, step: Step) -> bool:
        return self.pattern in (step.name.lower(), step.label.lower())


@dataclass(frozen=True)
class Outcome:
    """What one happening did: ``kind`` is dispatch, end, failed or blocked."""

    kind: str
    t: float
    step: Step
    condition: str | None = None


@dataclass
class _Undo:
    added: set
    removed: set
    fluents: dict


class Dispatcher:
    """Executes happenings of the current plan on the loop's state, in time order."""

    def __init__(self, model: Model, failures: Iterable[FailureSpec] = ()):
        self.model = model
        self.failures = list(failures)
        self.pending: list[Step] = []
        self.running: list[Step] = []
        self._undo: dict[Step, _Undo] = {}
        self._doomed: dict[Step, float] = {}

    def install(self, steps: Iterable[Step]) -> None:
        self.pending = sorted(steps, key=lambda s: (s.start, s.label))

    @property
    def idle(self) -> bool:
        return not self.pending and not self.running

    def _next(self) -> tuple[float, int, Step] | None:
        best: tuple[float, int, Step] | None = None
        for step in self.running:
            fail_at = self._doomed.get(step)
            cand = (fail_at, 1, step) if fail_at is not None else (step.end, 0, step)
            if best is None or cand[:2] < best[:2]:
                best = cand
        if self.pending:
            cand = (self.pending[0].start, 2, self.pending[0])
            if best is None or cand[:2] < best[:2]:
                best = cand
        return best

    def next_time(self) -> float | None:
        nxt = self._next()
        return None if nxt is None else nxt[0]

    def execute(self, state: WorldState) -> Outcome:
        """Carry out the earliest happening (end, injected failure, or start)."""
        nxt = self._next()
        if nxt is None:
            raise RuntimeError("nothing to execute")
        t, kind, step = nxt
        if kind == 0:
            problem = self.model.check(state, step, END)
            if problem:
                self._abort(state, step)
                return Outcome("blocked", t, step, problem)
            self.model.apply(state, step, END)
            self.running.remove(step)
            self._undo.pop(step, None)
            return Outcome("end", t, step)
        if kind == 1:
            self._abort(state, step)
            return Outcome("failed", t, step, "injected failure")
        for when in (START, OVER_ALL):
            problem = self.model.check(state, step, when)
            if problem:
                return Outcome("blocked", t, step, problem)
        self.pending.pop(0)
        before_atoms, before_fluents = set(state.atoms), dict(state.fluents)
        self.model.apply(state, step, START)
        self._undo[step] = _Undo(
            added=state.atoms - before_atoms,
            removed=before_atoms - state.atoms,
            fluents={k: v for k, v in before_fluents.items() if state.fluents.get(k) != v},
        )
        self.running.append(step)
        for spec in self.failures:
            if not spec.used and spec.matches(step) and spec.t < step.end:
                spec.used = True
                self._doomed[step] = max(spec.t, step.start)
                break
        return Outcome("dispatch", t, step)

    def abort(self, state: WorldState, step: Step) -> None:
        """Stop a running action as if it never happened (its invariant broke)."""
        self._abort(state, step)

    def _abort(self, state: WorldState, step: Step) -> None:
        undo = self._undo.pop(step, None)
        if undo is not None:
            state.atoms -= undo.added
            state.atoms |= undo.removed
            state.fluents.update(undo.fluents)
        if step in self.running:
            self.running.remove(step)
        self._doomed.pop(step, None)
