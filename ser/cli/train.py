"""``ser-train CONFIG.yaml``: train the multi-task LSTM and export it.

Writes into the config's ``output`` folder: ``metrics.jsonl`` (one JSON
object per epoch), ``best.pt`` / ``last.pt`` (state_dicts; reload with
``torch.load(..., weights_only=True)``; in ``member{k}/`` for an ensemble), ``model.npz`` (the exported model,
see :mod:`ser.export`) and ``summary.json``. Runs as is on one process, or
under ``torchrun --nproc_per_node N`` (DistributedDataParallel). Ensemble
members train side by side, one process per core (``train.workers``,
``--workers``); they come out the same as trained one after another.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from ser.cli.common import add_common
from ser.errors import cli_guard, need_extra
from ser.heap import retain_freed_memory

#: what training imports beyond the runtime: the [train] extra
TRAIN_MODULES = ("torch", "yaml", "sklearn")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ser-train", description="Train the multi-task LSTM "
                                "from a recipe's config and export it (needs the [train] extra).")
    p.add_argument("config", help="YAML training configuration (see recipes/*/train.yaml)")
    p.add_argument("--output", help="override the config's output folder")
    p.add_argument("--epochs", type=int, help="override train.epochs")
    p.add_argument("--seed", type=int, help="override train.seed")
    p.add_argument("--ensemble", type=int, help="override train.ensemble (members)")
    p.add_argument("--workers", type=int,
                   help="override train.workers (processes training members side by side)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_common(p)
    return p


@cli_guard("ser-train")
def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    retain_freed_memory()
    for module in TRAIN_MODULES:
        need_extra(module, "train", "ser-train")
    from ser import train

    overrides: dict = {}
    if args.output:
        overrides["output"] = args.output
    for key in ("epochs", "seed", "ensemble", "workers"):
        if getattr(args, key) is not None:
            overrides.setdefault("train", {})[key] = getattr(args, key)
    summary = train.run(args.config, overrides, progress=not args.quiet)
    if os.environ.get("RANK", "0") == "0":
        print(json.dumps({k: v for k, v in summary.items() if not k.startswith("validation")}))
        for key, whose in (("validation", ""), ("validation_file", " (file members)")):
            val = summary.get(key)
            if not val:
                continue
            temps = val["temperature"] if isinstance(val["temperature"], list) \
                else [val["temperature"]]
            what = "validation" if len(temps) == 1 else f"validation, mean of {len(temps)} members"
            print(f"{what}{whose}: UA {100 * val['ua']:.1f} WA {100 * val['wa']:.1f} "
                  f"ECE {val['ece_uncalibrated']:.3f} -> {val['ece']:.3f} "
                  f"(temperature {' '.join(f'{t:.2f}' for t in temps)})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
