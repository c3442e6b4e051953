"""Forward search over decision epochs (TFD/Sapa style), anytime, from any mid-execution state.

A search state is the world (atoms, fluent values), the running actions with their
fixed end times, and the current time. Successors either start an applicable action
now (with one of a few candidate durations when the duration is free) or let time
advance to the next pending end. Every happening is checked when it is made: its
conditions, the invariants of everything running, and EPSILON separation from
interfering happenings. The first plan comes from enforced hill-climbing on the
relaxed-plan heuristic (helpful actions first), falling back to greedy best-first
search with a preferred-operator queue (on a task that needs no concurrency, a
sequential EHC and lazy GBFS, one action at a time, take part: ``plan`` and
``portfolio``); then, until the time limit, greedy
searches bounded by the last plan's end find plans that end earlier. Plans are
compressed to earliest start times before they are compared.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import math
import random
import time as _time

from ..plan import Plan, Step
from ..state import State
from ..task import (
    EPSILON,
    TOLERANCE,
    Condition,
    Task,
    advance_values,
    apply,
    evaluate,
    fluents_of,
    uses_duration,
)
from .heuristic import INF, RelaxedPlanHeuristic, linear_in
from .postopt import Polisher
from .schedule import Happening, check, compress, happenings_of, til_snap

#: nodes a helpful climb sees without a better one before it tries the numeric repairs
REPAIR_AFTER = 8


class NoPlanError(Exception):
    """No plan was found; ``reason`` is 'unsolvable' or 'timeout'."""

    reason = "no plan"


class Unsolvable(NoPlanError):
    reason = "unsolvable"


class Timeout(NoPlanError):
    reason = "timeout"


class Node:
    """``til``: how many of the task's timed-literal happenings have happened."""

    __slots__ = ("atoms", "values", "running", "time", "recent", "parent", "step", "til")

    def __init__(self, atoms, values, running, time, recent, parent, step, til=0):
        self.atoms, self.values, self.running, self.time = atoms, values, running, time
        self.recent, self.parent, self.step, self.til = recent, parent, step, til

    def key(self):
        running = tuple((a, round(e - self.time, 6), d) for e, a, d, _ in self.running)
        if self.til:  # what is still to come depends on the clock
            return (self.atoms, self.values, running, self.til, round(self.time, 6))
        return (self.atoms, self.values, running)


def _next_queue(queues: tuple[list, list], boost: int, turn: int) -> tuple[int, int, int]:
    """The dual-queue policy of both best-first searches: the preferred-operator queue (0)
    and the regular one (1) take turns, and after progress ``boost`` pops favour queue 0;
    an empty queue gives its turn to the other.  Returns (queue, boost, turn)."""
    turn += 1
    use = 0 if queues[0] and (boost > 0 or turn % 2 == 0) else 1
    if not queues[use]:
        use = 1 - use
    return use, max(0, boost - 1), turn


def drain(steps):
    """Run a search generator (``*_steps``) to its end; its return value."""
    while True:
        try:
            next(steps)
        except StopIteration as stop:
            return stop.value


#: evaluations a strategy of ``portfolio`` makes before the next one takes its turn
SLICE = 16


def portfolio(strategies, deadline: float, share=None):
    """Interleave search generators (each yields after an evaluation and returns a goal node
    or None): in turn, strategy ``i`` makes ``share[i]`` x ``SLICE`` evaluations (default
    one share each), so that a strategy stuck on a plateau costs the others a fixed
    fraction of the work, not all of it. The turns count evaluations, not seconds: which
    strategy wins, and the counts, repeat from run to run. Returns (index, goal) of the
    first goal found, or (None, None) once every strategy gave up or ``deadline`` passed."""
    share = share or [1] * len(strategies)
    live = list(range(len(strategies)))
    try:
        while live and _time.monotonic() <= deadline:
            for i in list(live):
                try:
                    for _ in range(share[i] * SLICE):
                        next(strategies[i])
                except StopIteration as stop:
                    if stop.value is not None:
                        return i, stop.value
                    live.remove(i)
        return None, None
    finally:
        for g in strategies:
            g.close()


class Searcher:
    """Search machinery shared by the first-plan and the improving searches."""

    def __init__(self, task: Task, sequential: bool = False, heuristic: RelaxedPlanHeuristic | None = None):
        self.task = task
        self.sequential = sequential
        self.h = heuristic or RelaxedPlanHeuristic(task)
        self.by_atom: dict[int, list[int]] = {}
        self.free: list[int] = []
        for a in task.actions:
            pos = a.start.condition.pos
            if pos:
                self.by_atom.setdefault(min(pos), []).append(a.index)
            else:
                self.free.append(a.index)
        # duration-dependent numeric effects, for choosing durations (continuous change too)
        self.dur_effects: dict[int, list] = {}
        self.tils = task.tils
        self.continuous = task.continuous
        for a in task.actions:
            effs = [(op, f, e) for snap in (a.start, a.end) for op, f, e in snap.effect.num
                    if uses_duration(e) and op in ("increase", "decrease", "assign")]
            effs += [("increase", f, ("*", r, ("d",))) for f, r in a.rates]
            if effs:
                self.dur_effects[a.index] = effs
        # thresholds of conditions on one fluent (f op target): the values worth reaching exactly
        self.targets: dict[int, set[tuple[float, bool]]] = {}  # fluent -> (value, strict)
        self.other_conds: dict[int, list] = {}
        probe = [0.0] * len(task.fluents)
        for cond in self.h.conds:
            fl = fluents_of(cond[1], set())
            if len(fl) == 1 and not uses_duration(cond[1]):
                f = next(iter(fl))
                v = []
                for x in (0.0, 1.0, 2.0):
                    probe[f] = x
                    v.append(evaluate(cond[1], probe))
                probe[f] = 0.0
                if v[1] != v[0] and abs((v[2] - v[1]) - (v[1] - v[0])) < 1e-9:
                    self.targets.setdefault(f, set()).add((-v[0] / (v[1] - v[0]), cond[0] in "<>"))
                    continue
            for f in fl:
                self.other_conds.setdefault(f, []).append(cond)
        # numeric repairs: actions that change fluents and leave the atoms as they found them
        # (a social action that lifts a child's pleasure, a refuel); the relaxed plan leaves
        # them out when it only counts the harm to a condition (heuristic._threats)
        self.repairs = set()
        for a in task.actions:
            s, e = a.start.effect, a.end.effect
            if (s.num or e.num or a.rates) and not (s.conditional or e.conditional) and \
                    e.add <= s.delete and s.add <= e.delete and s.delete <= e.add and e.delete <= s.add:
                self.repairs.add(a.index)
        self._const_durations: dict[int, list[float]] = {}
        self.expanded = self.generated = self.evaluated = 0

    # ------------------------------------------------------------ successors
    def applicable(self, node: Node):
        atoms = node.atoms
        running = {a for _, a, _, _ in node.running}
        cands = list(self.free)
        for p in atoms:
            cands += self.by_atom.get(p, ())
        for i in cands:
            a = self.task.actions[i]
            if i in running:
                continue
            c = a.start.condition
            if c.pos <= atoms and not (c.neg & atoms):
                yield a

    def durations(self, a, values) -> list[float]:
        """The candidate durations of ``a`` started in ``values`` (at most six); computed once
        for an action whose candidates no fluent can change (a constant duration, no
        duration-dependent effect: every move of driverlog, zenotravel, satellite)."""
        got = self._const_durations.get(a.index)
        if got is not None:
            return got
        ds = self._durations(a, values)
        if a.index not in self.dur_effects and not a.end_duration and \
                not any(fluents_of(e, set()) for _, e in a.duration):
            self._const_durations[a.index] = ds
        return ds

    def _durations(self, a, values) -> list[float]:
        lo, hi = self.task.duration_bounds(a, values)
        if not a.durative:
            return [0.0]
        for op, e in a.end_duration:  # read at the end: today's value is the estimate
            v = evaluate(e, values)
            if v != v:
                return []
            if op in ("=", ">="):
                lo = max(lo, v)
            if op in ("=", "<="):
                hi = min(hi, v)
        if lo > hi + TOLERANCE or hi <= 0:
            return []
        if hi - lo <= TOLERANCE:
            return [hi]
        lo = max(lo, EPSILON)
        out = {math.ceil(lo * 1000 - 1e-6) / 1000}
        if hi < INF:
            out.add(math.floor(hi * 1000 + 1e-6) / 1000)
        for op, f, e in self.dur_effects.get(a.index, ()):
            e0 = evaluate(e, values, 0.0)
            slope = evaluate(e, values, 1.0) - e0
            if slope == 0 or slope != slope:
                continue
            targets = set(self.targets.get(f, ()))
            for cond in self.other_conds.get(f, ()):
                alpha, beta = linear_in(cond[1], f, values)
                if beta != 0 and beta == beta:
                    targets.add((-alpha / beta, cond[0] in "<>"))
            for target, strict in targets:
                if op == "increase":
                    d = (target - values[f] - e0) / slope
                elif op == "decrease":
                    d = (values[f] - target - e0) / slope
                else:
                    d = (target - e0) / slope
                x = math.ceil(d * 1000 - 1e-6) / 1000 + (0.001 if strict else 0.0)
                if lo - TOLERANCE <= x <= hi + TOLERANCE and x > 0:
                    out.add(round(x, 3))
        return sorted(out)[:6]

    def successors(self, node: Node, only=None):
        """Operators: ("start", action, duration) and ("end",).

        Starts at one epoch that do not interfere commute; only the increasing order
        of action ids is generated (the other orders reach the same state).
        ``only``: start just these actions, each with at most two durations (the
        shortest that reaches a threshold, and the longest): the helpful pass of EHC.
        Sequential searchers end what is running first, then offer ("seq", action,
        duration): the action's start and its end, one after the other.
        """
        if self.sequential:
            if node.running:
                yield ("end",)
                return
            for a in self.applicable(node):
                if only is None or a.index in only:
                    ds = self.durations(a, node.values)
                    if only is not None and len(ds) > 2:  # as below
                        ds = [ds[1], ds[-1]]
                    for d in ds:
                        yield ("seq", a.index, d)
            return
        last = node.step
        same_epoch = last is not None and last[0] == "start" and abs(last[2] - node.time) <= TOLERANCE
        for a in self.applicable(node):
            if only is not None and a.index not in only:
                continue
            if same_epoch and a.index < last[1] and \
                    not a.start.interferes(self.task.actions[last[1]].start):
                continue
            ds = self.durations(a, node.values)
            if only is not None and len(ds) > 2:
                ds = [ds[1], ds[-1]]
            for d in ds:
                yield ("start", a.index, d)
        til = self.tils[node.til][0] if node.til < len(self.tils) else INF
        if node.running and node.running[0][0] < til:
            yield ("end",)
        elif til < INF:
            yield ("til",)

    def _advanced(self, node: Node, t: float):
        """Fluent values at ``t`` under the running actions' continuous change, or None when an
        over-all condition fails at the end of that interval (linear change: the ends suffice)."""
        if not self.continuous or t <= node.time:
            return node.values
        values = advance_values(node.values, self._rates(node.running, node.values), t - node.time)
        for _, j, dj, _ in node.running:
            if not self.task.actions[j].invariant.test(node.atoms, values, dj):
                return None
        return values

    def _rates(self, running, values):
        return [(f, evaluate(r, values, d)) for _, j, d, _ in running for f, r in self.task.actions[j].rates]

    def apply(self, node: Node, op) -> Node | None:
        """The successor, or None when the happening breaks a condition or separation."""
        if op[0] == "seq":  # start, then end at once (nothing else runs meanwhile)
            child = self.apply(node, ("start", op[1], op[2]))
            if child is not None and child.running:
                child = self.apply(child, ("end",))
            return child
        task = self.task
        til = self.tils[node.til][0] if node.til < len(self.tils) else INF
        n_til = node.til
        if op[0] == "til":
            t, eff = self.tils[node.til]
            if node.running and node.running[0][0] < t - TOLERANCE:
                return None
            snap = til_snap(task, node.til)
            for tr, j, kind in node.recent:
                if t - tr < EPSILON - 1e-6 and _snap(task, j, kind).interferes(snap):
                    return None
            values = self._advanced(node, max(t, node.time))
            if values is None:
                return None
            atoms, values = apply(eff, node.atoms, values)
            t, i, d, kind, running, n_til = max(t, node.time), node.til, 0.0, "til", node.running, n_til + 1
        elif op[0] == "end":
            end, i, d, s = node.running[0]
            a = task.actions[i]
            t = end
            if t < node.time - TOLERANCE or t > til + TOLERANCE:
                return None
            for tr, j, kind in node.recent:
                if t - tr < EPSILON - 1e-6 and _snap(task, j, kind).interferes(a.end):
                    return None
            values = self._advanced(node, t)
            if values is None or not a.end.condition.test(node.atoms, values, d):
                return None
            if a.end_duration and not a.end_duration_ok(values, d):
                return None
            atoms, values = apply(a.end.effect, node.atoms, values, d)
            running = node.running[1:]
            kind = "end"
        else:
            _, i, d = op
            a = task.actions[i]
            t = node.time
            for tr, j, kind in node.recent:
                if t - tr < EPSILON - 1e-6 and _snap(task, j, kind).interferes(a.start):
                    t = max(t, tr + EPSILON)
            if node.running and t > node.running[0][0] + TOLERANCE:
                return None
            if til < INF and t > til - (EPSILON if til_snap(task, node.til).interferes(a.start) else TOLERANCE):
                return None  # the timed literal comes first
            values = self._advanced(node, t)
            if values is None:
                return None
            if (a.start.condition.num or a.start.condition.formula) and \
                    not a.start.condition.test(node.atoms, values, d):
                return None
            atoms, values = apply(a.start.effect, node.atoms, values, d)
            if a.durative:
                if not a.invariant.test(atoms, values, d):
                    return None
                running = tuple(sorted(node.running + ((t + d, i, d, t),)))
                kind = "start"
            else:
                running, kind = node.running, "inst"
        for _, j, dj, _ in running:
            if not task.actions[j].invariant.test(atoms, values, dj):
                return None
        recent = tuple(r for r in node.recent if t - r[0] < EPSILON) + ((t, i, kind),)
        return Node(atoms, values, running, t, recent, node, (kind, i, t, d), n_til)

    def is_goal(self, node: Node) -> bool:
        """Nothing running, and the goal holds once the timed literals still to come have
        happened (VAL checks the goal after them: they are steps of the plan)."""
        if node.running:
            return False
        atoms = node.atoms
        for _, eff in self.tils[node.til:]:
            atoms, _ = apply(eff, atoms, node.values)
        return self.task.goal.test(atoms, node.values)

    def evaluate(self, node: Node):
        self.evaluated += 1
        run = [(e, a, d) for e, a, d, _ in node.running]
        if node.til < len(self.tils):
            return self.h(node.atoms, node.values, run, node.time,
                          tils=[(t, eff.add) for t, eff in self.tils[node.til:]])
        return self.h(node.atoms, node.values, run, node.time)

    # ----------------------------------------------------------------- search
    def ehc(self, root: Node, deadline: float, max_plateau: int = 3000, fallback: bool = True,
            rng: random.Random | None = None):
        """Enforced hill-climbing (FF): breadth-first from the current node to a better h.

        Helpful successors (relaxed-plan starts, ends) first, all successors if that fails.
        Fast on the IPC domains; on a wide plateau it hands over to ``eager`` from there
        (``fallback``), or gives up (None). ``rng``: successors in a random order instead of
        the relaxed plan's (a restart that finds another plan).
        """
        return drain(self.ehc_steps(root, deadline, max_plateau, fallback, rng))

    def ehc_steps(self, root: Node, deadline: float, max_plateau: int = 3000, fallback: bool = True,
                  rng: random.Random | None = None):
        """``ehc`` as a generator that yields after each evaluation (for ``portfolio``); its
        return value is ehc's."""
        node, h = root, self.evaluate(root)
        yield
        if h[0] == INF:
            return None
        while not self.is_goal(node):
            step = None
            for helpful_only in (True, False):
                step = yield from self._climb(node, h, deadline, helpful_only,
                                              max_plateau // 3 if helpful_only else max_plateau, rng)
                if step is not None:
                    break
            if step is None:  # a wide plateau: best-first search from here, then from the root
                if not fallback:
                    return None
                goal, _ = yield from self.eager_steps(node, deadline)
                return goal
            node, h = step
        return node

    def _climb(self, start: Node, h0, deadline, helpful_only, limit, rng=None):
        frontier = [(start, h0)]
        seen = {start.key()}
        early, early_done = [], False  # nodes whose repairs a plateau makes worth a try
        while frontier and len(seen) < limit:
            nxt = []
            for node, h in frontier:
                # most promising first: the climb stops at the first better child
                rank = {a: r for r, a in enumerate(h[4])}
                if rng is not None:
                    order = list(rank)
                    rng.shuffle(order)
                    rank = {a: r for r, a in enumerate(order)}
                ops = sorted(self.successors(node, set(h[2]) if helpful_only else None),
                             key=lambda op: (-1 if h[3] else len(rank)) if op[0] in ("end", "til")
                             else rank.get(op[1], len(rank) + 1))
                for op in ops:
                    child = self._unseen_child(node, op, seen)
                    if child is None:
                        continue
                    if _time.monotonic() > deadline:  # a node may have thousands of children
                        return None
                    self.expanded += 1
                    if self.is_goal(child):
                        return child, (0, 0.0, (), False, [])
                    hc = self.evaluate(child)
                    yield
                    if hc[0] == INF:
                        continue
                    if hc[0] < h0[0]:
                        return child, hc
                    nxt.append((child, hc))
                if _time.monotonic() > deadline:
                    return None
            if helpful_only and not early_done:  # the first layers, up to one where starts are open
                if len(frontier) <= 2:
                    early += [n for n, _ in frontier]
                early_done = len(frontier) > 2 or any(not n.running for n, _ in frontier)
            if helpful_only and early_done and early and len(seen) >= REPAIR_AFTER:
                # the helpful climb is on a plateau: the numeric repairs the relaxed plan does
                # not name (the social action that lifts a threatened child's pleasure) are
                # tried from its first layers before it goes deeper, once
                for node in early:
                    step = yield from self._better_child(node, h0, seen, deadline)
                    if step is not None:
                        return step
                early, early_done = [], True
            frontier = sorted(nxt, key=lambda x: x[1][0])  # most promising first
        return None

    def _unseen_child(self, node: Node, op, seen: set):
        """The child ``op`` makes of ``node`` (counted as generated), or None where it is
        not applicable or its state is in ``seen``; a new state joins ``seen``."""
        child = self.apply(node, op)
        self.generated += 1
        if child is None:
            return None
        k = child.key()
        if k in seen:
            return None
        seen.add(k)
        return child

    def _better_child(self, node: Node, h0, seen: set, deadline: float):
        """The first child of ``node`` not in ``seen`` that starts a numeric repair (``repairs``)
        and whose h is below ``h0``, or None."""
        for op in self.successors(node):
            if op[0] not in ("start", "seq") or op[1] not in self.repairs:
                continue
            child = self._unseen_child(node, op, seen)
            if child is None:
                continue
            if _time.monotonic() > deadline:
                return None
            self.expanded += 1
            if self.is_goal(child):
                return child, (0, 0.0, (), False, [])
            hc = self.evaluate(child)
            yield
            if hc[0] < h0[0]:
                return child, hc
        return None

    def eager(self, root: Node, deadline: float, bound: float = INF):
        """Eager best-first search (children ranked by their own h), preferred-operator queue.

        Ranked by h_FF, then the critical-path time estimate; pruned where time + estimate >= bound.
        Returns (goal node or None, exhausted flag).
        """
        return drain(self.eager_steps(root, deadline, bound))

    def eager_steps(self, root: Node, deadline: float, bound: float = INF):
        """``eager`` as a generator that yields after each evaluation; returns eager's pair."""
        counter = itertools.count()
        queues: tuple[list, list] = ([], [])
        h0 = self.evaluate(root)
        if h0[0] == INF:
            return None, True
        if self.is_goal(root):
            return root, False
        closed = {root.key(): root.time}

        def key(node, h):
            return (h[0], h[1], next(counter))

        heapq.heappush(queues[1], (key(root, h0), root, h0))
        best_h, boost, turn = h0[0], 0, 0
        while queues[0] or queues[1]:
            if _time.monotonic() > deadline:
                return None, False
            use, boost, turn = _next_queue(queues, boost, turn)
            _, node, h = heapq.heappop(queues[use])
            self.expanded += 1
            preferred = set(h[2])
            for op in self.successors(node):
                child = self.apply(node, op)
                self.generated += 1
                if child is None:
                    continue
                k = child.key()
                if closed.get(k, INF) <= child.time + TOLERANCE:
                    continue
                if _time.monotonic() > deadline:
                    return None, False
                closed[k] = child.time
                if self.is_goal(child):
                    return child, False
                hc = self.evaluate(child)
                yield
                if hc[0] == INF or child.time + hc[1] >= bound - TOLERANCE:
                    continue
                if hc[0] < best_h:
                    best_h, boost = hc[0], 1000
                entry = (key(child, hc), child, hc)
                heapq.heappush(queues[1], entry)
                if (op[0] in ("end", "til") and (h[3] or not preferred)) or (op[0] in ("start", "seq") and op[1] in preferred):
                    heapq.heappush(queues[0], entry)
        return None, True


RESTARTS = 12  # randomised restarts in a row without a better plan before they stop


def _restarts(task, searcher, root, fixed, deadline, patient, offer, improve, best) -> int:
    """Sequential EHC again and again, the helpful actions tried in a random order: each
    restart finds another plan, compressed and polished like the first; the best counts
    (on satellite-simple 4 one went from makespan 109 to 53). Stops after ``RESTARTS``
    restarts in a row that gain nothing, or when patience or time runs out."""
    one = Searcher(task, sequential=True, heuristic=searcher.h)
    rng, n, idle = random.Random(1), 0, 0
    while idle < RESTARTS and _time.monotonic() < deadline and patient():
        n += 1
        goal = one.ehc(root, deadline, fallback=False, rng=rng)
        if goal is None:
            idle += 1
            continue
        seq, makespan = _finish_seq(task, root, fixed, goal)
        before = best()
        offer(makespan, seq, "restart")
        improve(seq)
        idle = 0 if best() < before - TOLERANCE else idle + 1
    return n


def sequential_first(task: Task, free: bool = False) -> bool:
    """Whether the first plan is worth seeking with one action at a time (then compressed).

    Temporally simple tasks need no concurrency: each action's start and end may happen
    back to back. Signs that one may need it: timed literals, continuous change, an action
    that gives at its start what it takes back at its end (or writes a fluent at both ends),
    a free duration (the search would choose among several; ``free``: allowed, as
    ``sequential_climb_first`` asks). The test only picks the order of the searches: a
    sequential search that finds nothing hands over to the temporal one.
    """
    if task.tils or task.continuous:
        return False
    for a in task.actions:
        if not a.durative:
            continue
        if a.end_duration or not (free or any(op == "=" for op, _ in a.duration)):
            return False
        s, e = a.start.effect, a.end.effect
        if s.add & e.delete or {f for _, f, _ in s.num} & {f for _, f, _ in e.num}:
            return False
    return True


def sequential_climb_first(task: Task) -> bool:
    """A task that would be temporally simple but for its free durations (the paper's
    squirrel domain): the sequential EHC climbs first, alone (one evaluation per action
    where the temporal search needs one for its start and one for its end: 2531-3925
    evaluations against 3548-6023 on squirrel 12 x 5 seeds 1-7); a plateau it cannot
    climb hands over to the temporal EHC and the sequential lazy GBFS, interleaved."""
    return not sequential_first(task) and sequential_first(task, free=True)


def lazy_gbfs(searcher: Searcher, root: Node, deadline: float):
    """Greedy best-first search with deferred evaluation (Fast Downward's lazy greedy search).

    A successor is queued under its parent's h and evaluated only when it is taken out;
    successors by preferred operators (the relaxed plan's first actions) also go to a
    second queue, taken in turn and, after each gain in h, a thousand times in a row.
    Far fewer evaluations than the eager search where the branching is wide (though on
    driverlog's plateaus EHC's own fallback does better: it is tried first).
    Returns (goal node or None, exhausted flag).
    """
    return drain(lazy_gbfs_steps(searcher, root, deadline))


def lazy_gbfs_steps(searcher: Searcher, root: Node, deadline: float):
    """``lazy_gbfs`` as a generator that yields after each evaluation; returns its pair."""
    counter = itertools.count()
    queues: tuple[list, list] = ([], [])
    closed: set = set()
    h0 = searcher.evaluate(root)
    if h0[0] == INF:
        return None, True
    heapq.heappush(queues[1], (h0[0], next(counter), root, None))
    best_h, boost, turn = h0[0], 0, 0
    while queues[0] or queues[1]:
        if _time.monotonic() > deadline:
            return None, False
        use, boost, turn = _next_queue(queues, boost, turn)
        _, _, parent, op = heapq.heappop(queues[use])
        node = parent if op is None else searcher.apply(parent, op)
        searcher.generated += 1
        if node is None:
            continue
        k = node.key()
        if k in closed:
            continue
        closed.add(k)
        if searcher.is_goal(node):
            return node, False
        if op is not None:
            h = searcher.evaluate(node)
            yield
        else:
            h = h0
        if h[0] == INF:
            continue
        searcher.expanded += 1
        if h[0] < best_h:
            best_h, boost = h[0], 1000
        preferred = set(h[2])
        for child_op in searcher.successors(node):
            entry = (h[0], next(counter), node, child_op)
            heapq.heappush(queues[1], entry)
            if child_op[0] in ("end", "til") or child_op[1] in preferred:
                heapq.heappush(queues[0], entry)
    return None, True


def _goal_of(steps):
    """A search generator that returns (goal, exhausted) as one that returns the goal."""
    goal, _ = yield from steps
    return goal


def _snap(task: Task, i: int, kind: str):
    if kind == "til":
        return til_snap(task, i)
    return task.actions[i].end if kind == "end" else task.actions[i].start


def _root(task: Task, state: State | None) -> tuple[Node, list[Happening]]:
    if state is None:
        return Node(task.init_atoms, task.init_values, (), 0.0, (), None, None), []
    # timed literals before the state's time have happened: the state already shows them
    past = sum(1 for t, _ in task.tils if t < state.time - TOLERANCE)
    atoms = frozenset(task.atom_index[a] for a in state.atoms if a in task.atom_index)
    values = tuple(state.fluents.get(f, math.nan) for f in task.fluents)
    running, fixed, recent = [], [], []
    for r in state.running:
        a = task.action_index[(r.name, tuple(r.args))]
        end = max(r.start + r.duration, state.time)  # overdue: it ends now at the earliest
        running.append((end, a.index, end - r.start, r.start))
        fixed.append(Happening("end", a.index, end, end - r.start, fixed=True))
        if state.time - r.start < EPSILON:
            recent.append((r.start, a.index, "start"))
    return Node(atoms, values, tuple(sorted(running)), state.time, tuple(recent), None, None, past), fixed


def _extract(node: Node) -> list[Happening]:
    out = []
    while node.step is not None:
        kind, i, t, d = node.step
        out.append(Happening(kind, i, t, d, fixed=kind == "til"))
        node = node.parent
    return out[::-1]


def _to_plan(task: Task, seq: list[Happening]) -> Plan:
    steps = []
    for h in seq:
        if h.kind in ("start", "inst") and not h.fixed:
            a = task.actions[h.action]
            steps.append(Step(round(h.time, 6), a.name, a.args, h.duration if a.durative else None))
    return Plan(steps)


def _finish_seq(task, root, fixed, goal) -> tuple[list[Happening], float]:
    """Compress the found sequence; keep the search's own timing if compression breaks it."""
    seq = _extract(goal)
    # the ends of actions already running belong in the sequence, at their place
    run = [(e, a, d) for e, a, d, _ in root.running]
    full = _merge_fixed(seq, fixed)
    squeezed = compress(task, full, root.time, root.recent)
    if check(task, squeezed, root.atoms, root.values, run, root.til, root.recent) is None:
        full = squeezed
    return full, max([h.time + (h.duration if h.kind == "start" else 0) for h in full if h.kind != "til"]
                     + [root.time])


def _merge_fixed(seq: list[Happening], fixed: list[Happening]) -> list[Happening]:
    """Put the fixed ends (already in ``seq`` as plain ends) back as fixed happenings."""
    fixed_actions = {h.action: h for h in fixed}
    out = []
    started = set()
    for h in seq:
        if h.kind == "start":
            started.add(h.action)
        if h.kind == "end" and h.action in fixed_actions and h.action not in started:
            out.append(fixed_actions.pop(h.action))
        else:
            out.append(h)
    return out


def regrounded(task: Task, state: State) -> Task:
    """``task``, or the task grounded afresh from ``state`` when the state reached atoms the
    original grounding pruned (an unexpected outcome) or names a running action it lacks.
    The goal is carried over by name, so a goal the caller replaced survives."""
    unknown = [a for a in state.atoms if a[0] in task.fluent_predicates and
               (a not in task.atom_index or (task.reachable is not None
                                             and task.atom_index[a] not in task.reachable))]
    missing = [r for r in state.running if (r.name, tuple(r.args)) not in task.action_index]
    if not unknown and not missing:
        return task
    if task.domain is None or task.problem is None:
        raise ValueError(f"state has atoms/actions the task lacks: {(unknown + missing)[:3]}")
    from ..ground import ground
    from ..pddl import ast
    atoms = [a for a in task.problem.init_atoms if a.predicate not in task.fluent_predicates]
    atoms += [ast.Atom(a[0], tuple(a[1:])) for a in state.atoms]
    fluents = {ast.FluentRef(k[0], tuple(k[1:])): v for k, v in task.static_values.items()}
    fluents.update({ast.FluentRef(k[0], tuple(k[1:])): v for k, v in state.fluents.items()})
    new = ground(task.domain, task.problem, atoms, fluents, keep=[(r.name, tuple(r.args)) for r in state.running])
    missing = [r for r in state.running if (r.name, tuple(r.args)) not in new.action_index]
    if missing:
        raise ValueError(f"running action ({missing[0].name} {' '.join(missing[0].args)}) is not in the domain")
    pos = [task.atoms[i] for i in task.goal.pos]
    if any(a not in new.atom_index for a in pos):
        raise Unsolvable("a goal atom can no longer be reached")
    fmap = {i: new.fluent_index.get(f) for i, f in enumerate(task.fluents)}
    goal = Condition(frozenset(new.atom_index[a] for a in pos),
                     frozenset(new.atom_index[task.atoms[i]] for i in task.goal.neg
                               if task.atoms[i] in new.atom_index),
                     tuple((op, _remap(e, fmap)) for op, e in task.goal.num),
                     _remap_formula(task.goal.formula, task, new, fmap))
    return dataclasses.replace(new, goal=goal)


def _remap_formula(f, old: Task, new: Task, fmap):
    """A goal formula of ``old`` in ``new``'s numbering (an atom ``new`` lacks is never true)."""
    if f is None:
        return None
    kind = f[0]
    if kind in ("a", "na"):
        i = new.atom_index.get(old.atoms[f[1]])
        if i is None:
            return ("F",) if kind == "a" else ("T",)
        return (kind, i)
    if kind == "n":
        return ("n", (f[1][0], _remap(f[1][1], fmap)))
    if kind in ("and", "or"):
        return (kind, *(_remap_formula(x, old, new, fmap) for x in f[1:]))
    return f


def _remap(e, fmap):
    if e[0] == "f":
        return ("f", fmap[e[1]]) if fmap.get(e[1]) is not None else ("c", math.nan)
    if e[0] in ("c", "d"):
        return e
    return (e[0], *(_remap(x, fmap) for x in e[1:]))


def plan(task: Task, time_limit: float = 10.0, *, state: State | None = None, anytime: bool = False,
         on_plan=None, incumbent: Plan | None = None, patience: float | None = None,
         polish: bool | None = None) -> Plan:
    """A valid plan from ``state`` (default: the task's initial state).

    ``anytime``: keep improving the makespan until ``time_limit`` and return the best;
    otherwise return the first plan. ``on_plan(plan)`` is called for each improvement.
    ``incumbent``: a known valid plan (e.g. a constructive one) to start from and beat;
    one the ground checker rejects is ignored (``stats["incumbent"]`` says why).
    ``patience``: in anytime mode, stop once this many seconds pass without an improvement.
    ``polish`` (default: ``anytime``): post-optimise each plan (``postopt``) before it counts.
    Steps are the actions to start (absolute times >= state.time); running actions
    are not repeated. Raises Unsolvable (search space exhausted) or Timeout.
    """
    t0 = _time.monotonic()
    deadline = t0 + time_limit
    polish = anytime if polish is None else polish
    if state is not None:
        task = regrounded(task, state)
    searcher = Searcher(task)
    root, fixed = _root(task, state)
    run = [(e, a, d) for e, a, d, _ in root.running]
    polisher = Polisher(task, root.atoms, root.values, run, root.time, til_from=root.til,
                        recent=root.recent)
    best: list = []  # [makespan, Plan, seq]
    last_gain = [t0]
    stats: dict = {}

    def offer(makespan, seq, how):
        if best and makespan >= best[0] - TOLERANCE:
            return
        if not best or makespan < best[0] * (1 - 1e-4):  # gains under 0.01 % do not renew patience
            last_gain[0] = _time.monotonic()
        p = _to_plan(task, seq)
        p.stats = {"found_by": how, "at_s": round(_time.monotonic() - t0, 3)}
        best[:] = [makespan, p, seq]
        if on_plan:
            on_plan(p)

    def improve(seq, until=None):
        if polish:
            polisher.improve(seq, deadline if until is None else min(until, deadline),
                             on_better=lambda got: offer(got[0], got[1], "postopt"), patience=patience)

    if incumbent is not None:
        try:
            seq = sorted(happenings_of(task, incumbent, run), key=lambda h: (h.time, h.kind != "end"))
            got = polisher.evaluate(polisher.draft(seq))
            why = None if got is not None else check(task, seq, root.atoms, root.values, run, root.til,
                                                     root.recent)
        except (ValueError, KeyError, IndexError) as exc:  # an action the task lacks, an end without start
            got, why = None, str(exc)
        if got is None:
            stats["incumbent"] = f"rejected: {why}"
        else:
            stats["incumbent"] = f"makespan {got[0]:.3f}"
            offer(got[0], got[1], "incumbent")
            improve(got[1], t0 + time_limit / 3)  # the rest of the time for the search's own plans
    # the temporal search first (it overlaps actions as it goes); on a temporally simple task
    # it gets a tenth of the time, then one action at a time, compressed afterwards
    simple = sequential_first(task)
    exhausted, how = False, "temporal"
    if simple:  # temporal EHC, sequential EHC and sequential lazy GBFS, interleaved
        one = Searcher(task, sequential=True, heuristic=searcher.h)
        won, goal = portfolio([searcher.ehc_steps(root, deadline), one.ehc_steps(root, deadline),
                               _goal_of(lazy_gbfs_steps(one, root, deadline))], t0 + 0.95 * time_limit)
        for k in ("expanded", "evaluated", "generated"):
            setattr(searcher, k, getattr(searcher, k) + getattr(one, k))
        how = "sequential" if won else "temporal"
    elif sequential_climb_first(task):
        one = Searcher(task, sequential=True, heuristic=searcher.h)
        goal, how = one.ehc(root, deadline, fallback=False), "sequential"
        if goal is None:
            won, goal = portfolio([searcher.ehc_steps(root, deadline),
                                   _goal_of(lazy_gbfs_steps(one, root, deadline))], t0 + 0.95 * time_limit)
            how = "sequential" if won else "temporal"
        for k in ("expanded", "evaluated", "generated"):
            setattr(searcher, k, getattr(searcher, k) + getattr(one, k))
    else:
        goal = searcher.ehc(root, deadline)
    if goal is None:
        goal, exhausted = searcher.eager(root, deadline)
    if goal is None and not best:
        raise (Unsolvable if exhausted else Timeout)(
            "search space exhausted" if exhausted else f"no plan within {time_limit:g} s")
    rounds = 0
    if goal is not None:
        rounds = 1
        stats["first_plan_s"] = round(_time.monotonic() - t0, 3)
        stats["first_search"] = how
        seq, makespan = _finish_seq(task, root, fixed, goal)
        offer(makespan, seq, "search")
        improve(seq)

    def patient():
        return patience is None or _time.monotonic() - last_gain[0] < patience

    if anytime and goal is not None:  # bounded greedy restarts: each must end earlier (in search time)
        bound = goal.time if how == "temporal" else best[0]  # a sequence's own end means little
        while _time.monotonic() < deadline and patient():
            # half the patience for the search, the rest for the local search's kicks below
            until = deadline if patience is None else min(deadline, last_gain[0] + patience / 2)
            if _time.monotonic() >= until:
                break
            goal, exhausted = searcher.eager(root, until, bound=bound - EPSILON)
            if goal is None:
                break
            bound, rounds = goal.time, rounds + 1
            seq, makespan = _finish_seq(task, root, fixed, goal)
            offer(makespan, seq, "search")
            improve(seq)
        stats["optimal_in_search_space"] = bool(goal is None and exhausted)
        if simple and not stats["optimal_in_search_space"]:
            stats["restarts"] = _restarts(task, searcher, root, fixed, deadline, patient, offer, improve,
                                          lambda: best[0])
        if polish and not stats["optimal_in_search_space"]:
            # iterated local search: a random neighbour of the best plan, post-optimised
            rng, kicks = random.Random(0), 0
            while _time.monotonic() < deadline and patient():
                got = polisher.kick(best[2], rng)
                kicks += 1
                if got is not None:
                    polisher.improve(got[1], deadline, patience=patience,
                                     on_better=lambda g: offer(g[0], g[1], "postopt"))
            stats["kicks"] = kicks
    result = best[1]
    result.stats = {**stats, **result.stats, "rounds": rounds}
    result.stats.update(makespan=round(best[0], 6), expanded=searcher.expanded,
                        evaluated=searcher.evaluated, generated=searcher.generated,
                        postopt_checks=polisher.checks,
                        seconds=round(_time.monotonic() - t0, 3), steps=len(result))
    return result
