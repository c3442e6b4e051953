"""Record the shipped runtime's outputs on corpus files (tests/test_runtime_reference.py).

Run it only when the shipped model or the features change on purpose, never to make
a refactoring's test pass: the reference is what "bit-identical" is measured against.

    python tests/data/make_runtime_reference.py   # needs ../shared/corpora
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from ser import audio, features, manifest  # noqa: E402
from ser.runtime import DEFAULT_MODEL, ArousalModel  # noqa: E402

OUT = Path(__file__).resolve().parent / "runtime_reference.json"
PER_CORPUS = 10


def corpus_files() -> list[dict]:
    """Ten labelled files of each committed corpus in ../shared, two speakers each."""
    rows = []
    for corpus in ("ravdess", "emodb", "emovo"):
        got = [r for r in manifest.read(REPO / "data_manifests" / f"{corpus}.jsonl") if r["arousal"]]
        speakers = sorted({r["speaker"] for r in got})[:2]
        for s in speakers:
            rows += [r for r in got if r["speaker"] == s][:: 7][: PER_CORPUS // 2]
    return rows


def outputs(model: ArousalModel, feats: list[np.ndarray], speakers: list[str]) -> dict:
    """Every path of the runtime: global statistics (file members), per-speaker group
    statistics (speaker members fused with the anchor), a stream per speaker (the
    members switching as it grows), each answer forced, and the raw heads."""
    out = {"global": model.p_high(feats), "speaker": model.p_high(feats, model.group_stats(feats, speakers))}
    stream = []
    for s in sorted(set(speakers)):
        norm = model.normalizer()
        for x, g in zip(feats, speakers, strict=True):
            if g == s:
                norm.update(x)
                stream.append(model.p_high([x], norm.stats())[0])
    out["stream"] = stream
    stats = model.group_stats(feats, speakers)
    for answer in ("speaker", "file", "both"):
        out[f"answer_{answer}"] = model.p_high(feats, stats, answer=answer)
    heads = model.forward([model.prepare(x, s) for x, s in zip(feats, stats, strict=True)])
    for name, v in heads.items():
        out[f"head_{name}"] = v.reshape(len(feats), -1)[:, -1]
    return {k: [float(v) for v in np.asarray(vals, np.float64).ravel()] for k, vals in out.items()}


def load_features(rows, root=None) -> list[np.ndarray]:
    paths = manifest.resolve_all(rows, REPO / "data_manifests" / "x.jsonl", root)
    return [features.extract(audio.load(p)) for p in paths]


def main() -> int:
    rows = corpus_files()
    feats = load_features(rows)
    model = ArousalModel.load()
    record = {"model_sha256": hashlib.sha256(DEFAULT_MODEL.read_bytes()).hexdigest(),
              "feature_version": features.VERSION, "ids": [r["id"] for r in rows],
              "outputs": outputs(model, feats, [r["speaker"] for r in rows])}
    OUT.write_text(json.dumps(record, indent=0) + "\n")
    print(f"wrote {OUT} ({len(rows)} files)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
