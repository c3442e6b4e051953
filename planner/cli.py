"""``pddl-plan DOMAIN PROBLEM [--time-limit S] [--first] [--patience S] [--out PREFIX] [--json]``.

The best plan found goes to stdout in IPC format (or as one JSON object with
``--json``); statistics and each improvement (makespan, seconds) go to stderr as
they are found. The search is anytime: it stops at ``--time-limit``, once it has
proved the incumbent optimal for its own search space, or after ``--patience``
seconds without an improvement (default 3); ``--first`` stops at the first plan.
``--out PREFIX`` writes every improved plan as PREFIX.1, PREFIX.2, ... (the IPC
anytime convention); ``--seed-plan FILE`` starts from a known valid plan. Exit codes:
0 a plan was printed; 1 proved unsolvable (the search space is exhausted);
3 no plan within the time limit; 2 bad input (one line naming file:line:col);
130 interrupted (the best plan so far, if any, is still printed).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from . import __version__
from .errors import EXIT_INTERRUPTED, guard, read_source
from .ground import ground
from .pddl import load
from .plan import parse_ipc
from .search import NoPlanError, Unsolvable, plan

PATIENCE = 3.0  # seconds without an improvement after which the anytime search stops

EXIT_PLAN, EXIT_UNSOLVABLE, EXIT_TIMEOUT = 0, 1, 3


def _emit(p, as_json: bool) -> None:
    if as_json:
        steps = [{"time": s.time, "action": s.name, "args": list(s.args), "duration": s.duration}
                 for s in p.steps]
        print(json.dumps({"makespan": p.makespan, "steps": steps, "stats": p.stats}))
    else:
        sys.stdout.write(p.to_ipc())
    sys.stdout.flush()


@guard("pddl-plan")
def plan_main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="pddl-plan", description="Plan a PDDL 2.1 temporal problem: the best plan found "
        "on stdout (IPC format), statistics and each improvement on stderr.",
        epilog="exit status: 0 a plan was printed, 1 proved unsolvable, 2 bad input, "
        "3 no plan within the time limit, 130 interrupted")
    ap.add_argument("domain")
    ap.add_argument("problem")
    ap.add_argument("--time-limit", type=float, default=60.0, help="seconds (default 60)")
    ap.add_argument("--first", action="store_true", help="stop at the first plan (no anytime improvement)")
    ap.add_argument("--patience", type=float, default=PATIENCE,
                    help=f"stop after this many seconds without an improvement (default {PATIENCE:g}; 0: never)")
    ap.add_argument("--out", metavar="PREFIX", help="write each improved plan to PREFIX.1, PREFIX.2, ...")
    ap.add_argument("--seed-plan", metavar="FILE", help="a valid plan to start from and improve on")
    ap.add_argument("--json", action="store_true", help="print the plan as one JSON object")
    ap.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    domain, problem = load(args.domain, args.problem)
    seed = None
    if args.seed_plan:
        seed = parse_ipc(read_source(args.seed_plan), args.seed_plan)
    task = ground(domain, problem)
    print(f";; grounded {len(task.actions)} actions, {len(task.atoms)} atoms, {len(task.fluents)} fluents "
          f"in {time.monotonic() - t0:.2f} s", file=sys.stderr)
    best = []

    def improved(p):
        best.append(p)
        print(f";; plan {len(best)}: makespan {p.makespan:.3f}, {len(p)} actions, "
              f"at {time.monotonic() - t0:.2f} s ({p.stats.get('found_by', 'search')})",
              file=sys.stderr, flush=True)
        if args.out:
            with open(f"{args.out}.{len(best)}", "w", encoding="utf-8") as f:
                f.write(p.to_ipc())

    try:
        result = plan(task, time_limit=max(0.0, args.time_limit - (time.monotonic() - t0)),
                      anytime=not args.first, on_plan=improved, incumbent=seed,
                      patience=args.patience if args.patience > 0 else None)
    except NoPlanError as exc:
        print(f"pddl-plan: no plan: {exc.reason}: {exc}", file=sys.stderr)
        return EXIT_UNSOLVABLE if isinstance(exc, Unsolvable) else EXIT_TIMEOUT
    except KeyboardInterrupt:
        if best:
            _emit(best[-1], args.json)
        print("pddl-plan: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    if str(result.stats.get("incumbent", "")).startswith("rejected"):
        print(f"pddl-plan: {args.seed_plan}: seed plan ignored, "
              f"{result.stats['incumbent'][len('rejected: '):]}", file=sys.stderr)
    print(";; " + " ".join(f"{k}={v}" for k, v in result.stats.items()), file=sys.stderr)
    _emit(result, args.json)
    return EXIT_PLAN


if __name__ == "__main__":
    sys.exit(plan_main())
