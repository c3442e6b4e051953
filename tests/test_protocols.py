"""recipes/protocols.py: the ensemble of saved per-item predictions."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
from conftest import need_extra

REPO = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("protocols", REPO / "recipes" / "protocols.py")
protocols = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(protocols)


def _record(path: Path, p: list[float], uids=("a", "b", "c", "d"), speakers=("s1", "s1", "s2", "s2")) -> Path:
    pred = {"uid": list(uids), "corpus": ["emodb"] * 4, "y": [0, 0, 1, 1], "p": p}
    if speakers:
        pred["speaker"] = list(speakers)
    path.write_text(json.dumps({"protocol": "loso", "result": {"predictions": pred}}))
    return path


def test_ensemble_averages_members_per_item(tmp_path):
    # member 1 misses d, member 2 misses a; their mean gets all four right
    a = _record(tmp_path / "a.json", [0.2, 0.1, 0.9, 0.45])
    b = _record(tmp_path / "b.json", [0.55, 0.3, 0.8, 0.9])
    line = protocols.ensemble([a, b])
    assert line.startswith("batch ensemble of 2") and "mean UA 100.0" in line
    assert "members 75.0 75.0" in line


def test_ensemble_against_a_baseline_reports_the_paired_difference(tmp_path):
    a = _record(tmp_path / "a.json", [0.2, 0.1, 0.9, 0.45])   # UA 75
    b = _record(tmp_path / "b.json", [0.2, 0.1, 0.9, 0.9])    # UA 100
    line = protocols.ensemble([b], against=[a])
    assert "emodb=100.0 [100.0, 100.0] vs 75.0: +25.0" in line
    assert protocols.main(["ensemble", "--inputs", str(b), "--against", str(a)]) == 0


def test_ensemble_finds_speakers_of_older_files_in_the_manifests(tmp_path):
    """Result files written before they kept speakers: the committed manifests say."""
    uids = ("emodb_03a01Fa#0", "emodb_03a01Nc#0", "emodb_08a01Ab#0", "emodb_08a01Lc#0")
    import ser.manifest as mf
    rows = {r["id"]: r for r in mf.read(REPO / "data_manifests" / "emodb.jsonl")}
    uids = tuple(u for u in uids if u.split("#")[0] in rows)
    assert len(uids) == 4, "the EmoDB manifest lost ids this test relies on"
    a = _record(tmp_path / "a.json", [0.2, 0.1, 0.9, 0.45], uids=uids, speakers=None)
    line = protocols.ensemble([a])
    # speaker 03's two low files are right, one of 08's two high files is wrong
    assert line.startswith("batch ensemble of 1") and "emodb=75.0 [" in line
    b = _record(tmp_path / "b.json", [0.2, 0.1, 0.9, 0.45], uids=("x",) + uids[1:], speakers=None)
    with pytest.raises(SystemExit, match="no speaker for x"):
        protocols.ensemble([b])


def test_errors_counts_wrong_files_per_emotion_and_class(tmp_path):
    import ser.manifest as mf
    rows = {r["id"]: r for r in mf.read(REPO / "data_manifests" / "emodb.jsonl")}
    uids = ("emodb_03a01Fa#0", "emodb_03a01Nc#0", "emodb_08a01Ab#0", "emodb_08a01Lc#0")
    assert all(u.split("#")[0] in rows for u in uids), "the EmoDB manifest lost test ids"
    emotions = [rows[u.split("#")[0]]["emotion"] for u in uids]  # classes: the records' y, 0 0 1 1
    a = _record(tmp_path / "a.json", [0.2, 0.1, 0.9, 0.45], uids=uids)   # the 4th is wrong
    b = _record(tmp_path / "b.json", [0.6, 0.1, 0.9, 0.9], uids=uids)    # the 1st is wrong
    table = protocols.errors([a], against=[b]).splitlines()
    assert table[0].split() == ["corpus", "emotion", "class", "files", "wrong", "baseline"]
    cells = {(r.split()[1], r.split()[2]): tuple(map(int, r.split()[3:])) for r in table[1:]}
    assert cells[(emotions[3], "high")] == (1, 1, 0)
    assert cells[(emotions[0], "low")] == (1, 0, 1)
    assert sum(v[0] for v in cells.values()) == 4
    by_gender = protocols.errors([a], by="gender")
    assert by_gender.splitlines()[0].split()[1] == "gender"
    assert protocols.main(["errors", "--inputs", str(a), "--by", "speaker"]) == 0
    c = _record(tmp_path / "c.json", [0.2, 0.1, 0.9, 0.45], uids=("x",) + uids[1:])
    with pytest.raises(SystemExit, match="no emotion for x"):
        protocols.errors([c])
    with pytest.raises(SystemExit, match="same items"):
        protocols.errors([a, c])
    with pytest.raises(SystemExit, match="no 'gendr' for the emodb files"):
        protocols.errors([a], by="gendr")


def test_ensemble_names_a_missing_or_broken_result_file(tmp_path):
    a = _record(tmp_path / "a.json", [0.2, 0.1, 0.9, 0.45])
    with pytest.raises(SystemExit, match="nope.json: no such result file"):
        protocols.ensemble([a], against=[tmp_path / "nope.json"])
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(SystemExit, match="bad.json: not a result file"):
        protocols.ensemble([bad])
    bad.write_text("[1, 2]")
    with pytest.raises(SystemExit, match="bad.json: not a result file"):
        protocols.ensemble([bad])


def test_ensemble_refuses_files_of_other_items(tmp_path):
    a = _record(tmp_path / "a.json", [0.2, 0.1, 0.9, 0.45])
    b = _record(tmp_path / "b.json", [0.2, 0.1, 0.9, 0.45], uids=("a", "b", "c", "z"))
    with pytest.raises(SystemExit, match="same items"):
        protocols.ensemble([a, b])
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"protocol": "loso", "result": {"ua": 0.9}}))
    with pytest.raises(SystemExit, match="without per-item predictions"):
        protocols.ensemble([old])


def test_answer_both_averages_the_file_members_in(tmp_path, monkeypatch):
    """`--answer both` scores whole speakers with both kinds of member, averaged."""
    import sys

    import numpy as np

    sys.path.insert(0, str(REPO / "tests"))
    from test_train import make_corpus

    from ser import train

    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    manifest = make_corpus(tmp_path / "data", speakers=4, per_class=3)
    cfg = train.load_config(None, {"train": {"epochs": 2, "batch_size": 8, "file_ensemble": 1},
                                   "data": {"val_fraction": 0.34}})
    items, _ = train.load_items(train.read_manifests([manifest]), cfg, copies=0)
    test = [i for i, it in enumerate(items) if it.speaker == "toy_0"]
    rest = [i for i in range(len(items)) if i not in test]
    speaker = protocols.lstm_fold(items, rest, test, cfg, answer="speaker")
    both = protocols.lstm_fold(items, rest, test, cfg, answer="both")
    file_member = 2 * both - speaker  # training is seeded: the speaker member is the same
    assert not np.allclose(both, speaker)
    assert np.all((file_member > -1e-6) & (file_member < 1 + 1e-6))


def test_session_inputs_keep_part_of_each_test_speakers_offset():
    need_extra("torch", "train")  # ser.train
    import numpy as np

    from ser import features as F
    from ser.normalize import Stats
    from ser.train import DEFAULTS, Item, normalise_items

    d = F.N_FEATURES
    rng = np.random.default_rng(0)

    def utt(shift):
        x = rng.normal(shift, 1.0, (120, d)).astype(np.float32)
        x[:, 0] = -20.0  # energy column constant: every frame active
        return x

    items = [Item(utt(s), {"arousal": 0}, spk, "c", g, f"{g}-{n}")
             for n, (s, spk, g) in enumerate([(1.5, "hi", "hi"), (1.5, "hi", "hi"),
                                              (-1.5, "lo", "lo"), (-1.5, "lo", "lo"),
                                              (1.5, "hi", "hi#aug1")])]
    cfg = json.loads(json.dumps(DEFAULTS))
    cfg["normalization"]["prior_frames"] = 10.0  # the speakers, not the prior, set the scale
    prior = Stats(np.zeros(d), np.ones(d), 1000.0)
    inputs = normalise_items(items, cfg, prior)
    out = protocols.session_inputs(items, inputs, [0, 2], cfg, prior, keep=0.5)
    assert out[1] is inputs[1] and out[4] is inputs[4]  # training items untouched
    assert out[0][:, 1].mean() > inputs[0][:, 1].mean() + 0.2  # the high speaker stays high
    assert out[2][:, 1].mean() < inputs[2][:, 1].mean() - 0.2


def test_stream_functionals_reach_whole_speaker_statistics_at_the_last_utterance():
    need_extra("sklearn", "train")  # fitting the anchor
    import numpy as np

    from ser import anchor
    from ser.normalize import fit_functional_groups

    rng = np.random.default_rng(0)
    d = 27
    xs = [rng.normal(size=(40, d)) + (k % 3) for k in range(12)]
    speakers = ["a"] * 7 + ["b"] * 5
    fitted = anchor.fit(xs, speakers, [k % 2 for k in range(12)], prior_utterances=1.0)
    whole = fit_functional_groups(xs, speakers, fitted.prior, 1.0)
    streamed = protocols._stream_functional_stats(xs, speakers, fitted)
    order = protocols.stream_order(speakers)
    for n in (order[6], order[11]):       # each speaker's last utterance heard
        assert np.allclose(streamed[n].mean, whole[speakers[n]].mean)
        assert np.allclose(streamed[n].std, whole[speakers[n]].std)
    for n in (order[0], order[7]):        # heard first: the prior weighs half
        assert streamed[n].count == 1
        assert not np.allclose(streamed[n].mean, whole[speakers[n]].mean)


def test_lstm_folds_fuse_the_anchor_as_the_svm_folds_score_it(tmp_path, monkeypatch):
    """With ``anchor.weight`` the LSTM's P(high) is the weighted mean of the networks'
    (weight 0) and the anchor's (``--model svm``, whole speakers)."""
    import sys

    import numpy as np

    sys.path.insert(0, str(REPO / "tests"))
    from test_train import make_corpus

    from ser import train

    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    manifest = make_corpus(tmp_path / "data", speakers=4, per_class=3)
    over = {"train": {"epochs": 2, "batch_size": 8}, "data": {"val_fraction": 0.34}}
    cfg = train.load_config(None, {**over, "anchor": {"weight": 0.25}})
    alone = train.load_config(None, over)
    items, _ = train.load_items(train.read_manifests([manifest]), cfg, copies=0)
    test = [i for i, it in enumerate(items) if it.speaker == "toy_0"]
    rest = [i for i in range(len(items)) if i not in test]
    fused = protocols.lstm_fold(items, rest, test, cfg)
    net = protocols.lstm_fold(items, rest, test, alone)
    svm = protocols.svm_fold(items, rest, test, cfg)
    assert np.allclose(fused, 0.75 * net + 0.25 * svm, atol=1e-6)
    assert not np.allclose(fused, net)
    streamed = protocols.svm_fold(items, rest, test, {**cfg, "svm_stream": 1.0})
    assert streamed.shape == svm.shape and not np.allclose(streamed, svm)


def test_stream_folds_with_an_anchor_keep_the_networks_alone_beside(tmp_path, monkeypatch):
    """One stream run gives fused and networks-alone predictions, for a paired comparison."""
    import sys

    import numpy as np

    sys.path.insert(0, str(REPO / "tests"))
    from test_train import make_corpus

    from ser import train

    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    manifest = make_corpus(tmp_path / "data", speakers=4, per_class=3)
    over = {"train": {"epochs": 2, "batch_size": 8}, "data": {"val_fraction": 0.34}}
    cfg = train.load_config(None, {**over, "anchor": {"weight": 0.5}})
    items, _ = train.load_items(train.read_manifests([manifest]), cfg, copies=0)
    test = [i for i, it in enumerate(items) if it.speaker == "toy_0"]
    rest = [i for i in range(len(items)) if i not in test]
    fused, streams = protocols.lstm_fold(items, rest, test, cfg, stream_priors=(300.0,))
    assert sorted(streams) == ["300", "300-networks", "batch-networks", "file"]
    alone = protocols.lstm_fold(items, rest, test, train.load_config(None, over))
    assert np.allclose(streams["batch-networks"], alone, atol=1e-6)
    assert not np.allclose(streams["300"], streams["300-networks"])
    rep = protocols._run_folds(items, [(rest, test)], "lstm", cfg, "t", (300.0,))
    assert sorted(rep["stream"]) == ["300", "300-networks", "batch-networks", "file"]


def test_lone_files_are_each_a_fresh_stream():
    """The lone-file score gives every test file its own new stream, never a neighbour's."""
    import numpy as np

    class Stream:
        def __init__(self):
            self.seen = []

        def update(self, x):
            self.seen.append(float(x[0, 0]))

        def stats(self):
            return tuple(self.seen)

    class Runtime:
        def normalizer(self):
            return Stream()

        def p_high(self, xs, stats):
            return np.array([len(s) + s[0] for s in stats])

    class It:
        def __init__(self, v):
            self.x = np.full((2, 1), v)

    p = protocols.lone_p_high(Runtime(), [It(0.25), It(0.5), It(0.75)])
    assert p.tolist() == [1.25, 1.5, 1.75]


def test_folds_side_by_side_equal_folds_in_turn(tmp_path, monkeypatch, capsys):
    import sys

    sys.path.insert(0, str(REPO / "tests"))
    from test_train import make_corpus

    from ser import train

    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    manifest = make_corpus(tmp_path / "data", speakers=4, per_class=3)
    over = {"train": {"epochs": 2, "batch_size": 8}, "data": {"val_fraction": 0.34}}
    items, _ = train.load_items(train.read_manifests([manifest]), train.load_config(None, over),
                                copies=0)
    runs = {}
    for workers in (1, 2):
        cfg = train.load_config(None, {**over, "train": {**over["train"], "workers": workers}})
        runs[workers] = protocols.loso(items, "toy", "lstm", cfg, 0)
    assert runs[1]["folds"] == runs[2]["folds"] == 4
    assert runs[1]["predictions"] == runs[2]["predictions"]  # same items, order, P(high)
    assert runs[1]["ua"] == runs[2]["ua"]
    printed = capsys.readouterr().err
    for n in range(1, 5):  # every fold is reported as it ends, in either form
        assert printed.count(f"loso toy fold {n}/4:") == 2


def test_loco_runs_every_corpus_or_the_held_out_ones(monkeypatch):
    from types import SimpleNamespace

    items = [SimpleNamespace(corpus=c, group=g, labels={"arousal": 1})
             for c in ("ravdess", "ased", "emotiontts") for g in ("x", "x#aug1")]
    seen = []

    def fake_folds(items_, folds, model_name, cfg, label, *rest):
        (tr, te), = folds
        seen.append((label, sorted({items_[i].corpus for i in tr}), [items_[i].group for i in te]))
        return {"ua": 0.5}

    monkeypatch.setattr(protocols, "_run_folds", fake_folds)
    out = protocols.loco(items, "svm", {})
    assert [s[0] for s in seen] == ["loco ased", "loco emotiontts", "loco ravdess"]
    assert seen[0][1] == ["emotiontts", "ravdess"] and seen[0][2] == ["x"]  # no augmented test copy
    assert out["mean_ua"] == 0.5
    seen.clear()
    protocols.loco(items, "svm", {}, held_out=("ased",))
    assert [s[0] for s in seen] == ["loco ased"]


def test_unknown_corpus_is_refused():
    with pytest.raises(SystemExit, match="unknown corpus 'crema'"):
        protocols.main(["loco", "--corpora", "ravdess,crema"])
