"""A PDDL 2.1 plan validator with VAL's semantics, on the lifted domain and problem.

It shares nothing with the planner but the parser: it never grounds the domain,
it binds each plan step's arguments and evaluates the action schema directly,
so a bug in grounding, search or scheduling shows up as a rejected plan.

Semantics (those of VAL, the reference validator of the IPC):

- A durative step ``t: (a x y) [d]`` is a start happening at ``t`` and an end
  happening at ``t + d``; an instantaneous step is one happening at ``t``.
- Events no more than ``tolerance / 10`` after the first event of a group form
  one happening. Our default tolerance is 0.001, as ``validate -t 0.001`` (the
  setting for planners whose epsilon is 0.001, like ours and POPF); VAL's own
  default, 0.01, makes events 0.001 apart simultaneous, so such plans fail
  there. Interfering events in separate happenings, however close, are not an
  error (VAL has no further epsilon check). All conditions of a happening's events are checked in the state
  before it; all effects are computed from that state and applied together
  (deletes before adds; additive updates of one fluent sum).
- Two events of one happening interfere (VAL's mutex rule) when one changes an
  atom or fluent that the other reads or changes, except two adds, two deletes
  or two increase/decrease of the same fluent, which commute.
- ``over all`` conditions hold on the open interval: in the state after the
  start happening and after every happening before the end happening.
- Numeric comparisons allow VAL's slack of 1e-4 (``>`` as ``>=``).
- Duration constraints are evaluated at the start, with the tolerance:
  ``(= ?duration e)`` within it, ``<=`` / ``>=`` up to it past the bound.
- The goal must hold in the state after the last happening.
"""

from __future__ import annotations

import argparse
import itertools
import math
import re
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from planner import __version__
from planner.pddl import PDDLError, ast, parse_domain, parse_problem

TOLERANCE = 0.001  # like `validate -t 0.001`, the check for epsilon-0.001 planners; VAL defaults to 0.01
EXIT_VALID, EXIT_INVALID, EXIT_INPUT = 0, 1, 2

# ----------------------------------------------------------------- plan steps


@dataclass(frozen=True)
class Step:
    """One line of an IPC plan: ``time: (name args...) [duration]``."""

    time: float
    name: str
    args: tuple[str, ...]
    duration: float | None = None
    line: int = 0

    def text(self) -> str:
        return "(" + " ".join((self.name, *self.args)) + ")"


@dataclass(frozen=True)
class Result:
    """``valid`` and ``makespan``, or the first ``failure`` in words.

    ``kind`` classifies the failure (``step``, ``duration``, ``condition``,
    ``invariant``, ``mutex``, ``effect``, ``goal``, ``unsupported``) and ``time`` says when.
    ``values`` are the fluents at the end of a valid plan, e.g.
    ``values[("pleasure", "c1")]`` (what the plan predicts, for monitoring).
    """

    valid: bool
    makespan: float | None
    failure: str | None = None
    kind: str | None = None
    time: float | None = None
    values: dict[tuple[str, ...], float] = field(default_factory=dict, repr=False)
    metric: float | None = None  # the problem's :metric at the end (VAL's "Final value")

    def __bool__(self) -> bool:
        return self.valid


_STEP = re.compile(
    r"^\s*(?P<time>[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)\s*:\s*\((?P<body>[^()]*)\)"
    r"\s*(?:\[\s*(?P<dur>[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)\s*\])?\s*$"
)


def read_plan(text: str, source: str = "<plan>") -> list[Step]:
    """Steps of an IPC plan text; ``;`` starts a comment, blank lines are skipped."""
    steps = []
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.split(";", 1)[0]
        if not line.strip():
            continue
        m = _STEP.match(line)
        if not m or not m.group("body").split():
            col = len(raw) - len(raw.lstrip()) + 1
            raise PDDLError(source, number, col, f"not a plan step 'TIME: (ACTION ARGS) [DURATION]': {raw.strip()!r}")
        words = m.group("body").lower().split()
        dur = m.group("dur")
        steps.append(Step(float(m.group("time")), words[0], tuple(words[1:]),
                          float(dur) if dur is not None else None, number))
    return steps


def _steps_of(plan) -> list[Step]:
    """Accept plan text, Steps, or the planner's plan objects (duck-typed)."""
    if isinstance(plan, str):
        return read_plan(plan)
    items = getattr(plan, "steps", plan)
    out = []
    for item in items:
        if isinstance(item, Step):
            out.append(item)
            continue
        name = getattr(item, "name", None) or getattr(item, "action", None)
        args = tuple(getattr(item, "args", ()))
        if isinstance(name, str) and name.startswith("("):
            words = name.strip("()").split()
            name, args = words[0], tuple(words[1:])
        dur = getattr(item, "duration", None)
        out.append(Step(float(item.time), str(name).lower(), tuple(a.lower() for a in args),
                        None if dur is None else float(dur)))
    return out


# ------------------------------------------------------------------ world model

#: VAL compares numbers with this slack, for ``<`` and ``>`` as for ``<=`` and ``>=``
#: (``Comparison::evaluateAtPointError``): rounding never decides a plan.
NUMERIC_SLACK = 0.0001


def _compare(op: str, diff: float) -> bool:
    """``left op right`` given ``diff = left - right``, with VAL's slack."""
    if op in ("<", "<="):
        return diff <= NUMERIC_SLACK if op == "<=" else diff < NUMERIC_SLACK
    if op in (">", ">="):
        return diff >= -NUMERIC_SLACK if op == ">=" else diff > -NUMERIC_SLACK
    return -NUMERIC_SLACK < diff < NUMERIC_SLACK



class _Undefined(Exception):
    """A fluent without a value was read; VAL treats the condition as failed."""


@dataclass
class _State:
    atoms: set[tuple[str, ...]]
    values: dict[tuple[str, ...], float]

    def copy(self) -> _State:
        return _State(set(self.atoms), dict(self.values))


@dataclass
class _Env:
    """Bindings of one action instance plus its duration (for ``?duration``)."""

    bindings: dict[str, str]
    duration: float | None = None

    def term(self, t: str) -> str:
        return self.bindings.get(t, t) if t.startswith("?") else t


@dataclass(frozen=True)
class _Bound:
    """A condition with its own bindings: the failing instance of a ``forall``."""

    condition: ast.Condition
    env: _Env


class _World:
    """Objects, types and the evaluation of lifted expressions under bindings."""

    def __init__(self, domain: ast.Domain, problem: ast.Problem):
        self.domain = domain
        self.objects: dict[str, tuple[str, ...]] = {}
        for o in (*domain.constants, *problem.objects):
            self.objects[o.name] = tuple(dict.fromkeys(self.objects.get(o.name, ()) + o.types))

    def is_a(self, obj: str, types: tuple[str, ...]) -> bool:
        mine = self.objects.get(obj)
        if mine is None:
            return False
        seen, todo = set(), list(mine)
        while todo:
            t = todo.pop()
            if t in types or t == "object" and "object" in types:
                return True
            if t not in seen:
                seen.add(t)
                todo.extend(self.domain.types.get(t, ()))
        return "object" in types

    def of_type(self, types: tuple[str, ...]) -> list[str]:
        return [o for o in self.objects if self.is_a(o, types)]

    def value(self, e: ast.NumExpr, env: _Env, s: _State) -> float:
        if isinstance(e, ast.Number):
            return e.value
        if isinstance(e, ast.FluentRef):
            key = (e.name, *(env.term(a) for a in e.args))
            if key not in s.values:
                raise _Undefined(_fluent_text(key))
            return s.values[key]
        if isinstance(e, ast.BinaryOp):
            a, b = self.value(e.left, env, s), self.value(e.right, env, s)
            if e.op == "+":
                return a + b
            if e.op == "-":
                return a - b
            if e.op == "*":
                return a * b
            if b == 0:
                raise _Undefined("division by zero")
            return a / b
        if isinstance(e, ast.Negate):
            return -self.value(e.expr, env, s)
        if isinstance(e, ast.DurationVar):
            if env.duration is None:
                raise _Undefined("?duration outside a durative action")
            return env.duration
        if isinstance(e, ast.TotalTime):  # only in a metric, where env.duration is the makespan
            if env.duration is None:
                raise _Undefined("(total-time) outside the metric")
            return env.duration
        raise _Undefined(f"unsupported expression {e!r}")

    def holds(self, c: ast.Condition, env: _Env, s: _State) -> bool:
        """Truth of ``c``; an undefined fluent makes a comparison false, as in VAL."""
        if isinstance(c, _Bound):
            return self.holds(c.condition, c.env, s)
        if isinstance(c, ast.And):
            return all(self.holds(p, env, s) for p in c.parts)
        if isinstance(c, ast.Atom):
            args = tuple(env.term(a) for a in c.args)
            if c.predicate == "=":
                return args[0] == args[1]
            return (c.predicate, *args) in s.atoms
        if isinstance(c, ast.Not):
            return not self.holds(c.condition, env, s)
        if isinstance(c, ast.Comparison):
            try:
                a, b = self.value(c.left, env, s), self.value(c.right, env, s)
            except _Undefined:
                return False
            return _compare(c.op, a - b)
        if isinstance(c, ast.Timed):
            return self.holds(c.condition, env, s)
        if isinstance(c, ast.Or):
            return any(self.holds(p, env, s) for p in c.parts)
        if isinstance(c, ast.Imply):
            return not self.holds(c.antecedent, env, s) or self.holds(c.consequent, env, s)
        if isinstance(c, ast.Quantified):
            test = all if c.kind == "forall" else any
            return test(self.holds(c.condition, e, s) for e in self.instances(c, env))
        raise TypeError(f"unsupported condition {c!r}")

    def instances(self, q: ast.Quantified, env: _Env) -> Iterator[_Env]:
        """``env`` extended by every binding of a quantifier's variables to objects."""
        names = [p.name for p in q.parameters]
        for combo in itertools.product(*[self.of_type(p.types) for p in q.parameters]):
            yield _Env(env.bindings | dict(zip(names, combo)), env.duration)

    def first_false(self, c: ast.Condition, env: _Env, s: _State) -> ast.Condition | None:
        """The first conjunct of ``c`` that is false in ``s`` (``None`` if ``c`` holds)."""
        if isinstance(c, ast.And):
            for p in c.parts:
                bad = self.first_false(p, env, s)
                if bad is not None:
                    return bad
            return None
        if isinstance(c, ast.Timed):
            return self.first_false(c.condition, env, s)
        if isinstance(c, ast.Quantified) and c.kind == "forall":
            for e in self.instances(c, env):
                if not self.holds(c.condition, e, s):  # name the failing instance
                    return _Bound(c.condition, e)
            return None
        return None if self.holds(c, env, s) else c

    def reads(self, c: ast.Condition, env: _Env, atoms: set, fluents: set) -> None:
        """Collect the atoms and fluents a condition looks at (for the mutex rule)."""
        if isinstance(c, ast.And):
            for p in c.parts:
                self.reads(p, env, atoms, fluents)
        elif isinstance(c, ast.Atom):
            if c.predicate != "=":
                atoms.add((c.predicate, *(env.term(a) for a in c.args)))
        elif isinstance(c, ast.Not | ast.Timed):
            self.reads(c.condition, env, atoms, fluents)
        elif isinstance(c, ast.Or):
            for p in c.parts:
                self.reads(p, env, atoms, fluents)
        elif isinstance(c, ast.Imply):
            self.reads(c.antecedent, env, atoms, fluents)
            self.reads(c.consequent, env, atoms, fluents)
        elif isinstance(c, ast.Quantified):
            for e in self.instances(c, env):
                self.reads(c.condition, e, atoms, fluents)
        elif isinstance(c, _Bound):
            self.reads(c.condition, c.env, atoms, fluents)
        elif isinstance(c, ast.Comparison):
            self.expr_reads(c.left, env, fluents)
            self.expr_reads(c.right, env, fluents)

    def expr_reads(self, e: ast.NumExpr, env: _Env, fluents: set) -> None:
        if isinstance(e, ast.FluentRef):
            fluents.add((e.name, *(env.term(a) for a in e.args)))
        elif isinstance(e, ast.BinaryOp):
            self.expr_reads(e.left, env, fluents)
            self.expr_reads(e.right, env, fluents)
        elif isinstance(e, ast.Negate):
            self.expr_reads(e.expr, env, fluents)


# ------------------------------------------------------------- text for users


def _t(x: float) -> str:
    """A time as plans write it: three decimals, more when they would hide a difference."""
    return f"{x:.3f}" if abs(x - round(x, 3)) < 1e-9 else f"{x:.6f}"


def _fluent_text(key: tuple[str, ...]) -> str:
    return "(" + " ".join(key) + ")"


def _expr_text(e: ast.NumExpr, env: _Env) -> str:
    if isinstance(e, ast.Number):
        return f"{e.value:g}"
    if isinstance(e, ast.FluentRef):
        return _fluent_text((e.name, *(env.term(a) for a in e.args)))
    if isinstance(e, ast.BinaryOp):
        return f"({e.op} {_expr_text(e.left, env)} {_expr_text(e.right, env)})"
    if isinstance(e, ast.Negate):
        return f"(- {_expr_text(e.expr, env)})"
    if isinstance(e, ast.DurationVar):
        return "?duration"
    return "(total-time)"


def cond_text(c: ast.Condition, env: _Env | None = None) -> str:
    """PDDL text of a condition with the step's arguments substituted."""
    env = env or _Env({})
    if isinstance(c, ast.And):
        return "(and " + " ".join(cond_text(p, env) for p in c.parts) + ")"
    if isinstance(c, ast.Atom):
        return _fluent_text((c.predicate, *(env.term(a) for a in c.args)))
    if isinstance(c, ast.Not):
        return f"(not {cond_text(c.condition, env)})"
    if isinstance(c, ast.Comparison):
        return f"({c.op} {_expr_text(c.left, env)} {_expr_text(c.right, env)})"
    if isinstance(c, ast.Timed):
        return cond_text(c.condition, env)
    if isinstance(c, ast.Or):
        return "(or " + " ".join(cond_text(p, env) for p in c.parts) + ")"
    if isinstance(c, ast.Imply):
        return f"(imply {cond_text(c.antecedent, env)} {cond_text(c.consequent, env)})"
    if isinstance(c, ast.Quantified):
        names = " ".join(p.name for p in c.parameters)
        return f"({c.kind} ({names}) {cond_text(c.condition, env)})"
    if isinstance(c, _Bound):
        return cond_text(c.condition, c.env)
    return repr(c)


def _explain(world: _World, c: ast.Condition, env: _Env, s: _State) -> str:
    if isinstance(c, _Bound):
        return _explain(world, c.condition, c.env, s)
    text = cond_text(c, env)
    if isinstance(c, ast.Comparison):
        try:
            a, b = world.value(c.left, env, s), world.value(c.right, env, s)
            return f"{text} is false ({a:.6g} vs {b:.6g})"
        except _Undefined as u:
            return f"{text} is undefined ({u})"
    return f"{text} is false"


# -------------------------------------------------------------- action pieces


@dataclass
class _Prim:
    """One primitive effect of an action instance, with its own bindings."""

    effect: ast.AtomEffect | ast.NumericEffect
    env: _Env
    when: str  # start | end | now
    guards: list[tuple[ast.Condition, _Env]] = field(default_factory=list)


def _timed_parts(c: ast.Condition) -> Iterator[tuple[str, ast.Condition]]:
    if isinstance(c, ast.And):
        for p in c.parts:
            yield from _timed_parts(p)
    elif isinstance(c, ast.Timed):
        yield c.when, c.condition
    else:
        yield "now", c


def _conj(parts: list[ast.Condition]) -> ast.Condition:
    return parts[0] if len(parts) == 1 else ast.And(tuple(parts))


def _prims(world: _World, effects: Iterable[ast.Effect], env: _Env, when: str,
           guards: list) -> Iterator[_Prim]:
    for e in effects:
        if isinstance(e, ast.TimedEffect):
            yield from _prims(world, (e.effect,), env, e.when, guards)
        elif isinstance(e, ast.ForallEffect):
            domains = [world.of_type(p.types) for p in e.parameters]
            yield from _forall(world, e, env, when, guards, domains, 0, dict(env.bindings))
        elif isinstance(e, ast.WhenEffect):
            yield from _prims(world, e.effects, env, when, [*guards, (e.condition, env)])
        else:
            yield _Prim(e, env, when, guards)


def _forall(world, e, env, when, guards, domains, i, bindings) -> Iterator[_Prim]:
    if i == len(e.parameters):
        yield from _prims(world, e.effects, _Env(dict(bindings), env.duration), when, guards)
        return
    for obj in domains[i]:
        bindings[e.parameters[i].name] = obj
        yield from _forall(world, e, env, when, guards, domains, i + 1, bindings)


@dataclass
class _Event:
    """A start, end or instantaneous happening of one plan step."""

    step: Step
    part: str  # start | end | now | til (a timed initial literal, as VAL: a step of its own)
    time: float
    action: ast.Action | ast.DurativeAction | None
    env: _Env
    conditions: list[tuple[str, ast.Condition]]  # (label, condition)
    prims: list[_Prim]
    index: int
    start_state: _State | None = None  # the state before this step's start happening

    def label(self) -> str:
        if self.part == "til":
            return f"{_t(self.time)}: timed literal {self.step.name}"
        where = "" if self.part == "now" else f" [{self.part}]"
        return f"{_t(self.step.time)}: {self.step.text()}{where}"


# ----------------------------------------------------------------- validation


class _Invalid(Exception):
    def __init__(self, kind: str, time: float | None, message: str):
        super().__init__(message)
        self.kind, self.time, self.message = kind, time, message


def _bind(world: _World, domain: ast.Domain, step: Step) -> tuple[ast.Action | ast.DurativeAction, _Env]:
    try:
        action = domain.action(step.name)
    except KeyError:
        raise _Invalid("step", step.time, f"line {step.line}: unknown action '{step.name}'") from None
    if len(action.parameters) != len(step.args):
        raise _Invalid("step", step.time, f"{step.text()}: '{action.name}' takes "
                       f"{len(action.parameters)} arguments, the plan gives {len(step.args)}")
    for p, arg in zip(action.parameters, step.args):
        if arg not in world.objects:
            raise _Invalid("step", step.time, f"{step.text()}: unknown object '{arg}'")
        if not world.is_a(arg, p.types):
            raise _Invalid("step", step.time, f"{step.text()}: '{arg}' is not of type "
                           f"{' or '.join(p.types)} (parameter {p.name})")
    durative = isinstance(action, ast.DurativeAction)
    if durative and step.duration is None:
        raise _Invalid("step", step.time, f"{step.text()}: durative action without [duration]")
    if durative and not step.duration > 0:
        raise _Invalid("step", step.time, f"{step.text()}: duration {step.duration:g} is not positive")
    if step.time < 0 or not math.isfinite(step.time):
        raise _Invalid("step", step.time, f"{step.text()}: time {step.time:g} is not a valid time")
    env = _Env({p.name: a for p, a in zip(action.parameters, step.args)},
               step.duration if durative else None)
    return action, env


def _events(world: _World, domain: ast.Domain, steps: list[Step], problem: ast.Problem | None = None):
    events: list[_Event] = []
    durative_parts = []
    for step in steps:
        action, env = _bind(world, domain, step)
        prims = list(_prims(world, action.effects, env, "now", []))
        rates = [p for p in prims if isinstance(p.effect, ast.ContinuousEffect)]
        if isinstance(action, ast.DurativeAction):
            parts: dict[str, list[ast.Condition]] = {"start": [], "all": [], "end": []}
            for when, c in _timed_parts(action.condition):
                parts["start" if when == "now" else when].append(c)
            start = _Event(step, "start", step.time, action, env,
                           [("at-start condition", c) for c in parts["start"]],
                           [p for p in prims if p.when == "start"], len(events))
            end = _Event(step, "end", step.time + step.duration, action, env,
                         [("at-end condition", c) for c in parts["end"]],
                         [p for p in prims if p.when == "end"], len(events) + 1)
            events += [start, end]
            durative_parts.append((start, end, parts["all"], rates))
        else:
            events.append(_Event(step, "now", step.time, action, env,
                                 [("precondition", action.precondition)], prims, len(events)))
    for lit in problem.timed_literals if problem is not None else ():
        text = cond_text(lit.atom) if lit.positive else f"(not {cond_text(lit.atom)})"
        step = Step(lit.time, f"(at {lit.time:g} {text})", ())
        events.append(_Event(step, "til", lit.time, None, _Env({}), [],
                             [_Prim(ast.AtomEffect(lit.atom, lit.positive), _Env({}), "til")], len(events)))
    return events, durative_parts


def _happenings(events: list[_Event], tolerance: float) -> list[list[_Event]]:
    """VAL's grouping: events within tolerance/10 of a group's first event are simultaneous."""
    order = sorted(events, key=lambda e: (e.time, e.index))
    groups: list[list[_Event]] = []
    i = 0
    while i < len(order):
        j = i
        while j < len(order) and not order[j].time > order[i].time + tolerance / 10:
            j += 1
        groups.append(order[i:j])
        i = j
    return groups


def _check_duration(world: _World, ev: _Event, s: _State, tolerance: float) -> None:
    """The duration constraints read in this event's state (``at end`` ones at the end)."""
    d = ev.step.duration
    for dc in ev.action.duration:
        if dc.when != ev.part:
            continue
        try:
            bound = world.value(dc.expr, ev.env, s)
        except _Undefined as u:
            raise _Invalid("duration", ev.time, f"{ev.label()}: duration bound undefined ({u})") from None
        ok = {"=": abs(d - bound) < tolerance, "<=": d - bound <= tolerance,
              ">=": bound - d <= tolerance}[dc.op]
        if not ok:
            where = "" if isinstance(dc.expr, ast.Number) else f", which is {bound:.6g} here"
            raise _Invalid("duration", ev.time, f"{ev.label()}: duration {d:g} violates "
                           f"({dc.op} ?duration {_expr_text(dc.expr, ev.env)}){where}")


def _check_conditions(world: _World, ev: _Event, s: _State) -> None:
    for label, c in ev.conditions:
        bad = world.first_false(c, ev.env, s)
        if bad is not None:
            raise _Invalid("condition", ev.time, f"{ev.label()}: {label} {_explain(world, bad, ev.env, s)}")


@dataclass
class _Changes:
    adds: set = field(default_factory=set)
    dels: set = field(default_factory=set)
    updates: list = field(default_factory=list)  # (key, op, value, event)


def _effects(world: _World, ev: _Event, s: _State, out: _Changes,
             reads: tuple[set, set], writes: dict) -> None:
    """Compute ``ev``'s effects from ``s`` into ``out``; record what it reads and writes."""
    atoms_read, fluents_read = reads
    for prim in ev.prims:
        live = True
        for g, genv in prim.guards:
            for when, part in _timed_parts(g):
                if when not in ("now", ev.part) and not (when == "start" and ev.part == "end"):
                    raise _Invalid("effect", ev.time, f"{ev.label()}: conditional effect with "
                                   f"'{when}' condition is not supported by this validator")
                if not (when == "start" and ev.part == "end"):  # read by the start (VAL's mutex)
                    world.reads(part, genv, atoms_read, fluents_read)
                live = live and world.holds(part, genv, s if when != "start" or ev.part == "start"
                                            else ev.start_state)
        if not live:
            continue
        e = prim.effect
        if isinstance(e, ast.AtomEffect):
            key = (e.atom.predicate, *(prim.env.term(a) for a in e.atom.args))
            (out.adds if e.positive else out.dels).add(key)
            writes.setdefault(key, set()).add("add" if e.positive else "del")
        else:
            key = (e.fluent.name, *(prim.env.term(a) for a in e.fluent.args))
            world.expr_reads(e.expr, prim.env, fluents_read)
            try:
                v = world.value(e.expr, prim.env, s)
                if e.op != "assign" and key not in s.values:
                    raise _Undefined(_fluent_text(key))
            except _Undefined as u:
                raise _Invalid("effect", ev.time, f"{ev.label()}: effect ({e.op} {_fluent_text(key)} "
                               f"{_expr_text(e.expr, prim.env)}) uses an undefined value ({u})") from None
            out.updates.append((key, e.op, v, ev))
            writes.setdefault(key, set()).add("add" if e.op in ("increase", "decrease") else "assign")


def _mutex(evs: list[_Event], reads: dict, writes: dict, t: float) -> None:
    """VAL's ownership rule between different events of one happening."""
    for a in evs:
        for key, kinds in writes[a.index].items():
            for b in evs:
                if b is a:
                    continue
                atoms_b, fluents_b = reads[b.index]
                other = writes[b.index].get(key, set())
                clash = None
                if key in atoms_b or key in fluents_b:
                    clash = "reads"
                elif other and (other | kinds) not in ({"add"}, {"del"}):
                    clash = "also changes"
                if clash:
                    raise _Invalid("mutex", t, f"{a.label()} and {b.label()} interfere at "
                                   f"{_t(t)}: the first changes {_fluent_text(key)}, "
                                   f"which the second {clash}")


def _apply(s: _State, ch: _Changes, t: float) -> _State:
    new = s.copy()
    new.atoms -= ch.dels
    new.atoms |= ch.adds
    for key, op, v, ev in ch.updates:
        old = new.values.get(key)
        if op == "assign":
            new.values[key] = v
        elif op == "increase":
            new.values[key] = old + v
        elif op == "decrease":
            new.values[key] = old - v
        elif op == "scale-up":
            new.values[key] = old * v
        elif op == "scale-down":
            if v == 0:
                raise _Invalid("effect", t, f"{ev.label()}: scale-down of {_fluent_text(key)} by 0")
            new.values[key] = old / v
    return new


def _flow(world: _World, active, state: _State, dt: float) -> _State:
    """``state`` after ``dt`` of the running actions' continuous change, each rate read
    at the start of the interval (exact for rates that only change at happenings)."""
    new = state.copy()
    moving = {(p.effect.fluent.name, *(p.env.term(a) for a in p.effect.fluent.args))
              for *_, rates in active for p in rates}
    for start, _end, _inv, rates in active:
        for prim in rates:
            e = prim.effect
            key = (e.fluent.name, *(prim.env.term(a) for a in e.fluent.args))
            read: set = set()
            world.expr_reads(e.rate, prim.env, read)
            if read & moving:
                raise _Invalid("unsupported", start.time, f"{start.label()}: the rate of {_fluent_text(key)} "
                               f"reads {_fluent_text(sorted(read & moving)[0])}, which changes continuously "
                               "then (non-linear change is not supported by this validator)")
            try:
                rate = world.value(e.rate, prim.env, state)
                if key not in state.values:
                    raise _Undefined(_fluent_text(key))
            except _Undefined as u:
                raise _Invalid("effect", start.time, f"{start.label()}: continuous change of "
                               f"{_fluent_text(key)} uses an undefined value ({u})") from None
            new.values[key] += (rate if e.op == "increase" else -rate) * dt
    return new


def validate(domain: ast.Domain, problem: ast.Problem, plan, tolerance: float = TOLERANCE,
             observations: Iterable[tuple[float, tuple[str, ...], float]] = ()) -> Result:
    """Check ``plan`` (text, Steps or the planner's Plan) against the lifted domain and problem.

    ``observations`` are ``(time, ("arousal", "c1"), value)`` assignments from outside the
    model (what an execution monitor saw): each is applied before the happenings at or
    after its time, and the over-all conditions of actions running then must survive it.
    This is how a plan made from a mid-execution state is checked as a whole.
    """
    try:
        return _validate(domain, problem, _steps_of(plan), tolerance,
                         sorted((float(t), tuple(k), float(v)) for t, k, v in observations))
    except _Invalid as bad:
        return Result(False, None, bad.message, bad.kind, bad.time)


def _check_invariants(world: _World, actions, state: _State, t: float, what: str) -> None:
    for start, _end, invariants, _rates in actions:
        for c in invariants:
            bad = world.first_false(c, start.env, state)
            if bad is not None:
                raise _Invalid("invariant", t, f"{_t(start.step.time)}: {start.step.text()}: "
                               f"over-all condition {_explain(world, bad, start.env, state)} "
                               f"after {what} at {_t(t)}")


def _validate(domain: ast.Domain, problem: ast.Problem, steps: list[Step], tolerance: float,
              observations: list) -> Result:
    world = _World(domain, problem)
    state = _State({(a.predicate, *a.args) for a in problem.init_atoms},
                   {(f.name, *f.args): float(v) for f, v in problem.init_fluents.items()})
    events, durative = _events(world, domain, steps, problem)
    groups = _happenings(events, tolerance)
    position = {ev.index: gi for gi, g in enumerate(groups) for ev in g}
    pending = list(observations)
    makespan = 0.0

    def observe(until: float) -> None:
        nonlocal state
        while pending and pending[0][0] <= until + tolerance / 10:
            o, key, value = pending.pop(0)
            state = state.copy()
            state.values[key] = value
            inside = [d for d in durative if d[0].time + tolerance / 10 < o < d[1].time - tolerance / 10]
            _check_invariants(world, inside, state, o, f"the observation {_fluent_text(key)} = {value:g}")

    active: list = []
    clock = 0.0
    for gi, group in enumerate(groups):
        t = group[0].time
        if any(d[3] for d in active) and t > clock:  # continuous change since the last happening
            state = _flow(world, active, state, t - clock)
            _check_invariants(world, active, state, t, "the continuous change up to the happening")
        clock = t
        observe(t)
        makespan = max([makespan] + [ev.time for ev in group if ev.part != "til"])
        for ev in group:
            if ev.part == "end" and position[ev.index - 1] == gi:
                raise _Invalid("duration", t, f"{ev.label()}: starts and ends in the same happening "
                               f"(duration {ev.step.duration:g} is below tolerance/10)")
        for ev in group:
            if ev.part == "start":
                ev.start_state = state
            if ev.part in ("start", "end"):
                _check_duration(world, ev, state, tolerance)
            _check_conditions(world, ev, state)
        changes, reads, writes = _Changes(), {}, {}
        for ev in group:
            atoms_read, fluents_read = set(), set()
            for _, c in ev.conditions:
                world.reads(c, ev.env, atoms_read, fluents_read)
            if ev.part in ("start", "end"):
                for dc in ev.action.duration:
                    if dc.when == ev.part:
                        world.expr_reads(dc.expr, ev.env, fluents_read)
            if ev.part == "start":  # conditions of end effects judged at the start are read now
                for prim in events[ev.index + 1].prims:
                    for g, genv in prim.guards:
                        for when, part in _timed_parts(g):
                            if when == "start":
                                world.reads(part, genv, atoms_read, fluents_read)
            writes[ev.index] = {}
            reads[ev.index] = (atoms_read, fluents_read)
            if ev.part == "end":
                ev.start_state = events[ev.index - 1].start_state
            _effects(world, ev, state, changes, reads[ev.index], writes[ev.index])
        if len(group) > 1:
            _mutex(group, reads, writes, t)
        state = _apply(state, changes, t)
        active = [d for d in durative if position[d[0].index] <= gi < position[d[1].index]]
        _check_invariants(world, active, state, t, "the happening")
    observe(float("inf"))
    bad = world.first_false(problem.goal, _Env({}), state)
    if bad is not None:
        raise _Invalid("goal", makespan, f"goal {_explain(world, bad, _Env({}), state)} at the end "
                       f"of the plan ({_t(makespan)})")
    metric = None
    if problem.metric is not None:
        try:
            metric = world.value(problem.metric.expr, _Env({}, makespan), state)
        except _Undefined:
            metric = None
    return Result(True, makespan, values=dict(state.values), metric=metric)


# --------------------------------------------------------------------- command


def validate_files(domain_path: str, problem_path: str, plan_path: str,
                   tolerance: float = TOLERANCE) -> Result:
    """Read the three files (PDDLError / OSError on bad input) and validate."""
    from planner.errors import read_source  # not UTF-8: a PDDLError naming file:line:col

    domain = parse_domain(read_source(domain_path), str(domain_path))
    problem = parse_problem(read_source(problem_path), str(problem_path), domain)
    steps = read_plan(read_source(plan_path), str(plan_path))
    return validate(domain, problem, steps, tolerance)


def main(argv: list[str] | None = None) -> int:
    """``pddl-validate DOMAIN PROBLEM PLAN``: exit 0 valid, 1 invalid, 2 bad input."""
    parser = argparse.ArgumentParser(prog="pddl-validate", description=__doc__.splitlines()[0])
    parser.add_argument("domain")
    parser.add_argument("problem")
    parser.add_argument("plan")
    parser.add_argument("--tolerance", type=float, default=TOLERANCE,
                        help="VAL's -t: slack of durations; events within tolerance/10 are simultaneous (default 0.001)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.epilog = "exit status: 0 valid, 1 invalid, 2 bad input, 130 interrupted"
    args = parser.parse_args(argv)
    try:
        result = validate_files(args.domain, args.problem, args.plan, args.tolerance)
    except PDDLError as exc:
        print(f"pddl-validate: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as exc:
        print(f"pddl-validate: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("pddl-validate: interrupted", file=sys.stderr)
        return 130
    if result.valid:
        extra = "" if result.metric is None else f" metric {result.metric:.6g}"
        print(f"valid makespan {_t(result.makespan)}{extra}")
        return EXIT_VALID
    if result.kind == "unsupported":  # no verdict: the plan uses what this validator cannot judge
        print(f"pddl-validate: {args.plan}: {result.failure}", file=sys.stderr)
        return EXIT_INPUT
    print(f"invalid: {result.failure}")
    return EXIT_INVALID


if __name__ == "__main__":
    sys.exit(main())
