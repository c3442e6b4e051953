"""Benchmark of the planning loop: compute per second of audio, and replan latency.

1. Three children at --speed 0 on the bundled demo sessions (the paper's
   problem): CPU time of the whole loop (recognisers, loop, planner) divided by
   the session's audio seconds (the streams run side by side, so a session of
   57 s must be handled in 57 s of one core). Goal: at most 5 % of a core.
2. Replan latency on the paper's problem: wall time from an observation that
   breaks the plan being handed to the loop until the new plan is installed
   and its due action dispatched. Scripted observations (no audio) make the
   children drift during the task; each one triggers a replan. Goal: p95 at
   most 100 ms.
3. Wall-clock pacing (moved here from the unit tests, which use a fake clock): the
   paper's problem on a WallClock at --pace-speed; the wall seconds the run takes
   against its loop seconds / speed. Goal: never ahead of the clock, and at most
   0.5 s behind it.

    python bench/bench_loop.py [--replans 40] [--skip-audio] [--pace-speed 400]

Prints a table; exits 1 when a goal is missed. Runs on one thread (set before
numpy loads); pin it to one core with ``taskset -c 0`` for the reference number.
Latency is judged on the loop's CPU time (what it takes on a core of its own),
because on a shared machine wall time mostly measures waiting for the CPU;
``--wall`` judges the wall clock instead (use it on an unshared machine).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from planner.loop import (  # noqa: E402
    EventLog,
    Loop,
    LoopConfig,
    Observation,
    SimClock,
    WallClock,
    percentile,
)
from ser import hookup  # noqa: E402

EXAMPLES = Path(hookup.__file__).resolve().parent / "assets" / "examples"
CPU_GOAL = 0.05
LATENCY_GOAL_MS = 100.0
PACE_LATE_S = 0.5


class Scripted:
    """A sensor that delivers prepared observations at their times (no audio)."""

    def __init__(self, child: str, items: list[Observation]):
        self.child = child
        self.items = sorted(items, key=lambda o: o.t)
        self.end = self.items[-1].t if self.items else 0.0
        self._t = -1.0

    @property
    def done(self) -> bool:
        return self._t >= self.end

    def poll(self, t: float) -> list:
        self._t = t
        out = []
        while self.items and self.items[0].t <= t + 1e-9:
            out.append(self.items.pop(0))
        return out


def audio_seconds(paths) -> float:
    import soundfile as sf

    return max(sf.info(str(p)).duration for p in paths)


def bench_audio(time_limit: float, chunk: float) -> dict:
    mics = {c: str(EXAMPLES / f"{c}.flac") for c in ("c1", "c2", "c3")}
    seconds = audio_seconds(mics.values())
    model = hookup.build_model(*hookup.default_files(), time_limit=time_limit)
    from ser.recognize import Recognizer

    recognizer = Recognizer.from_pretrained()
    cpu0, wall0 = time.process_time(), time.perf_counter()
    result = hookup.run_session(model, mics, speed=0, log=EventLog(), recognizer=recognizer,
                                config=LoopConfig(tick=chunk))
    cpu = time.process_time() - cpu0
    wall = time.perf_counter() - wall0
    planner = sum(result.loop.compute_cpu)
    cpu_lat = [x * 1000 for x in result.loop.latencies_cpu]
    return {"latency_cpu_p95_ms": percentile(cpu_lat, 95),
            "latency_cpu_max_ms": max(cpu_lat) if cpu_lat else float("nan"),
            "latency_wall_p95_ms": percentile([x * 1000 for x in result.loop.latencies], 95),"audio_s": seconds, "cpu_s": cpu, "wall_s": wall, "planner_s": planner,
            "sensors_s": result.loop.sensor_cpu,
            "replan_cpu_ms": [round(x * 1000) for x in result.loop.compute_cpu[1:]],
            "replans": result.summary["replan_count"],
            "completed": result.summary["completed"],
            "cpu_per_audio_s": cpu / seconds,
            "cpu_per_stream_audio_s": cpu / (3 * seconds)}


def drift_script(n: int) -> list[Scripted]:
    """Observations that each push one child's arousal away from the plan's prediction."""
    items: dict[str, list[Observation]] = {"c1": [], "c2": [], "c3": []}
    pattern = [("c2", 0.3), ("c3", 0.35), ("c1", -0.6), ("c2", 0.95), ("c3", 0.95),
               ("c1", 0.5)]
    for i in range(n):
        child, value = pattern[i % len(pattern)]
        items[child].append(Observation(5.0 + 11.0 * i, child, "arousal", value, 0.9))
    return [Scripted(c, obs) for c, obs in items.items()]


def bench_latency(n: int, time_limit: float) -> dict:
    model = hookup.build_model(*hookup.default_files(), time_limit=time_limit)
    loop = Loop(model, SimClock(), EventLog(), drift_script(n), LoopConfig(threshold=0.3))
    summary = loop.run()
    lat = [x * 1000 for x in loop.latencies]
    cpu = [x * 1000 for x in loop.latencies_cpu]
    return {"replans": len(lat), "reasons": summary["replans"],
            "p50_ms": percentile(lat, 50), "p95_ms": percentile(lat, 95),
            "max_ms": max(lat) if lat else float("nan"),
            "cpu_p50_ms": percentile(cpu, 50), "cpu_p95_ms": percentile(cpu, 95),
            "initial_plan_ms": loop.compute[0] * 1000, "completed": summary["completed"]}


def bench_pacing(speed: float, time_limit: float) -> dict:
    model = hookup.build_model(*hookup.default_files(), time_limit=time_limit)
    start = time.monotonic()
    summary = Loop(model, WallClock(speed=speed), EventLog()).run()
    wall = time.monotonic() - start
    return {"wall_s": wall, "due_s": summary["completion_time"] / speed,
            "completed": summary["completed"]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replans", type=int, default=40)
    parser.add_argument("--time-limit", type=float, default=30.0)
    parser.add_argument("--skip-audio", action="store_true")
    parser.add_argument("--chunk", type=float, default=0.1,
                        help="seconds of audio per microphone read (ser-loop --chunk)")
    parser.add_argument("--wall", action="store_true",
                        help="judge latency by wall clock (on an unshared core) instead of CPU time")
    parser.add_argument("--pace-speed", type=float, default=400.0,
                        help="WallClock speed of the pacing check (0 skips it)")
    args = parser.parse_args()
    ok = True
    rows = []
    if not args.skip_audio:
        a = bench_audio(args.time_limit, args.chunk)
        good = a["cpu_per_audio_s"] <= CPU_GOAL
        ok &= good
        rows.append((f"loop CPU per second of session audio (3 children, chunk {args.chunk:g} s)",
                     f"{100 * a['cpu_per_audio_s']:.2f} % of a core", f"<= {100 * CPU_GOAL:.0f} %",
                     "ok" if good else "MISSED"))
        rows.append(("  per second of one stream's audio", f"{100 * a['cpu_per_stream_audio_s']:.2f} %",
                     "", ""))
        own = a["cpu_s"] - a["planner_s"] - a["sensors_s"]
        rows.append(("  split: recognisers / planner / loop itself",
                     f"{a['sensors_s']:.2f} / {a['planner_s']:.2f} / {own:.2f} s CPU", "", ""))
        rows.append(("  session", f"{a['audio_s']:.1f} s audio, {a['cpu_s']:.2f} s CPU "
                     f"(planner {a['planner_s']:.2f} s CPU, {a['replans']} replans), "
                     f"completed={a['completed']}", "", ""))
        good = a["latency_cpu_p95_ms"] <= LATENCY_GOAL_MS
        ok &= good
        rows.append(("replan latency p95 in the demo session, CPU time",
                     f"{a['latency_cpu_p95_ms']:.1f} ms (max {a['latency_cpu_max_ms']:.0f})",
                     f"<= {LATENCY_GOAL_MS:.0f} ms", "ok" if good else "MISSED"))
        rows.append(("  planner CPU per replan in the session (ms)",
                     " ".join(str(x) for x in a["replan_cpu_ms"]), "", ""))
    lat = bench_latency(args.replans, args.time_limit)
    gate = "p95_ms" if args.wall else "cpu_p95_ms"
    good = lat[gate] <= LATENCY_GOAL_MS
    ok &= good
    rows.append(("replan latency p95, CPU time (observation -> plan dispatched)",
                 f"{lat['cpu_p95_ms']:.1f} ms", f"<= {LATENCY_GOAL_MS:.0f} ms",
                 ("ok" if good else "MISSED") if gate == "cpu_p95_ms" else ""))
    rows.append(("replan latency p95, wall clock", f"{lat['p95_ms']:.1f} ms",
                 f"<= {LATENCY_GOAL_MS:.0f} ms" if args.wall else "(info)",
                 ("ok" if good else "MISSED") if gate == "p95_ms" else ""))
    rows.append(("  p50 CPU / p50 wall / max wall",
                 f"{lat['cpu_p50_ms']:.1f} / {lat['p50_ms']:.1f} / {lat['max_ms']:.1f} ms", "", ""))
    rows.append(("  replans measured", f"{lat['replans']} {lat['reasons']}", "", ""))
    rows.append(("  initial plan (not a replan)", f"{lat['initial_plan_ms']:.1f} ms", "", ""))
    if args.pace_speed > 0:
        pace = bench_pacing(args.pace_speed, args.time_limit)
        late = pace["wall_s"] - pace["due_s"]
        good = pace["completed"] and -0.01 <= late <= PACE_LATE_S
        ok &= good
        rows.append((f"wall-clock pacing at {args.pace_speed:g}x (wall s - loop s / speed)",
                     f"{late:+.3f} s ({pace['wall_s']:.2f} s wall)",
                     f"0..{PACE_LATE_S:g} s", "ok" if good else "MISSED"))
    width = max(len(r[0]) for r in rows)
    print(f"{'measure':<{width}}  {'value':<28} {'goal':<10} status")
    for name, value, goal, status in rows:
        print(f"{name:<{width}}  {value:<28} {goal:<10} {status}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
