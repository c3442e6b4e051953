"""Benchmark of `ser-infer`: real-time factor, cold start, streaming latency, memory.

Goals (issue 4), each a row of the table; exit status 1 when one is missed:
- end-to-end real-time factor <= 0.005 on one core, one thread, 10-minute recording;
- cold start: `ser-infer` on a 3 s file within 0.5 s wall clock (issue 22; was 1.0),
  peak RSS < 400 MB;
- streaming latency: <= 20 ms of compute from the segmenter closing an utterance
  to its result (95th percentile and maximum reported);
- memory flat in file length: a 2-hour file peaks within 20 MB of a 10-minute one.

Recordings are built from real RAVDESS sentences (../shared/corpora) separated by
0.3-3 s pauses, under a steady low noise floor and written to a temporary folder. `--quick` skips the
2-hour file (memory row compares 10 with 30 minutes instead); `--cold-start` measures only
the cold start (the `ser-infer` found on PATH: run it from a fresh venv's bin to time an install).

    python bench/bench_infer.py [--quick | --cold-start] [--data-root ../shared/corpora]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf

REPO = Path(__file__).resolve().parent.parent
SR = 16000
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def build_recording(corpus: Path, minutes: float, out: Path, seed: int = 0) -> Path:
    """Real sentences with pauses, written block by block (memory flat while writing)."""
    sys.path.insert(0, str(REPO))
    from ser import audio

    rng = np.random.default_rng(seed)
    clips = sorted(corpus.glob("Actor_0[1-4]/*.flac"))
    cache = [audio.load(p) for p in clips[:48]]
    total = int(minutes * 60 * SR)
    written = 0
    with sf.SoundFile(out, "w", SR, 1, subtype="PCM_16") as f:
        while written < total:
            gap = np.zeros(int(rng.uniform(0.3, 3.0) * SR), np.float32)
            clip = cache[int(rng.integers(len(cache)))]
            block = np.concatenate([gap, clip])[: total - written]
            block = block + rng.normal(0, 1e-4, len(block)).astype(np.float32)  # steady room noise
            f.write(block)
            written += len(block)
    return out


def run_measured(cmd: list[str], env: dict | None = None) -> tuple[float, float, str]:
    """Wall seconds, peak RSS (MB) and stdout of one child process."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, **(env or {})})
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd} failed: {err.decode()[-500:]}")
    return wall, _peak_rss_mb(err), out.decode()


def _peak_rss_mb(stderr: bytes) -> float:
    for line in stderr.decode().splitlines():
        if line.startswith("PEAK_RSS_KB "):
            return int(line.split()[1]) / 1024
    return float("nan")


PROBE = r"""
import resource, sys, time
t0 = time.process_time()
from ser.recognize import Recognizer
rec = Recognizer.from_pretrained()
t1 = time.process_time()
r = rec.recognize_file(sys.argv[1])
t2 = time.process_time()
print(f"{t1 - t0:.4f} {t2 - t1:.4f} {r.duration:.3f} {len(r.utterances)}")
print("PEAK_RSS_KB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)
"""


def pinned(cmd: list[str]) -> list[str]:
    return (["taskset", "-c", "0"] if shutil.which("taskset") else []) + cmd


def bench_rtf(path: Path) -> tuple[float, float, float]:
    """Median CPU seconds per audio second of recognize_file (one core, one thread)."""
    runs = []
    for _ in range(3):
        _, rss, out = run_measured(pinned([sys.executable, "-c", PROBE, str(path)]), ONE_THREAD)
        load_s, compute_s, duration, _ = out.split()
        runs.append((float(compute_s) / float(duration), rss, float(load_s)))
    runs.sort()
    return runs[1]


def bench_cold_start(path: Path) -> tuple[float, float]:
    """The installed `ser-infer` command itself: median wall time, worst peak RSS (kernel rusage)."""
    exe = shutil.which("ser-infer")
    cmd = [exe, str(path)] if exe else [sys.executable, "-m", "ser.cli.infer", str(path)]
    walls, rsss = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        walls.append(time.perf_counter() - t0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise RuntimeError(f"{cmd} exited {proc.returncode}")
        rsss.append(usage.ru_maxrss / 1024)
    return statistics.median(walls), max(rsss)


LATENCY_PROBE = r"""
import json, sys, time
from ser import audio
from ser.recognize import Recognizer, StreamRecognizer
rec = Recognizer.from_pretrained()
stream = rec.stream()
timings = []
original = StreamRecognizer._classify_utterance
def timed(self, u):
    t0 = time.process_time()
    out = original(self, u)
    timings.append((time.process_time() - t0) / max(1, len(out)))
    return out
StreamRecognizer._classify_utterance = timed
for chunk in audio.FileSource(sys.argv[1], chunk_seconds=0.1):
    stream.push(chunk)
stream.flush()
print(json.dumps(timings))
"""


def bench_latency(path: Path) -> tuple[float, float, int]:
    """CPU from the segmenter closing an utterance to its result (features + LSTM),
    per utterance, streaming 100 ms chunks in a one-core, one-thread process."""
    _, _, out = run_measured(pinned([sys.executable, "-c", LATENCY_PROBE, str(path)]), ONE_THREAD)
    ms = np.array(json.loads(out)) * 1000
    return float(np.percentile(ms, 95)), float(ms.max()), len(ms)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="30-minute instead of 2-hour memory file")
    ap.add_argument("--data-root", default=os.environ.get("SER_DATA_ROOT", REPO.parent / "shared" / "corpora"))
    ap.add_argument("--json", action="store_true", help="also print the rows as JSON")
    ap.add_argument("--cold-start", action="store_true", help="only the cold start rows")
    args = ap.parse_args()
    corpus = Path(args.data_root) / "ravdess"
    if not corpus.is_dir():
        print(f"bench_infer: {corpus}: corpus not found", file=sys.stderr)
        return 2
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ten = build_recording(corpus, 0.5 if args.cold_start else 10, tmp / "ten.wav")
        three = tmp / "three.wav"
        y, _ = sf.read(ten, frames=3 * SR, dtype="float32")
        sf.write(three, y, SR)

        if not args.cold_start:
            rtf, rss_ten, load_s = bench_rtf(ten)
            rows.append(("end-to-end RTF, 10 min, 1 core", f"{rtf:.5f}", "<= 0.005", rtf <= 0.005))
        wall, rss = bench_cold_start(three)
        rows.append(("cold start wall, 3 s file (s)", f"{wall:.3f}", "<= 0.5", wall <= 0.5))
        rows.append(("cold start peak RSS (MB)", f"{rss:.0f}", "< 400", rss < 400))
        if not args.cold_start:
            p95, worst, n = bench_latency(ten)
            rows.append((f"stream latency p95, {n} utts (ms)", f"{p95:.1f}", "<= 20", p95 <= 20))
            rows.append(("stream latency max (ms)", f"{worst:.1f}", "(info)", True))
            long_minutes = 30 if args.quick else 120
            long = build_recording(corpus, long_minutes, tmp / "long.wav", seed=1)
            _, rss_long, _ = run_measured(pinned([sys.executable, "-c", PROBE, str(long)]), ONE_THREAD)
            delta = rss_long - rss_ten
            rows.append((f"peak RSS {long_minutes} min - 10 min (MB)", f"{delta:+.1f}", "<= 20",
                         delta <= 20))
            rows.append(("model + VAD load CPU (s)", f"{load_s:.3f}", "(info)", True))
    width = max(len(r[0]) for r in rows)
    print(f"{'measure':<{width}}  {'value':>9}  {'goal':>8}  ok")
    for name, value, goal, ok in rows:
        print(f"{name:<{width}}  {value:>9}  {goal:>8}  {'yes' if ok else 'NO'}")
    if args.json:
        print(json.dumps([dict(zip(("measure", "value", "goal", "ok"), r)) for r in rows]))
    return 0 if all(r[3] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
