"""The linear anchor: fitting, stream statistics, export, and late fusion in the runtime."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import need_extra

from ser import anchor
from ser import features as F
from ser.errors import InputError
from ser.normalize import (
    Stats,
    StreamNormalizer,
    fit_functional_groups,
    functionals,
)
from ser.runtime import ArousalModel

D = F.N_FEATURES


def _corpus(seed=0, speakers=6, per=10):
    """Utterances whose high class is louder and higher than its speaker's low class,
    each speaker with its own offset (larger than the class difference)."""
    rng = np.random.default_rng(seed)
    xs, spk, y = [], [], []
    for s in range(speakers):
        offset = rng.normal(scale=3.0, size=D)
        for k in range(per):
            label = k % 2
            x = offset + rng.normal(scale=0.5, size=(80, D))
            x[:, :3] += 1.0 * label
            xs.append(x.astype(np.float32))
            spk.append(f"s{s}")
            y.append(label)
    return xs, spk, y


def test_functionals_summarise_the_active_frames():
    x = np.random.default_rng(1).normal(size=(50, D))
    f = functionals(x)
    assert f.shape == (5 * D,) and np.isfinite(f).all()
    assert functionals(np.full((1, D), np.nan)).tolist() == [0.0] * (5 * D)  # no NaN out
    assert functionals(np.zeros((0, D))).tolist() == [0.0] * (5 * D)
    for n in (2, 3, 50):  # its percentiles are numpy's (linear interpolation)
        a = x[:n]
        want = np.percentile(a, [20, 50, 80], axis=0).ravel()
        assert np.allclose(functionals(a)[2 * D:], want, atol=1e-12)


def test_anchor_learns_arousal_relative_to_each_speaker():
    need_extra("sklearn", "train")  # fitting the anchor
    xs, spk, y = _corpus(0)
    fitted = anchor.fit(xs, spk, y)
    assert fitted.w.shape == (5 * D,) and fitted.prior.count == len(xs)
    txs, tspk, ty = _corpus(1)  # unseen speakers, own offsets
    table = fit_functional_groups(txs, tspk, fitted.prior, 1.0)
    p = fitted.p_high(txs, [table[s] for s in tspk])
    assert ((p >= 0.5) == np.array(ty, bool)).mean() > 0.9
    # with the training statistics alone the speakers' offsets swamp the class
    alone = fitted.p_high(txs, [fitted.prior] * len(txs))
    assert ((alone >= 0.5) == np.array(ty, bool)).mean() < 0.8
    assert fitted.p_high([], []).shape == (0,)


def test_stream_statistics_reach_the_whole_speakers_at_the_last_utterance():
    need_extra("sklearn", "train")  # fitting the anchor
    xs, spk, _ = _corpus(2, speakers=1, per=7)
    fitted = anchor.fit(*_corpus(3))
    frames = Stats(np.zeros(D), np.ones(D), 1e4)
    stream = StreamNormalizer(frames, 300.0, functional_prior=fitted.prior,
                              functional_prior_count=1.0)
    first = None
    for x in xs:
        stream.update(x)
        first = first or stream.stats().functionals
    whole = fit_functional_groups(xs, spk, fitted.prior, 1.0)["s0"]
    last = stream.stats().functionals
    assert np.allclose(last.mean, whole.mean) and np.allclose(last.std, whole.std)
    assert last.count == 7 and first.count == 1
    assert not np.allclose(first.mean, whole.mean)
    # without a functional prior the stream keeps frame statistics only
    plain = StreamNormalizer(frames, 300.0)
    plain.update(xs[0])
    assert plain.stats().functionals is None


def _export_pair(tmp_path, weight=0.5):
    """One network exported with an anchor fused at ``weight`` and without one."""
    torch = need_extra("torch", "train")

    from ser.export import export
    from ser.model import MultiTaskLSTM

    torch.manual_seed(0)
    net = MultiTaskLSTM(D, input_stats=True).eval()
    stats = Stats(np.zeros(D), np.ones(D) * 3.0, 1e5)
    norm = {"mode": "speaker", "adapt": "speaker", "prior_frames": 300.0}
    fitted = anchor.fit(*_corpus(4))
    common = dict(stats=stats, decimate=4, clip=6.0, temperature=1.5, normalization=norm)
    fused = export(net, tmp_path / "fused.npz", anchor=fitted, anchor_weight=weight, **common)
    plain = export(net, tmp_path / "plain.npz", **common)
    return ArousalModel.load(fused), ArousalModel.load(plain), fitted, fused


def test_runtime_fuses_the_anchor_where_the_speaker_is_known(tmp_path):
    fused, plain, fitted, _ = _export_pair(tmp_path)
    assert fused.anchor is not None and fused.anchor_weight == 0.5 and plain.anchor is None
    assert np.allclose(fused.anchor.w, fitted.w) and fused.anchor.b == pytest.approx(fitted.b)
    xs, spk, _ = _corpus(5)
    # global statistics: nothing is known of the speaker, the networks answer alone
    assert np.abs(fused.predict(xs) - plain.predict(xs)).max() < 1e-6
    stats = fused.group_stats(xs, spk)
    assert all(s.functionals is not None for s in stats)
    assert plain.group_stats(xs, spk)[0].functionals is None
    net = plain.p_high(xs, stats)
    table = fit_functional_groups(xs, spk, fitted.prior, 1.0)
    want = 0.5 * net + 0.5 * fitted.p_high(xs, [table[s] for s in spk])
    got = fused.predict(xs, stats)
    assert np.allclose(got[:, 1], want, atol=1e-6) and np.allclose(got.sum(1), 1.0, atol=1e-6)
    assert np.abs(fused.p_high(xs, stats, answer="file") - net).max() < 1e-6
    # the stream normaliser carries the functional statistics the anchor needs
    stream = fused.normalizer()
    stream.update(xs[0])
    assert stream.stats().functionals is not None
    assert fused.p_high([xs[0]], [stream.stats()])[0] != pytest.approx(
        plain.p_high([xs[0]], [stream.stats()])[0])


def test_a_zero_weight_anchor_changes_nothing(tmp_path):
    fused, plain, _, _ = _export_pair(tmp_path, weight=0.0)
    xs, spk, _ = _corpus(6)
    stats = fused.group_stats(xs, spk)
    assert np.abs(fused.predict(xs, stats) - plain.predict(xs, stats)).max() < 1e-6


def _rewrite(path, out, config_edit=None, drop=()):
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k not in drop}
    config = json.loads(str(arrays["config"]))
    if config_edit:
        config_edit(config)
    arrays["config"] = np.array(json.dumps(config))
    np.savez(out, **arrays)
    return out


def test_broken_anchors_are_refused_with_the_file_named(tmp_path):
    _, _, _, path = _export_pair(tmp_path)
    missing = _rewrite(path, tmp_path / "missing.npz", drop=("anchor.w",))
    with pytest.raises(InputError, match="missing.npz"):
        ArousalModel.load(missing)
    heavy = _rewrite(path, tmp_path / "heavy.npz",
                     lambda c: c["anchor"].update(weight=1.5))
    with pytest.raises(InputError, match="anchor.weight"):
        ArousalModel.load(heavy)


def test_the_config_bounds_the_anchor(tmp_path):
    from ser.train import load_config

    cfg = tmp_path / "c.yaml"
    for bad in ("weight: 1.5", "weight: -0.1", "c: 0", "prior_utterances: yes"):
        cfg.write_text(f"anchor:\n  {bad}\n")
        with pytest.raises(InputError, match="anchor."):
            load_config(cfg)
    cfg.write_text("anchor:\n  weight: 0.5\n")
    assert load_config(cfg)["anchor"]["weight"] == 0.5


def test_training_with_one_arousal_class_and_an_anchor_stops_before_training(tmp_path,
                                                                            monkeypatch):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_train import make_corpus

    from ser import train

    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    manifest = make_corpus(tmp_path / "data", speakers=2, per_class=2)
    rows = [json.loads(line) for line in manifest.read_text().splitlines()]
    manifest.write_text("".join(json.dumps(r) + "\n" for r in rows if r["arousal"] == "high"))
    over = {"data": {"train": [str(manifest)]}, "anchor": {"weight": 0.5},
            "output": str(tmp_path / "out"), "train": {"epochs": 1}}
    with pytest.raises(InputError, match="both arousal classes"):
        train.run(None, over, progress=False)
    assert not (tmp_path / "out" / "metrics.jsonl").exists()  # nothing trained, nothing half-written
