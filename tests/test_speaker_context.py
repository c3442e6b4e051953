"""recipes/speaker_context.py: the five speaker contexts mean what their names say."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import need_extra

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipes"))

from speaker_context import CONTEXTS, context_p_high, main, one_class_speakers, turns  # noqa: E402

from ser.runtime import ArousalModel  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return ArousalModel.load()


def _feats(model, n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    d = len(model.stats.mean)
    return [(model.stats.mean + model.stats.std * rng.normal(0.5 * (k % 2), 1.0, (200, d)))
            .astype(np.float32) for k in range(n)]


def test_one_file_per_speaker_makes_stream_and_file_the_same(model):
    feats = _feats(model, 4)
    spk = ["a", "b", "c", "d"]
    assert np.allclose(context_p_high(model, feats, spk, "stream"),
                       context_p_high(model, feats, spk, "file"))


def test_one_speaker_makes_speaker_and_corpus_the_same(model):
    feats = _feats(model, 5)
    spk = ["a"] * 5
    assert np.allclose(context_p_high(model, feats, spk, "speaker"),
                       context_p_high(model, feats, spk, "corpus"))


def test_contexts_differ_and_stay_probabilities(model):
    feats = _feats(model, 6)
    spk = ["a", "a", "a", "b", "b", "b"]
    out = {c: context_p_high(model, feats, spk, c) for c in CONTEXTS}
    for p in out.values():
        assert p.shape == (6,) and np.all((p >= 0) & (p <= 1))
    assert not np.allclose(out["none"], out["file"])
    assert not np.allclose(out["speaker"], out["file"])


def test_unknown_context_is_refused(model):
    with pytest.raises(ValueError, match="context"):
        context_p_high(model, _feats(model, 1), ["a"], "planet")


def test_bad_inputs_are_one_line_and_exit_2(tmp_path, capsys):
    no_speaker = tmp_path / "m.jsonl"
    no_speaker.write_text('{"path": "a.wav", "arousal": "high"}\n')
    assert main([str(no_speaker)]) == 2
    assert main([str(no_speaker), "--model", str(tmp_path / "missing.npz")]) == 2
    assert main([str(tmp_path / "missing.jsonl")]) == 2
    assert main([str(no_speaker), "--keep-offset", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and "speaker" in err[0] and "model file not found" in err[1]
    assert "--keep-offset" in err[3]
    assert all(line.startswith("speaker_context: ") for line in err)


def test_answer_picks_the_member_kind(tmp_path):
    """On a model of both kinds, `answer` forces one kind; `auto` follows the frames heard."""
    torch = need_extra("torch", "train")

    from ser.export import export
    from ser.model import MultiTaskLSTM
    from ser.normalize import Stats
    torch.manual_seed(0)
    d = 26
    nets = [MultiTaskLSTM(d).eval() for _ in range(2)]
    stats = Stats(np.zeros(d), np.ones(d), 1e5)
    norm = {"mode": "speaker", "adapt": "speaker", "prior_frames": 300.0,
            "file_switch_frames": 500.0}
    both = ArousalModel.load(export(nets, tmp_path / "b.npz", stats, 4, 6.0, [1.0, 1.0], norm,
                                    member_context=["speaker", "file"]))
    one = {k: ArousalModel.load(export(n, tmp_path / f"{k}.npz", stats, 4, 6.0, 1.0, norm))
           for k, n in zip(("speaker", "file"), nets)}
    feats = _feats(both, 6)
    spk = ["a", "a", "a", "b", "b", "b"]  # up to 600 frames per speaker: <= 400 heard besides a file
    for context in CONTEXTS:
        for kind in ("speaker", "file"):
            assert np.allclose(context_p_high(both, feats, spk, context, answer=kind),
                               context_p_high(one[kind], feats, spk, context), atol=1e-6)
    # auto: with at most 400 < 500 frames heard, even whole speakers go to the file members
    assert np.allclose(context_p_high(both, feats, spk, "speaker"),
                       context_p_high(one["file"], feats, spk, "speaker"), atol=1e-6)
    # both: the mean of the two kinds' probabilities
    mean = (context_p_high(one["speaker"], feats, spk, "speaker")
            + context_p_high(one["file"], feats, spk, "speaker")) / 2
    assert np.allclose(context_p_high(both, feats, spk, "speaker", answer="both"), mean, atol=1e-6)
    with pytest.raises(ValueError, match="answer"):
        context_p_high(both, feats, spk, "none", answer="all")


def test_json_gives_ua_and_ece_per_context(corpora_root, tmp_path, monkeypatch, capsys):
    import json

    from ser import manifest as mf

    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    rows = mf.read(mf.REPO_ROOT / "data_manifests" / "emodb.jsonl")
    rows = [r for r in rows if r["arousal"] in ("high", "low")][::20]
    sample = tmp_path / "sample.jsonl"
    sample.write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert main([str(sample), "--data-root", str(corpora_root), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n"] == len(rows)
    assert set(out["ua"]) == set(out["ece"]) == set(CONTEXTS)
    assert all(0.0 <= v <= 1.0 for part in ("ua", "ece") for v in out[part].values())
    assert out["ua"]["speaker"] > 0.8  # seen in training: a sanity check, not a benchmark


def test_one_class_speakers_split_each_speaker_by_label():
    got = one_class_speakers(["a", "a", "b", "a"], ["high", "low", "low", "high"])
    assert got == ["a|high", "a|low", "b|low", "a|high"]
    with pytest.raises(ValueError):
        one_class_speakers(["a"], ["high", "low"])


def test_turns_interleave_the_speakers():
    spk = ["a", "a", "a", "b", "c", "c"]
    assert turns([0, 1, 2, 3, 4, 5], spk) == [0, 3, 4, 1, 5, 2]


def test_keep_offset_changes_speaker_and_stream_contexts_only():
    model = ArousalModel.load()
    feats = _feats(model, 6)
    spk = ["a", "a", "a", "b", "b", "b"]
    before = {c: context_p_high(model, feats, spk, c) for c in CONTEXTS}
    model.keep_offset = 0.5
    after = {c: context_p_high(model, feats, spk, c) for c in CONTEXTS}
    for c in ("corpus", "none", "file"):
        assert np.allclose(before[c], after[c])
    assert not np.allclose(before["speaker"], after["speaker"])
    assert not np.allclose(before["stream"], after["stream"])
