"""`ser-infer`: arousal per utterance for audio files, with the shipped default model.

Output formats are a contract read by other tools:
- default: a table per file and a summary line (share of high / low arousal);
- ``--json``: one object per file per line (``error`` objects for failures);
- ``--csv``: one row per utterance, ``file,start,end,arousal,p_high``.

Exit status: 0 every file done, 2 bad input (an argument, or any file: each gets one
line on stderr and the others are still processed), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path

from ser.cli.common import AUDIO_SUFFIXES, add_common, check_plot_path, expand_paths
from ser.errors import EXIT_INPUT_ERROR, InputError, cli_guard, report
from ser.heap import retain_freed_memory

__all__ = ["AUDIO_SUFFIXES", "expand_paths", "main"]
COMMAND = "ser-infer"
#: The chain's matrix products are small: one BLAS thread is faster than a spinning pool
#: (set before numpy is first imported; a user's own setting wins).
BLAS_THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog=COMMAND, description="Estimate arousal (low/high) for each utterance of audio files."
    )
    parser.add_argument("paths", nargs="+", metavar="FILE_OR_DIR", help="audio files or folders")
    parser.add_argument("--model", help="exported model (.npz); default: the shipped model")
    parser.add_argument(
        "--segment",
        choices=("vad", "none"),
        default="vad",
        help="vad: utterances from the GMM VAD (default); none: the whole file is one utterance",
    )
    fmt = parser.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help="one JSON object per file per line")
    fmt.add_argument("--csv", action="store_true", help="one CSV row per utterance")
    parser.add_argument("--plot", metavar="OUT.png", help="plot arousal over time (one file only)")
    parser.add_argument("--jobs", type=int, default=1, metavar="N", help="worker processes")
    parser.add_argument(
        "--one-stream",
        action="store_true",
        help="the files are one speaker's (one microphone's) recordings: normalisation "
        "statistics carry over from file to file, in the order given (default: each file "
        "starts afresh)",
    )
    add_common(parser)
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error("--jobs must be at least 1")
    if args.one_stream and args.jobs > 1:
        parser.error("--one-stream reads the files in order: it cannot use --jobs")
    return args


def _format_table(result) -> str:
    lines = [f"# {result.file}  duration {result.duration:.3f} s"]
    lines.append(f"{'start':>9} {'end':>9}  {'arousal':<7} {'p_high':>6}")
    for u in result.utterances:
        lines.append(f"{u.start:9.3f} {u.end:9.3f}  {u.arousal:<7} {u.p_high:6.3f}")
    s = result.summary()
    lines.append(
        f"summary: {s['utterances']} utterances, high {s['high_pct']:.1f}%, low {s['low_pct']:.1f}%"
    )
    return "\n".join(lines)


def _format_csv_rows(result) -> list[str]:
    name = result.file.replace('"', '""')
    quoted = f'"{name}"' if ("," in name or '"' in name) else name
    return [f"{quoted},{u.start:.3f},{u.end:.3f},{u.arousal},{u.p_high:.4f}" for u in result.utterances]


_WORKER = None


def _init_worker(model: str | None, in_pool: bool = False) -> None:
    global _WORKER
    from ser.recognize import Recognizer

    if in_pool:  # a worker process: its warnings one line each, like the command's
        import warnings

        from ser.errors import one_line_warnings

        warnings.showwarning = one_line_warnings(COMMAND)
    _WORKER = Recognizer(model) if model else Recognizer.from_pretrained()


def _work(job: tuple[str, str], normalizer=None):
    path, segment = job
    try:
        return path, _WORKER.recognize_file(path, segment=segment, normalizer=normalizer), None
    except InputError as exc:
        return path, None, str(exc)
    except OSError as exc:
        return path, None, f"{path}: {exc.strerror or exc}"


def _results(paths: list[str], args: argparse.Namespace) -> Iterator[tuple[str, object, str | None]]:
    jobs = [(p, args.segment) for p in paths]
    if args.jobs == 1 or len(jobs) == 1:
        _init_worker(args.model)
        shared = _WORKER.model.normalizer() if args.one_stream else None
        # one speaker's statistics, updated utterance by utterance across the files
        yield from (_work(job, shared) for job in jobs)
        return
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(args.jobs, _init_worker, (args.model, True)) as pool:
        yield from pool.imap(_work, jobs)


@cli_guard(COMMAND)
def main(argv: list[str] | None = None) -> int:
    for name in BLAS_THREADS:
        os.environ.setdefault(name, "1")
    retain_freed_memory()
    args = _parse_args(argv)
    paths = list(expand_paths(args.paths))
    if args.plot and len(paths) != 1:
        raise InputError(args.plot, "--plot takes exactly one input file")
    check_plot_path(args.plot)
    if args.model and not Path(args.model).is_file():
        raise InputError(args.model, "model file not found")
    progress = None
    if len(paths) > 1 and sys.stderr.isatty():
        from tqdm import tqdm

        progress = tqdm(total=len(paths), unit="file", file=sys.stderr)
    if args.csv:
        print("file,start,end,arousal,p_high", flush=True)
    failures = 0
    for path, result, error in _results(paths, args):
        if progress is not None:
            progress.update(1)
        if error is not None:
            failures += 1
            report(COMMAND, error)
            if args.json:
                print(json.dumps({"file": path, "error": error}), flush=True)
            continue
        if args.json:
            print(json.dumps(result.to_dict()), flush=True)
        elif args.csv:
            for row in _format_csv_rows(result):
                print(row)
            sys.stdout.flush()
        else:
            print(_format_table(result), flush=True)
        if args.plot:
            from ser.plot import plot_arousal

            plot_arousal(result, args.plot)
    if progress is not None:
        progress.close()
    return EXIT_INPUT_ERROR if failures else 0


if __name__ == "__main__":
    sys.exit(main())
