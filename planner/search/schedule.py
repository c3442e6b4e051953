"""From a searched sequence of happenings to the earliest valid timing, and a ground checker.

The search returns happenings in an order that it checked step by step. Any two
that interfere (one writes what the other reads or writes, invariants counted as
read at both ends) keep their order and are at least EPSILON apart; others commute,
so each happening may move to the earliest time those orderings allow. Start times
are rounded up to the 1 ms grid so that the IPC text says exactly what was meant.
``check`` re-simulates a timed plan on the ground task under PDDL 2.1 semantics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..task import EPSILON, Condition, Effect, Snap, Task, advance_values, apply, evaluate

SEP = "sep"  # marks an ordering edge: EPSILON, plus 1 us after an off-grid time (safe printing)


def ceil_ms(t: float) -> float:
    return math.ceil(t * 1000.0 - 1e-6) / 1000.0


def _on_grid(t: float) -> bool:
    return abs(t * 1000.0 - round(t * 1000.0)) < 1e-6


@dataclass(frozen=True)
class Happening:
    kind: str  # "start" | "end" | "inst" | "til" (action: the index in task.tils)
    action: int
    time: float
    duration: float
    fixed: bool = False  # the end of an action already running when planning began


def til_snap(task: Task, i: int) -> Snap:
    """Timed-literal happening ``i`` as a snap (it writes its atoms; an empty one past the last)."""
    if i >= len(task.tils):
        return Snap(Condition(), Effect())
    eff = task.tils[i][1]
    return Snap(Condition(), eff, writes_atoms=eff.add | eff.delete)


def _snap_of(task: Task, h: Happening) -> Snap:
    if h.kind == "til":
        return til_snap(task, h.action)
    return task.actions[h.action].end if h.kind == "end" else task.actions[h.action].start


_RESOURCES: dict = {"task": None, "of": {}}  # (kind, index) -> (reads, writes), per task


def _resources(task: Task):
    """What each snap reads and writes, atoms and fluents in one numbering (fluent f is -1 - f)."""
    if _RESOURCES["task"] is not task:
        _RESOURCES["task"], _RESOURCES["of"] = task, {}
    cache = _RESOURCES["of"]

    def of(h: Happening):
        key = (h.kind if h.kind in ("end", "til") else "start", h.action)
        v = cache.get(key)
        if v is None:
            snap = _snap_of(task, h)
            reads = tuple(snap.reads_atoms) + tuple(-1 - f for f in snap.reads_fluents)
            writes = tuple(snap.writes_atoms) + tuple(-1 - f for f in snap.writes_fluents)
            v = cache[key] = (reads, writes)
        return v
    return of


def _separated(t: float) -> float:
    return t + (EPSILON if _on_grid(t) else EPSILON + 1e-6)


def compress(task: Task, seq: list[Happening], now: float = 0.0, recent=()) -> list[Happening]:
    """Earliest start times that keep every interfering pair in order (see module doc).

    Two snaps interfere when one writes what the other reads or writes, so the latest
    interfering predecessor of a happening is found per resource: the latest writer of
    each resource it reads or writes, and the latest reader of each resource it writes.
    ``recent``: (time, action, kind) of happenings just before ``now`` (a start at the
    state's own time): the plan keeps EPSILON from those it interferes with.
    """
    n = len(seq)
    of = _resources(task)
    res = [of(h) for h in seq]
    seed_w: dict[int, float] = {}
    seed_r: dict[int, float] = {}
    for t, i, kind in recent:
        reads, writes = of(Happening(kind, i, t, 0.0))
        for x in reads:
            seed_r[x] = max(seed_r.get(x, -math.inf), _separated(t))
        for x in writes:
            seed_w[x] = max(seed_w.get(x, -math.inf), _separated(t))
    after: dict[int, tuple[int, float]] = {}  # end j -> (its start, duration)
    before: dict[int, tuple[int, float]] = {}  # start i -> (its end, duration)
    open_starts: dict[int, list[int]] = {}
    for j, h in enumerate(seq):
        if h.kind == "start":
            open_starts.setdefault(h.action, []).append(j)
        elif h.kind == "end" and not h.fixed:
            i = open_starts[h.action].pop(0)
            after[j] = (i, h.duration)
            before[i] = (j, h.duration)
    times = [h.time if h.fixed else now for h in seq]
    fixed = [h.fixed for h in seq]
    ends = [h.kind == "end" for h in seq]
    for _ in range(4 * n + 4):
        changed = False
        last_w = dict(seed_w)  # resource -> latest (time + separation) of a writer
        last_r = dict(seed_r)
        for j in range(n):
            reads, writes = res[j]
            if not fixed[j]:
                lb = now
                for x in reads:
                    v = last_w.get(x)
                    if v is not None and v > lb:
                        lb = v
                for x in writes:
                    v = last_w.get(x)
                    if v is not None and v > lb:
                        lb = v
                    v = last_r.get(x)
                    if v is not None and v > lb:
                        lb = v
                if j in after:
                    i, d = after[j]
                    lb = max(lb, times[i] + d)
                elif j in before:
                    e, d = before[j]
                    lb = max(lb, times[e] - d)
                if not ends[j]:
                    lb = ceil_ms(lb)
                if lb > times[j] + 1e-12:
                    times[j], changed = lb, True
            s = _separated(times[j])
            for x in reads:
                if s > last_r.get(x, -math.inf):
                    last_r[x] = s
            for x in writes:
                if s > last_w.get(x, -math.inf):
                    last_w[x] = s
        if not changed:
            break
    else:
        return seq
    return [Happening(h.kind, h.action, t, h.duration, h.fixed) for h, t in zip(seq, times)]


def check(task: Task, seq: list[Happening], atoms=None, values=None, running=(), til_from: int = 0,
          recent=()) -> str | None:
    """None if the timed happenings are valid from the given state, else the first failure.

    ``running``: (end_time, action, duration) of actions already running at the start;
    timed literals from ``til_from`` on that ``seq`` lacks are added at their times;
    ``recent``: happenings just before, as for :func:`compress` (for EPSILON separation).
    Continuous change moves the fluents between happenings; over-all conditions are
    checked at both ends of each interval (the change is linear).
    """
    atoms = task.init_atoms if atoms is None else atoms
    values = task.init_values if values is None else values
    active: dict[int, tuple[float, float]] = {a: (d, e - d) for e, a, d in running}
    have = {h.action for h in seq if h.kind == "til"}
    seq = list(seq) + [Happening("til", k, task.tils[k][0], 0.0, fixed=True)
                       for k in range(til_from, len(task.tils)) if k not in have]
    events = sorted(seq, key=lambda h: h.time)
    last: list[tuple[float, object]] = [(t, _snap_of(task, Happening(k, i, t, 0.0))) for t, i, k in recent]
    clock = events[0].time if events else 0.0
    for h in events:
        snap = _snap_of(task, h)
        if task.continuous and h.time > clock:
            rates = [(f, evaluate(r, values, d)) for a, (d, _) in active.items() for f, r in task.actions[a].rates]
            values = advance_values(values, rates, h.time - clock)
            for a, (d, _) in active.items():
                if not task.actions[a].invariant.test(atoms, values, d):
                    return f"{task.actions[a].label()} over-all condition broken before {h.time:.6f}"
        clock = max(clock, h.time)
        for t, other in last:
            if h.time - t < EPSILON - 1e-6 and snap.interferes(other) and other is not snap:
                return f"happening {h.kind} at {h.time:.6f} interferes with a happening at {t:.6f}"
        last = [(t, s) for t, s in last if h.time - t < EPSILON] + [(h.time, snap)]
        if h.kind == "til":
            atoms, values = apply(snap.effect, atoms, values)
            for a, (d, _) in active.items():
                if not task.actions[a].invariant.test(atoms, values, d):
                    return f"{task.actions[a].label()} over-all condition broken at {h.time:.6f}"
            continue
        act = task.actions[h.action]
        if h.kind == "start":
            if h.action in active:
                return f"{act.label()} starts at {h.time:.6f} while already running"
            lo, hi = task.duration_bounds(act, values)
            if not (lo - 1e-6 <= h.duration <= hi + 1e-6) or h.duration <= 0:
                return f"{act.label()} duration {h.duration} outside [{lo}, {hi}]"
        if not snap.condition.test(atoms, values, h.duration):
            return f"{act.label()} {h.kind} condition fails at {h.time:.6f}"
        if h.kind == "end" and act.end_duration and not act.end_duration_ok(values, h.duration):
            return f"{act.label()} duration {h.duration} breaks an at-end duration constraint"
        atoms, values = apply(snap.effect, atoms, values, h.duration)
        if h.kind == "start" and act.durative:
            active[h.action] = (h.duration, h.time)
        elif h.kind == "end":
            d, t0 = active.pop(h.action, (h.duration, math.nan))
            if not abs(t0 + d - h.time) < 1e-6:
                return f"{act.label()} ends at {h.time:.6f}, not at its start + duration"
        for a, (d, _) in active.items():
            if not task.actions[a].invariant.test(atoms, values, d):
                return f"{task.actions[a].label()} over-all condition broken at {h.time:.6f}"
    if active:
        return "actions still running at the end"
    if not task.goal.test(atoms, values):
        return "goal not reached"
    return None


def happenings_of(task: Task, plan, running=()) -> list[Happening]:
    """A Plan's steps (plus ends of already-running actions) as timed happenings."""
    out = [Happening("end", a, e, d, fixed=True) for e, a, d in running]
    for s in plan.steps:
        a = task.action_index.get((s.name, tuple(s.args)))
        if a is None:
            raise ValueError(f"unknown ground action ({s.name} {' '.join(s.args)})")
        if not a.durative:
            out.append(Happening("inst", a.index, s.time, 0.0))
            continue
        out.append(Happening("start", a.index, s.time, s.duration))
        out.append(Happening("end", a.index, s.time + s.duration, s.duration))
    return out
