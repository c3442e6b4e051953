"""A temporal, numeric relaxed-plan heuristic (h_FF over a time-ordered relaxed exploration).

Each durative action becomes one relaxed action that needs its start, invariant and
end conditions (minus what its own start adds) and adds its start effects at once
and its end effects one duration later; running actions add their end effects when
they finish. Numeric fluents are relaxed to intervals (Metric-FF style): effects
only widen them, a condition is reached when its interval can satisfy it, and
effects may be repeated when one application is not enough. The exploration is a
Dijkstra over earliest times, so it gives both a relaxed plan (its size guides the
search; its first actions are the preferred ones) and a critical-path time estimate.
"""

from __future__ import annotations

import heapq
import math
from collections import Counter

from ..task import Task, evaluate, fluents_of, uses_duration

INF = math.inf
MAX_REPEATS = 40
THREAT_DEPTH = 4  # a condition k harms away from failing costs 1/k


def _mul(a, b, c, d):
    ps = [x * y if not ((x == 0 and abs(y) == INF) or (y == 0 and abs(x) == INF)) else 0.0
          for x, y in ((a, c), (a, d), (b, c), (b, d))]
    return min(ps), max(ps)


def interval(e, lo, hi, dlo, dhi):
    kind = e[0]
    if kind == "c":
        return e[1], e[1]
    if kind == "f":
        return lo[e[1]], hi[e[1]]
    if kind == "d":
        return dlo, dhi
    if kind == "neg":
        a, b = interval(e[1], lo, hi, dlo, dhi)
        return -b, -a
    a, b = interval(e[1], lo, hi, dlo, dhi)
    c, d = interval(e[2], lo, hi, dlo, dhi)
    if kind == "+":
        return a + c, b + d
    if kind == "-":
        return a - d, b - c
    if kind == "*":
        return _mul(a, b, c, d)
    if c <= 0 <= d:
        return -INF, INF
    return _mul(a, b, 1 / d, 1 / c)


def _delta(op, f, a, b):
    """A numeric effect whose change lies in [a, b], as what it does to an interval."""
    if op == "increase":
        return f, 0, a, b
    if op == "decrease":
        return f, 0, -b, -a
    if op == "assign":
        return f, 1, a, b
    return f, 2, a, b  # scale-up / scale-down: the range opens up (a, b: NaN when undefined)


def satisfiable(cond, lo, hi, dlo, dhi) -> bool:
    a, b = interval(cond[1], lo, hi, dlo, dhi)
    if a != a or b != b:
        return False
    op = cond[0]
    if op == ">=":
        return b >= -1e-9
    if op == ">":
        return b > 1e-9
    if op == "<=":
        return a <= 1e-9
    if op == "<":
        return a < -1e-9
    return a <= 1e-9 and b >= -1e-9


class RelaxedPlanHeuristic:
    """Precomputed relaxed actions of a Task; ``__call__`` evaluates one search state."""

    def __init__(self, task: Task):
        self.task = task
        na = len(task.atoms)
        conds: dict = {}

        def cid(c):
            if c not in conds:
                conds[c] = na + len(conds)
            return conds[c]

        self.pre, self.start_add, self.end_add, self.num_eff, self.dur_const = [], [], [], [], []
        self.end_num: list[tuple] = []
        self.users: list[list[int]] = [[] for _ in range(na)]
        for a in task.actions:
            s, inv, e = a.start.condition, a.invariant, a.end.condition
            atoms = s.pos | inv.pos | (e.pos - a.start.effect.add)
            nums = {cid(c) for c in s.num + inv.num + e.num}
            self.pre.append(tuple(atoms) + tuple(nums))
            sa, ea, ne = set(a.start.effect.add), set(a.end.effect.add), []
            for snap, adds in ((a.start, sa), (a.end, ea)):
                ne += list(snap.effect.num)
                for _, eff in snap.effect.conditional:
                    adds |= eff.add
                    ne += list(eff.num)
            ne += [("increase", f, ("*", r, ("d",))) for f, r in a.rates]  # relaxed: all by the end
            self.start_add.append(tuple(sa))
            self.end_add.append(tuple(ea))
            self.num_eff.append(tuple(ne))
            self.end_num.append(tuple(a.end.effect.num) + tuple(
                x for _, eff in a.end.effect.conditional for x in eff.num)
                + tuple(("increase", f, ("*", r, ("d",))) for f, r in a.rates))
            const = all(x[0] == "c" for _, x in a.duration)
            self.dur_const.append(task.duration_bounds(a, ()) if const else None)
        self.goal = tuple(task.goal.pos) + tuple(cid(c) for c in task.goal.num)
        goal_atoms = task.goal.pos
        # goals an action destroys: a relaxed plan using it must achieve them again
        self.breaks = [(a.start.effect.delete | a.end.effect.delete) & goal_atoms for a in task.actions]
        self.conds = [None] * len(conds)
        for c, i in conds.items():
            self.conds[i - na] = c
        self.n_atoms = na
        self.n_facts = na + len(conds)
        # preconditions shared by many actions (a mutex atom, a condition on every child) are
        # counted once, as one fact reached when all of them are: ``fact_pre``; ``groups[j]`` is
        # fact n_facts + j and is counted by pseudo-action len(pre) + j
        n_act = self.n_actions = len(self.pre)
        freq = Counter(f for pre in self.pre for f in pre)
        common = {f for f, n in freq.items() if n >= max(16, n_act // 4)}
        groups: dict[frozenset, int] = {}
        self.fact_pre = []
        for pre in self.pre:
            shared = frozenset(pre) & common
            if len(shared) < 2:
                self.fact_pre.append(pre)
                continue
            v = groups.setdefault(shared, self.n_facts + len(groups))
            self.fact_pre.append(tuple(f for f in pre if f not in shared) + (v,))
        # preconditions that always come together (the same actions need each of them: a
        # child's three bounds in every hand-over by that child) are one fact as well
        needed_by: dict[int, list[int]] = {}
        for i, pre in enumerate(self.fact_pre):
            for f in pre:
                if f < self.n_facts:
                    needed_by.setdefault(f, []).append(i)
        together: dict[tuple, list[int]] = {}
        for f, acts in needed_by.items():
            if len(acts) >= 2:
                together.setdefault(tuple(acts), []).append(f)
        merged = {}
        for facts in together.values():
            if len(facts) >= 2:
                v = groups.setdefault(frozenset(facts), self.n_facts + len(groups))
                merged.update(dict.fromkeys(facts, v))
        if merged:
            self.fact_pre = [tuple(dict.fromkeys(merged.get(f, f) for f in pre)) for pre in self.fact_pre]
        self.groups = list(groups)
        self.users += [[] for _ in range(len(conds) + len(groups))]
        for i, pre in enumerate(self.fact_pre + self.groups):
            for f in pre:
                self.users[f].append(i)
        self.cond_by_fluent: dict[int, list[int]] = {}
        for i, c in enumerate(self.conds):
            for f in fluents_of(c[1], set()):
                self.cond_by_fluent.setdefault(f, []).append(na + i)
        self.cond_uses_d = [uses_duration(c[1]) for c in self.conds]
        self.cond_fluents = [tuple(fluents_of(c[1], set())) for c in self.conds]
        self.effect_reads: set[int] = set()
        for effs in self.num_eff:
            for _, _, e in effs:
                fluents_of(e, self.effect_reads)
        self.no_pre = [i for i, p in enumerate(self.pre) if not p]
        # effects whose change does not depend on fluents: their intervals, computed once
        self.fixed_eff: list[tuple | None] = []
        for i, effs in enumerate(self.num_eff):
            b = self.dur_const[i]
            if b is None or b[0] > b[1] or any(fluents_of(e, set()) for _, _, e in effs):
                self.fixed_eff.append(None)
                continue
            dlo, dhi = max(b[0], 0.001), b[1]
            self.fixed_eff.append(tuple((op, f, *interval(e, (), (), dlo, dhi)) for op, f, e in effs))

        # numeric conditions linear in one fluent (alpha + beta * f op 0), and the unconditional
        # numeric effects on such fluents: what a relaxed plan's own actions may break
        self.lin: dict[int, tuple] = {}
        for i, c in enumerate(self.conds):
            fl = self.cond_fluents[i]
            if len(fl) == 1 and not self.cond_uses_d[i]:
                f, probe = fl[0], [0.0] * len(task.fluents)
                v = []
                for x in (0.0, 1.0, 2.0):
                    probe[f] = x
                    v.append(evaluate(c[1], probe))
                if v[1] != v[0] and abs((v[2] - v[1]) - (v[1] - v[0])) < 1e-9:
                    self.lin[na + i] = (f, v[0], v[1] - v[0], c[0])
        # which conditions a widening can newly satisfy: a linear one needs its fluent's upper
        # (or lower) bound to move its way; others are tried whenever the fluent widens
        self.cond_when: dict[tuple[int, bool], list[int]] = {}  # (fluent, upper bound moved)
        for f, cs in self.cond_by_fluent.items():
            for c in cs:
                x = self.lin.get(c)
                if x is None or x[0] != f or x[3] not in (">=", ">", "<=", "<"):
                    sides = (True, False)
                else:
                    sides = ((x[2] > 0) == (x[3] in (">=", ">")),)
                for up in sides:
                    self.cond_when.setdefault((f, up), []).append(c)
        lin_fl = {x[0] for x in self.lin.values()}
        self.harm = [tuple((op, f, e) for snap in (a.start, a.end) for op, f, e in snap.effect.num
                           if f in lin_fl and op in ("increase", "decrease", "assign"))
                     for a in task.actions]

        self.need0 = [len(p) for p in self.fact_pre + self.groups]
        self.n_facts += len(groups)
        # shortest duration of actions with constant bounds (the fast path of the exploration)
        self.dmin = [max(b[0], 0.001) if b is not None and b[0] <= b[1] and not self.num_eff[i] else None
                     for i, b in enumerate(self.dur_const)]
        # the slow path's constants: an action's duration interval (None: it depends on the
        # state; False: none is allowed), and its fixed numeric effects as the change they make
        # to a fluent's interval, (fluent, kind, x, y): kind 0 adds x to the lower bound and y
        # to the upper, 1 sets the interval to [x, y], 2 opens it up
        self.dconst = [None if b is None else (max(b[0], 0.001), b[1]) if b[0] <= b[1] else False
                       for b in self.dur_const]
        self.fixed_delta = [None if effs is None else tuple(_delta(op, f, a, b) for op, f, a, b in effs)
                            for effs in self.fixed_eff]
        # the harms' changes where they are constants (a fixed duration, no fluent read), and
        # each action's preconditions that are such linear conditions, as a set
        self.harm_x = [None if not h or not self.dconst[i] or any(fluents_of(e, set()) for _, _, e in h)
                       else tuple((op, f, evaluate(e, (), self.dconst[i][0])) for op, f, e in h)
                       for i, h in enumerate(self.harm)]
        self.pre_set = [frozenset(p) for p in self.pre]
        # the one atom a fast-path action adds, at its end and nothing at its start (else -1)
        self.single = [self.end_add[i][0] if d is not None and not self.start_add[i] and len(self.end_add[i]) == 1
                       else -1 for i, d in enumerate(self.dmin)]
        n_fl = len(task.fluents)
        self.reads = [f in self.effect_reads for f in range(n_fl)]
        self.n_conds_of = [len(self.cond_by_fluent.get(f, ())) for f in range(n_fl)]

    def _fire0(self, i, values, atime, dur, ftime, sup, heap, pending_num, widen):
        """Fire action i at time 0 (one without preconditions), as the exploration's loop does."""
        atime[i] = 0.0
        d = self._duration(i, values)
        if d is None:
            return
        dur[i] = d
        for p in self.start_add[i]:
            if 0.0 < ftime[p]:
                ftime[p], sup[p] = 0.0, i
                heapq.heappush(heap, (0.0, p))
        te = d[0]
        for p in self.end_add[i]:
            if te < ftime[p]:
                ftime[p], sup[p] = te, i
                heapq.heappush(heap, (te, p))
        if self.num_eff[i]:
            pending_num.append(i)
            widen(i, te, 1)

    def _duration(self, i, values):
        b = self.dur_const[i]
        if b is None:
            b = self.task.duration_bounds(self.task.actions[i], values)
        lo, hi = b
        if lo > hi:
            return None
        return max(lo, 0.001), hi

    def __call__(self, atoms, values, running, now: float = 0.0, tils=()):
        """(h_ff, h_time, preferred ids, running-needed flag, relaxed plan in time order).

        h_ff is inf at dead ends. ``tils``: (time, atoms added) of timed literals to come;
        their atoms arrive by waiting (like a running action's end, they set the flag).

        ``running``: sequence of (end_time, action_id, duration).
        """
        na = self.n_atoms
        ftime = [INF] * self.n_facts
        sup = [-1] * self.n_facts
        reps = {}
        atime = [INF] * len(self.pre)
        need = list(self.need0)
        # numeric fluents start from the values the running actions will leave behind:
        # intervals only widen, so harm done by a running action would stay invisible
        base = list(values)
        for _, i, d in sorted(running):
            for op, f, e in self.end_num[i]:
                v = evaluate(e, base, d)
                base[f] = {"assign": v, "increase": base[f] + v, "decrease": base[f] - v,
                           "scale-up": base[f] * v}.get(op, base[f] / v if v else math.nan)
        lo, hi = list(base), list(base)
        heap: list = []
        for p in atoms:
            ftime[p] = 0.0
            heap.append((0.0, p))
        # per fluent: its conditions not reached yet, plus one if an effect reads it (while
        # positive, widening the fluent may still teach something)
        live = [n + r for n, r in zip(self.n_conds_of, self.reads)]
        conds, cond_fluents = self.conds, self.cond_fluents
        for i, c in enumerate(conds):
            if satisfiable(c, lo, hi, 0.001, INF):
                ftime[na + i] = 0.0
                heap.append((0.0, na + i))
                for f in cond_fluents[i]:
                    live[f] -= 1
        heapq.heapify(heap)
        cond_when = self.cond_when
        dur = {}
        pending_num = []  # actions whose numeric effects may be repeated
        num_eff, fixed_delta = self.num_eff, self.fixed_delta
        push = heapq.heappush

        def widen(i, t, rep):
            """Apply action i's numeric effects (once more) at time t: True if an interval grew."""
            effs = fixed_delta[i]
            if effs is None:
                dlo, dhi = dur[i]
                effs = [_delta(op, f, *interval(e, lo, hi, dlo, dhi)) for op, f, e in num_eff[i]]
            touched = []
            for f, kind, a, b in effs:
                if a != a or b != b or not live[f]:
                    continue  # nothing left to learn from this fluent
                if kind == 0:
                    nlo, nhi = lo[f] + a, hi[f] + b
                elif kind == 1:
                    nlo, nhi = a, b
                else:
                    nlo, nhi = -INF, INF
                if nhi > hi[f]:
                    hi[f] = nhi
                    touched.append((f, True))
                if nlo < lo[f]:
                    lo[f] = nlo
                    touched.append((f, False))
            for side in touched:
                for c in cond_when.get(side, ()):
                    if ftime[c] == INF and satisfiable(conds[c - na], lo, hi, 0.001, INF):
                        ftime[c], sup[c] = t, i
                        for g in cond_fluents[c - na]:
                            live[g] -= 1
                        if rep > 1:
                            reps[c] = rep
                        push(heap, (t, c))
            return bool(touched)

        for end_time, i, _ in running:
            te = max(0.0, end_time - now)
            for p in self.end_add[i]:
                if te < ftime[p]:
                    ftime[p], sup[p] = te, -2 - i
                    push(heap, (te, p))

        for t_lit, adds in tils:
            te = max(0.0, t_lit - now)
            for p in adds:
                if te < ftime[p]:
                    ftime[p], sup[p] = te, -2 - self.n_actions - 1
                    push(heap, (te, p))

        goal = self.goal
        goal_set = set(goal)
        users, dmin, dconst, start_add, end_add = self.users, self.dmin, self.dconst, self.start_add, self.end_add
        single = self.single
        n_act, n_group0 = self.n_actions, self.n_facts - len(self.groups)
        pop = heapq.heappop
        for i in self.no_pre:
            self._fire0(i, values, atime, dur, ftime, sup, heap, pending_num, widen)
        rounds = 1
        while True:
            left = {g for g in goal_set if ftime[g] > 0.0}
            while heap:
                t, p = pop(heap)
                if t > ftime[p]:
                    continue
                if p in left:
                    left.discard(p)
                    if not left:  # popped in time order: every goal time is now final
                        break
                for i in users[p]:
                    need[i] -= 1
                    if need[i]:
                        continue
                    if i >= n_act:  # a shared group of preconditions is complete
                        q = i - n_act + n_group0
                        if t < ftime[q]:
                            ftime[q] = t
                            push(heap, (t, q))
                        continue
                    # the action's last precondition: it fires now
                    atime[i] = t
                    d0 = dmin[i]
                    q = single[i]
                    if q >= 0:  # the fast path's commonest case: one end effect, no start effect
                        te = t + d0
                        if te < ftime[q]:
                            ftime[q] = te
                            sup[q] = i
                            push(heap, (te, q))
                        continue
                    if d0 is None:
                        d = dconst[i]
                        if d is None:
                            d = self._duration(i, values)
                        if not d:
                            continue
                        dur[i] = d
                        d0 = d[0]
                    for q in start_add[i]:
                        if t < ftime[q]:
                            ftime[q] = t
                            sup[q] = i
                            push(heap, (t, q))
                    te = t + d0
                    for q in end_add[i]:
                        if te < ftime[q]:
                            ftime[q] = te
                            sup[q] = i
                            push(heap, (te, q))
                    if num_eff[i]:
                        pending_num.append(i)
                        widen(i, te, 1)
            if all(ftime[g] < INF for g in goal) or not pending_num or rounds >= MAX_REPEATS:
                break
            rounds += 1
            changed = False
            for i in list(pending_num):
                changed |= widen(i, atime[i] + rounds * dur[i][0], rounds)
            if not changed:
                break
        if any(ftime[g] == INF for g in goal):
            return INF, INF, (), False, []
        # relaxed plan extraction
        count: dict[int, int] = {}
        expanded = set()
        seen = set()
        stack = list(goal)
        running_needed = False
        while stack:
            p = stack.pop()
            if p in seen:
                continue
            seen.add(p)
            if ftime[p] == 0.0 and sup[p] == -1:
                continue
            s = sup[p]
            if s <= -2:
                running_needed = True
                continue
            if s < 0:
                continue
            r = reps.get(p, 1)
            if count.get(s, 0) < r:
                count[s] = r
            if s not in expanded:
                expanded.add(s)
                stack.extend(self.pre[s])
        broken = set()
        for a in count:
            if self.breaks[a]:
                broken |= self.breaks[a] & atoms
        threats = self._threats(count, base, dur, ftime, sup, seen, goal_set)
        h_time = max([ftime[g] for g in goal] + [e - now for e, _, _ in running] + [0.0])
        preferred = tuple(a for a in count if atime[a] == 0.0)
        relaxed_plan = sorted(count, key=lambda a: (atime[a], a))
        return sum(count.values()) + len(broken) + threats, h_time, preferred, running_needed, relaxed_plan

    def _threats(self, count, base, dur, ftime, sup, seen, goal_set) -> int:
        """Numeric conditions true now that one relaxed-plan action's effect (at its shortest
        duration) would make false while another relaxed-plan action (or the goal) needs them:
        like goals an action deletes, each costs one more action to restore."""
        lin, pre_set = self.lin, self.pre_set
        changes: dict[int, list] = {}  # fluent -> (change, action) for each relaxed-plan action
        harm, harm_x = self.harm, self.harm_x
        for a in count:
            if not harm[a]:
                continue
            xs = harm_x[a]
            if xs is None:
                d = dur[a][0] if a in dur else (self.dmin[a] or 0.001)
                xs = [(eop, f, evaluate(e, base, d)) for eop, f, e in harm[a]]
            new: dict[int, float] = {}
            for eop, f, x in xs:
                v = new.get(f, base[f])
                new[f] = v + x if eop == "increase" else v - x if eop == "decrease" else x
            for f, v in new.items():
                if v != base[f]:
                    changes.setdefault(f, []).append((v - base[f], a))
        out = 0.0
        for c in seen:
            x = lin.get(c)
            if x is None or ftime[c] != 0.0 or sup[c] != -1 or x[0] not in changes:
                continue
            f, alpha, beta, op = x
            if c in goal_set:
                sole = None
            else:  # the relaxed-plan actions that need it
                users = [s for s in count if c in pre_set[s]]
                if not users:
                    continue
                sole = users[0] if len(users) == 1 else None
            sign = beta if op in (">=", ">") else -beta
            # the most harmful single change by another action (in the condition's terms)
            worst = min([sign * ch for ch, a in changes[f] if a != sole] + [0.0])
            if worst < 0:
                margin = (alpha + beta * base[f]) * (1 if op in (">=", ">") else -1)
                k = 1 + int(max(margin, 0.0) / -worst)  # harms it survives, plus one
                out += 1.0 / k if k <= THREAT_DEPTH else 0.0
        return out


def linear_in(e, f: int, values, duration=math.nan):
    """(alpha, beta) with e == alpha + beta * values[f] near ``values`` (for duration choice)."""
    v0 = evaluate(e, values, duration)
    bumped = list(values)
    bumped[f] = values[f] + 1.0
    return v0 - (evaluate(e, bumped, duration) - v0) * values[f], evaluate(e, bumped, duration) - v0
