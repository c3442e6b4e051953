"""The ground temporal task and its PDDL 2.1 happening semantics.

Atoms and numeric fluents are numbered; a world state is ``(atoms, values)``:
a frozenset of atom ids and a tuple of floats (``nan`` where undefined).
Numeric expressions are small tuples: ``("c", v)`` constant, ``("f", i)`` fluent,
``("d",)`` the action's duration, ``(op, a, b)`` arithmetic, ``("neg", a)``.
A numeric condition ``(op, e)`` means ``e op 0``.

A condition outside a conjunction of literals (what ``or``, ``imply``, ``exists`` and
``forall`` leave after grounding over the objects) is a ground formula in negation
normal form: ``("a", atom)``, ``("na", atom)``, ``("n", numcond)``, ``("and", f...)``,
``("or", f...)``; it is evaluated as it stands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

EPSILON = 0.001  # separation of interfering happenings, as in the paper's plans
TOLERANCE = 1e-9

NumExpr = tuple
NumCond = tuple  # (op, expr): expr op 0


def evaluate(e: NumExpr, values, duration: float = math.nan) -> float:
    kind = e[0]
    if kind == "c":
        return e[1]
    if kind == "f":
        return values[e[1]]
    if kind == "d":
        return duration
    if kind == "neg":
        return -evaluate(e[1], values, duration)
    a, b = evaluate(e[1], values, duration), evaluate(e[2], values, duration)
    if kind == "+":
        return a + b
    if kind == "-":
        return a - b
    if kind == "*":
        return a * b
    return a / b if b != 0 else math.nan


def holds(cond: NumCond, values, duration: float = math.nan) -> bool:
    v = evaluate(cond[1], values, duration)
    op = cond[0]
    if op == ">=":
        return v >= -TOLERANCE
    if op == ">":
        return v > TOLERANCE
    if op == "<=":
        return v <= TOLERANCE
    if op == "<":
        return v < -TOLERANCE
    return abs(v) <= TOLERANCE  # "=", NaN compares false everywhere


def satisfied(f: tuple, atoms, values, duration: float = math.nan) -> bool:
    """Truth of a ground NNF formula (see the module doc)."""
    kind = f[0]
    if kind == "a":
        return f[1] in atoms
    if kind == "na":
        return f[1] not in atoms
    if kind == "n":
        return holds(f[1], values, duration)
    if kind == "and":
        return all(satisfied(x, atoms, values, duration) for x in f[1:])
    if kind == "or":
        return any(satisfied(x, atoms, values, duration) for x in f[1:])
    return kind == "T"


def formula_reads(f: tuple, atoms: set, fluents: set) -> None:
    kind = f[0]
    if kind in ("a", "na"):
        atoms.add(f[1])
    elif kind == "n":
        fluents_of(f[1][1], fluents)
    elif kind in ("and", "or"):
        for x in f[1:]:
            formula_reads(x, atoms, fluents)


def fluents_of(e: NumExpr, out: set[int]) -> set[int]:
    if e[0] == "f":
        out.add(e[1])
    elif e[0] not in ("c", "d"):
        for sub in e[1:]:
            fluents_of(sub, out)
    return out


def uses_duration(e: NumExpr) -> bool:
    if e[0] == "d":
        return True
    return e[0] not in ("c", "f") and any(uses_duration(s) for s in e[1:])


@dataclass(frozen=True)
class Condition:
    """A conjunction: atoms that must be true, atoms that must be false, numeric tests,
    and (``formula``) what is left that is not a conjunction of literals."""

    pos: frozenset[int] = frozenset()
    neg: frozenset[int] = frozenset()
    num: tuple[NumCond, ...] = ()
    formula: tuple | None = None

    def test(self, atoms, values, duration: float = math.nan) -> bool:
        return (self.pos <= atoms and not (self.neg & atoms)
                and all(holds(c, values, duration) for c in self.num)
                and (self.formula is None or satisfied(self.formula, atoms, values, duration)))

    def reads(self) -> tuple[frozenset[int], frozenset[int]]:
        fl: set[int] = set()
        for c in self.num:
            fluents_of(c[1], fl)
        at = set(self.pos | self.neg)
        if self.formula is not None:
            formula_reads(self.formula, at, fl)
        return frozenset(at), frozenset(fl)


@dataclass(frozen=True)
class Effect:
    add: frozenset[int] = frozenset()
    delete: frozenset[int] = frozenset()
    num: tuple[tuple[str, int, NumExpr], ...] = ()  # (op, fluent, expr)
    conditional: tuple[tuple[Condition, Effect], ...] = ()

    def writes(self) -> tuple[frozenset[int], frozenset[int]]:
        atoms, fl = set(self.add | self.delete), {f for _, f, _ in self.num}
        for _, eff in self.conditional:
            a, f = eff.writes()
            atoms |= a
            fl |= f
        return frozenset(atoms), frozenset(fl)

    def reads(self) -> tuple[frozenset[int], frozenset[int]]:
        atoms: set[int] = set()
        fl: set[int] = set()
        for _, _, e in self.num:
            fluents_of(e, fl)
        for cond, eff in self.conditional:
            a, f = cond.reads()
            atoms |= a
            fl |= f
            a, f = eff.reads()
            atoms |= a
            fl |= f
        return frozenset(atoms), frozenset(fl)


def apply(effect: Effect, atoms: frozenset[int], values: tuple, duration: float = math.nan):
    """One happening's effects: all read the state before it; deletes before adds."""
    add, delete, num = set(effect.add), set(effect.delete), list(effect.num)
    for cond, eff in effect.conditional:
        if cond.test(atoms, values, duration):
            add |= eff.add
            delete |= eff.delete
            num += eff.num
    if delete or add:
        atoms = (atoms - delete) | add
    if num:
        new = list(values)
        for op, f, e in num:
            v = evaluate(e, values, duration)
            if op == "assign":
                new[f] = v
            elif op == "increase":
                new[f] += v
            elif op == "decrease":
                new[f] -= v
            elif op == "scale-up":
                new[f] = new[f] * v
            else:
                new[f] = new[f] / v if v != 0 else math.nan
        values = tuple(new)
    return atoms, values


@dataclass(frozen=True)
class Snap:
    """One end of an action: what it needs and does, and what it reads/writes (for mutexes)."""

    condition: Condition
    effect: Effect
    reads_atoms: frozenset[int] = frozenset()
    reads_fluents: frozenset[int] = frozenset()
    writes_atoms: frozenset[int] = frozenset()
    writes_fluents: frozenset[int] = frozenset()

    def interferes(self, other: Snap) -> bool:
        return bool(self.writes_atoms & (other.reads_atoms | other.writes_atoms)
                    or other.writes_atoms & self.reads_atoms
                    or self.writes_fluents & (other.reads_fluents | other.writes_fluents)
                    or other.writes_fluents & self.reads_fluents)


@dataclass(frozen=True)
class GroundAction:
    index: int
    name: str
    args: tuple[str, ...]
    durative: bool
    duration: tuple[tuple[str, NumExpr], ...]  # (op, expr) with op in = <= >=
    start: Snap
    invariant: Condition
    end: Snap  # an instantaneous action has an empty end
    end_duration: tuple[tuple[str, NumExpr], ...] = ()  # (at end (op ?duration e)): e read at the end
    rates: tuple[tuple[int, NumExpr], ...] = ()  # continuous change: (fluent, signed rate per time unit)

    def end_duration_ok(self, values, duration: float) -> bool:
        for op, e in self.end_duration:
            v = evaluate(e, values)
            if not ((op == "=" and abs(duration - v) <= 1e-6) or (op == "<=" and duration <= v + 1e-6)
                    or (op == ">=" and duration >= v - 1e-6)):
                return False
        return True

    def label(self) -> str:
        return "(" + " ".join((self.name, *self.args)) + ")"


@dataclass
class Task:
    """A ground temporal task: numbered atoms and fluents, ground actions, init, goal."""

    atoms: list[tuple[str, ...]]  # id -> ("pred", "arg", ...)
    fluents: list[tuple[str, ...]]  # id -> ("function", "arg", ...)
    actions: list[GroundAction]
    init_atoms: frozenset[int]
    init_values: tuple[float, ...]
    goal: Condition
    static_values: dict[tuple[str, ...], float] = field(default_factory=dict)
    domain: object = None  # the lifted ast.Domain / ast.Problem it came from (re-grounding)
    problem: object = None
    metric_fluent_weight: float = 0.0  # unused: the planner minimises total time
    fluent_predicates: frozenset[str] = frozenset()  # predicates some effect changes
    reachable: frozenset[int] | None = None  # atoms the relaxed reachability pass reached
    tils: tuple[tuple[float, Effect], ...] = ()  # timed initial literals: (time, effect), by time

    def __post_init__(self):
        self.atom_index = {a: i for i, a in enumerate(self.atoms)}
        self.fluent_index = {f: i for i, f in enumerate(self.fluents)}
        self.action_index = {(a.name, a.args): a for a in self.actions}

    def duration_bounds(self, action: GroundAction, values) -> tuple[float, float]:
        """[lo, hi] allowed for ``action`` started in ``values`` (hi may be inf; lo > hi: none)."""
        lo, hi = 0.0, math.inf
        for op, e in action.duration:
            v = evaluate(e, values)
            if v != v:
                return math.inf, -math.inf
            if op in ("=", ">="):
                lo = max(lo, v)
            if op in ("=", "<="):
                hi = min(hi, v)
        return lo, hi

    @property
    def continuous(self) -> bool:
        return any(a.rates for a in self.actions)

    def describe_atom(self, i: int) -> str:
        return "(" + " ".join(self.atoms[i]) + ")"


def advance_values(values: tuple, rates, dt: float) -> tuple:
    """Fluent values ``dt`` later under constant ``rates`` ((fluent, rate) pairs, summed)."""
    if dt <= 0 or not rates:
        return values
    new = list(values)
    for f, r in rates:
        new[f] += r * dt
    return tuple(new)
