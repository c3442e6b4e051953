"""UA of one model on one manifest under each speaker context the toolkit offers.

Why: per-speaker normalisation is what makes the model carry across corpora,
so how much of a speaker it has heard decides the score on unseen data. The
contexts, from most to least (all unsupervised: labels are only scored):

- ``speaker``: each speaker's files normalised together (``ser-eval``);
- ``stream``: one stream per speaker, files in a fixed shuffled order, each
  classified with the statistics so far (``ser-infer --one-stream``, the loop);
- ``corpus``: the manifest's corpus as one group (``ser-eval`` without speakers);
- ``none``: the training statistics only (``ser-eval --adapt none``);
- ``file``: every file a fresh stream (``ser-infer`` on lone files).

    python recipes/speaker_context.py data_manifests/emovo.jsonl --model runs/no-emovo/model.npz
    python recipes/speaker_context.py data_manifests/emovo.jsonl --model M --answer speaker

``--one-class`` splits every speaker into a high-only and a low-only
pseudo-speaker (labels used to group, as a stress test): the case of a speaker
who shows one arousal class only, which per-speaker normalisation can erase.

``--keep-offset F`` keeps that share of each speaker's mean offset from the
manifest's speakers pooled (one session, :meth:`ArousalModel.session`) in the
speaker and stream contexts; the streams then share that session and take turns,
one utterance each, as the children of one game do.

``--answer speaker`` (or ``file``, or ``both`` averaged) makes those members
answer every utterance, for a model with file members (:mod:`ser.runtime`); the
default is the deployed choice.

Use a model that has not heard the manifest's corpus (e.g. the aggregate recipe
with that corpus left out of ``data.train``): on seen data every context scores high.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from protocols import stream_order  # noqa: E402

from ser import evaluate as ev  # noqa: E402
from ser import manifest as mf  # noqa: E402
from ser.errors import InputError, cli_guard  # noqa: E402
from ser.features import FeatureCache  # noqa: E402
from ser.heap import retain_freed_memory  # noqa: E402
from ser.runtime import ArousalModel  # noqa: E402

CONTEXTS = ("speaker", "stream", "corpus", "none", "file")
ANSWERS = ("auto", "speaker", "file", "both")


def one_class_speakers(speakers: list[str], labels: list[str]) -> list[str]:
    """Each speaker split by arousal label: ``spk`` -> ``spk|high`` and ``spk|low``."""
    return [f"{s}|{a}" for s, a in zip(speakers, labels, strict=True)]


def turns(order: list[int], speakers: list[str]) -> list[int]:
    """``order`` (speaker by speaker) interleaved: each speaker's next utterance in turn."""
    queues: dict[str, list[int]] = {}
    for n in order:
        queues.setdefault(speakers[n], []).append(n)
    out: list[int] = []
    while any(queues.values()):
        for q in queues.values():
            if q:
                out.append(q.pop(0))
    return out


def context_p_high(model: ArousalModel, feats: list[np.ndarray], speakers: list[str],
                   context: str, seed: int = 0, answer: str = "auto") -> np.ndarray:
    """P(high) per utterance when the model knows ``context`` of each speaker.

    ``answer``: which members answer, for a model with file members: ``auto`` as
    deployed (by the frames heard of the speaker, :mod:`ser.runtime`), or always the
    ``speaker`` members, the ``file`` members, or ``both`` (to compare them)."""
    if answer not in ANSWERS:
        raise ValueError(f"answer must be one of {', '.join(ANSWERS)}, not {answer!r}")
    heard = None
    if context == "none":
        stats = [None] * len(feats)
    elif context == "speaker":
        stats = model.group_stats(feats, speakers, sessions=["all"] * len(feats))
    elif context == "corpus":
        stats = model.group_stats(feats, ["all"] * len(feats))
        heard = np.zeros(len(feats))  # as in ser-eval: a corpus tells nothing of the speaker
    elif context == "file":
        stats = []
        for x in feats:
            s = model.normalizer()
            s.update(x)
            stats.append(s.stats())
    elif context == "stream":
        stats = [None] * len(feats)
        streams: dict[str, object] = {}
        session = model.session()
        order = stream_order(speakers, seed)  # the protocols' order
        if session is not None:
            order = turns(order, speakers)
        for n in order:
            s = streams.setdefault(speakers[n], model.normalizer(session))
            s.update(feats[n])
            stats[n] = s.stats()
    else:
        raise ValueError(f"context must be one of {', '.join(CONTEXTS)}, not {context!r}")
    return model.p_high(feats, stats, heard, None if answer == "auto" else answer)


@cli_guard("speaker_context")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("manifest", help="CSV or JSON Lines with path, arousal and speaker")
    p.add_argument("--model", help="exported model (.npz); default: the shipped one")
    p.add_argument("--data-root", help="folder that relative manifest paths start from")
    p.add_argument("--answer", choices=ANSWERS, default="auto",
                   help="which members answer (a model with file members): as deployed, "
                        "or always one kind, or both averaged")
    p.add_argument("--one-class", action="store_true",
                   help="stress test: split each speaker into high-only and low-only speakers")
    p.add_argument("--keep-offset", type=float, default=None, metavar="F",
                   help="keep this share (0-1) of each speaker's offset from the pooled "
                        "speakers (speaker and stream contexts; default: the model's, 0)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = p.parse_args(argv)
    retain_freed_memory()
    model = ArousalModel.load(args.model)  # a missing or bad file: InputError, one line
    if args.keep_offset is not None:
        model.set_keep_offset(args.keep_offset, "--keep-offset")
    rows = mf.read(args.manifest, require=("path", "arousal", "speaker"), strict=False)
    rows = [r for r in rows if r.get("arousal") in ev.CLASSES]
    if not rows:
        raise InputError(args.manifest, "no row with arousal high or low")
    paths = mf.resolve_all(rows, args.manifest, args.data_root)
    feats, errors = FeatureCache().get(paths, name=Path(args.manifest).stem)
    for e in errors:
        if e is not None:
            print(f"speaker_context: skipped {e}", file=sys.stderr)
    keep = [i for i, f in enumerate(feats) if f is not None]
    feats = [feats[i] for i in keep]
    speakers = [str(rows[i]["speaker"]) for i in keep]
    y = [ev.CLASSES.index(rows[i]["arousal"]) for i in keep]
    if args.one_class:
        speakers = one_class_speakers(speakers, [rows[i]["arousal"] for i in keep])
    reports = {c: ev.report(y, context_p_high(model, feats, speakers, c, answer=args.answer))
               for c in CONTEXTS}
    if args.json:
        print(json.dumps({"n": len(y), "ua": {c: r["ua"] for c, r in reports.items()},
                          "ece": {c: r["ece"] for c, r in reports.items()}}))
    else:
        print(f"{Path(args.manifest).name}: {len(y)} utterances, UA % and ECE by speaker context")
        for c in CONTEXTS:
            print(f"  {c:<8} {100 * reports[c]['ua']:5.1f}  {reports[c]['ece']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
