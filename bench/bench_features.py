"""Feature extraction speed over all three corpora: real-time factor per core.

    python bench/bench_features.py [--limit N] [--goal 0.003] [--default-allocator]

Loads every file of data_manifests/{ravdess,emodb,emovo}.jsonl (16 kHz mono,
through the project's loader; loading is not timed), then times
``ser.features.extract`` alone in CPU seconds of this process with BLAS and
OpenMP pinned to one thread, so the number is per core and does not depend
on how busy the shared machine is. Prints a table; exits 1 if any corpus's
RTF (CPU seconds / audio seconds) exceeds the goal (issue 3: 0.003).

The project's commands (ser-train, ser-eval, the protocols) keep freed memory
for reuse (``ser.heap``), and so does this bench; ``--default-allocator``
measures glibc's default policy instead, which returns memory to the kernel
after each file and page-faults it back in for the next (CPU seconds include
the kernel's).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from ser import features, heap, manifest  # noqa: E402
from ser.features import _load_audio  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--limit", type=int, default=0, help="files per corpus (0: all)")
    p.add_argument("--goal", type=float, default=0.003)
    p.add_argument("--default-allocator", action="store_true",
                   help="do not keep freed memory (glibc's default policy)")
    args = p.parse_args()
    kept = False if args.default_allocator else heap.retain_freed_memory()
    rows_out = []
    total_audio = total_cpu = 0.0
    for corpus in ("ravdess", "emodb", "emovo"):
        path = REPO / "data_manifests" / f"{corpus}.jsonl"
        rows = manifest.read(path)
        if args.limit:
            rows = rows[: args.limit]
        paths = manifest.resolve_all(rows, path)
        audio = [_load_audio(p) for p in paths]
        seconds = sum(len(y) for y in audio) / features.SR
        start = time.process_time()
        for y in audio:
            features.extract(y)
        cpu = time.process_time() - start
        rows_out.append((corpus, len(audio), seconds, cpu, cpu / seconds))
        total_audio += seconds
        total_cpu += cpu
    print(f"freed memory kept for reuse: {'yes' if kept else 'no'}")
    print(f"{'corpus':<10}{'files':>7}{'audio_s':>10}{'cpu_s':>9}{'rtf':>9}   goal <= {args.goal}")
    for corpus, n, seconds, cpu, rtf in rows_out:
        print(f"{corpus:<10}{n:>7}{seconds:>10.1f}{cpu:>9.2f}{rtf:>9.4f}")
    print(f"{'all':<10}{sum(r[1] for r in rows_out):>7}{total_audio:>10.1f}{total_cpu:>9.2f}"
          f"{total_cpu / total_audio:>9.4f}")
    missed = [r[0] for r in rows_out if r[4] > args.goal]
    if missed:
        print(f"FAIL: RTF above {args.goal} for {', '.join(missed)}")
        return 1
    print("OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
