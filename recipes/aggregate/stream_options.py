"""Set an exported model's stream options, its networks and statistics untouched.

Why: the stream options (``normalization.stream_answer``, ``f0_rank_weight``,
``f0_rank_prior``; :mod:`ser.pitch_rank`) act only where a stream classifies
(``ser-infer``, ``ser-loop``), after the networks, so they are chosen on
``bench/bench_sessions.py`` without retraining. ``ser-train`` exports the
recipe's values itself; this writes them into a model trained before they existed.

    python recipes/aggregate/stream_options.py ser/assets/arousal_default.npz OUT.npz \
        --stream-answer file --f0-rank-weight 0.4 --f0-rank-prior 2
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from ser.errors import InputError, cli_guard  # noqa: E402
from ser.runtime import ArousalModel  # noqa: E402


def with_stream_options(source: Path, out: Path, options: dict) -> ArousalModel:
    """Copy ``source`` to ``out`` with ``options`` in its config's normalization; the
    copy is loaded back (and so checked) before it is returned."""
    ArousalModel.load(source)  # a clear error for a file that is not a model
    with np.load(source, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    config = json.loads(str(arrays.pop("config")))
    config.setdefault("normalization", {}).update(options)
    fmt = arrays.pop("format")
    tmp = out.with_name(out.name + ".tmp.npz")
    with open(tmp, "wb") as fh:
        np.savez(fh, format=fmt, config=np.array(json.dumps(config)), **arrays)
    try:
        ArousalModel.load(tmp)
    except InputError:
        tmp.unlink()
        raise
    tmp.replace(out)
    return ArousalModel.load(out)


@cli_guard("stream_options")
def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--stream-answer", choices=("auto", "speaker", "file", "both"))
    p.add_argument("--f0-rank-weight", type=float)
    p.add_argument("--f0-rank-prior", type=float)
    args = p.parse_args(argv)
    options = {k: v for k, v in (("stream_answer", args.stream_answer),
                                 ("f0_rank_weight", args.f0_rank_weight),
                                 ("f0_rank_prior", args.f0_rank_prior)) if v is not None}
    model = with_stream_options(args.model, args.out, options)
    print(json.dumps({k: model.config["normalization"].get(k) for k in
                      ("stream_answer", "f0_rank_weight", "f0_rank_prior")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
