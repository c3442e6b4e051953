"""Schedule post-optimisation: a shorter plan from a valid one, every change checked.

The search commits to durations and actions one decision at a time; the plan it
returns often holds social actions longer than anything later needs, slow
strategies where a faster one applies, and detours. Local moves on the
happening sequence remove that waste (the order of interfering happenings is
kept, so causal links survive; ``compress`` re-times, ``check`` re-simulates):

- **shrink**: each free duration is cut to the least that every later numeric
  condition allows. The conditions' margins and each duration's effect on them
  are linearised along one simulation of the plan, so one pass costs one
  simulation; the result is re-checked as a whole.
- **eliminate**: an action is dropped together with what then becomes
  inapplicable (greedy justification); a later action that loses its
  precondition may be replaced by one with the same lasting effects that
  applies there (two moves become one).
- **substitute**: an action is replaced by another with the same lasting
  effects that changes the same fluents the same way, at the duration that
  changes them at least as much (a faster strategy); a replacement of equal
  length is kept when the shrink that follows makes the plan shorter.
- **merge**: two occurrences of one action with free duration become one.

Moves are tried until none helps or the deadline passes; each accepted plan is
strictly shorter, so the search ends.
"""

from __future__ import annotations

import time as _time

from ..task import TOLERANCE, Task, apply, evaluate, fluents_of, uses_duration
from .heuristic import linear_in
from .schedule import Happening, ceil_ms, check, compress, til_snap

GAIN = 1e-6  # the least makespan reduction that counts


class Draft:
    """A plan under edit: occurrences (action, duration) and their happenings' order.

    ``order`` holds ``(occ, kind)``; ``occ`` is -1 - k for the k-th fixed end (an action
    already running when planning began).
    """

    __slots__ = ("occs", "order")

    def __init__(self, occs, order):
        self.occs, self.order = occs, order

    def copy(self) -> Draft:
        return Draft([list(o) for o in self.occs], list(self.order))

    def without(self, dropped: set[int]) -> Draft:
        keep = [i for i in range(len(self.occs)) if i not in dropped]
        new_id = {old: new for new, old in enumerate(keep)}
        return Draft([list(self.occs[i]) for i in keep],
                     [(new_id[o] if o >= 0 else o, k) for o, k in self.order if o < 0 or o not in dropped])


class Polisher:
    """Post-optimises plans of one task from one state (see module doc)."""

    def __init__(self, task: Task, atoms, values, running=(), now: float = 0.0, til_from: int = 0,
                 recent=()):
        self.task, self.atoms, self.values, self.now = task, atoms, values, now
        self.recent = tuple(recent)  # happenings just before ``now`` (see schedule.compress)
        self.til_from = til_from  # timed literals before this one have happened
        self.running = list(running)  # (end, action, duration)
        self.fixed: list[Happening] = []  # ends of the running actions, in sequence order
        self.net_adds, self.sig = [], []
        for a in task.actions:
            adds = a.start.effect.add | a.end.effect.add
            dels = a.start.effect.delete | a.end.effect.delete
            # what the action leaves behind: adds it does not also take back (a lock
            # deleted at start and added at end is not a lasting effect)
            self.net_adds.append(adds - (a.start.effect.delete & a.end.effect.add) - (dels - adds))
            self.sig.append(frozenset((f, _direction(op)) for snap in (a.start, a.end)
                                      for op, f, e in snap.effect.num if _direction(op)))
        self.by_add: dict[int, list[int]] = {}
        self.by_sig: dict[tuple, list[int]] = {}
        for a in task.actions:
            for p in self.net_adds[a.index]:
                self.by_add.setdefault(p, []).append(a.index)
            for s in self.sig[a.index]:
                self.by_sig.setdefault(s, []).append(a.index)
        self.flexible = [a.durative and not all(op == "=" for op, _ in a.duration) for a in task.actions]
        self.checks = 0

    # ------------------------------------------------------------ conversion
    def draft(self, seq: list[Happening]) -> Draft:
        occs: list = []
        order: list = []
        open_: dict = {}
        fixed_k = 0
        self.fixed = [h for h in seq if h.fixed]  # ends of running actions, timed literals
        for h in seq:
            if h.fixed:
                order.append((-1 - fixed_k, h.kind))
                fixed_k += 1
            elif h.kind == "end":
                order.append((open_[h.action].pop(0), "end"))
            else:
                occs.append([h.action, h.duration])
                if h.kind == "start":
                    open_.setdefault(h.action, []).append(len(occs) - 1)
                order.append((len(occs) - 1, h.kind))
        return Draft(occs, order)

    def happenings(self, d: Draft) -> list[Happening]:
        out = []
        for o, kind in d.order:
            if o < 0:
                out.append(self.fixed[-1 - o])
            else:
                a, dur = d.occs[o]
                out.append(Happening(kind, a, 0.0, dur))
        return out

    def evaluate(self, d: Draft):
        """(makespan, timed happenings) or None when the draft is not a valid plan."""
        self.checks += 1
        seq = compress(self.task, self.happenings(d), self.now, self.recent)
        if check(self.task, seq, self.atoms, self.values, self.running, self.til_from,
                 self.recent) is not None:
            return None
        return max([h.time + (h.duration if h.kind == "start" else 0.0) for h in seq if h.kind != "til"]
                   + [self.now]), seq

    # ----------------------------------------------------------------- moves
    def improve(self, seq: list[Happening], deadline: float, on_better=None, patience: float | None = None):
        """The shortest plan the moves reach from ``seq`` by ``deadline`` (or ``patience``
        seconds without a gain of at least 0.01 %): (makespan, seq)."""
        best = self.evaluate(self.draft(seq))
        if best is None:
            return None
        draft = self.draft(best[1])
        last, mark = _time.monotonic(), best[0]
        while _time.monotonic() < deadline:
            # the cheap moves first; after any gain, start again from them
            for move in (self.shrink, self.merge, self.transfer, self.substitute, self.eliminate):
                until = deadline if patience is None else min(deadline, last + patience)
                got = move(draft, best[0], until)
                if _time.monotonic() > until and (got is None or got[1][0] >= best[0] - GAIN):
                    return best
                if got is not None and got[1][0] < best[0] - GAIN:
                    draft, best = got
                    if best[0] < mark * (1 - 1e-4):
                        last, mark = _time.monotonic(), best[0]
                    if on_better:
                        on_better(best)
                    break
            else:
                break  # no move helps: a local optimum
        return best

    def shrink(self, draft: Draft, current: float, deadline: float):
        """Every free duration cut to what the later numeric conditions allow (see module doc)."""
        out = None
        for reverse in (True, False):
            if _time.monotonic() > deadline:
                break
            d = draft.copy()
            if not self._shrink_linear(d, reverse):
                continue
            got = self.evaluate(d)
            if got is None:  # the linearisation was wrong somewhere: cut one at a time
                got = self._shrink_checked(draft, current, deadline)
                if got is None:
                    continue
                d, got = got
            if got[0] < current - GAIN:
                out, current, draft = (d, got), got[0], d
        return out

    def _trace(self, d: Draft):
        """Simulate in time order; per happening, the state before it and the numeric checkpoints.

        Returns (positions, states, checkpoints): ``positions[(occ, kind)]`` is the rank of
        that happening; a checkpoint is (rank, phase, grad {fluent: d value / d fluent},
        margin, strict), phase 0 before the happening's effects, 1 after them.
        """
        task = self.task
        seq = compress(task, self.happenings(d), self.now, self.recent)
        ranks = sorted(range(len(seq)), key=lambda i: seq[i].time)
        atoms, values = self.atoms, self.values
        active: dict[int, float] = {a: dur for _, a, dur in self.running}
        pos, states, cps = {}, [], []
        for r, i in enumerate(ranks):
            h = seq[i]
            o, kind = d.order[i]
            pos[(o, kind)] = r
            states.append((atoms, values))
            if h.kind == "til":
                atoms, values = apply(til_snap(task, h.action).effect, atoms, values)
                continue
            act = task.actions[h.action]
            snap = act.end if h.kind == "end" else act.start
            for c in snap.condition.num:
                cps.append(_checkpoint(c, values, h.duration, r, 0))
            atoms, values = apply(snap.effect, atoms, values, h.duration)
            if h.kind == "start" and act.durative:
                active[h.action] = h.duration
            elif h.kind == "end":
                active.pop(h.action, None)
            for a, dur in active.items():
                for c in task.actions[a].invariant.num:
                    cps.append(_checkpoint(c, values, dur, r, 1))
        return pos, states, cps

    def _rates(self, a: int, values_start, values_end, dur):
        """[(rank kind, fluent, d fluent / d duration)] for the duration-dependent effects."""
        act, out = self.task.actions[a], []
        for kind, snap, vals in (("start", act.start, values_start), ("end", act.end, values_end)):
            for op, f, e in snap.effect.num:
                if not uses_duration(e):
                    continue
                slope = evaluate(e, vals, dur) - evaluate(e, vals, dur - 1.0)
                if op == "decrease":
                    slope = -slope
                elif op not in ("increase", "assign"):
                    return None  # scaling effects: not linear in the duration
                out.append((kind, f, slope))
        return out

    def _shrink_linear(self, d: Draft, reverse: bool) -> bool:
        pos, states, cps = self._trace(d)
        if any(cp is None for cp in cps):
            return False
        changed = False
        occs = range(len(d.occs) - 1, -1, -1) if reverse else range(len(d.occs))
        for o in occs:
            a, dur = d.occs[o]
            if not self.flexible[a] or (o, "start") not in pos:
                continue
            rs, re_ = pos[(o, "start")], pos.get((o, "end"))
            if re_ is None:
                continue
            lo, hi = self.task.duration_bounds(self.task.actions[a], states[rs][1])
            lo = max(lo, 0.001)
            if dur - lo < 0.001 - 1e-9:
                continue
            rates = self._rates(a, states[rs][1], states[re_][1], dur)
            if rates is None:
                continue
            # per checkpoint, the margin lost per second cut; ``full_cut``: the whole duration
            # may go (its own conditions aside), so the action is not needed
            slack, full_cut = dur - lo, True
            hits = []
            for k, cp in enumerate(cps):
                rank, phase, grad, margin, strict = cp
                g = 0.0
                for kind, f, slope in rates:
                    at = rs if kind == "start" else re_
                    if (rank > at or (rank == at and phase == 1)) and f in grad:
                        g += grad[f] * slope
                if g == 0.0:
                    continue
                if strict is None:  # an equality: any change breaks it
                    slack = 0.0
                    break
                hits.append((k, g))
                if g > 0:
                    room = max(0.0, (margin - (1e-7 if strict else 0.0)) / g)
                    slack = min(slack, room)
                    full_cut = full_cut and room >= dur - 1e-9
            if slack >= dur - 1e-9 and full_cut and not self.net_adds[a]:
                new = 0.0  # nothing later needs it at all: drop it
            else:
                new = max(ceil_ms(lo), ceil_ms(dur - slack))
            if new >= dur - 1e-9:
                continue
            cut = dur - new
            for k, g in hits:
                rank, phase, grad, margin, strict = cps[k]
                cps[k] = (rank, phase, grad, margin - g * cut, strict)
            d.occs[o][1] = new
            changed = True
        drop = {o for o, (_, dur) in enumerate(d.occs) if dur == 0.0}
        if drop:
            d.occs, d.order = (lambda x: (x.occs, x.order))(d.without(drop))
        return changed

    def _shrink_checked(self, draft: Draft, current: float, deadline: float):
        """Slow path: halve each free duration's cut until the plan stays valid."""
        best, out = current, None
        d = draft.copy()
        for o in range(len(d.occs) - 1, -1, -1):
            a, dur = d.occs[o]
            if not self.flexible[a] or _time.monotonic() > deadline:
                continue
            lo = max(ceil_ms(self.task.duration_bounds(self.task.actions[a], self.values)[0]), 0.001)
            step = dur - lo
            while step >= 0.001:
                d.occs[o][1] = ceil_ms(dur - step)
                got = self.evaluate(d)
                if got is not None and got[0] < best - GAIN:
                    best, out = got[0], (d.copy(), got)
                    break
                step /= 2
            else:
                d.occs[o][1] = dur
        return out

    def eliminate(self, draft: Draft, current: float, deadline: float):
        """Drop one action and what it alone enabled; repair a broken step by a same-effect one."""
        # actions of a numeric role only (no lasting atom effect) are dropped by ``shrink``
        order = sorted((o for o in range(len(draft.occs)) if self.net_adds[draft.occs[o][0]]
                        or not self.flexible[draft.occs[o][0]]), key=lambda o: -draft.occs[o][1])
        for o in order:
            if _time.monotonic() > deadline:
                return None
            d = self._justify(draft, {o})
            if d is None:
                continue
            got = self.evaluate(d)
            if got is not None and got[0] < current - GAIN:
                return d, got
        return None

    def _justify(self, draft: Draft, dropped: set[int]) -> Draft | None:
        """``draft`` without ``dropped``, and without (or with a replacement for) every later
        action whose start condition then fails; None when nothing else would change."""
        task, d = self.task, draft.copy()
        atoms, values = self.atoms, self.values
        dropped = set(dropped)
        for o, kind in d.order:
            if o in dropped:
                continue
            if o < 0 and self.fixed[-1 - o].kind == "til":
                atoms, values = apply(til_snap(task, self.fixed[-1 - o].action).effect, atoms, values)
                continue
            if o < 0:
                act, dur = task.actions[self.fixed[-1 - o].action], self.fixed[-1 - o].duration
            else:
                a, dur = d.occs[o]
                act = task.actions[a]
            snap = act.end if kind == "end" else act.start
            if kind != "end" and not snap.condition.test(atoms, values, dur):
                sub = self._replacement(act.index, dur, atoms, values)
                if sub is None:
                    dropped.add(o)
                    continue
                d.occs[o] = list(sub)
                act, dur = task.actions[sub[0]], sub[1]
                snap = act.start
            atoms, values = apply(snap.effect, atoms, values, dur)
        if not task.goal.pos <= atoms:
            return None
        return d.without(dropped)

    def _replacement(self, a: int, dur: float, atoms, values):
        """An action with at least ``a``'s lasting effects that can start in (atoms, values);
        for an action of a numeric role, one that makes the same changes at least as large."""
        need = self.net_adds[a]
        if not need:
            return next(iter(self._alternatives(a, dur, atoms, values, slower=True)), None)
        first = min(need, key=lambda p: len(self.by_add.get(p, ())))
        for b in self.by_add.get(first, ()):
            if b == a or not need <= self.net_adds[b]:
                continue
            act = self.task.actions[b]
            lo, hi = self.task.duration_bounds(act, values)
            if lo > hi + TOLERANCE:
                continue
            db = min(max(dur, lo), hi) if act.durative else 0.0
            if act.start.condition.test(atoms, values, db):
                return b, db
        return None

    def merge(self, draft: Draft, current: float, deadline: float):
        """Each run of one free-duration action's occurrences as one (the later ones' time added
        to the first, up to its bound), all at once; kept only if the plan stays valid."""
        d, dropped, first = draft.copy(), set(), {}
        bounds = {}
        for o, (a, dur) in enumerate(d.occs):
            if not self.flexible[a]:
                continue
            if a not in bounds:
                bounds[a] = self.task.duration_bounds(self.task.actions[a], self.values)
            lo, hi = bounds[a]
            keep = first.get(a)
            if keep is not None and d.occs[keep][1] + dur <= hi + 1e-9 and lo <= hi:
                d.occs[keep][1] = round(d.occs[keep][1] + dur, 6)
                dropped.add(o)
            else:
                first[a] = o
        if not dropped or _time.monotonic() > deadline:
            return None
        d = d.without(dropped)
        got = self.evaluate(d)
        if got is not None and got[0] < current - GAIN:
            return d, got
        return None

    def transfer(self, draft: Draft, current: float, deadline: float):
        """Drop an action of a numeric role; a nearby one that changes the same fluents the same
        way, at least as fast, runs longer by what the dropped one gave."""
        pos, states, _ = self._trace(draft)
        task = self.task
        occs = draft.occs
        roles = [o for o, (a, _) in enumerate(occs) if self.flexible[a] and not self.net_adds[a]
                 and self.sig[a] and (o, "start") in pos]
        by_rank = sorted(roles, key=lambda o: pos[(o, "start")])
        for k, o in sorted(enumerate(by_rank), key=lambda x: -occs[x[1]][1]):
            a, dur = occs[o]
            values = states[pos[(o, "start")]][1]
            gave = _changes(task.actions[a], values, dur)
            for q in by_rank[max(0, k - 3):k] + by_rank[k + 1:k + 4]:
                if _time.monotonic() > deadline:
                    return None
                b, dq = occs[q]
                shared = self.sig[a] & self.sig[b]
                if not shared:
                    continue
                bvals = states[pos[(q, "start")]][1]
                one, zero = _changes(task.actions[b], bvals, 1.0), _changes(task.actions[b], bvals, 0.0)
                extra = 0.0
                for f, _ in shared:
                    rate = abs(one.get(f, 0.0) - zero.get(f, 0.0))
                    if rate <= 0:
                        extra = -1.0
                        break
                    extra = max(extra, abs(gave.get(f, 0.0)) / rate)
                if extra < 0 or extra >= dur - 1e-9:
                    continue  # not faster: nothing to gain
                lo, hi = task.duration_bounds(task.actions[b], bvals)
                new = ceil_ms(dq + extra)
                if new > hi + 1e-9:
                    continue
                d = draft.copy()
                d.occs[q][1] = new
                d = d.without({o})
                got = self.evaluate(d)
                if got is not None and got[0] < current - GAIN:
                    return d, got
        return None

    def substitute(self, draft: Draft, current: float, deadline: float):
        """Replace one action by another with the same lasting effects (see module doc)."""
        pos, states, _ = self._trace(draft)
        for o in sorted(range(len(draft.occs)), key=lambda o: -draft.occs[o][1]):
            a, dur = draft.occs[o]
            if (o, "start") not in pos and (o, "inst") not in pos:
                continue
            atoms, values = states[pos.get((o, "start"), pos.get((o, "inst")))]
            for b, db in self._alternatives(a, dur, atoms, values):
                if _time.monotonic() > deadline:
                    return None
                d = draft.copy()
                d.occs[o] = [b, db]
                got = self.evaluate(d)
                if got is None:  # later steps may need a repair: another strategy, or none
                    d = self._justify(d, set())
                    got = None if d is None else self.evaluate(d)
                if got is None:
                    continue
                if got[0] < current - GAIN:
                    return d, got
                if got[0] <= current * 1.02:  # about as long: worth it if the freed margin can be cut
                    shrunk = self.shrink(d, got[0], deadline)
                    if shrunk is not None and shrunk[1][0] < current - GAIN:
                        return shrunk
        return None

    def _alternatives(self, a: int, dur: float, atoms, values, slower: bool = False):
        task = self.task
        act = task.actions[a]
        need, sig = self.net_adds[a], self.sig[a]
        if need:
            first = min(need, key=lambda p: len(self.by_add.get(p, ())))
            cands = [b for b in self.by_add.get(first, ()) if need <= self.net_adds[b]]
        elif sig:
            cands = sorted({b for s in sig for b in self.by_sig.get(s, ())})
        else:
            return
        change = _changes(act, values, dur)
        for b in cands:
            if b == a:
                continue
            bact = task.actions[b]
            if not bact.start.condition.pos <= atoms or bact.start.condition.neg & atoms:
                continue
            after = (atoms - bact.start.effect.delete) | bact.start.effect.add
            if not bact.invariant.pos <= after or bact.invariant.neg & after:
                continue
            if bact.durative != act.durative:
                continue
            lo, hi = task.duration_bounds(bact, values)
            if lo > hi + TOLERANCE:
                continue
            lo = max(lo, 0.001)
            if not need:  # a numeric role: the same changes at least as large, as fast as possible
                shared = [(f, s) for f, s in sig if (f, s) in self.sig[b]]
                if not shared:
                    continue
                db = lo
                if self.flexible[b]:
                    for f, _ in shared:
                        want = abs(change.get(f, 0.0))
                        one = abs(_changes(bact, values, 1.0).get(f, 0.0) - _changes(bact, values, 0.0).get(f, 0.0))
                        if one > 0:
                            db = max(db, want / one)
                    db = min(hi, ceil_ms(db))
                if db >= dur - 1e-9 and self.flexible[a] and not slower:
                    continue
            else:
                db = min(max(dur, lo), hi) if self.flexible[b] else (lo if bact.durative else 0.0)
            if bact.start.condition.test(atoms, values, db):
                yield b, db


    def kick(self, seq: list[Happening], rng):
        """A random valid neighbour of ``seq``, not necessarily shorter (iterated local search):
        one action replaced by another with the same role (slower ones too), or a free
        duration set anywhere in its range; later steps repaired as in ``eliminate``."""
        draft = self.draft(seq)
        if not draft.occs:
            return None
        pos, states, _ = self._trace(draft)
        for _ in range(8):
            o = rng.randrange(len(draft.occs))
            a, dur = draft.occs[o]
            at = pos.get((o, "start"), pos.get((o, "inst")))
            if at is None:
                continue
            atoms, values = states[at]
            options = list(self._alternatives(a, dur, atoms, values, slower=True))
            if self.flexible[a]:
                lo, hi = self.task.duration_bounds(self.task.actions[a], values)
                if hi < float("inf"):
                    options.append((a, ceil_ms(rng.uniform(max(lo, 0.001), hi))))
            if not options:
                continue
            d = draft.copy()
            d.occs[o] = list(rng.choice(options))
            got = self.evaluate(d)
            if got is None:
                d = self._justify(d, set())
                got = None if d is None else self.evaluate(d)
            if got is not None:
                return got
        return None


def _direction(op: str) -> str | None:
    return "+" if op == "increase" else "-" if op == "decrease" else None


def _changes(act, values, dur) -> dict[int, float]:
    """Net change of each fluent by the action's increase/decrease effects at ``dur``."""
    out: dict[int, float] = {}
    for snap in (act.start, act.end):
        for op, f, e in snap.effect.num:
            if op in ("increase", "decrease"):
                v = evaluate(e, values, dur)
                if v == v:
                    out[f] = out.get(f, 0.0) + (v if op == "increase" else -v)
    return out


def _checkpoint(cond, values, dur, rank, phase):
    """(rank, phase, gradient, margin, strict) of ``cond`` in ``values``; None if not linear."""
    op, e = cond
    v = evaluate(e, values, dur)
    if v != v:
        return None
    grad = {}
    for f in fluents_of(e, set()):
        _, beta = linear_in(e, f, values, dur)
        if beta != beta:
            return None
        if beta:
            grad[f] = beta if op in (">=", ">") else -beta
    if op == "=":
        return rank, phase, grad, 0.0, None
    margin = v if op in (">=", ">") else -v
    return rank, phase, grad, margin, op in ("<", ">")


def polish(task: Task, seq: list[Happening], deadline: float, *, atoms=None, values=None,
           running=(), now: float = 0.0, on_better=None):
    """Convenience: (makespan, seq) of the post-optimised plan, or None if ``seq`` is invalid."""
    p = Polisher(task, task.init_atoms if atoms is None else atoms,
                 task.init_values if values is None else values, running, now)
    return p.improve(seq, deadline, on_better)

