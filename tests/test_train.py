"""ser-train on a tiny synthetic corpus: reproducible, logged, checkpointed, DDP on 2 CPUs."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from conftest import need_extra

torch = need_extra("torch", "train")

from ser import train  # noqa: E402
from ser.cli.train import main as train_main  # noqa: E402
from ser.errors import InputError  # noqa: E402
from ser.runtime import ArousalModel  # noqa: E402

SR = 16000


def make_corpus(root: Path, speakers: int = 4, per_class: int = 5, seconds: float = 0.6) -> Path:
    """High arousal: loud, high, wobbling pitch; low: soft, low, steady. One JSON Lines manifest."""
    rng = np.random.default_rng(0)
    rows = []
    t = np.arange(int(seconds * SR)) / SR
    for s in range(speakers):
        base = 110.0 * (1.6 if s % 2 else 1.0)
        for arousal in ("high", "low"):
            for k in range(per_class):
                if arousal == "high":
                    f0 = base * 1.5 * (1 + 0.08 * np.sin(2 * np.pi * 5 * t))
                    amp = 0.5
                else:
                    f0, amp = base * np.ones_like(t), 0.08
                phase = 2 * np.pi * np.cumsum(f0) / SR
                y = sum(np.sin(h * phase) / h for h in range(1, 5)) * amp / 2
                y = y + 0.003 * rng.standard_normal(len(t))
                rel = f"spk{s}/{arousal}{k}.wav"
                (root / rel).parent.mkdir(parents=True, exist_ok=True)
                sf.write(root / rel, y.astype(np.float32), SR)
                rows.append({"id": f"s{s}_{arousal}{k}", "path": rel, "duration": seconds,
                             "speaker": f"toy_{s}", "gender": "male" if s % 2 == 0 else "female",
                             "corpus": "toy", "language": "xx",
                             "emotion": "angry" if arousal == "high" else "sad",
                             "arousal": arousal,
                             "valence": "negative", "naturalness": None})
    manifest = root / "toy.jsonl"
    manifest.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return manifest


def write_config(tmp_path: Path, manifest: Path, out: Path, epochs: int = 3) -> Path:
    cfg = tmp_path / f"cfg_{out.name}.yaml"
    cfg.write_text(
        f"data:\n  train: [{manifest}]\n  val_fraction: 0.25\n"
        "augment:\n  copies: 1\n"
        f"train:\n  epochs: {epochs}\n  batch_size: 8\n  patience: 10\n  seed: 3\n"
        f"output: {out}\n")
    return cfg


@pytest.fixture()
def corpus(tmp_path, monkeypatch):
    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    return make_corpus(tmp_path / "data")


def _records(path: Path):
    out = [json.loads(line) for line in path.read_text().splitlines()]
    for r in out:
        r.pop("seconds")
    return out


def test_train_is_reproducible_and_writes_everything(tmp_path, corpus):
    a = train.run(write_config(tmp_path, corpus, tmp_path / "a"), progress=False)
    b = train.run(write_config(tmp_path, corpus, tmp_path / "b"), progress=False)
    assert b["epochs"] == a["epochs"]
    assert a["epochs"] == 3 and a["val_utterances"] == 10 and a["train_utterances"] == 60
    assert _records(tmp_path / "a/metrics.jsonl") == _records(tmp_path / "b/metrics.jsonl")
    state = torch.load(tmp_path / "a/best.pt", weights_only=True)
    assert "lstm.weight_ih_l0" in state
    assert (tmp_path / "a/last.pt").exists()
    ma, mb = ArousalModel.load(tmp_path / "a/model.npz"), ArousalModel.load(tmp_path / "b/model.npz")
    for k in ma.w:
        assert np.array_equal(ma.w[k], mb.w[k]), k
    assert ma.config["normalization"]["adapt"] == "speaker"
    assert 0.05 < ma.temperature < 20
    summary = json.loads((tmp_path / "a/summary.json").read_text())
    assert 0.0 <= summary["validation"]["ece"] <= 1.0


def test_learns_the_toy_task(tmp_path, corpus):
    summary = train.run(write_config(tmp_path, corpus, tmp_path / "c", epochs=12), progress=False)
    assert summary["validation"]["ua"] >= 0.9


def test_temperature_scaling_fixes_overconfidence():
    g = torch.Generator().manual_seed(0)
    y = torch.randint(0, 2, (400,), generator=g)
    clean = (2 * y - 1).float() * 1.0 + torch.randn(400, generator=g)
    logits = torch.stack([-clean, clean], 1) * 6.0  # six times too confident
    t = train.fit_temperature(logits, y)
    assert 3.0 < t < 12.0


def test_config_errors(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("modle: {}\n")
    with pytest.raises(InputError, match="unknown config section"):
        train.load_config(bad)
    bad.write_text("normalization: {mode: per_planet}\n")
    with pytest.raises(InputError, match="normalization.mode"):
        train.load_config(bad)
    bad.write_text("data: [unclosed\n")
    with pytest.raises(InputError, match="YAML"):
        train.load_config(bad)
    assert train_main([str(tmp_path / "missing.yaml")]) == 2


def test_speaker_split_is_disjoint(corpus):
    rows = train.read_manifests([corpus])
    items, errors = train.load_items(rows, train.load_config(None), copies=0)
    tr, va = train.speaker_split(items, 0.25, 0)
    assert not errors and tr and va
    assert not {items[i].speaker for i in tr} & {items[i].speaker for i in va}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_torchrun_two_cpu_processes(tmp_path, corpus):
    out = tmp_path / "ddp"
    cfg = write_config(tmp_path, corpus, out, epochs=2)
    env = dict(os.environ, CUDA_VISIBLE_DEVICES="", OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2",
           "--master_addr", "127.0.0.1", "--master_port", str(_free_port()),
           "-m", "ser.cli.train", str(cfg), "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=240)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["world_size"] == 2
    assert len((out / "metrics.jsonl").read_text().splitlines()) == 2
    assert ArousalModel.load(out / "model.npz").config["hidden"] == 128


def test_tasks_in_config_replace_the_defaults(tmp_path):
    cfg = tmp_path / "single.yaml"
    cfg.write_text("tasks: {arousal: 1.0}\n")
    assert train.load_config(cfg)["tasks"] == {"arousal": 1.0}
    assert set(train.load_config(None)["tasks"]) == {"arousal", "gender", "valence", "naturalness"}


def test_ensemble_training_writes_one_model_of_k_members(tmp_path, corpus, capsys):
    cfg = write_config(tmp_path, corpus, tmp_path / "e", epochs=3)
    assert train_main([str(cfg), "--ensemble", "2", "--quiet"]) == 0
    assert "validation, mean of 2 members: UA" in capsys.readouterr().err
    summary = json.loads((tmp_path / "e/summary.json").read_text())
    assert summary["members"] == 2 and summary["epochs"] == [3, 3]
    assert len(summary["validation"]["members"]) == 2
    m = ArousalModel.load(tmp_path / "e/model.npz")
    assert m.members == 2 and len(m.config["temperature"]) == 2
    for k in (0, 1):
        assert (tmp_path / f"e/member{k}/best.pt").exists()
    members = {json.loads(line)["member"] for line in (tmp_path / "e/metrics.jsonl").open()}
    assert members == {0, 1}
    # member 0 is the single model of the same seed: same data, split and weights
    single = train.run(write_config(tmp_path, corpus, tmp_path / "s", epochs=3), progress=False)
    s = ArousalModel.load(tmp_path / "s/model.npz")
    assert single["members"] == 1
    assert np.array_equal(s.w["lstm.0.w_ih"][0], m.w["lstm.0.w_ih"][0])
    assert not np.array_equal(m.w["lstm.0.w_ih"][0], m.w["lstm.0.w_ih"][1])


def _item(corpus: str, arousal: int):
    labels = {"arousal": arousal, "gender": -1, "valence": -1, "naturalness": float("nan")}
    return train.Item(np.zeros((3, 2), np.float32), labels, "s", corpus, "s", f"{corpus}{arousal}")


def test_corpus_balance_gives_each_corpus_and_class_the_same_weight():
    items = [_item("big", 1)] * 6 + [_item("big", 0)] * 2 + [_item("small", 1), _item("small", 0)]
    w = train.corpus_class_weights(items, list(range(len(items))))
    total = {}
    for i, it in enumerate(items):
        key = (it.corpus, it.labels["arousal"])
        total[key] = total.get(key, 0.0) + w[i]
    assert sorted(total) == [("big", 0), ("big", 1), ("small", 0), ("small", 1)]
    assert np.allclose(list(total.values()), 2.5)  # 10 items, 4 cells: mean weight 1
    assert np.isclose(np.mean(list(w.values())), 1.0)


def test_sample_weights_weight_the_arousal_loss():
    from ser.model import multitask_loss

    logits = {"arousal": torch.tensor([[2.0, -2.0], [2.0, -2.0]])}
    targets = {"arousal": torch.tensor([0, 1])}  # first right, second wrong
    plain, _ = multitask_loss(logits, targets, {"arousal": 1.0})
    right, _ = multitask_loss(logits, targets, {"arousal": 1.0}, None, torch.tensor([1.0, 0.0]))
    wrong, _ = multitask_loss(logits, targets, {"arousal": 1.0}, None, torch.tensor([0.0, 1.0]))
    assert float(right) < float(plain) < float(wrong)


def test_balance_must_be_known(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("train: {balance: languages}\n")
    with pytest.raises(InputError, match="train.balance"):
        train.load_config(bad)


def test_file_members_learn_from_files_normalised_alone(tmp_path, corpus):
    cfg = write_config(tmp_path, corpus, tmp_path / "f", epochs=2)
    summary = train.run(cfg, {"train": {"file_ensemble": 1}}, progress=False)
    assert summary["members"] == 2 and summary["file_members"] == 1
    # the toy task is easy: both kinds of member must have learnt it (2 epochs give UA 1.0
    # here), each scored on its own held-out utterances
    for key in ("validation", "validation_file"):
        report = summary[key]
        assert report["ua"] >= 0.9, (key, report)
        assert report["n"] > 0 and sum(map(sum, report["confusion"])) == report["n"]
    m = ArousalModel.load(tmp_path / "f/model.npz")
    assert m.member_context == ("speaker", "file")
    assert m.file_switch_frames == 1000.0
    # the speaker member is the plain single model of the same seed
    single = ArousalModel.load(export_single(tmp_path, corpus))
    assert np.array_equal(single.w["lstm.0.w_ih"][0], m.w["lstm.0.w_ih"][0])
    assert not np.array_equal(m.w["lstm.0.w_ih"][0], m.w["lstm.0.w_ih"][1])


def export_single(tmp_path, corpus):
    train.run(write_config(tmp_path, corpus, tmp_path / "one", epochs=2), progress=False)
    return tmp_path / "one/model.npz"


def test_file_inputs_and_file_split(corpus):
    cfg = train.load_config(None, {"augment": {"copies": 1},
                                   "normalization": {"stream_prior_frames": 300}})
    items, _ = train.load_items(train.read_manifests([corpus]), cfg)
    prior = train.pool_prior(items, range(len(items)))
    alone = train.normalise_items(items, cfg, prior, mode="file")
    by_speaker = train.normalise_items(items, cfg, prior)
    assert len(alone) == len(items) and not np.allclose(alone[0], by_speaker[0])
    # one file's input does not depend on the other files of its speaker
    assert np.array_equal(train.normalise_items(items[:1], cfg, prior, mode="file")[0], alone[0])
    tr, va = train.file_split(items, 0.25, 0)
    held = {items[i].uid.partition("#")[0] for i in va}
    assert held and all("#aug" not in items[i].group for i in va)
    assert not held & {items[i].uid.partition("#")[0] for i in tr}  # copies go with their file
    assert {items[i].speaker for i in va} <= {items[i].speaker for i in tr}


def test_speaker_answer_is_checked(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("normalization: {speaker_answer: most}\n")
    with pytest.raises(InputError, match="speaker_answer"):
        train.load_config(bad)


def test_ensemble_sizes_are_checked(tmp_path):
    bad = tmp_path / "bad.yaml"
    for text in ("train: {file_ensemble: -1}\n", "train: {file_ensemble: two}\n",
                 "train: {ensemble: 0}\n", "train: {file_ensemble: true}\n"):
        bad.write_text(text)
        with pytest.raises(InputError, match="whole number"):
            train.load_config(bad)


def _by_member(path: Path):
    return sorted(_records(path), key=lambda r: (r["member"], r["epoch"]))


def test_members_trained_side_by_side_equal_those_trained_in_turn(tmp_path, corpus):
    more = {"ensemble": 2, "file_ensemble": 1}
    one = train.run(write_config(tmp_path, corpus, tmp_path / "w1", epochs=3),
                    {"train": {**more, "workers": 1}}, progress=False)
    two = train.run(write_config(tmp_path, corpus, tmp_path / "w2", epochs=3),
                    {"train": {**more, "workers": 2}}, progress=True)
    assert one["epochs"] == two["epochs"] == [3, 3, 3]
    # the parent relays every worker's records into the one log
    assert _by_member(tmp_path / "w1/metrics.jsonl") == _by_member(tmp_path / "w2/metrics.jsonl")
    a, b = ArousalModel.load(tmp_path / "w1/model.npz"), ArousalModel.load(tmp_path / "w2/model.npz")
    assert a.member_context == b.member_context == ("speaker", "speaker", "file")
    assert a.config["temperature"] == b.config["temperature"]
    for k in a.w:
        assert np.array_equal(a.w[k], b.w[k]), k
    for k in range(3):
        assert (tmp_path / f"w2/member{k}/best.pt").exists()


def test_worker_count(monkeypatch):
    from ser import parallel

    assert train.load_config(None)["train"]["workers"] == "auto"
    monkeypatch.setattr(parallel.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    assert parallel.workers("auto", 6) == 4
    assert parallel.workers("auto", 3) == 3  # at most one per job
    assert parallel.workers(2, 6) == 2
    assert parallel.workers("auto", 6, threads=2) == 1  # several threads each: in turn
    monkeypatch.setenv("WORLD_SIZE", "2")  # under torchrun each rank trains every member
    assert parallel.workers("auto", 6) == 1


def test_workers_are_checked(tmp_path):
    bad = tmp_path / "bad.yaml"
    for text in ("train: {workers: 0}\n", "train: {workers: many}\n", "train: {workers: true}\n",
                 "train: {workers: 2, threads: 2}\n"):
        bad.write_text(text)
        with pytest.raises(InputError, match="train.workers"):
            train.load_config(bad)


def test_epoch_items_draws_a_fresh_subset_only_above_the_cap(tmp_path, corpus, monkeypatch):
    """A cap at or above the training set trains exactly as none; under it, each epoch
    sees that many distinct items, a different draw each epoch."""
    seen = []
    batches = train._batches

    def spy(lengths, idx, batch_size, rng):
        seen.append(sorted(idx))
        return batches(lengths, idx, batch_size, rng)

    monkeypatch.setattr(train, "_batches", spy)
    base = train.run(write_config(tmp_path, corpus, tmp_path / "a"), progress=False)
    over = train.run(write_config(tmp_path, corpus, tmp_path / "b"),
                     {"train": {"epoch_items": base["train_utterances"]}}, progress=False)
    assert _records(tmp_path / "a/metrics.jsonl") == _records(tmp_path / "b/metrics.jsonl")
    assert over["epochs"] == base["epochs"]
    seen.clear()
    train.run(write_config(tmp_path, corpus, tmp_path / "c"), {"train": {"epoch_items": 20}},
              progress=False)
    assert [len(set(s)) for s in seen] == [20] * len(seen) and len(seen) == 3
    assert seen[0] != seen[1]
    assert _records(tmp_path / "a/metrics.jsonl") != _records(tmp_path / "c/metrics.jsonl")
