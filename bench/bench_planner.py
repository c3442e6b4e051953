"""Planner benchmark: the paper's problem, generated problems, IPC-2002 coverage, replanning.

Every plan is checked by ``planner.validate`` and, when VAL's binary (``validate``
or ``Validate``) is on PATH, by VAL too (``-t 0.001``, the planner's epsilon);
a disagreement is a missed goal. Goals (exit 1 when one is missed):

- the paper's problem solved (first plan) and validated within 1 s;
- generated problems up to 12 toys and 5 children solved within 30 s each,
  generated unsolvable ones reported unsolvable;
- IPC-2002 temporal domains, instances 1-20, 60 s each: every plan valid
  (coverage and makespans are reported);
- replanning from a mid-execution state of the paper's problem within 100 ms;
- the modelling features beyond PDDL 2.1's core (ADL conditions and conditional
  effects, timed initial literals, at start/at end duration constraints, linear
  continuous change: ``tests/pddl_features``, and the generator's continuous PAD
  variant, 3 and 4 toys, 3 children): every solvable problem solved within
  10 s with a valid plan, the unsolvable one reported unsolvable; with VAL, its
  verdicts and ours agree on each plan and on ``--feature-mutants`` mutants of it.

    python bench/bench_planner.py            # everything (IPC part: up to 2 h)
    python bench/bench_planner.py --quick    # a subset: IPC instances 1-3, 20 s each
"""

from __future__ import annotations

import argparse
import json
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
from planner.ground import ground  # noqa: E402
from planner.pddl import parse_domain, parse_problem  # noqa: E402
from planner.plan import Plan, Step  # noqa: E402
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


def bench_generated(checker: Checker, rng, sizes, limit: float, tmp: Path) -> list[Row]:
    rows = []
    for toys, children, boxes, seed, unsolvable in sizes:
        dt, pt = gen.generate(toys, children, boxes, seed, unsolvable)
        name = f"t{toys} c{children} b{boxes} s{seed}" + (" unsolvable" if unsolvable else "")
        dp, pp = tmp / f"gen_{toys}_{children}_{seed}_d.pddl", tmp / f"gen_{toys}_{children}_{seed}_p.pddl"
        dp.write_text(dt)
        pp.write_text(pt)
        domain, problem = _load(dp, pp)
        witness = validate(domain, problem, gen.witness_plan(gen.instance(toys, children, boxes, seed, unsolvable)))
        baseline = f"witness plan {witness.makespan:.0f} s" if witness.valid else "no witness"
        t0 = time.perf_counter()
        try:
            p = plan(ground(domain, problem), time_limit=limit)
        except Unsolvable:
            s = time.perf_counter() - t0
            _add(rows, Row("generated", name, "unsolvable", s, None, f"<= {limit:g} s",
                            unsolvable and s <= limit))
            continue
        except NoPlanError as exc:
            _add(rows, Row("generated", name, type(exc).__name__.lower(), time.perf_counter() - t0,
                            None, f"<= {limit:g} s", False, baseline))
            continue
        s = time.perf_counter() - t0
        ok, note = checker.check(dp, pp, domain, problem, p.to_ipc(), rng)
        _add(rows, Row("generated", name, "valid" if ok else "INVALID", s, p.makespan,
                        f"<= {limit:g} s", ok and s <= limit and not unsolvable, note or baseline))
    return rows


def _solve_ipc(dp: Path, pp: Path, limit: float):
    t0 = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-m", "planner.cli", str(dp), str(pp), "--first",
                            "--json", "--time-limit", str(limit)], capture_output=True,
                           text=True, timeout=limit + 60, cwd=REPO)
    except subprocess.TimeoutExpired:
        return None, time.perf_counter() - t0
    return r, time.perf_counter() - t0


def bench_ipc(checker: Checker, rng, instances, limit: float, jobs: int = 1) -> list[Row]:
    """Each instance planned by ``pddl-plan --first`` in a subprocess (``jobs`` at once)."""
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
    ap.add_argument("--mutants", type=int, default=4, help="mutated plans per plan compared with VAL")
    ap.add_argument("--feature-mutants", type=int, default=40,
                    help="mutated plans per feature-test plan compared with VAL (default 40)")
    ap.add_argument("--only-features", action="store_true", help="just the modelling-feature part")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    val = val_binary()
    checker = Checker(val, args.mutants)
    print(f"VAL: {val} -t 0.001" if val else "VAL: not on PATH ('validate' / 'Validate'); "
          "plans are checked by planner.validate only")
    rows: list[Row] = []
    if args.only_features:
        args.only_ipc = args.no_ipc = True
    paper_row, paper_plan = bench_paper(checker, rng)
    if not args.only_ipc:
        rows.append(paper_row)
    features_ran = not args.only_ipc or args.only_features
    if features_ran:
        rows += bench_features(checker, rng, args.feature_mutants)
    sizes = [(3, 3, 1, 1, False), (6, 4, 2, 1, False), (12, 5, 2, 1, False), (4, 3, 1, 1, True)]
    if not args.quick:
        sizes = [(3, 3, 1, 1, False), (6, 3, 1, 2, False), (6, 4, 2, 1, False), (9, 4, 2, 3, False),
                 (9, 5, 3, 4, False), (12, 3, 2, 5, False), (12, 5, 2, 1, False), (12, 5, 3, 6, False),
                 (4, 3, 1, 1, True), (12, 5, 2, 2, True)]
    if not args.only_ipc and not args.only_features:
        with tempfile.TemporaryDirectory() as tmp:
            rows += bench_generated(checker, rng, sizes, 30.0, Path(tmp))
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
            rows += bench_ipc(checker, rng, instances, limit, args.jobs)
    print_table(rows)
    print()
    ipc = [r for r in rows if r.section in IPC_DOMAINS]
    for dom in IPC_DOMAINS:
        mine = [r for r in ipc if r.section == dom]
        if mine:
            solved = [r for r in mine if r.status == "valid"]
            print(f"coverage {dom:34} {len(solved):2d}/{len(mine)}")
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
