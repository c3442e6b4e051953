"""The runtime's outputs on 30 corpus files equal those recorded before ser/runtime.py
was split into its parts (tests/data/make_runtime_reference.py), to float32 rounding:
bit for bit on the recording machine, within a few ulps on a CPU whose SIMD kernels
sum in another order (seen: 0.08859917521 against 0.08859914541 on an AMD EPYC)."""

from __future__ import annotations

import hashlib
import importlib.util
import json
from pathlib import Path

import numpy as np

from ser import features
from ser.runtime import DEFAULT_MODEL, ArousalModel

DATA = Path(__file__).resolve().parent / "data"


def _maker():
    spec = importlib.util.spec_from_file_location("make_runtime_reference",
                                                  DATA / "make_runtime_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_runtime_outputs_equal_the_recorded_ones(corpora_root):
    ref = json.loads((DATA / "runtime_reference.json").read_text())
    sha = hashlib.sha256(DEFAULT_MODEL.read_bytes()).hexdigest()
    assert sha == ref["model_sha256"] and ref["feature_version"] == features.VERSION, (
        "the shipped model or the features changed: record a new reference on purpose "
        "(python tests/data/make_runtime_reference.py) with the code it was recorded by")
    maker = _maker()
    rows = maker.corpus_files()
    assert [r["id"] for r in rows] == ref["ids"]
    feats = maker.load_features(rows, corpora_root)
    got = maker.outputs(ArousalModel.load(), feats, [r["speaker"] for r in rows])
    assert sorted(got) == sorted(ref["outputs"])
    for key, want in ref["outputs"].items():
        # float32 rounding of the same arithmetic; any change of the computation moves
        # the outputs far more
        np.testing.assert_allclose(got[key], want, rtol=1e-5, atol=1e-6, err_msg=key)

