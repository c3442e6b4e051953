"""`ser-loop`: the robot's planning loop, fed live by each child's microphone.

Each ``--mic CHILD=FILE`` is replayed as that child's lapel microphone through
the streaming recogniser; utterance arousal estimates update the child's
``arousal`` fluent and the planner replans when the children drift from what
the plan predicted. ``--demo`` runs the paper's problem on the bundled clips.
Exit status: 0 task completed, 1 not completed, 2 bad input, 130 interrupted.
"""

from __future__ import annotations

import os

# The loop's numpy work is many small products per tick; a BLAS thread pool only spins on
# them (measured: 19 s instead of 2.4 s of CPU for the demo). Set before numpy loads;
# the user's own settings win.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from ser.cli.common import add_common, check_plot_path  # noqa: E402
from ser.errors import EXIT_INTERRUPTED, InputError, cli_guard  # noqa: E402
from ser.heap import retain_freed_memory  # noqa: E402

COMMAND = "ser-loop"
EXAMPLES = Path(__file__).resolve().parent.parent / "assets" / "examples"
DEMO_MICS = {"c1": "c1.flac", "c2": "c2.flac", "c3": "c3.flac"}


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog=COMMAND,
        description="Run the emotion-aware planning loop on children's microphone recordings.")
    parser.add_argument("--domain", help="PDDL domain (default: the paper's squirrel_emotion)")
    parser.add_argument("--problem", help="PDDL problem (default: the paper's problem)")
    parser.add_argument("--mic", action="append", default=[], metavar="CHILD=FILE",
                        help="one child's microphone recording (repeat per child)")
    parser.add_argument("--observations", action="append", default=[],
                        metavar="CHILD=FILE.jsonl",
                        help="recorded observations of another sensor (faces, pose): JSON "
                             "lines {t, fluent, value, confidence}")
    parser.add_argument("--speed", type=float, default=None, metavar="X",
                        help="1 real time (default), 10 ten times faster, 0 as fast as "
                             "possible (the default with --demo)")
    parser.add_argument("--log", metavar="EVENTS.jsonl", help="write every event, as it happens")
    parser.add_argument("--plot", metavar="TIMELINE.png",
                        help="draw pleasure/arousal/dominance, observations, replans, actions")
    parser.add_argument("--fail", action="append", default=[], metavar="ACTION@TIME",
                        help="inject a failure of ACTION (name or full label) at TIME seconds")
    parser.add_argument("--seed", type=int, default=0, metavar="N",
                        help="recorded in the log; the loop and the planner draw nothing at "
                             "random, so a run is fixed by its files and speed")
    parser.add_argument("--demo", action="store_true",
                        help="the paper's problem with the bundled recordings of c1, c2, c3")
    parser.add_argument("--threshold", type=float, default=0.3,
                        help="|observed - predicted| arousal that triggers a replan (0.3)")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S",
                        help="planner time limit per replan (default 30 s at --speed 0, where "
                             "a run must not depend on the machine's speed, else 5 s)")
    parser.add_argument("--chunk", type=float, default=0.1, metavar="S",
                        help="seconds of audio per microphone read, one per tick of the loop (0.1)")
    parser.add_argument("--max-time", type=float, default=3600.0, metavar="S",
                        help="stop the loop at S seconds of its clock (3600)")
    parser.add_argument("--keep-offset", type=float, default=None, metavar="F",
                        help="keep this share (0-1) of each child's offset from all the "
                             "children's pooled statistics, against the one-class trap "
                             "(default: the model's, 0)")
    parser.add_argument("--quiet", action="store_true", help="print only the summary")
    parser.add_argument("--timing", action="store_true",
                        help="add wall-clock planner times to the log (no longer reproducible)")
    add_common(parser, "exit status: 0 task completed, 1 not completed (the planner proved "
                       "that no plan exists, or --max-time), 2 bad input, 130 interrupted")
    args = parser.parse_args(argv)
    if args.speed is None:
        args.speed = 0.0 if args.demo else 1.0
    if args.time_limit is None:
        args.time_limit = 30.0 if args.speed == 0 else 5.0
    if args.speed < 0:
        parser.error("--speed must be 0 or more")
    if not args.demo and not args.mic and not args.observations:
        parser.error("give at least one --mic CHILD=FILE (or --observations), or --demo")
    if args.threshold <= 0 or args.time_limit <= 0 or args.max_time <= 0:
        parser.error("--threshold, --time-limit and --max-time must be positive")
    if not 0.01 <= args.chunk <= 5.0:
        parser.error("--chunk must lie between 0.01 and 5 seconds")
    return args


def _narrate(event: dict) -> None:
    """One readable line for the events a person watching the loop cares about."""
    t, kind = event["t"], event["type"]
    head = f"[{t:8.2f} s]"
    child = event.get("child", "")
    if kind == "observation":
        if "p_high" in event:
            line = (f"{child} utterance {event['start']:.1f}-{event['end']:.1f} s: "
                    f"{event['label']} (p_high {event['p_high']:.2f}) -> {event['fluent']} "
                    f"{event['belief']:+.2f}")
        else:
            line = (f"{child} {event['fluent']} observed {event['value']:+.2f} (confidence "
                    f"{event['confidence']:.2f}) -> {event['belief']:+.2f}")
        if event.get("predicted") is not None:
            line += f" (plan expected {event['predicted']:+.2f})"
    elif kind == "replan":
        why = event["reason"]
        if event.get("condition"):
            why += f": {event.get('action')} needs {event['condition']}"
        elif event.get("error") is not None:
            why += f": {child} off by {event['error']:.2f}"
        line = (f"plan v{event['version']} ({why}): {event['steps']} actions, "
                f"task done at {event['makespan']:.1f} s")
    elif kind == "dispatch":
        line = f"start {event['action']} [{event['duration']:g} s]"
    elif kind in ("action_failed", "action_aborted", "blocked"):
        line = f"{kind.replace('_', ' ')}: {event['action']} ({event.get('why') or event.get('condition')})"
    elif kind in ("stream_lost", "estimate_stale"):
        line = f"{child} {kind.replace('_', ' ')}" + (f": {event['why']}" if "why" in event else
                                                       f" (confidence {event['confidence']:.2f})")
    elif kind == "no_plan":
        line = f"no plan ({event['why']}): {event['then']} {event.get('action') or ''}".rstrip()
    elif kind in ("goal_reached", "interrupted", "stopped"):
        line = kind.replace("_", " ") + (f": {event['why']}" if "why" in event else "")
    else:
        return
    print(f"{head} {line}", flush=True)


def print_summary(summary: dict, out=None) -> None:
    out = out or sys.stdout
    print("\nchild  utterances  high %  low %  pleasure  arousal  dominance  stream", file=out)
    for child, c in summary["children"].items():
        pad = "  ".join(f"{c.get(k, float('nan')):+8.2f}" for k in ("pleasure", "arousal",
                                                                    "dominance"))
        print(f"{child:<6} {c.get('utterances', 0):>10}  {c.get('high_pct', 0):6.1f}  "
              f"{c.get('low_pct', 0):5.1f}  {pad}  {'lost' if c['lost'] else 'live'}", file=out)
    reasons = {k: v for k, v in summary["replans"].items() if k != "initial"}
    text = ", ".join(f"{k} {v}" for k, v in reasons.items()) or "none"
    print(f"replans: {summary['replan_count']} ({text}); plan versions {summary['plan_versions']}; "
          f"actions dispatched {summary['dispatched']}, failed {summary['failed']}", file=out)
    if summary["completed"]:
        print(f"task completed at {summary['completion_time']:.3f} s", file=out)
    elif summary.get("unsolvable"):
        print("task not completed: the planner proved that no plan reaches the goal "
              "(see the log's no_plan event)", file=out)
    else:
        print("task not completed" + (" (interrupted)" if summary["interrupted"] else ""),
              file=out)


class _StopFlag:
    """SIGINT / SIGTERM handler: the first signal asks the loop to stop at its next
    step (a flag, so it cannot be lost inside library code); a second one raises."""

    def __init__(self):
        self.requested = False

    def __call__(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


@cli_guard(COMMAND)
def main(argv: list[str] | None = None) -> int:
    args = _parse_args(argv)
    check_plot_path(args.plot)
    retain_freed_memory()
    from planner.ground import GroundingError
    from planner.loop import EventLog, LoopConfig
    from planner.pddl import PDDLError
    from ser import hookup

    default_domain, default_problem = hookup.default_files()
    domain = Path(args.domain) if args.domain else default_domain
    problem = Path(args.problem) if args.problem else default_problem
    mics = hookup.parse_mics(args.mic)
    if args.demo:
        for child, name in DEMO_MICS.items():
            mics.setdefault(child, str(EXAMPLES / name))
    observations = hookup.parse_mics(args.observations, "--observations")
    for child, path in [*mics.items(), *observations.items()]:
        if not Path(path).is_file():
            raise InputError(path, f"no such file (sensor of {child})")
    try:
        model = hookup.build_model(domain, problem, time_limit=args.time_limit)
    except PDDLError as exc:  # its message starts with file:line:col
        where, sep, what = str(exc).partition(": ")
        raise InputError(where, what) if sep else InputError(problem, str(exc)) from None
    except GroundingError as exc:
        raise InputError(problem, f"cannot be grounded: {exc}") from None
    log = EventLog(args.log, timing=args.timing)
    if not args.quiet:
        log.subscribe(_narrate)
    stop = _StopFlag()
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        result = hookup.run_session(
            model, mics, speed=args.speed, log=log, failures=args.fail,
            observation_files=observations,
            config=LoopConfig(tick=args.chunk, threshold=args.threshold,
                              max_time=args.max_time),
            meta={"seed": args.seed, "domain": domain.name, "problem": problem.name,
                  "mics": {c: Path(p).name for c, p in sorted(mics.items())},
                  "speed": args.speed, "chunk": args.chunk},
            should_stop=lambda: stop.requested, keep_offset=args.keep_offset)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        log.close()
    print_summary(result.summary)
    if args.plot:
        from planner.loop.timeline import plot_timeline

        plot_timeline(result.log.events, args.plot)
        print(f"timeline: {args.plot}")
    if result.summary["interrupted"]:
        return EXIT_INTERRUPTED
    return 0 if result.summary["completed"] else 1


if __name__ == "__main__":
    sys.exit(main())
