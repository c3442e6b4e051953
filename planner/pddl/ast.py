"""The lifted PDDL 2.1 syntax tree shared by the planner and the validator.

All names are lower-case (PDDL is case-insensitive). A term is a plain string:
a variable starts with ``?``, anything else is an object or constant name.
Nodes are frozen dataclasses so they can be hashed and shared; this module only
adds fields, never renames them (the validator depends on it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

# ---------------------------------------------------------------- terms, types


@dataclass(frozen=True)
class TypedName:
    """A typed variable or object; ``types`` has several entries for ``(either ...)``."""

    name: str
    types: tuple[str, ...] = ("object",)


# ---------------------------------------------------------- numeric expressions


@dataclass(frozen=True)
class Number:
    value: float


@dataclass(frozen=True)
class FluentRef:
    """A numeric fluent (function) applied to terms, e.g. ``(pleasure ?c)``."""

    name: str
    args: tuple[str, ...] = ()


@dataclass(frozen=True)
class BinaryOp:
    op: str  # one of + - * /
    left: NumExpr
    right: NumExpr


@dataclass(frozen=True)
class Negate:
    """Unary minus: ``(- x)``."""

    expr: NumExpr


@dataclass(frozen=True)
class DurationVar:
    """``?duration`` inside a durative action's duration, conditions or effects."""


@dataclass(frozen=True)
class TotalTime:
    """``(total-time)`` in a metric."""


NumExpr = Number | FluentRef | BinaryOp | Negate | DurationVar | TotalTime

# ------------------------------------------------------------------ conditions


@dataclass(frozen=True)
class Atom:
    """A predicate applied to terms; predicate ``=`` is object equality."""

    predicate: str
    args: tuple[str, ...] = ()


@dataclass(frozen=True)
class Not:
    condition: Condition


@dataclass(frozen=True)
class And:
    parts: tuple[Condition, ...]


@dataclass(frozen=True)
class Comparison:
    op: str  # one of < <= = >= >
    left: NumExpr
    right: NumExpr


@dataclass(frozen=True)
class Timed:
    """A durative action's condition annotated ``at start`` / ``over all`` / ``at end``."""

    when: str  # "start" | "all" | "end"
    condition: Condition


@dataclass(frozen=True)
class Or:
    parts: tuple[Condition, ...]


@dataclass(frozen=True)
class Imply:
    antecedent: Condition
    consequent: Condition


@dataclass(frozen=True)
class Quantified:
    """``(forall (?x - t) c)`` or ``(exists (?x - t) c)``, over the problem's objects."""

    kind: str  # "forall" | "exists"
    parameters: tuple[TypedName, ...]
    condition: Condition


Condition = Atom | Not | And | Or | Imply | Quantified | Comparison | Timed

# --------------------------------------------------------------------- effects


@dataclass(frozen=True)
class AtomEffect:
    """Add (``positive``) or delete an atom."""

    atom: Atom
    positive: bool = True


@dataclass(frozen=True)
class NumericEffect:
    op: str  # assign | increase | decrease | scale-up | scale-down
    fluent: FluentRef
    expr: NumExpr


@dataclass(frozen=True)
class ForallEffect:
    parameters: tuple[TypedName, ...]
    effects: tuple[Effect, ...]


@dataclass(frozen=True)
class WhenEffect:
    """Conditional effect; in a durative action the condition holds ``Timed`` parts."""

    condition: Condition
    effects: tuple[Effect, ...]


@dataclass(frozen=True)
class TimedEffect:
    when: str  # "start" | "end"
    effect: Effect


@dataclass(frozen=True)
class ContinuousEffect:
    """``(increase (f) (* #t rate))`` in a durative action: ``f`` changes at ``rate`` per
    time unit while the action runs (``rate`` is read at the start of each interval)."""

    op: str  # increase | decrease
    fluent: FluentRef
    rate: NumExpr


Effect = AtomEffect | NumericEffect | ForallEffect | WhenEffect | TimedEffect | ContinuousEffect

# --------------------------------------------------------------------- actions


@dataclass(frozen=True)
class DurationConstraint:
    """``(= ?duration e)``, ``(<= ?duration e)`` or ``(>= ?duration e)``; ``when`` says in
    which state ``e`` is read: at the start (the default) or ``(at end ...)`` at the end."""

    op: str  # = | <= | >=
    expr: NumExpr
    when: str = "start"  # "start" | "end"


@dataclass(frozen=True)
class Action:
    """An instantaneous ``:action``."""

    name: str
    parameters: tuple[TypedName, ...]
    precondition: Condition
    effects: tuple[Effect, ...]
    line: int = 0


@dataclass(frozen=True)
class DurativeAction:
    """A ``:durative-action``; ``condition`` is a conjunction of ``Timed`` parts."""

    name: str
    parameters: tuple[TypedName, ...]
    duration: tuple[DurationConstraint, ...]
    condition: Condition
    effects: tuple[Effect, ...]  # TimedEffect, or Forall/When wrapping TimedEffect
    line: int = 0


@dataclass(frozen=True)
class Metric:
    direction: str  # minimize | maximize
    expr: NumExpr


@dataclass
class Domain:
    name: str
    requirements: tuple[str, ...]
    types: dict[str, tuple[str, ...]]  # type -> parent types ("object" has none)
    constants: tuple[TypedName, ...]
    predicates: dict[str, tuple[TypedName, ...]]
    functions: dict[str, tuple[TypedName, ...]]
    actions: tuple[Action | DurativeAction, ...]
    source: str = "<domain>"

    def action(self, name: str) -> Action | DurativeAction:
        for a in self.actions:
            if a.name == name:
                return a
        raise KeyError(name)


@dataclass(frozen=True)
class TimedLiteral:
    """PDDL 2.2 ``(at 10 (p))`` / ``(at 10 (not (p)))`` in :init: the world sets it at ``time``."""

    time: float
    atom: Atom
    positive: bool = True


@dataclass
class Problem:
    name: str
    domain_name: str
    objects: tuple[TypedName, ...]
    init_atoms: tuple[Atom, ...]
    init_fluents: dict[FluentRef, float]
    goal: Condition
    metric: Metric | None = None
    source: str = "<problem>"
    requirements: tuple[str, ...] = field(default=())
    timed_literals: tuple[TimedLiteral, ...] = field(default=())
