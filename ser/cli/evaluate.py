"""``ser-eval MANIFEST``: UA, WA, macro-F1, confusion matrix and per-corpus breakdown.

MANIFEST is JSON Lines or CSV with at least ``path`` and ``arousal``
(high/low; other values are skipped) and optionally ``speaker`` and
``corpus``. Each file is one utterance. ``--adapt speaker`` normalises each
speaker's files with that speaker's statistics (unsupervised; rows without a
speaker with their corpus's); ``none`` uses the model's global statistics.
Unreadable files are reported on stderr and skipped; the exit status is then
2. Files not found are counted in one line, with the hint where relative paths
start from. An empty manifest, or one where no file could be read, is an error
(nothing is scored, no JSON written). When the model was trained on the
manifest's files, a warning says so: such scores are not held-out.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from ser.cli.common import add_common
from ser.errors import EXIT_INPUT_ERROR, InputError, cli_guard
from ser.heap import retain_freed_memory


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ser-eval", description="UA, WA, macro-F1, confusion "
                                "matrix and per-corpus breakdown of a model on a manifest.")
    p.add_argument("manifest", help="utterance manifest (.jsonl or .csv)")
    p.add_argument("--model", help="exported model .npz (default: the shipped model)")
    p.add_argument("--adapt", choices=("none", "speaker"), default=None,
                   help="normalisation at test time (default: the model's own choice)")
    p.add_argument("--keep-offset", type=float, default=None, metavar="F",
                   help="with --adapt speaker: keep this share (0-1) of each speaker's offset "
                        "from their corpus's pooled statistics (default: the model's, 0)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--data-root", help="folder that relative manifest paths start from")
    p.add_argument("--cache", help="feature cache folder (default $SER_CACHE or ~/.cache/ser)")
    add_common(p)
    return p


def _finite(value):
    """The value with NaN / infinity as None, so that ``--json`` is JSON (a corpus with
    one class has no UA; JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _missing_line(result, manifest: str) -> str:
    from ser.manifest import DATA_ROOT_ENV, DEFAULT_DATA_ROOT

    first = result.missing[0]
    return (f"ser-eval: {manifest}: {len(result.missing)} of {result.labelled} files not found "
            f"(the first: {first}); relative paths start from --data-root DIR or "
            f"${DATA_ROOT_ENV} (default {DEFAULT_DATA_ROOT})")


@cli_guard("ser-eval")
def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    retain_freed_memory()
    from ser.evaluate import evaluate_manifest, format_report
    from ser.features import FeatureCache
    from ser.runtime import ArousalModel

    model = ArousalModel.load(args.model)
    if args.keep_offset is not None:
        model.set_keep_offset(args.keep_offset, "--keep-offset")
    adapt = args.adapt or model.adapt_default
    result = evaluate_manifest(args.manifest, model, adapt=adapt, data_root=args.data_root,
                               cache=FeatureCache(args.cache), progress=sys.stderr.isatty())
    for failure in result.failures:
        print(f"ser-eval: {failure}", file=sys.stderr)
    if result.missing:
        print(_missing_line(result, args.manifest), file=sys.stderr)
    if result.result["n"] == 0:
        raise InputError(args.manifest, f"none of its {result.labelled} labelled files could "
                                        "be read: nothing to score")
    if result.in_training:
        print(f"ser-eval: warning: {result.in_training} of {result.result['n']} files are in "
              f"the model's training data ({', '.join(result.training_manifests)}): these "
              "scores are not held-out", file=sys.stderr)
    r = result.result
    if args.json:
        keep = ("ua", "wa", "f1", "n", "ece", "confusion")
        out = {k: r[k] for k in keep}
        out["per_corpus"] = {c: {k: v[k] for k in keep} for c, v in r.get("per_corpus", {}).items()}
        out.update(adapt=adapt, keep_offset=model.keep_offset, failed=len(result.failures),
                   skipped_unlabelled=result.skipped_unlabelled,
                   grouped_by_corpus=result.grouped_by_corpus)
        out["in_training"] = result.in_training
        print(json.dumps(_finite(out), allow_nan=False))
    else:
        print(f"model: {model.source}  adapt: {adapt}"
              + (f"  keep offset: {model.keep_offset:g}" if model.keep_offset else ""))
        print(format_report(r))
        if result.skipped_unlabelled:
            print(f"skipped {result.skipped_unlabelled} rows without a high/low arousal label")
        if result.grouped_by_corpus:
            print(f"{result.grouped_by_corpus} rows without a speaker were normalised with "
                  "their corpus's statistics")
    if result.failures or result.missing:
        print(f"ser-eval: {len(result.failures) + len(result.missing)} file(s) could not be "
              "read", file=sys.stderr)
        return EXIT_INPUT_ERROR
    return 0


if __name__ == "__main__":
    sys.exit(main())
