"""``ser-export [MODEL] --onnx OUT.onnx``: an exported model's networks as ONNX.

MODEL is a ``.npz`` written by ``ser-train`` (default: the shipped model). The
graph's input and output, and what stays outside it, are in :mod:`ser.onnx_export`
and the README ("Exporting for robots"). Needs the ``[onnx]`` extra.
"""

from __future__ import annotations

import argparse
import sys

from ser.cli.common import add_common
from ser.errors import InputError, cli_guard

COMMAND = "ser-export"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=COMMAND, description="Write an exported model's networks "
                                "as ONNX (needs the [onnx] extra).")
    p.add_argument("model", nargs="?", help="exported model (.npz; default: the shipped model)")
    p.add_argument("--onnx", required=True, metavar="OUT.onnx", help="write the ONNX graph here")
    add_common(p)
    return p


@cli_guard(COMMAND)
def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if not args.onnx.lower().endswith(".onnx"):
        raise InputError(args.onnx, "the ONNX file's name must end in .onnx")
    from ser.onnx_export import export_onnx
    from ser.runtime import DEFAULT_MODEL

    out = export_onnx(args.model or DEFAULT_MODEL, args.onnx)
    print(f"{COMMAND}: wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
