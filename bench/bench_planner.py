"""Planner benchmark: the paper's problem, generated problems, IPC-2002 coverage, replanning.

Every plan is checked by ``planner.validate`` and, when VAL's binary (``validate``
or ``Validate``) is on PATH, by VAL too (``-t 0.001``, the planner's epsilon);
a disagreement is a missed goal. Goals (exit 1 when one is missed):

- the paper's problem solved (first plan) and validated within 1 s; anytime (as
  ``pddl-plan`` runs by default) its makespan no worse than 536.016;
- generated paper-style problems (default 3-12 toys x 3-5 children x 1-2 boxes,
  seeds 1-7), 30 s each, anytime with a constructive plan as the first incumbent
  (the shorter of the generator's witness and ``handover_plan``, the recipe in which
  children hand toys over; ``--from-scratch``: neither): the makespan <= the witness's
  on every one, on average <= 0.92 x; each row's note gives the witness, the ratio
  and a cheap lower bound (the task actions in sequence and the repairs the
  pleasure drift forces, ``pleasure_floor``); generated
  unsolvable ones reported unsolvable;
- paper-style 12 toys x 5 children, seeds 1-7, from scratch: the first plan (grounding
  included, as ``pddl-plan --first``) within 5 s, valid (CPU seconds; ``--wall``: wall clock);
- the same with every social action at one fixed duration (25-30 s, by seed;
  default 3-12 toys x 3 and 5 children): each solved within 30 s; with POPF or OPTIC
  on PATH, the makespan within 2 % of the best valid plan either prints in 30 s;
- IPC-2002 temporal domains, instances 1-20, 60 s each (``pddl-plan`` as users
  run it: anytime, default patience): every plan valid (coverage and makespans are
  reported); when POPF or OPTIC is on PATH (``popf``/``popf3-clp``,
  ``optic``/``optic-clp``), each runs on the same instances and limit, its plans
  checked by VAL: coverage at least each one's per domain, makespan sum over the
  instances all solve no worse than the better one's;
- replanning from a mid-execution state of the paper's problem within 100 ms.
- the modelling features beyond PDDL 2.1's core (ADL conditions and conditional
  effects, timed initial literals, at start/at end duration constraints, linear
  continuous change: ``tests/pddl_features``, and the generator's continuous PAD
  variant, 3 and 4 toys, 3 children): every solvable problem solved within
  10 s with a valid plan, the unsolvable one reported unsolvable; with VAL, its
  verdicts and ours agree on each plan and on ``--feature-mutants`` mutants of it.

    python bench/bench_planner.py            # everything (IPC part: up to 2 h)
    python bench/bench_planner.py --quick    # a subset: IPC instances 1-3, 20 s each
    python bench/bench_planner.py --only-references --reference-cache refs.json  # POPF/OPTIC once
    python bench/bench_planner.py --only-ipc --reference-cache refs.json        # then reuse them

OPTIC is anytime and uses the whole limit on every instance (2 h for 120 at 60 s):
the cache keeps reference runs between calls; their plans are checked again each time.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from planner.domains.squirrel_emotion import generate as gen  # noqa: E402
from planner.domains.squirrel_emotion.handover import handover_plan  # noqa: E402
from planner.ground import ground  # noqa: E402
from planner.pddl import parse_domain, parse_problem  # noqa: E402
from planner.plan import Plan, Step, parse_ipc  # noqa: E402
from planner.search import NoPlanError, Unsolvable, plan  # noqa: E402
from planner.state import State  # noqa: E402
from planner.validate import validate  # noqa: E402

SQUIRREL = REPO / "planner" / "domains" / "squirrel_emotion"
FEATURES = REPO / "tests" / "pddl_features"
FEATURE_UNSOLVABLE = {"tils-closed"}
CONTINUOUS_SQUIRREL = [(3, 3, 1), (4, 3, 2), (4, 3, 3)]  # (toys, children, seed); session 220 s per toy
PDDL_ROOT = Path(os.environ.get("SER_SHARED", REPO.parent / "shared")) / "pddl" / "ipc-2002"
IPC_DOMAINS = ["driverlog-time-simple-automatic", "driverlog-time-automatic",
               "satellite-time-simple-automatic", "satellite-time-automatic",
               "zenotravel-time-simple-automatic", "zenotravel-time-automatic"]
GENERATED = "3,6,9,12:3-5:1-2:1-7"  # toys : children : boxes : seeds
FIXED = "3,6,9,12:3,5:1:1"  # the fixed-duration problems (social actions 25-30 s)
PLANNER_FILES = ["pddl", "ground.py", "task.py", "state.py", "search", "plan.py", "cli.py", "errors.py"]


# ------------------------------------------------------------------ checking


def val_binary() -> str | None:
    return shutil.which("validate") or shutil.which("Validate")


def run_val(val: str, domain: Path, problem: Path, plan_text: str) -> tuple[bool, float | None]:
    """VAL's verdict on ``plan_text`` (exit 0 and 'Plan valid') and its 'Final value'."""
    with tempfile.NamedTemporaryFile("w", suffix=".plan", delete=False) as f:
        f.write(plan_text)
    try:
        r = subprocess.run([val, "-t", "0.001", str(domain), str(problem), f.name],
                           capture_output=True, text=True, timeout=120)
        final = re.search(r"Final value:\s*([-+0-9.eE]+)", r.stdout)
        return r.returncode == 0 and "Plan valid" in r.stdout, float(final.group(1)) if final else None
    finally:
        os.unlink(f.name)


def mutations(plan_text: str, n: int, rng: random.Random) -> list[str]:
    """``n`` randomly broken variants: shifted time, dropped step, changed duration, swap."""
    lines = [ln for ln in plan_text.splitlines() if ln.strip()]
    out = []
    for _ in range(n):
        ls = list(lines)
        i = rng.randrange(len(ls))
        t, rest = ls[i].split(":", 1)
        kind = rng.choice(["shift", "drop", "duration", "swap", "nudge"])
        if kind == "drop" and len(ls) > 1:
            del ls[i]
        elif kind == "duration" and "[" in rest:
            head, d = rest.rsplit("[", 1)
            ls[i] = f"{t}:{head}[{float(d.rstrip(']')) * rng.choice([0.5, 0.9, 1.1, 2.0]):.3f}]"
        elif kind == "nudge" and "[" in rest:  # a duration just across a bound
            head, d = rest.rsplit("[", 1)
            ls[i] = f"{t}:{head}[{max(0.001, float(d.rstrip(']')) + rng.choice([-1, -0.01, -0.002, 0.002, 0.01, 1])):.3f}]"
        elif kind == "swap" and len(ls) > 1:
            j = rng.randrange(len(ls))
            ti, tj = ls[i].split(":", 1)[0], ls[j].split(":", 1)[0]
            ls[i], ls[j] = tj + ":" + ls[i].split(":", 1)[1], ti + ":" + ls[j].split(":", 1)[1]
        else:
            ls[i] = f"{max(0.0, float(t) + rng.choice([-5, -1, -0.001, 0.0005, 1, 5])):.4f}:{rest}"
        out.append("\n".join(ls) + "\n")
    return out


@dataclass
class Checker:
    """Validates with ours and VAL, counting agreement on plans and on mutants."""

    val: str | None
    n_mutants: int
    agree: int = 0
    disagree: int = 0
    ours_ok: int = 0
    val_ok: int = 0
    metrics: int = 0  # valid plans whose :metric value was compared with VAL's

    def check(self, domain_path: Path, problem_path: Path, domain, problem, plan_text: str,
              rng: random.Random) -> tuple[bool, str]:
        ours = validate(domain, problem, plan_text)
        note = "" if ours.valid else ours.failure
        if not self.val:
            return ours.valid, note
        theirs, final = run_val(self.val, domain_path, problem_path, plan_text)
        self._count(ours.valid, theirs)
        if theirs != ours.valid:
            note = f"VAL says {'valid' if theirs else 'invalid'}; ours: {note or 'valid'}"
        elif theirs and ours.metric is not None and final is not None:
            self.metrics += 1
            if abs(ours.metric - final) > 1e-3 * max(1.0, abs(final)):
                self.disagree += 1
                note = f"metric: ours {ours.metric:.6g}, VAL {final:.6g}"
        for mutant in mutations(plan_text, self.n_mutants, rng):
            self._count(validate(domain, problem, mutant).valid,
                        run_val(self.val, domain_path, problem_path, mutant)[0], mutant)
        return ours.valid and theirs and not note, note

    def _count(self, ours: bool, theirs: bool, mutant: str | None = None) -> None:
        self.ours_ok += ours
        self.val_ok += theirs
        if ours == theirs:
            self.agree += 1
        else:
            self.disagree += 1
            if mutant is not None:
                print(f"  ! disagreement on a mutant (ours {ours}, VAL {theirs}):\n{mutant}",
                      file=sys.stderr)


# ------------------------------------------------------------------ sections


@dataclass
class Row:
    section: str
    name: str
    status: str
    seconds: float
    makespan: float | None
    goal: str
    ok: bool
    note: str = ""
    ratio: float | None = None  # planner / witness makespan (generated problems)
    bound: float | None = None  # lower bound / witness makespan


def _load(domain_path: Path, problem_path: Path):
    domain = parse_domain(domain_path.read_text(), str(domain_path))
    return domain, parse_problem(problem_path.read_text(), str(problem_path), domain)


def bench_paper(checker: Checker, rng) -> tuple[Row, Plan | None]:
    dp, pp = SQUIRREL / "domain.pddl", SQUIRREL / "problem.pddl"
    t0 = time.perf_counter()
    domain, problem = _load(dp, pp)
    try:
        p = plan(ground(domain, problem), time_limit=1.0)
    except NoPlanError as exc:
        return Row("paper", "paper problem", type(exc).__name__, time.perf_counter() - t0, None,
                   "<= 1 s", False), None
    valid = validate(domain, problem, p)
    seconds = time.perf_counter() - t0
    ok, note = checker.check(dp, pp, domain, problem, p.to_ipc(), rng)
    return Row("paper", "paper problem (solve+validate)", "valid" if ok else "INVALID", seconds,
               valid.makespan, "<= 1 s", ok and seconds <= 1.0, note), p


PAPER_MAKESPAN = 536.016  # the planner's makespan on the paper's problem before post-optimisation


def bench_paper_anytime(checker: Checker, rng) -> Row:
    """The paper's problem as ``pddl-plan`` solves it by default (anytime, default patience)."""
    from planner.cli import PATIENCE

    dp, pp = SQUIRREL / "domain.pddl", SQUIRREL / "problem.pddl"
    domain, problem = _load(dp, pp)
    t0 = time.perf_counter()
    p = plan(ground(domain, problem), time_limit=60.0, anytime=True, patience=PATIENCE)
    seconds = time.perf_counter() - t0
    ok, note = checker.check(dp, pp, domain, problem, p.to_ipc(), rng)
    return Row("paper", "paper problem (anytime)", "valid" if ok else "INVALID", seconds, p.makespan,
               f"<= {PAPER_MAKESPAN}", ok and p.makespan <= PAPER_MAKESPAN + 1e-6, note)


def task_floor(toys: int) -> float:
    """A cheap lower bound on a generated problem's makespan: every action holds ``not_busy``,
    so the task actions run one after another; each toy needs classify, pickup (or kid_give)
    and tidy, and a move into its own waypoint, and some move must reach a box."""
    d = gen.TASK_DURATIONS
    return toys * (d["classify"] + d["pickup"] + d["tidy"] + d["move"]) + d["move"]


def pleasure_floor(inst: gen.Instance) -> float:
    """A tighter lower bound: the task actions plus the repairs the pleasure drift forces.

    Relaxations only: ``kid_give`` needs the helper's dominance <= 0.7 and dominance
    only rises (by 0.3 per help), so child c helps at most k_c times; G = min(toys,
    sum k_c) helps at best. A toy not handed over needs a move into its own waypoint
    and one into a box's; every toy needs classify and tidy, each pickup or help 60 s.
    Before the last task action (a tidy) starts, each child's pleasure must have been
    lifted by the drift of the task time before it (helps do not drift), less 0.3 per
    help of its own, at 0.02 per social second at best; helps go where they save most.
    """
    t, rate = gen.TASK_DURATIONS, gen.TASK_PLEASURE_RATE
    gain = t["kid_give"] * 0.005
    cap = 1 - gain
    k = {c: (int((cap - d) / 0.3 + 1e-9) + 1 if d <= cap + 1e-9 else 0) for c, (_, _, d) in inst.children.items()}
    toys = len(inst.toys)
    helps = min(toys, sum(k.values()))
    task = toys * (t["classify"] + t["pickup"] + t["tidy"] + t["move"]) + (toys - helps) * t["move"]
    drift = rate * (task - helps * t["kid_give"] - t["tidy"])
    need = {c: max(0.0, drift - p) for c, (p, _, _) in inst.children.items()}
    left = helps
    for c in sorted(need, key=lambda c: -need[c]):  # each help lifts its helper by ``gain``
        use = min(k[c], left, int(math.ceil(need[c] / gain - 1e-9)))
        need[c] = max(0.0, need[c] - gain * use)
        left -= use
    return task + sum(need.values()) / gen.RATE["++"]


def bench_generated(checker: Checker, rng, sizes, limit: float, tmp: Path, patience: float | None,
                    seeded: bool = True) -> list[Row]:
    """Each problem: the anytime planner (a constructive incumbent when ``seeded``) against the
    generator's witness; the note holds witness, ratio and the task floor."""
    rows = []
    for toys, children, boxes, seed, unsolvable in sizes:
        dt, pt = gen.generate(toys, children, boxes, seed, unsolvable)
        name = f"t{toys} c{children} b{boxes} s{seed}" + (" unsolvable" if unsolvable else "")
        dp, pp = tmp / f"gen_{toys}_{children}_{seed}_d.pddl", tmp / f"gen_{toys}_{children}_{seed}_p.pddl"
        dp.write_text(dt)
        pp.write_text(pt)
        domain, problem = _load(dp, pp)
        wtext = gen.witness_plan(gen.instance(toys, children, boxes, seed, unsolvable))
        witness = validate(domain, problem, wtext)
        baseline = f"witness {witness.makespan:.3f}" if witness.valid else "no witness"
        incumbent = parse_ipc(wtext) if seeded and witness.valid else None
        if seeded and not unsolvable:  # the handover recipe's plan, when valid and shorter
            htext = handover_plan(gen.instance(toys, children, boxes, seed))
            hand = validate(domain, problem, htext) if htext else None
            if hand is not None and hand.valid and (incumbent is None or hand.makespan < witness.makespan):
                incumbent = parse_ipc(htext)
                baseline += f" handover {hand.makespan:.3f}"
        t0 = time.perf_counter()
        try:
            task = ground(domain, problem)  # grounding counts against the limit, as in pddl-plan
            p = plan(task, time_limit=max(0.1, limit - (time.perf_counter() - t0)), anytime=True,
                     patience=patience, incumbent=incumbent)
        except Unsolvable:
            s = time.perf_counter() - t0
            _add(rows, Row("generated", name, "unsolvable", s, None, f"<= {limit:g} s",
                            unsolvable and s <= limit + 1.0))
            continue
        except NoPlanError as exc:
            _add(rows, Row("generated", name, type(exc).__name__.lower(), time.perf_counter() - t0,
                            None, f"<= {limit:g} s", False, baseline))
            continue
        s = time.perf_counter() - t0
        ok, note = checker.check(dp, pp, domain, problem, p.to_ipc(), rng)
        goal = "<= witness"
        if witness.valid:
            ratio = p.makespan / witness.makespan
            floor = max(task_floor(toys), pleasure_floor(gen.instance(toys, children, boxes, seed, unsolvable)))
            baseline += (f" ratio {ratio:.3f} floor {floor:.1f} "
                         f"first {p.stats.get('first_plan_s', '-')} s by {p.stats.get('found_by')}")
            ok = ok and p.makespan <= witness.makespan + 1e-6
        row = Row("generated", name, "valid" if ok else "INVALID", s, p.makespan, goal,
                  ok and s <= limit + 1.0 and not unsolvable, note or baseline)
        row.ratio = ratio if witness.valid else None
        row.bound = floor / witness.makespan if witness.valid else None
        _add(rows, row)
    return rows


#: the fixed-duration problems' goal: the makespan within this factor of the best reference's
FIXED_FACTOR = 1.02


def bench_fixed(checker: Checker, rng, sizes, limit: float, tmp: Path, patience: float | None) -> list[Row]:
    """Generated problems with every social action at one fixed duration (25-30 s by seed):
    the ground POPF and OPTIC handle. Anytime from scratch (no witness applies). When
    POPF or OPTIC is on PATH, each runs on the same problem and limit; its last plan counts
    when VAL (else ours) accepts it, and the planner's makespan must be within 2 % of the
    best one's."""
    rows = []
    refs = reference_planners()
    print("fixed-duration: reference planners " + (", ".join(f"{n} {p}" for n, p in refs.items()) if refs
          else "none on PATH (popf / popf3-clp, optic / optic-clp): no side-by-side comparison"),
          file=sys.stderr)
    for toys, children, boxes, seed, _ in sizes:
        social = 25 + seed % 6
        dt, pt = gen.generate(toys, children, boxes, seed, social_duration=social)
        name = f"t{toys} c{children} b{boxes} s{seed} social={social}"
        dp, pp = tmp / f"fix_{toys}_{children}_{seed}_d.pddl", tmp / f"fix_{toys}_{children}_{seed}_p.pddl"
        dp.write_text(dt)
        pp.write_text(pt)
        domain, problem = _load(dp, pp)
        t0 = time.perf_counter()
        try:
            task = ground(domain, problem)
            p = plan(task, time_limit=max(0.1, limit - (time.perf_counter() - t0)), anytime=True,
                     patience=patience)
        except NoPlanError as exc:
            _add(rows, Row("fixed-duration", name, type(exc).__name__.lower(), time.perf_counter() - t0,
                           None, f"<= {limit:g} s", False))
            continue
        s = time.perf_counter() - t0
        ok, note = checker.check(dp, pp, domain, problem, p.to_ipc(), rng)
        theirs = {}
        for ref, binary in refs.items():
            text, _ = run_reference(binary, dp, pp, limit)
            if text is None:
                theirs[ref] = "no plan"
                continue
            good = run_val(checker.val, dp, pp, text)[0] if checker.val else validate(domain, problem, text).valid
            theirs[ref] = parse_ipc(text).makespan if good else "invalid"
        made = [v for v in theirs.values() if not isinstance(v, str)]
        best = min(made) if made else None
        within = best is None or p.makespan <= best * FIXED_FACTOR + 1e-6
        refs_note = " ".join(f"{n} {v if isinstance(v, str) else f'{v:.3f}'}" for n, v in theirs.items())
        if best is not None:
            refs_note += f" ratio to best {p.makespan / best:.3f}"
        _add(rows, Row("fixed-duration", name, "valid" if ok else "INVALID", s, p.makespan,
                       f"<= {limit:g} s" + (f", <= {FIXED_FACTOR:g} x ref" if best is not None else ""),
                       ok and s <= limit + 1.0 and within,
                       note or f"first {p.stats.get('first_plan_s', '-')} s {refs_note}".rstrip()))
    return rows


FIRST = "12:5:1:1-7"  # paper-style problems whose first plan is timed
FIRST_LIMIT = 5.0


def bench_first(checker: Checker, rng, sizes, tmp: Path, limit: float = FIRST_LIMIT, wall: bool = False) -> list[Row]:
    """Paper-style problems (free social durations) from scratch, as ``pddl-plan --first``
    runs them: grounding plus the search's first plan within ``limit`` s, the plan valid.

    Judged on the CPU seconds (what it takes on a core of its own: on a shared machine the
    wall clock mostly measures waiting, as in bench_loop), ``wall``: on the wall clock.
    """
    rows = []
    for toys, children, boxes, seed, _ in sizes:
        dt, pt = gen.generate(toys, children, boxes, seed)
        name = f"t{toys} c{children} b{boxes} s{seed}"
        dp, pp = tmp / f"first_{toys}_{children}_{seed}_d.pddl", tmp / f"first_{toys}_{children}_{seed}_p.pddl"
        dp.write_text(dt)
        pp.write_text(pt)
        domain, problem = _load(dp, pp)
        t0, c0 = time.perf_counter(), time.process_time()
        goal = f"<= {limit:g} s" + ("" if wall else " cpu")
        try:  # the search goes on past the limit (wall clock), so that a miss says by how much
            p = plan(ground(domain, problem), time_limit=12 * limit)
        except NoPlanError as exc:
            _add(rows, Row("first plan", name, type(exc).__name__.lower(), time.perf_counter() - t0, None,
                           goal, False, f"cpu {time.process_time() - c0:.2f} s"))
            continue
        s, cpu = time.perf_counter() - t0, time.process_time() - c0
        ok, note = checker.check(dp, pp, domain, problem, p.to_ipc(), rng)
        _add(rows, Row("first plan", name, "valid" if ok else "INVALID", s, p.makespan, goal,
                       ok and (s if wall else cpu) <= limit,
                       note or f"cpu {cpu:.2f} s, expanded {p.stats.get('expanded')}"))
    return rows


def generated_sizes(spec: str) -> list[tuple]:
    """``TOYS:CHILDREN:BOXES:SEEDS`` with comma lists and a-b ranges, e.g. ``3,6,9,12:3-5:1-2:1-7``."""
    def nums(x):
        out = []
        for part in x.split(","):
            a, _, b = part.partition("-")
            out += list(range(int(a), int(b or a) + 1))
        return out
    toys, children, boxes, seeds = (nums(x) for x in spec.split(":"))
    return [(t, c, b, s, False) for t in toys for c in children for b in boxes for s in seeds]


def _solve_ipc(dp: Path, pp: Path, limit: float):
    t0 = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-m", "planner.cli", str(dp), str(pp),
                            "--json", "--time-limit", str(limit)], capture_output=True,
                           text=True, timeout=limit + 60, cwd=REPO)
    except subprocess.TimeoutExpired:
        return None, time.perf_counter() - t0
    return r, time.perf_counter() - t0


#: reference planners, each under the names its builds use; called when on PATH
REFERENCES = {"popf": ("popf", "popf3-clp", "popf2"), "optic": ("optic", "optic-clp", "optic-cplex")}
_PLAN_LINE = re.compile(r"^\s*\d+(\.\d+)?\s*:\s*\([^()]*\)\s*\[\s*\d+(\.\d+)?\s*\]\s*$")


def reference_planners() -> dict[str, str]:
    found = {}
    for name, binaries in REFERENCES.items():
        for b in binaries:
            path = shutil.which(b)
            if path:
                found[name] = path
                break
    return found


def run_reference(binary: str, dp: Path, pp: Path, limit: float) -> tuple[str | None, float]:
    """The last complete plan a reference planner printed within ``limit`` s (None if none)."""
    t0 = time.perf_counter()
    try:
        r = subprocess.run([binary, str(dp), str(pp)], capture_output=True, text=True, timeout=limit)
        out = r.stdout
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode(errors="replace") if isinstance(exc.stdout, bytes) else (exc.stdout or "")
    groups, current = [], []
    for line in out.splitlines():
        if _PLAN_LINE.match(line):
            current.append(line.strip())
        elif current:
            groups.append(current)
            current = []
    if current:
        groups.append(current)
    return ("\n".join(groups[-1]) + "\n" if groups else None), time.perf_counter() - t0


def bench_references(checker: Checker, rng, instances, limit: float, refs: dict[str, str],
                     cache: Path | None = None) -> list[Row]:
    """POPF / OPTIC on the same IPC instances; a plan counts when VAL (else ours) accepts it.

    ``cache``: a JSON file of earlier runs (planner binary, instance, limit -> plan text and
    seconds); a run found there is not repeated (the reference planners do not change),
    but its plan is checked again."""
    rows = []
    memo = json.loads(cache.read_text()) if cache is not None and cache.exists() else {}
    for name, binary in refs.items():
        for dom in IPC_DOMAINS:
            for i in instances:
                dp, pp = PDDL_ROOT / dom / "domain.pddl", PDDL_ROOT / dom / "instances" / f"instance-{i}.pddl"
                if not pp.exists():
                    continue
                key = f"{binary} {dom} {i} {limit:g}"
                if key in memo:
                    text, s = memo[key]
                else:
                    text, s = run_reference(binary, dp, pp, limit)
                    if cache is not None:
                        memo[key] = [text, s]
                        cache.write_text(json.dumps(memo, indent=0))
                if text is None:
                    _add(rows, Row(f"{dom} [{name}]", f"instance-{i}", "no plan", s, None, "(ref)", True))
                    continue
                if checker.val:
                    ok = run_val(checker.val, dp, pp, text)[0]
                else:
                    domain, problem = _load(dp, pp)
                    ok = validate(domain, problem, text).valid
                _add(rows, Row(f"{dom} [{name}]", f"instance-{i}", "valid" if ok else "invalid", s,
                               parse_ipc(text).makespan, "(ref)", True))
    return rows


def compare_references(rows: list[Row], refs: dict[str, str]) -> list[Row]:
    """Per domain: coverage against each reference's, makespan sum on commonly solved instances."""
    missed = []
    for dom in IPC_DOMAINS:
        ours = {r.name: r.makespan for r in rows if r.section == dom and r.status == "valid"}
        if not any(r.section == dom for r in rows):
            continue
        theirs = {n: {r.name: r.makespan for r in rows if r.section == f"{dom} [{n}]" and r.status == "valid"}
                  for n in refs}
        common = set(ours).intersection(*theirs.values()) if theirs else set()
        sums = {n: sum(t[k] for k in common) for n, t in theirs.items()}
        mine = sum(ours[k] for k in common)
        cov = " ".join(f"{n} {len(t)}" for n, t in theirs.items())
        print(f"vs references {dom:34} coverage ours {len(ours)} {cov}; makespan sum on {len(common)} "
              f"common: ours {mine:.1f} " + " ".join(f"{n} {v:.1f}" for n, v in sums.items()))
        if any(len(ours) < len(t) for t in theirs.values()):
            missed.append(Row(dom, "coverage vs references", "lower", 0, None, ">= each", False))
        if sums and mine > min(sums.values()) + 1e-6:
            missed.append(Row(dom, "makespan sum vs references", "longer", 0, None, "<= best", False))
    return missed


def bench_ipc(checker: Checker, rng, instances, limit: float, jobs: int = 1) -> list[Row]:
    """Each instance planned by ``pddl-plan`` (anytime, default patience) in a subprocess
    (``jobs`` at once)."""
    from concurrent.futures import ThreadPoolExecutor

    todo = [(dom, i, PDDL_ROOT / dom / "domain.pddl", PDDL_ROOT / dom / "instances" / f"instance-{i}.pddl")
            for dom in IPC_DOMAINS for i in instances]
    todo = [t for t in todo if t[3].exists()]
    rows = []
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(_solve_ipc, dp, pp, limit) for _, _, dp, pp in todo]
        for (dom, i, dp, pp), fut in zip(todo, futures):
            r, s = fut.result()
            if r is None:
                _add(rows, Row(dom, f"instance-{i}", "killed", s, None, "valid", True))
                continue
            if r.returncode != 0 or not r.stdout.strip():
                status = {1: "unsolvable", 3: "timeout", 2: "input error"}.get(r.returncode, f"rc {r.returncode}")
                tail = r.stderr.strip().splitlines()[-1:] if r.stderr.strip() else []
                _add(rows, Row(dom, f"instance-{i}", status, s, None, "valid",
                               r.returncode in (1, 3), " ".join(tail)[:80]))
                continue
            data = json.loads(r.stdout)
            p = Plan([Step(st["time"], st["action"], tuple(st["args"]), st["duration"]) for st in data["steps"]])
            domain, problem = _load(dp, pp)
            ok, note = checker.check(dp, pp, domain, problem, p.to_ipc(), rng)
            _add(rows, Row(dom, f"instance-{i}", "valid" if ok else "INVALID", s, p.makespan,
                           "valid", ok, note))
    return rows


def bench_replan(checker: Checker, rng, paper_plan: Plan | None) -> list[Row]:
    """Cut the paper's plan (an action running), replan; again after c1's arousal is seen low.

    The executed prefix plus the new plan is validated as one plan (by VAL too); with
    the observation it is validated by ours with the observation injected (VAL has no
    such input).
    """
    dp, pp = SQUIRREL / "domain.pddl", SQUIRREL / "problem.pddl"
    domain, problem = _load(dp, pp)
    task = ground(domain, problem)
    if paper_plan is None:
        paper_plan = plan(task, time_limit=5.0)
    steps = sorted(paper_plan.steps, key=lambda s: s.time)
    rows = []
    for frac in (0.3, 0.5, 0.7):
        cut = paper_plan.makespan * frac
        started = [s for s in steps if s.time <= cut]
        state = State.initial(task)
        for s in started:
            state = state.advance(task, s.time).start(task, s.name, s.args, s.duration, s.time)
        state = state.advance(task, cut)
        running = len(state.running)
        t0 = time.perf_counter()
        try:
            rest = plan(task, state=state, time_limit=1.0)
        except NoPlanError as exc:
            _add(rows, Row("replan", f"at {cut:.0f} s", type(exc).__name__, time.perf_counter() - t0,
                            None, "<= 0.1 s", False))
            continue
        s = time.perf_counter() - t0
        whole = Plan(started + list(rest.steps))
        ok, note = checker.check(dp, pp, domain, problem, whole.to_ipc(), rng)
        _add(rows, Row("replan", f"at {cut:.0f} s ({running} running)", "valid" if ok else "INVALID",
                        s, whole.makespan, "<= 0.1 s", ok and s <= 0.1, note))
        # the loop's case: c1's arousal observed low; the new plan must repair c1 first
        low = state.set_fluent(("arousal", "c1"), -0.3)
        t0 = time.perf_counter()
        try:
            after = plan(task, state=low, time_limit=1.0)
        except NoPlanError as exc:
            _add(rows, Row("replan", f"at {cut:.0f} s, c1 arousal -0.3", type(exc).__name__,
                            time.perf_counter() - t0, None, "<= 0.1 s", False))
            continue
        s = time.perf_counter() - t0
        # the whole execution (prefix, the observation, the new plan) checked by ours
        whole = Plan(started + list(after.steps))
        check = validate(domain, problem, whole.to_ipc(), observations=[(cut, ("arousal", "c1"), -0.3)])
        social = [st.name for st in sorted(after.steps, key=lambda x: x.time) if st.args == ("c1",)]
        _add(rows, Row("replan", f"at {cut:.0f} s, c1 arousal -0.3", "valid" if check.valid else "INVALID",
                        s, whole.makespan, "<= 0.1 s", check.valid and s <= 0.1,
                        (",".join(social[:3]) or "no c1 action") if check.valid else check.failure))
    return rows


def bench_features(checker: Checker, rng, n_mutants: int, limit: float = 10.0) -> list[Row]:
    """Each feature problem planned (first plan) and cross-checked, with more mutants."""
    rows: list[Row] = []
    saved, checker.n_mutants = checker.n_mutants, n_mutants
    tmp = tempfile.TemporaryDirectory()
    cases = [(pp.stem, FEATURES / f"{pp.stem.split('-')[0]}-domain.pddl", pp)
             for pp in sorted(FEATURES.glob("*-*.pddl")) if not pp.name.endswith("-domain.pddl")]
    for toys, children, seed in CONTINUOUS_SQUIRREL:  # the generator's continuous PAD variant
        dt, pt = gen.generate(toys, children, 1, seed=seed, continuous=True)
        stem = Path(tmp.name) / f"cont_{toys}_{children}_{seed}"
        dp, pp = stem.with_suffix(".d.pddl"), stem.with_suffix(".p.pddl")
        dp.write_text(dt)
        pp.write_text(pt)
        cases.append((f"squirrel-continuous t{toys} c{children} s{seed}", dp, pp))
    try:
        for name, dp, pp in cases:
            domain, problem = _load(dp, pp)
            t0 = time.perf_counter()
            try:
                p = plan(ground(domain, problem), time_limit=limit)
            except NoPlanError as exc:
                s = time.perf_counter() - t0
                expected = name in FEATURE_UNSOLVABLE and isinstance(exc, Unsolvable)
                _add(rows, Row("features", name, type(exc).__name__, s, None, "unsolvable"
                               if name in FEATURE_UNSOLVABLE else f"<= {limit:g} s", expected))
                continue
            s = time.perf_counter() - t0
            ok, note = checker.check(dp, pp, domain, problem, p.to_ipc(), rng)
            if name in FEATURE_UNSOLVABLE:
                ok, note = False, "a plan for an unsolvable problem"
            _add(rows, Row("features", name, "valid" if ok else "INVALID", s, p.makespan,
                           f"<= {limit:g} s", ok and s <= limit, note))
    finally:
        checker.n_mutants = saved
        tmp.cleanup()
    return rows


def count_lines(paths: list[Path]) -> int:
    n = 0
    for root in paths:
        for f in [root] if root.is_file() else sorted(root.rglob("*.py")):
            for line in f.read_text().splitlines():
                s = line.strip()
                if s and not s.startswith("#"):
                    n += 1
    return n


# ------------------------------------------------------------------ report


HEADER = f"{'section':34} {'problem':34} {'status':12} {'seconds':>8} {'makespan':>10} {'goal':>9}  ok"


def row_text(r: Row) -> str:
    ms = "-" if r.makespan is None else f"{r.makespan:.3f}"
    return (f"{r.section:34} {r.name:34} {r.status:12} {r.seconds:8.3f} {ms:>10} {r.goal:>9}  "
            f"{'yes' if r.ok else 'NO'}{'  ' + r.note if r.note else ''}")


def _add(rows: list[Row], row: Row) -> None:
    """Keep ``row`` and show it at once on stderr (long runs report as they go)."""
    rows.append(row)
    print(row_text(row), file=sys.stderr, flush=True)


def print_table(rows: list[Row]) -> None:
    print(HEADER)
    for r in rows:
        print(row_text(r))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="IPC instances 1-3 at 20 s, fewer generated problems")
    ap.add_argument("--ipc-limit", type=float, help="seconds per IPC instance (default 60, quick 20)")
    ap.add_argument("--instances", type=str, help="IPC instances, e.g. 1-20 or 1,2,5")
    ap.add_argument("--no-ipc", action="store_true")
    ap.add_argument("--only-ipc", action="store_true", help="just the IPC coverage part")
    ap.add_argument("--jobs", type=int, default=1, help="IPC instances planned at once")
    ap.add_argument("--reference-cache", type=Path, metavar="FILE",
                    help="JSON file of POPF/OPTIC runs: reused when present, extended when not")
    ap.add_argument("--only-references", action="store_true",
                    help="IPC part: just the reference planners (e.g. to fill --reference-cache)")
    ap.add_argument("--mutants", type=int, default=4, help="mutated plans per plan compared with VAL")
    ap.add_argument("--feature-mutants", type=int, default=40,
                    help="mutated plans per feature-test plan compared with VAL (default 40)")
    ap.add_argument("--only-features", action="store_true", help="just the modelling-feature part")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--generated", help=f"generated problems TOYS:CHILDREN:BOXES:SEEDS (default {GENERATED})")
    ap.add_argument("--gen-limit", type=float, default=30.0, help="seconds per generated problem (default 30)")
    ap.add_argument("--patience", type=float, default=10.0,
                    help="stop a generated problem after this long without improvement (default 10; 0: never)")
    ap.add_argument("--fixed", help=f"fixed-duration problems TOYS:CHILDREN:BOXES:SEEDS (default {FIXED})")
    ap.add_argument("--no-fixed", action="store_true", help="skip the fixed-duration problems")
    ap.add_argument("--first", help=f"problems whose first plan is timed, TOYS:CHILDREN:BOXES:SEEDS "
                    f"(default {FIRST}, goal <= {FIRST_LIMIT:g} s)")
    ap.add_argument("--no-first", action="store_true", help="skip timing the first plans")
    ap.add_argument("--wall", action="store_true",
                    help="judge the first plans on the wall clock, not on CPU seconds (an unshared machine)")
    ap.add_argument("--from-scratch", action="store_true",
                    help="generated problems without a constructive plan as the first incumbent")
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    val = val_binary()
    checker = Checker(val, args.mutants)
    print(f"VAL: {val} -t 0.001" if val else "VAL: not on PATH ('validate' / 'Validate'); "
          "plans are checked by planner.validate only")
    rows: list[Row] = []
    refs: dict[str, str] = {}
    ref_rows: list[Row] = []
    if args.only_features:
        args.only_ipc = args.no_ipc = True
    if args.only_references:
        args.only_ipc = True
    paper_row, paper_plan = bench_paper(checker, rng)
    if not args.only_ipc:
        rows.append(paper_row)
        _add(rows, bench_paper_anytime(checker, rng))
    features_ran = not args.only_ipc or args.only_features
    if features_ran:
        rows += bench_features(checker, rng, args.feature_mutants)
    spec = args.generated or ("3,6,12:3,5:1-2:1" if args.quick else GENERATED)
    sizes = generated_sizes(spec) + [(4, 3, 1, 1, True), (12, 5, 2, 2, True)]
    if not args.only_ipc and not args.only_features:
        with tempfile.TemporaryDirectory() as tmp:
            rows += bench_generated(checker, rng, sizes, args.gen_limit, Path(tmp),
                                    args.patience if args.patience > 0 else None, not args.from_scratch)
            if not args.no_first:
                rows += bench_first(checker, rng, generated_sizes(args.first or ("12:5:1:1-2" if args.quick
                                                                                 else FIRST)), Path(tmp),
                                    wall=args.wall)
            if not args.no_fixed:
                rows += bench_fixed(checker, rng, generated_sizes(args.fixed or ("3,12:3,5:1:1" if args.quick
                                                                                 else FIXED)),
                                    args.gen_limit, Path(tmp), args.patience if args.patience > 0 else None)
        rows += bench_replan(checker, rng, paper_plan)
    if not args.no_ipc:
        if not PDDL_ROOT.exists():
            print(f"{PDDL_ROOT} is missing: IPC part skipped", file=sys.stderr)
        else:
            spec = args.instances or ("1-3" if args.quick else "1-20")
            if "-" in spec:
                a, b = spec.split("-")
                instances = list(range(int(a), int(b) + 1))
            else:
                instances = [int(x) for x in spec.split(",")]
            limit = args.ipc_limit or (20.0 if args.quick else 60.0)
            if not args.only_references:
                rows += bench_ipc(checker, rng, instances, limit, args.jobs)
            refs = reference_planners()
            if refs:
                print("reference planners: " + ", ".join(f"{n} {p}" for n, p in refs.items()))
                ref_rows = bench_references(checker, rng, instances, limit, refs, args.reference_cache)
            else:
                print("reference planners: none on PATH (popf / popf3-clp, optic / optic-clp): "
                      "no side-by-side comparison")
                ref_rows = []
    print_table(rows)
    print()
    ratios = [r.ratio for r in rows if r.ratio is not None]
    if ratios:
        mean = sum(ratios) / len(ratios)
        print(f"generated: planner/witness makespan mean {mean:.3f} over {len(ratios)} problems "
              f"(goal <= 0.92), max {max(ratios):.3f} (goal <= 1)"
              + ("" if not args.from_scratch else "; planner from scratch"))
        bounds = [r.bound for r in rows if r.bound is not None]
        print(f"generated: lower bound/witness mean {sum(bounds) / len(bounds):.3f} (no plans can average "
              f"below it on these problems)")
        if mean > 0.92:
            rows.append(Row("generated", "mean ratio to witness", f"{mean:.3f}", 0, None, "<= 0.92", False))
    ipc = [r for r in rows if r.section in IPC_DOMAINS]
    for dom in IPC_DOMAINS:
        mine = [r for r in ipc if r.section == dom]
        if mine:
            solved = [r for r in mine if r.status == "valid"]
            print(f"coverage {dom:34} {len(solved):2d}/{len(mine)}")
    if not args.no_ipc and PDDL_ROOT.exists() and refs:
        rows += compare_references(rows + ref_rows, refs)
    planner_loc = count_lines([REPO / "planner" / f for f in PLANNER_FILES])
    print(f"planner lines of code (non-blank, non-comment; {', '.join(PLANNER_FILES)}): {planner_loc}")
    print(f"validator lines of code (planner/validate.py): {count_lines([REPO / 'planner' / 'validate.py'])}")
    if val:
        total = checker.agree + checker.disagree
        print(f"validator vs VAL: {checker.agree}/{total} verdicts agree "
              f"(plans, {checker.n_mutants} mutants each"
              f"{f' and {args.feature_mutants} of each feature plan' if features_ran else ''}; ours valid {checker.ours_ok}, VAL valid {checker.val_ok}); "
              f"metric values compared on {checker.metrics} plans")
    missed = [r for r in rows if not r.ok] + ([Row("val", "agreement", "", 0, None, "", False)]
                                               if checker.disagree else [])
    print("all goals met" if not missed else f"{len(missed)} goal(s) missed")
    return 0 if not missed else 1


if __name__ == "__main__":
    sys.exit(main())
