"""Lifted domain + problem -> ground Task.

Static predicates and static functions (never changed by any effect) are folded
away while enumerating parameters, so actions whose static conditions fail (or
whose static fluents are undefined) never exist. A delete-relaxed reachability
pass then drops actions that can never start from the initial state.
"""

from __future__ import annotations

import dataclasses
import math
from itertools import product

from .pddl import ast
from .task import Condition, Effect, GroundAction, Snap, Task, fluents_of, holds

_FALSE = object()  # a condition that can never hold


class GroundingError(ValueError):
    """The lifted task uses something the ground planner cannot represent."""


class _Grounder:
    def __init__(self, domain: ast.Domain, problem: ast.Problem, init_atoms=None):
        self.domain, self.problem = domain, problem
        self.objects: dict[str, list[str]] = {t: [] for t in domain.types}
        for obj in list(domain.constants) + list(problem.objects):
            for t in obj.types:
                for anc in self._ancestors(t):
                    if obj.name not in self.objects.setdefault(anc, []):
                        self.objects[anc].append(obj.name)
        self.fluent_preds: set[str] = set()
        self.fluent_funcs: set[str] = set()
        for a in domain.actions:
            self._scan_effects(a.effects)
        for lit in problem.timed_literals:  # the world changes these: they are not static
            self.fluent_preds.add(lit.atom.predicate)
        atoms = problem.init_atoms if init_atoms is None else init_atoms
        self.init_set = {(a.predicate, *a.args) for a in atoms}
        self.init_values = {(f.name, *f.args): v for f, v in problem.init_fluents.items()}
        self._memo: dict = {}
        self.reach: set[tuple[str, ...]] | None = None
        self._vars: dict[int, tuple[str, ...]] = {}
        self.atom_ids: dict[tuple[str, ...], int] = {}
        self.fluent_ids: dict[tuple[str, ...], int] = {}

    def _ancestors(self, t: str) -> list[str]:
        out, todo = [], [t]
        while todo:
            x = todo.pop()
            if x not in out:
                out.append(x)
                todo += list(self.domain.types.get(x, ("object",) if x != "object" else ()))
        return out

    def _scan_effects(self, effects) -> None:
        for e in effects:
            if isinstance(e, ast.AtomEffect):
                self.fluent_preds.add(e.atom.predicate)
            elif isinstance(e, ast.NumericEffect | ast.ContinuousEffect):
                self.fluent_funcs.add(e.fluent.name)
            elif isinstance(e, ast.TimedEffect):
                self._scan_effects([e.effect])
            else:
                self._scan_effects(e.effects)

    # ids
    def atom_id(self, key: tuple[str, ...]) -> int:
        if key not in self.atom_ids:
            self.atom_ids[key] = len(self.atom_ids)
        return self.atom_ids[key]

    def fluent_id(self, key: tuple[str, ...]) -> int:
        if key not in self.fluent_ids:
            self.fluent_ids[key] = len(self.fluent_ids)
        return self.fluent_ids[key]

    # numeric expressions
    def expr(self, e: ast.NumExpr, b: dict[str, str]) -> tuple:
        if isinstance(e, ast.Number):
            return ("c", e.value)
        if isinstance(e, ast.DurationVar):
            return ("d",)
        if isinstance(e, ast.FluentRef):
            key = (e.name, *(b.get(x, x) for x in e.args))
            if e.name in self.fluent_funcs:
                return ("f", self.fluent_id(key))
            return ("c", self.init_values.get(key, math.nan))
        if isinstance(e, ast.Negate):
            inner = self.expr(e.expr, b)
            return ("c", -inner[1]) if inner[0] == "c" else ("neg", inner)
        if isinstance(e, ast.BinaryOp):
            left, right = self.expr(e.left, b), self.expr(e.right, b)
            if left[0] == "c" and right[0] == "c":
                from .task import evaluate
                return ("c", evaluate((e.op, left, right), ()))
            return (e.op, left, right)
        raise GroundingError(f"unsupported expression {e}")

    # memoised by (node, values of its variables): many bindings share most of an action
    def _free(self, node) -> tuple[str, ...]:
        v = self._vars.get(id(node))
        if v is None:
            found: set[str] = set()

            def walk(x):
                if isinstance(x, str):
                    if x.startswith("?"):
                        found.add(x)
                elif isinstance(x, tuple):
                    for y in x:
                        walk(y)
                elif dataclasses.is_dataclass(x):
                    for f in dataclasses.fields(x):
                        walk(getattr(x, f.name))

            walk(node)
            v = self._vars[id(node)] = tuple(sorted(found))
        return v

    def condition(self, c: ast.Condition, b, parts, when: str, positive: bool = True) -> bool:
        """Fill parts[when] = (pos, neg, num, formulas); False if statically false."""
        key = ("c", id(c), when, positive, tuple(b.get(v) for v in self._free(c)))
        hit = self._memo.get(key)
        if hit is None:
            fresh: dict = {}
            ok = self._condition(c, b, fresh, when, positive)
            hit = self._memo[key] = (ok, {w: tuple(tuple(x) for x in v) for w, v in fresh.items()})
        ok, got = hit
        if ok:
            for w, v in got.items():
                slot = parts.setdefault(w, ([], [], [], []))
                for i in range(4):
                    slot[i].extend(v[i])
        return ok

    def _condition(self, c: ast.Condition, b, parts, when: str, positive: bool = True) -> bool:
        if isinstance(c, ast.And) and positive:
            return all(self.condition(p, b, parts, when) for p in c.parts)
        if isinstance(c, ast.Timed):
            return self.condition(c.condition, b, parts, c.when, positive)
        if isinstance(c, ast.Not):
            return self.condition(c.condition, b, parts, when, not positive)
        if isinstance(c, ast.Quantified) and (c.kind == "forall") == positive and _has_timed(c.condition):
            # a conjunction over the objects, which may hold 'at start'/'over all' parts
            names = [p.name for p in c.parameters]
            for combo in product(*[self._objects_of(p.types) for p in c.parameters]):
                if not self.condition(c.condition, b | dict(zip(names, combo)), parts, when, positive):
                    return False
            return True
        if isinstance(c, ast.Atom):
            key = (c.predicate, *(b.get(x, x) for x in c.args))
            if c.predicate == "=":
                return (key[1] == key[2]) == positive
            if c.predicate not in self.fluent_preds:
                return (key in self.init_set) == positive
            parts.setdefault(when, ([], [], [], []))[0 if positive else 1].append(self.atom_id(key))
            return True
        if isinstance(c, ast.Comparison) and (positive or c.op != "="):
            op = c.op if positive else {"<": ">=", "<=": ">", ">": "<=", ">=": "<"}[c.op]
            left, right = self.expr(c.left, b), self.expr(c.right, b)
            e = ("-", left, right)
            if left[0] == "c" and right[0] == "c":
                return holds((op, ("c", left[1] - right[1])), ())
            if right == ("c", 0.0):
                e = left
            parts.setdefault(when, ([], [], [], []))[2].append((op, e))
            return True
        # or, imply, exists, forall, negated conjunctions: one ground NNF formula
        f = self.formula(c, b, positive)
        if f[0] == "F":
            return False
        slot = parts.setdefault(when, ([], [], [], []))
        for g in (f[1:] if f[0] == "and" else (f,)):
            if g[0] == "a":
                slot[0].append(g[1])
            elif g[0] == "na":
                slot[1].append(g[1])
            elif g[0] == "n":
                slot[2].append(g[1])
            elif g[0] != "T":
                slot[3].append(g)
        return True

    def formula(self, c: ast.Condition, b, positive: bool = True) -> tuple:
        """``c`` (or its negation) grounded over the objects, in negation normal form,
        with static parts folded to ``("T",)`` / ``("F",)``."""
        if isinstance(c, ast.Not):
            return self.formula(c.condition, b, not positive)
        if isinstance(c, ast.Atom):
            key = (c.predicate, *(b.get(x, x) for x in c.args))
            if c.predicate == "=":
                return ("T",) if (key[1] == key[2]) == positive else ("F",)
            if c.predicate not in self.fluent_preds:
                return ("T",) if (key in self.init_set) == positive else ("F",)
            return ("a" if positive else "na", self.atom_id(key))
        if isinstance(c, ast.Comparison):
            left, right = self.expr(c.left, b), self.expr(c.right, b)
            e = left if right == ("c", 0.0) else ("-", left, right)
            ops = [c.op] if positive else {"<": [">="], "<=": [">"], ">": ["<="], ">=": ["<"],
                                           "=": ["<", ">"]}[c.op]
            parts = []
            for op in ops:
                if left[0] == "c" and right[0] == "c":
                    parts.append(("T",) if holds((op, ("c", left[1] - right[1])), ()) else ("F",))
                else:
                    parts.append(("n", (op, e)))
            return _junction("or", parts)
        if isinstance(c, ast.And | ast.Or):
            kind = "and" if isinstance(c, ast.And) == positive else "or"
            return _junction(kind, [self.formula(p, b, positive) for p in c.parts])
        if isinstance(c, ast.Imply):  # a -> c  ==  (not a) or c
            return _junction("or" if positive else "and",
                             [self.formula(c.antecedent, b, not positive), self.formula(c.consequent, b, positive)])
        if isinstance(c, ast.Quantified):
            kind = "and" if (c.kind == "forall") == positive else "or"
            names = [p.name for p in c.parameters]
            return _junction(kind, [self.formula(c.condition, b | dict(zip(names, combo)), positive)
                                    for combo in product(*[self._objects_of(p.types) for p in c.parameters])])
        if isinstance(c, ast.Timed):
            raise GroundingError("'at start'/'over all'/'at end' inside a disjunction is not supported")
        raise GroundingError(f"unsupported condition {c}")

    def effects(self, effs, b, out, when: str | None) -> None:
        """Fill out[when] = (add, del, num, conditional)."""
        for e in effs:
            # a conditional effect may own a private atom per ground action: no sharing
            scope = sorted(b.items()) if _has_when(e) else tuple(b.get(v) for v in self._free(e))
            key = ("e", id(e), when, tuple(scope))
            got = self._memo.get(key)
            if got is None:
                fresh: dict = {}
                self._effect(e, b, fresh, when)
                got = self._memo[key] = {w: tuple(tuple(x) for x in v) for w, v in fresh.items()}
            for w, v in got.items():
                slot = out.setdefault(w, ([], [], [], []))
                for i in range(4):
                    slot[i].extend(v[i])

    def _effect(self, effect, b, out, when: str | None) -> None:
        for e in (effect,):
            if isinstance(e, ast.TimedEffect):
                self.effects([e.effect], b, out, e.when)
            elif isinstance(e, ast.ForallEffect):
                names = [p.name for p in e.parameters]
                domains = [self._objects_of(p.types) for p in e.parameters]
                for combo in product(*domains):
                    self.effects(e.effects, b | dict(zip(names, combo)), out, when)
            elif isinstance(e, ast.WhenEffect):
                parts: dict = {}
                if not self.condition(e.condition, b, parts, when or "?"):
                    continue
                inner: dict = {}
                self.effects(e.effects, b, inner, when)
                for w, eff in inner.items():
                    earlier = set(parts) - {w, "?"}
                    if earlier and (w != "end" or earlier != {"start"}):
                        raise GroundingError("conditional effect with an 'over all' condition, or whose "
                                             "condition comes after its effect, is not supported")
                    merged = ([], [], [], [])
                    for k, v in parts.items():
                        if k != "start" or not earlier:
                            for i in range(4):
                                merged[i].extend(v[i])
                    if earlier:  # (when (at start c) (at end e)): c is judged at the start, remembered
                        token = self.atom_id(("when#", str(id(e)), *(f"{k}={v}" for k, v in sorted(b.items()))))
                        out.setdefault("start", ([], [], [], []))[3].append(
                            (_cond(parts["start"]), Effect(add=frozenset({token}))))
                        merged[0].append(token)
                        out.setdefault("end", ([], [], [], []))[1].append(token)
                    out.setdefault(w, ([], [], [], []))[3].append((_cond(merged), _effect(eff)))
            elif isinstance(e, ast.ContinuousEffect):
                key = (e.fluent.name, *(b.get(x, x) for x in e.fluent.args))
                rate = self.expr(e.rate, b)
                out.setdefault("rates", ([], [], [], []))[2].append(
                    (self.fluent_id(key), rate if e.op == "increase" else _negated(rate)))
            else:
                slot = out.setdefault(when or "start", ([], [], [], []))
                if isinstance(e, ast.AtomEffect):
                    key = (e.atom.predicate, *(b.get(x, x) for x in e.atom.args))
                    slot[0 if e.positive else 1].append(self.atom_id(key))
                else:
                    key = (e.fluent.name, *(b.get(x, x) for x in e.fluent.args))
                    slot[2].append((e.op, self.fluent_id(key), self.expr(e.expr, b)))

    def _objects_of(self, types: tuple[str, ...]) -> list[str]:
        out: list[str] = []
        for t in types:
            out += [o for o in self.objects.get(t, []) if o not in out]
        return out

    def _static_literals(self, cond, positive=True):
        """(atom, positive) pairs of static predicates / equality in a conjunction."""
        if isinstance(cond, ast.And) and positive:
            for p in cond.parts:
                yield from self._static_literals(p, positive)
        elif isinstance(cond, ast.Timed):
            yield from self._static_literals(cond.condition, positive)
        elif isinstance(cond, ast.Not) and isinstance(cond.condition, ast.Atom | ast.Not):
            yield from self._static_literals(cond.condition, not positive)
        elif isinstance(cond, ast.Atom) and cond.predicate not in self.fluent_preds:
            yield cond, positive

    def _start_atoms(self, cond, when="start"):
        if isinstance(cond, ast.And):
            for p in cond.parts:
                yield from self._start_atoms(p, when)
        elif isinstance(cond, ast.Timed):
            yield from self._start_atoms(cond.condition, cond.when)
        elif isinstance(cond, ast.Atom) and cond.predicate in self.fluent_preds and when != "end":
            yield cond

    def adds(self, effects, b):
        """Atoms an action may add (conditional ones included): for the reachability bound."""
        for e in effects:
            if isinstance(e, ast.AtomEffect) and e.positive:
                yield (e.atom.predicate, *(b.get(x, x) for x in e.atom.args))
            elif isinstance(e, ast.TimedEffect):
                yield from self.adds([e.effect], b)
            elif isinstance(e, ast.WhenEffect):
                yield from self.adds(e.effects, b)
            elif isinstance(e, ast.ForallEffect):
                names = [p.name for p in e.parameters]
                for combo in product(*[self._objects_of(p.types) for p in e.parameters]):
                    yield from self.adds(e.effects, b | dict(zip(names, combo)))

    def reachable_atoms(self, budget: int = 40_000) -> set[tuple[str, ...]] | None:
        """Fixpoint of fluent atoms reachable when only start/over-all atoms are required.

        Gives up (None: no pruning) after ``budget`` enumerated bindings, where plain
        grounding is cheaper than iterating (deterministic: counts, not seconds).
        """
        self.reach = {k for k in self.init_set if k[0] in self.fluent_preds}
        self.reach |= {(lit.atom.predicate, *lit.atom.args) for lit in self.problem.timed_literals if lit.positive}
        work = 0
        while True:
            new = set(self.reach)
            for lifted in self.domain.actions:
                for b in self.bindings(lifted):
                    work += 1
                    new.update(self.adds(lifted.effects, b))
                if work > budget:
                    self.reach = None
                    return None
            if len(new) == len(self.reach):
                return self.reach
            self.reach = new

    def bindings(self, action):
        cond = action.precondition if isinstance(action, ast.Action) else action.condition
        params = action.parameters
        names = [p.name for p in params]
        checks: list[list] = [[] for _ in params]
        literals = list(self._static_literals(cond))
        if self.reach is not None:  # positive fluent atoms needed at start or throughout
            literals += [(a, None) for a in self._start_atoms(cond)]
        for atom, positive in literals:
            idx = [names.index(x) for x in atom.args if x in names]
            checks[max(idx) if idx else 0].append((atom, positive)) if params else None
        domains = [self._objects_of(p.types) for p in params]
        b: dict[str, str] = {}

        def ok(atom, positive):
            key = tuple(b.get(x, x) for x in atom.args)
            if positive is None:
                return (atom.predicate, *key) in self.reach
            if atom.predicate == "=":
                return (key[0] == key[1]) == positive
            return ((atom.predicate, *key) in self.init_set) == positive

        def rec(i):
            if i == len(params):
                yield dict(b)
                return
            for obj in domains[i]:
                b[names[i]] = obj
                if all(ok(a, p) for a, p in checks[i]):
                    yield from rec(i + 1)
            b.pop(names[i], None)

        yield from rec(0)

    def ground_action(self, action, b, index: int) -> GroundAction | None:
        args = tuple(b[p.name] for p in action.parameters)
        parts: dict = {}
        durative = isinstance(action, ast.DurativeAction)
        cond = action.condition if durative else action.precondition
        if not self.condition(cond, b, parts, "start"):
            return None
        duration, end_duration = [], []
        if durative:
            for d in action.duration:
                e = self.expr(d.expr, b)
                if e[0] == "c" and (e[1] != e[1] or e[1] < 0):
                    return None
                # a bound on no fluent reads the same at the end as at the start
                (end_duration if d.when == "end" and fluents_of(e, set()) else duration).append((d.op, e))
        out: dict = {}
        self.effects(action.effects, b, out, None if durative else "start")
        empty = ([], [], [], [])
        start_c, inv, end_c = (_cond(parts.get(w, empty)) for w in ("start", "all", "end"))
        start_e, end_e = _effect(out.get("start", empty)), _effect(out.get("end", empty))
        rates = tuple(out.get("rates", empty)[2])
        end_snap = _snap(end_c, end_e, inv)
        start_snap = _snap(start_c, start_e, inv)
        if rates:  # the changed fluents are written throughout: both ends own them
            wf = frozenset(f for f, _ in rates)
            rf: set[int] = set()
            for _, r in rates:
                fluents_of(r, rf)
            start_snap = dataclasses.replace(start_snap, writes_fluents=start_snap.writes_fluents | wf,
                                             reads_fluents=start_snap.reads_fluents | rf)
            end_snap = dataclasses.replace(end_snap, writes_fluents=end_snap.writes_fluents | wf,
                                           reads_fluents=end_snap.reads_fluents | rf)
        if end_duration:
            fl: set[int] = set()
            for _, e in end_duration:
                fluents_of(e, fl)
            end_snap = dataclasses.replace(end_snap, reads_fluents=end_snap.reads_fluents | fl)
        return GroundAction(index, action.name, args, durative, tuple(duration),
                            start_snap, inv, end_snap, tuple(end_duration), rates)


def _cond(parts) -> Condition:
    pos, neg, num, formulas = parts
    formula = None
    if formulas:
        formula = formulas[0] if len(formulas) == 1 else ("and", *dict.fromkeys(formulas))
    return Condition(frozenset(pos), frozenset(neg), tuple(dict.fromkeys(num)), formula)


def _junction(kind: str, parts: list[tuple]) -> tuple:
    """``("and"|"or", ...)`` flattened, constants folded, one part unwrapped."""
    unit, zero = (("T",), ("F",)) if kind == "and" else (("F",), ("T",))
    out: list[tuple] = []
    for p in parts:
        if p == zero:
            return zero
        if p == unit:
            continue
        for q in (p[1:] if p[0] == kind else (p,)):
            if q not in out:
                out.append(q)
    if not out:
        return unit
    return out[0] if len(out) == 1 else (kind, *out)


def _negated(e: tuple) -> tuple:
    return ("c", -e[1]) if e[0] == "c" else ("neg", e)


def _has_when(e) -> bool:
    if isinstance(e, ast.WhenEffect):
        return True
    if isinstance(e, ast.ForallEffect):
        return any(_has_when(x) for x in e.effects)
    return isinstance(e, ast.TimedEffect) and _has_when(e.effect)


def _has_timed(c) -> bool:
    if isinstance(c, ast.Timed):
        return True
    if isinstance(c, ast.And | ast.Or):
        return any(_has_timed(p) for p in c.parts)
    if isinstance(c, ast.Not | ast.Quantified):
        return _has_timed(c.condition)
    if isinstance(c, ast.Imply):
        return _has_timed(c.antecedent) or _has_timed(c.consequent)
    return False


def _effect(parts) -> Effect:
    add, dele, num, cond = parts
    return Effect(frozenset(add), frozenset(dele), tuple(num), tuple(cond))


def _snap(cond: Condition, eff: Effect, inv: Condition) -> Snap:
    """Reads include the invariant: it must hold just after a start and just before an end."""
    ra, rf = cond.reads()
    ia, iff = inv.reads()
    ea, ef = eff.reads()
    wa, wf = eff.writes()
    return Snap(cond, eff, ra | ia | ea, rf | iff | ef, wa, wf)


def _duration_fluents(action: GroundAction) -> frozenset[int]:
    fl: set[int] = set()
    for _, e in action.duration:
        fluents_of(e, fl)
    return frozenset(fl)


def ground(domain: ast.Domain, problem: ast.Problem, init_atoms=None, init_fluents=None,
           keep=()) -> Task:
    """Ground ``problem`` over ``domain``; ``init_atoms``/``init_fluents`` override its init.

    ``keep``: (name, args) of actions to keep even if unreachable (actions already running).
    """
    if init_fluents is not None:
        problem = dataclasses.replace(problem, init_fluents=dict(init_fluents))
    g = _Grounder(domain, problem, init_atoms)
    actions: list[GroundAction] = []
    g.reachable_atoms()  # bounds the enumeration below to bindings that can ever start
    for lifted in domain.actions:
        try:
            for b in g.bindings(lifted):
                ga = g.ground_action(lifted, b, len(actions))
                if ga is not None:
                    actions.append(ga)
        except GroundingError as exc:
            raise GroundingError(f"{domain.source}:{lifted.line}: action '{lifted.name}': {exc}") from None
    changing = {f for a in actions for f, _ in a.rates}
    for a in actions:
        for _, r in a.rates:
            if fluents_of(r, set()) & changing:
                raise GroundingError(f"{domain.source}:{domain.action(a.name).line}: action '{a.name}': "
                                     "a rate that reads a continuously changing fluent (non-linear "
                                     "change) is not supported")
    goal_parts: dict = {}
    goal_ok = g.condition(problem.goal, {}, goal_parts, "start")
    goal = _cond(goal_parts.get("start", ([], [], [], [])))
    if not goal_ok:
        goal = Condition(num=(("=", ("c", 1.0)),))
    init_atoms_ids = frozenset(g.atom_id(k) for k in g.init_set if k[0] in g.fluent_preds)
    tils = _timed_literals(g, problem)
    til_adds = frozenset(p for _, e in tils for p in e.add)
    actions, reached = _reachable(actions, init_atoms_ids | til_adds, set(keep))
    # the duration reads fluents at start: make that visible to the mutex test
    fixed = []
    for i, a in enumerate(actions):
        df = _duration_fluents(a)
        start = a.start
        if df:
            start = Snap(start.condition, start.effect, start.reads_atoms, start.reads_fluents | df,
                         start.writes_atoms, start.writes_fluents)
        fixed.append(dataclasses.replace(a, index=i, start=start))
    atoms = [None] * len(g.atom_ids)
    for k, i in g.atom_ids.items():
        atoms[i] = k
    fluents = [None] * len(g.fluent_ids)
    for k, i in g.fluent_ids.items():
        fluents[i] = k
    values = tuple(g.init_values.get(k, math.nan) for k in fluents)
    statics = {k: v for k, v in g.init_values.items() if k[0] not in g.fluent_funcs}
    return Task(atoms, fluents, fixed, init_atoms_ids, values, goal, statics, domain, problem,
                fluent_predicates=frozenset(g.fluent_preds), reachable=frozenset(reached), tils=tils)


def _timed_literals(g: _Grounder, problem: ast.Problem) -> tuple[tuple[float, Effect], ...]:
    """The problem's timed initial literals, one happening (an Effect) per distinct time."""
    by_time: dict[float, tuple[set, set]] = {}
    for lit in problem.timed_literals:
        adds, dels = by_time.setdefault(lit.time, (set(), set()))
        (adds if lit.positive else dels).add(g.atom_id((lit.atom.predicate, *lit.atom.args)))
    return tuple((t, Effect(frozenset(a), frozenset(d))) for t, (a, d) in sorted(by_time.items()))


def _reachable(actions: list[GroundAction], init: frozenset[int], keep=frozenset()):
    """Actions whose delete-relaxed start/invariant/end conditions can become true."""
    need: list[int] = []
    users: dict[int, list[int]] = {}
    for i, a in enumerate(actions):
        pre = (a.start.condition.pos | a.invariant.pos | (a.end.condition.pos - a.start.effect.add))
        need.append(len(pre))
        for p in pre:
            users.setdefault(p, []).append(i)
    reached = set(init)
    todo = list(init)
    fired = [n == 0 or (a.name, a.args) in keep for n, a in zip(need, actions)]
    queue = [i for i, f in enumerate(fired) if f]
    while queue or todo:
        while todo:
            p = todo.pop()
            for i in users.get(p, ()):
                need[i] -= 1
                if need[i] == 0 and not fired[i]:
                    fired[i] = True
                    queue.append(i)
        if queue:
            a = actions[queue.pop()]
            adds = set(a.start.effect.add | a.end.effect.add)
            for snap in (a.start, a.end):
                for _, eff in snap.effect.conditional:
                    adds |= eff.add
            for p in adds - reached:
                reached.add(p)
                todo.append(p)
    return [a for a, f in zip(actions, fired) if f], reached
