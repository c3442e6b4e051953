"""The stream's pitch rank: causal, shrunk while young, and fused only where the model asks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ser import features
from ser.pitch_rank import PitchRank, mean_f0
from ser.recognize import Recognizer
from ser.runtime import DEFAULT_MODEL, ArousalModel


def test_rank_is_half_until_there_is_something_to_compare():
    r = PitchRank(prior=0.0)
    assert r.update(50.0) == 0.5
    assert r.update(float("nan")) == 0.5 and len(r.heard) == 1  # unvoiced: not kept
    assert r.update(60.0) == 1.0  # above the one heard before
    assert r.update(40.0) == 0.0
    assert r.update(55.0) == pytest.approx(2 / 3)  # above 50 and 40, under 60


def test_prior_shrinks_a_young_stream_towards_half_and_the_window_forgets():
    young, old = PitchRank(prior=2.0), PitchRank(prior=2.0)
    young.update(50.0)
    assert young.update(60.0) == pytest.approx(0.5 + 1 / 3 * 0.5)
    for f in range(40, 60):
        old.update(float(f))
    assert old.update(70.0) == pytest.approx(0.5 + 20 / 22 * 0.5)
    short, every = PitchRank(prior=0.0, window=2), PitchRank(prior=0.0)
    for f in (90.0, 10.0, 20.0):
        short.update(f)
        every.update(f)
    assert every.update(15.0) == pytest.approx(1 / 3)  # above 10, under 90 and 20
    assert short.update(15.0) == 0.0  # 90 and 10 forgotten: only 20, above it


def test_mean_f0_reads_voiced_active_frames():
    x = np.zeros((4, features.N_FEATURES), np.float32)
    assert np.isnan(mean_f0(x))
    y = np.random.default_rng(0).normal(0, 0.1, 16000).astype(np.float32)
    t = np.arange(16000) / 16000
    y[4000:12000] += 0.5 * np.sin(2 * np.pi * 220 * t[4000:12000])
    assert mean_f0(features.extract(y)) == pytest.approx(12 * np.log2(220 / 27.5), abs=1.0)


def _model(**norm) -> ArousalModel:
    with np.load(DEFAULT_MODEL, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    config = json.loads(str(arrays.pop("config")))
    arrays.pop("format")
    config["normalization"].update(norm)
    return ArousalModel(config, arrays)


def test_stream_fuses_the_rank_at_its_weight_and_answers_with_the_members_named():
    rng = np.random.default_rng(1)
    t = np.arange(24000) / 16000
    clips = [(0.3 * np.sin(2 * np.pi * f * t) + rng.normal(0, 0.01, len(t))).astype(np.float32)
             for f in (180, 240, 150, 300, 200, 260, 170, 220, 190, 280)]
    plain, fused, filed = Recognizer(), Recognizer(), Recognizer()
    fused.model = _model(f0_rank_weight=0.4)  # the prior left at its default: 2 utterances
    filed.model = _model(stream_answer="file")
    streams = [r.stream() for r in (plain, fused, filed)]
    got = np.array([[s.classify(y, 0.0).p_high for y in clips] for s in streams])
    rank = PitchRank(2.0)
    ranks = [rank.update(mean_f0(features.extract(y))) for y in clips]
    np.testing.assert_allclose(got[1], 0.6 * got[0] + 0.4 * np.array(ranks), atol=1e-6)
    assert ranks[3] > 0.5 > ranks[2]
    assert 0.5 > ranks[6] > 0.0
    norm = plain.model.normalizer()
    alone = []
    for y in clips:
        x = features.extract(y)
        norm.update(x)
        alone.append(plain.model.p_high([x], norm.stats(), answer="file")[0])
    np.testing.assert_allclose(got[2], alone, atol=1e-6)
    assert not np.allclose(got[2], got[0])  # after 10 s heard the speaker members answer


@pytest.mark.parametrize("norm", [{"stream_answer": "nobody"}, {"f0_rank_weight": 1.5}])
def test_bad_stream_options_are_refused(norm):
    with pytest.raises(ValueError, match="normalization"):
        _model(**norm)


def test_stream_options_recipe_sets_them_and_keeps_every_array(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "recipes" / "aggregate" / "stream_options.py"
    spec = importlib.util.spec_from_file_location("stream_options", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "m.npz"
    model = module.with_stream_options(DEFAULT_MODEL, out, {"stream_answer": "file",
                                                            "f0_rank_weight": 0.4})
    assert model.config["normalization"]["stream_answer"] == "file"
    assert model.config["normalization"]["f0_rank_weight"] == 0.4
    with np.load(DEFAULT_MODEL) as a, np.load(out) as b:
        assert set(a.files) == set(b.files)
        for k in a.files:
            if k != "config":
                assert np.array_equal(a[k], b[k]), k
    with pytest.raises(Exception, match="f0_rank_weight"):
        module.with_stream_options(DEFAULT_MODEL, tmp_path / "bad.npz", {"f0_rank_weight": 2})
    assert not (tmp_path / "bad.npz").exists() and not list(tmp_path.glob("*.tmp.npz"))
