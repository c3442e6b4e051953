"""Mutation testing of the core modules on a seeded sample of mutants (mutmut), outside CI.

Why: a green suite is not a protective one. mutmut changes one thing at a time in the code
(an operator, a constant, a condition) and runs the tests that call the changed function; a
mutant that no test notices marks a behaviour nothing pins down.

Each module is mutated in its own scratch copy of the tree under .mutation/<module>/, with
mutmut's test selection set to the fast test files mapped to that module (TESTS_FOR below),
so a mutant only ever runs those files (mutmut narrows further, to the tests that call the
mutated function). The sample is stratified: each module gets a share of the requested total
in proportion to its mutant count, at least MIN_PER_MODULE, drawn with a fixed seed.

    nice -n 10 python bench/mutation.py                      # seed 24, all modules: 300 asked, 331 drawn
    nice -n 15 python bench/mutation.py --module ser.vad --sample 20   # one module, for iterating

Prints the score per module and every surviving mutant with its diff; exits 1 when the goal
(>= 85 % killed overall, >= 75 % in each module) is missed. Mutants that are equivalent (the
same behaviour; no test can kill them) are listed in bench/mutation_equivalent.md with the
reason and the fingerprint of the mutant's diff, and are left out of the score only while
that fingerprint still matches (code moves mutant names: a line whose name now points at
another mutation is reported as stale and the mutant is scored like any other).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import random
import re
import shutil
import subprocess
import sys
import time
from fnmatch import fnmatch
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRATCH = REPO / ".mutation"
EQUIVALENT = REPO / "bench" / "mutation_equivalent.md"

# module -> (files mutmut mutates, fast test files that cover it)
SER = "tests/test_ser_contracts.py"  # small contracts of every ser module
FEATURES = "tests/test_planner_features.py"  # ADL, timed literals, continuous change
TESTS_FOR: dict[str, tuple[list[str], list[str]]] = {
    "ser.vad": (["ser/vad.py"],
                ["tests/test_vad.py", "tests/test_vad_reference.py", "tests/test_segment.py", SER]),
    "ser.segment": (["ser/segment.py"],
                    ["tests/test_segment.py", "tests/test_segment_properties.py", SER]),
    "ser.features": (["ser/features.py"],
                     ["tests/test_features.py", "tests/test_normalize.py", SER]),
    "ser.normalize": (["ser/normalize.py"],
                      ["tests/test_normalize.py", "tests/test_runtime.py", SER]),
    "ser.runtime": (["ser/runtime.py"], ["tests/test_runtime.py", SER]),
    "ser.recognize": (["ser/recognize.py"],
                      ["tests/test_recognize.py", SER,
                       # the stream options, and the multi-microphone streams:
                       "tests/test_pitch_rank.py::"
                       "test_stream_fuses_the_rank_at_its_weight_and_answers_with_the_members_named",
                       "tests/test_listen.py::test_multistream_keeps_each_childs_own_utterances_only"]),
    "ser.hookup": (["ser/hookup.py"], ["tests/test_hookup.py", SER]),
    "planner.pddl": (["planner/pddl/*.py"],
                     ["tests/test_pddl_parser.py", "tests/test_ground.py", FEATURES]),
    "planner.ground": (["planner/ground.py"],
                       ["tests/test_ground.py", "tests/test_search.py", "tests/test_schedule.py",
                        FEATURES]),
    "planner.search": (["planner/search/*.py"],
                       ["tests/test_search.py", "tests/test_heuristic.py", "tests/test_schedule.py",
                        "tests/test_postopt.py", "tests/test_squirrel_domain.py", FEATURES]),
    "planner.validate": (["planner/validate.py"],
                         ["tests/test_validate.py", "tests/test_squirrel_domain.py", FEATURES]),
    "planner.loop": (["planner/loop/*.py"], ["tests/test_loop.py", "tests/test_hookup.py"]),
}
# slow tests that pin nothing the fast ones miss (a librosa cross-check of 25 s)
DESELECT = ["tests/test_features.py::test_mfcc_and_centroid_agree_with_librosa"]
# functions left out of the sample, with the reason (fnmatch patterns over mutant names)
EXCLUDE = {
    "planner.loop.timeline.x_plot_timeline__mutmut_*":
        "matplotlib styling of the session plot: looked at, not asserted",
}
MIN_PER_MODULE = 15
GOAL_OVERALL, GOAL_MODULE = 0.85, 0.75
KILLED = {"killed", "timeout", "segfault"}


def _equivalent() -> dict[str, tuple[str, str]]:
    """Mutant name -> (diff fingerprint, reason), from the committed list of equivalent mutants."""
    out: dict[str, tuple[str, str]] = {}
    if EQUIVALENT.exists():
        for line in EQUIVALENT.read_text().splitlines():
            m = re.match(r"^- `([^`]+)` \[([0-9a-f]{8})\]: (.+)$", line.strip())
            if m:
                out[m.group(1)] = (m.group(2), m.group(3))
    return out



def _scratch(module: str, root: Path = SCRATCH) -> Path:
    """A fresh copy of the tree for one module, with mutmut's configuration for it."""
    paths, tests = TESTS_FOR[module]
    work = root / module
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("ser", "planner", "tests", "bench"):
        shutil.copytree(REPO / name, work / name, ignore=ignore)
    selection = tests + [f"--deselect={d}" for d in DESELECT]
    (work / "pyproject.toml").write_text(
        "[tool.mutmut]\n"
        f"source_paths = {json.dumps(['ser', 'planner'])}\n"
        f"only_mutate = {json.dumps(paths)}\n"
        f"pytest_add_cli_args_test_selection = {json.dumps(selection)}\n"
        f"pytest_add_cli_args = {json.dumps(['-p', 'no:cacheprovider', '-x', '-q'])}\n"
        'also_copy = ["bench"]\n'
        "use_git_change_detection = false\n"
    )
    return work


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)  # the scratch copy is the code under test
    env.setdefault("SER_SHARED", str(REPO.parent / "shared"))
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        env[var] = "1"  # mutmut forks per mutant; one thread each keeps forks safe and fair
    env.pop("CI", None)
    return env


GENERATE = """
from mutmut.__main__ import (copy_also_copy_files, copy_src_dir, create_mutants,
    setup_source_paths, store_lines_covered_by_tests)
from mutmut.configuration import config, get_mutants_dir
import os
config(); os.makedirs(get_mutants_dir(), exist_ok=True)
copy_src_dir(); copy_also_copy_files(); setup_source_paths(); store_lines_covered_by_tests()
create_mutants(1)
"""


def _meta(work: Path) -> dict[str, int | None]:
    """Every mutant mutmut made in this scratch copy -> its exit code (None: not run)."""
    out: dict[str, int | None] = {}
    for meta in sorted((work / "mutants").rglob("*.py.meta")):
        out.update(json.loads(meta.read_text())["exit_code_by_key"])
    return out


def _generate(work: Path) -> list[str]:
    subprocess.run([sys.executable, "-c", GENERATE], cwd=work, env=_env(), check=True,
                   stdout=subprocess.DEVNULL)
    return sorted(n for n in _meta(work) if not any(fnmatch(n, p) for p in EXCLUDE))


def _allocate(counts: dict[str, int], total: int) -> dict[str, int]:
    """Each module's share of the sample: proportional, at least MIN_PER_MODULE."""
    grand = sum(counts.values())
    share = {m: min(n, max(MIN_PER_MODULE, math.floor(total * n / grand))) for m, n in counts.items()}
    by_size = sorted(counts, key=lambda m: -counts[m])
    i = 0
    while sum(share.values()) < min(total, grand):
        m = by_size[i % len(by_size)]
        if share[m] < counts[m]:
            share[m] += 1
        i += 1
    return share


def _status(code: int | None) -> str:
    from mutmut.stats import status_by_exit_code

    return status_by_exit_code[code]


def _diff(work: Path, name: str) -> tuple[str, str]:
    """(the changed lines, for people; a fingerprint of the change with its context lines)."""
    out = subprocess.run(["mutmut", "show", name], cwd=work, env=_env(), text=True,
                         capture_output=True).stdout
    body = [ln for ln in out.splitlines() if ln[:1] in " +-" and not ln.startswith(("+++", "---"))]
    changed = " | ".join(ln.strip() for ln in body if ln[:1] in "+-")
    return changed, hashlib.sha1("\n".join(body).encode()).hexdigest()[:8]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sample", type=int, default=300, help="mutants in all (default 300)")
    ap.add_argument("--seed", type=int, default=24)
    ap.add_argument("--module", action="append", choices=sorted(TESTS_FOR),
                    help="only these modules (repeatable); the sample is then theirs alone")
    ap.add_argument("--workers", type=int, default=2, help="mutants run side by side")
    ap.add_argument("--mutant", action="append", help="run exactly these mutant names")
    ap.add_argument("--scratch", type=Path, default=SCRATCH,
                    help="where the per-module copies go (default .mutation/; one per run)")
    args = ap.parse_args(argv)
    if shutil.which("mutmut") is None:
        print("bench/mutation.py: mutmut is not installed: pip install -e '.[mutation]'",
              file=sys.stderr)
        return 2
    modules = args.module or list(TESTS_FOR)
    equivalent = _equivalent()

    t0 = time.monotonic()
    works = {m: _scratch(m, args.scratch.resolve()) for m in modules}
    names = {m: _generate(works[m]) for m in modules}
    if args.mutant:
        chosen = {m: [n for n in names[m] if n in args.mutant] for m in modules}
    else:
        share = _allocate({m: len(names[m]) for m in modules}, args.sample)
        rng = random.Random(args.seed)
        chosen = {m: sorted(rng.sample(names[m], share[m])) for m in modules}
    print(f"mutants made: {sum(map(len, names.values()))}; sampled: "
          f"{sum(map(len, chosen.values()))} (seed {args.seed})", flush=True)

    results: dict[str, dict[str, str]] = {}
    diffs: dict[str, tuple[str, str]] = {}  # name -> (changed lines, fingerprint)
    for m in modules:
        if not chosen[m]:
            continue
        print(f"--- {m}: {len(chosen[m])} mutants", flush=True)
        with open(works[m] / "mutmut.log", "w") as log:
            subprocess.run(["mutmut", "run", "--max-children", str(args.workers), *chosen[m]],
                           cwd=works[m], env=_env(), stdout=log, stderr=subprocess.STDOUT)
        codes = _meta(works[m])
        results[m] = {n: _status(codes.get(n)) for n in chosen[m]}
        for n, s in results[m].items():
            if n in equivalent or s not in KILLED:
                diffs[n] = _diff(works[m], n)
    excluded = {n for n, (_, fp) in diffs.items() if n in equivalent and fp == equivalent[n][0]}
    stale = sorted(n for n in diffs if n in equivalent and n not in excluded)

    print(f"\n{'module':18} {'sampled':>7} {'equiv':>5} {'killed':>6} {'survived':>8} {'score':>6}")
    tot_k = tot_n = 0
    ok = True
    survivors: list[tuple[str, str, str]] = []
    for m, res in results.items():
        scored = {n: s for n, s in res.items() if n not in excluded}
        k = sum(s in KILLED for s in scored.values())
        n = len(scored)
        tot_k, tot_n = tot_k + k, tot_n + n
        score = k / n if n else 1.0
        ok &= score >= GOAL_MODULE
        print(f"{m:18} {len(res):7d} {len(res) - n:5d} {k:6d} {n - k:8d} {100 * score:5.1f}%")
        survivors += [(m, name, s) for name, s in scored.items() if s not in KILLED]
    overall = tot_k / tot_n if tot_n else 1.0
    ok &= overall >= GOAL_OVERALL
    print(f"{'all':18} {sum(map(len, results.values())):7d} "
          f"{sum(map(len, results.values())) - tot_n:5d} {tot_k:6d} {tot_n - tot_k:8d} "
          f"{100 * overall:5.1f}%")
    print(f"goal: >= {100 * GOAL_OVERALL:.0f} % overall, >= {100 * GOAL_MODULE:.0f} % per module: "
          f"{'met' if ok else 'MISSED'}; {time.monotonic() - t0:.0f} s wall")
    if excluded:
        print("\nequivalent mutants left out (bench/mutation_equivalent.md):")
        for name in sorted(excluded):
            print(f"{name}\t{equivalent[name][1]}")
    if stale:
        print("\nstale equivalence lines (the name now points at another mutation; scored):")
        for name in stale:
            print(f"{name}\t[{diffs[name][1]}]\t{diffs[name][0][:300]}")
    if survivors:
        print("\nsurviving mutants (module, name, status, [fingerprint], diff):")
        for m, name, s in survivors:
            print(f"{m}\t{name}\t{s}\t[{diffs[name][1]}]\t{diffs[name][0][:300]}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
