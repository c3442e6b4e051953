"""The numpy runtime equals torch within 1e-5; the .npz loads without pickle."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import need_extra

torch = need_extra("torch", "train")

from ser import features as F  # noqa: E402
from ser.errors import InputError  # noqa: E402
from ser.export import export  # noqa: E402
from ser.model import MultiTaskLSTM  # noqa: E402
from ser.normalize import Stats  # noqa: E402
from ser.runtime import DEFAULT_MODEL, ArousalModel, decimate, prepare  # noqa: E402

D = F.N_FEATURES


def torch_input(f, stats, dec, clip):
    """The network's input prepared here, in torch, not by ser.runtime.prepare: z-normalise
    by the stats, clip to +-clip, average each run of ``dec`` frames (the last run may be
    shorter)."""
    x = (torch.from_numpy(np.asarray(f, np.float64)) - torch.from_numpy(stats.mean)) \
        / torch.from_numpy(stats.std)
    x = torch.clamp(x, -clip, clip)
    return torch.stack([x[i:i + dec].mean(0) for i in range(0, len(x), dec)]).float()


def torch_probs(model, feats, stats, dec, clip, temperature):
    inputs = [torch_input(f, stats, dec, clip).numpy() for f in feats]
    lengths = torch.tensor([len(x) for x in inputs])
    x = torch.zeros(len(inputs), int(lengths.max()), D)
    for i, z in enumerate(inputs):
        x[i, : len(z)] = torch.from_numpy(z)
    with torch.no_grad():
        out = model(x, lengths)
    return torch.softmax(out["arousal"] / temperature, 1).numpy(), out


@pytest.mark.parametrize("pooling,input_stats", [("mean", False), ("attention", False),
                                                 ("attention", True)])
def test_export_matches_torch(tmp_path, pooling, input_stats):
    torch.manual_seed(0)
    model = MultiTaskLSTM(D, pooling=pooling, input_stats=input_stats).eval()
    rng = np.random.default_rng(0)
    stats = Stats(rng.normal(size=D), rng.uniform(0.5, 2, size=D), 100.0)
    path = export(model, tmp_path / "m.npz", stats, decimate=4, clip=6.0, temperature=1.3)
    rt = ArousalModel.load(path)
    feats = [rng.normal(size=(n, D)).astype(np.float32) * 2 for n in (1, 3, 37, 250, 120, 8)]
    got = rt.predict(feats)
    want, out = torch_probs(model, feats, stats, 4, 6.0, 1.3)
    beyond = sum(int((np.abs((f - stats.mean) / stats.std) > 6.0).sum()) for f in feats)
    assert beyond > 100  # the clip is part of what is compared
    assert np.abs(got - want).max() < 1e-5
    heads = rt.forward([rt.prepare(f) for f in feats])
    gender = torch.softmax(out["gender"], 1).numpy()
    assert np.abs(heads["gender"] - gender).max() < 1e-5
    assert np.abs(heads["naturalness"][:, 0] - torch.sigmoid(out["naturalness"][:, 0]).numpy()).max() < 1e-5
    assert np.allclose(rt.p_high(feats), got[:, 1])
    # batching must not change results: one at a time gives the same numbers
    single = np.concatenate([rt.predict([f]) for f in feats])
    assert np.abs(single - got).max() < 1e-6


def test_input_preparation_matches_an_independent_one():
    rng = np.random.default_rng(11)
    stats = Stats(rng.normal(size=D), rng.uniform(0.5, 2, size=D), 100.0)
    for n, dec in ((1, 4), (9, 4), (37, 3), (40, 1)):
        f = (rng.normal(size=(n, D)) * 8).astype(np.float32)  # many values beyond +-6
        want = torch_input(f, stats, dec, 6.0).numpy()
        got = prepare(f, stats, dec, 6.0)
        assert got.shape == want.shape == (-(-n // dec), D)
        assert np.abs(got - want).max() < 1e-5
        assert np.abs(got).max() <= 6.0 + 1e-6


def test_per_utterance_stats(tmp_path):
    torch.manual_seed(1)
    model = MultiTaskLSTM(D, tasks=("arousal",)).eval()
    stats = Stats(np.zeros(D), np.ones(D), 1.0)
    rt = ArousalModel.load(export(model, tmp_path / "m.npz", stats, 2, 8.0))
    f = np.random.default_rng(1).normal(size=(50, D)).astype(np.float32)
    shifted = Stats(np.full(D, 0.5), np.ones(D), 1.0)
    a = rt.predict([f, f], stats=[stats, shifted])
    assert np.allclose(a[0], rt.predict([f])[0]) and not np.allclose(a[0], a[1])
    assert np.allclose(a[1], rt.predict([f - 0.5])[0], atol=1e-6)


def test_decimate():
    x = np.arange(10, dtype=np.float32)[:, None]
    assert decimate(x, 4)[:, 0].tolist() == [1.5, 5.5, 8.5]
    assert decimate(x, 1).shape == (10, 1)


def test_load_rejects_bad_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        ArousalModel.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"hello")
    with pytest.raises(InputError):
        ArousalModel.load(junk)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(InputError, match="not a"):
        ArousalModel.load(other)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, format=np.array("ser-arousal-lstm/1"), config=np.array([{"a": 1}], dtype=object))
    with pytest.raises(InputError):
        ArousalModel.load(pickled)


def test_shipped_model_loads():
    if not DEFAULT_MODEL.exists():
        pytest.fail("the shipped model ser/assets/arousal_default.npz is missing")
    rt = ArousalModel.load()
    assert rt.feature_names == list(F.FEATURE_NAMES)
    assert rt.config["feature_version"] == F.VERSION
    assert rt.config["hidden"] == 128 and rt.config["layers"] == 2
    y = np.random.default_rng(0).normal(0, 0.05, F.SR).astype(np.float32)
    p = rt.predict([F.extract(y)])
    assert p.shape == (1, 2) and np.isclose(p.sum(), 1.0, atol=1e-5)
    json.dumps(rt.config)


def test_ensemble_is_the_mean_of_its_members(tmp_path):
    rng = np.random.default_rng(2)
    stats = Stats(rng.normal(size=D), rng.uniform(0.5, 2, size=D), 100.0)
    models = []
    for seed in (3, 4, 5):
        torch.manual_seed(seed)
        models.append(MultiTaskLSTM(D, pooling="attention", input_stats=True).eval())
    temps = [0.8, 1.5, 2.5]
    rt = ArousalModel.load(export(models, tmp_path / "e.npz", stats, 4, 6.0, temps))
    assert rt.members == 3 and rt.config["temperature"] == temps
    feats = [rng.normal(size=(n, D)).astype(np.float32) for n in (5, 90, 41)]
    want = np.mean([torch_probs(m, feats, stats, 4, 6.0, t)[0] for m, t in zip(models, temps)],
                   axis=0)
    assert np.abs(rt.predict(feats) - want).max() < 1e-5
    one = ArousalModel.load(export(models[1], tmp_path / "one.npz", stats, 4, 6.0, temps[1]))
    assert not np.allclose(one.predict(feats), rt.predict(feats))
    assert np.abs(one.predict(feats) - torch_probs(models[1], feats, stats, 4, 6.0, 1.5)[0]).max() < 1e-5


def test_ensemble_members_must_share_their_shape(tmp_path):
    stats = Stats(np.zeros(D), np.ones(D), 1.0)
    a, b = MultiTaskLSTM(D), MultiTaskLSTM(D, hidden=64)
    with pytest.raises(ValueError, match="architecture"):
        export([a, b], tmp_path / "x.npz", stats, 4, 6.0)
    with pytest.raises(ValueError, match="temperatures"):
        export([a, a], tmp_path / "x.npz", stats, 4, 6.0, [1.0, 2.0, 3.0])


def test_version_1_files_still_load(tmp_path):
    """A /1 file: one network, arrays without the member axis, scalar temperature."""
    from ser.export import _arrays, build_config

    torch.manual_seed(6)
    model = MultiTaskLSTM(D, tasks=("arousal",)).eval()
    stats = Stats(np.zeros(D), np.ones(D), 1.0)
    config = build_config(model, stats, 4, 6.0, 1.7)
    del config["members"]
    config["temperature"] = 1.7
    arrays = {k: (v[0] if not k.startswith("norm.") else v) for k, v in _arrays(model, stats).items()}
    path = tmp_path / "v1.npz"
    np.savez(path, format=np.array("ser-arousal-lstm/1"), config=np.array(json.dumps(config)),
             **arrays)
    rt = ArousalModel.load(path)
    f = [np.random.default_rng(3).normal(size=(60, D)).astype(np.float32)]
    assert rt.members == 1 and rt.temperature == pytest.approx(1.7)
    assert np.abs(rt.predict(f) - torch_probs(model, f, stats, 4, 6.0, 1.7)[0]).max() < 1e-5


def test_member_count_that_disagrees_with_the_arrays_is_refused(tmp_path):
    stats = Stats(np.zeros(D), np.ones(D), 1.0)
    path = export([MultiTaskLSTM(D), MultiTaskLSTM(D)], tmp_path / "two.npz", stats, 4, 6.0)
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    config = json.loads(str(arrays.pop("config")))
    config["members"] = 3
    bad = tmp_path / "bad.npz"
    np.savez(bad, config=np.array(json.dumps(config)), **arrays)
    with pytest.raises(InputError, match="bad.npz.*members"):
        ArousalModel.load(bad)


def test_a_model_of_other_features_is_refused(tmp_path):
    """Same input count or not, descriptors of another feature version mean other things."""
    stats = Stats(np.zeros(D), np.ones(D), 1.0)
    path = export(MultiTaskLSTM(D), tmp_path / "m.npz", stats, 4, 6.0)
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    config = json.loads(str(arrays.pop("config")))
    assert config["feature_version"] == F.VERSION
    config["feature_version"] = F.VERSION + 1
    np.savez(tmp_path / "other.npz", config=np.array(json.dumps(config)), **arrays)
    with pytest.raises(InputError, match=f"other.npz.*feature version {F.VERSION + 1}"):
        ArousalModel.load(tmp_path / "other.npz")


def test_trim_silence_keeps_the_margin_around_speech():
    from ser.runtime import trim_silence

    energy = F.FEATURE_NAMES.index("log_energy")
    x = np.zeros((100, D), np.float32)
    x[:, energy] = -100.0  # silence
    x[30:60, energy] = 0.0  # speech
    assert len(trim_silence(x, 5)) == 40 and trim_silence(x, 5)[5, energy] == 0.0
    assert len(trim_silence(x, 0)) == 30
    assert len(trim_silence(x, 50)) == 100  # margin clipped at the ends
    assert len(trim_silence(x[:0], 5)) == 0


def test_trim_margin_travels_with_the_model(tmp_path):
    torch.manual_seed(7)
    model = MultiTaskLSTM(D, tasks=("arousal",), input_stats=True).eval()
    stats = Stats(np.zeros(D), np.ones(D), 1.0)
    rt = ArousalModel.load(export(model, tmp_path / "t.npz", stats, 4, 6.0, 1.0, trim_margin=10))
    assert rt.trim_margin == 10
    energy = F.FEATURE_NAMES.index("log_energy")
    f = np.random.default_rng(4).normal(size=(200, D)).astype(np.float32)
    f[:, energy] = 0.0
    padded = f.copy()
    padded[:60, energy] = padded[-60:, energy] = -100.0
    core = padded[50:150]  # 10 frames of margin on each side of the speech
    assert np.abs(rt.predict([padded]) - rt.predict([core])).max() < 1e-6
    untrimmed = ArousalModel.load(export(model, tmp_path / "u.npz", stats, 4, 6.0, 1.0))
    assert untrimmed.trim_margin is None
    assert not np.allclose(untrimmed.predict([padded]), untrimmed.predict([core]))


def _two_kinds(tmp_path, switch=100.0):
    """A model of one speaker member and one file member, and each alone."""
    rng = np.random.default_rng(7)
    stats = Stats(rng.normal(size=D), rng.uniform(0.5, 2, size=D), 1e5)
    torch.manual_seed(8)
    spk, fil = (MultiTaskLSTM(D, input_stats=True).eval() for _ in range(2))
    norm = {"mode": "speaker", "adapt": "speaker", "prior_frames": 300.0,
            "file_switch_frames": switch}
    both = ArousalModel.load(export([spk, fil], tmp_path / "both.npz", stats, 4, 6.0, [1.2, 2.0],
                                    norm, member_context=["speaker", "file"]))
    alone = [ArousalModel.load(export(m, tmp_path / f"{n}.npz", stats, 4, 6.0, t, norm))
             for n, m, t in (("s", spk, 1.2), ("f", fil, 2.0))]
    return both, alone, stats


def test_file_members_answer_where_the_speaker_is_unheard(tmp_path):
    both, (spk, fil), stats = _two_kinds(tmp_path)
    rng = np.random.default_rng(9)
    feats = [rng.normal(size=(n, D)).astype(np.float32) for n in (60, 140)]
    own = [Stats(f.mean(0), f.std(0) + 0.5, 60.0) for f in feats]  # the utterance's own frames
    wide = [Stats(s.mean, s.std, 5000.0) for s in own]  # the same plus a speaker's history
    assert both.members == 2 and both.member_context == ("speaker", "file")
    assert np.abs(both.predict(feats, wide) - spk.predict(feats, wide)).max() < 1e-6
    assert np.abs(both.predict(feats, own) - fil.predict(feats, own)).max() < 1e-6
    assert np.abs(both.predict(feats) - fil.predict(feats)).max() < 1e-6  # global statistics
    assert not np.allclose(spk.predict(feats, own), fil.predict(feats, own))
    # a mixed batch is answered utterance by utterance; `heard` overrides the statistics' count
    mixed = both.predict(feats, [wide[0], own[1]])
    assert np.allclose(mixed[0], spk.predict(feats[:1], wide[0])[0], atol=1e-6)
    assert np.allclose(mixed[1], fil.predict(feats[1:], own[1])[0], atol=1e-6)
    told = both.predict(feats, wide, heard=[0.0, 1e4])
    assert np.allclose(told[0], fil.predict(feats[:1], wide[0])[0], atol=1e-6)
    assert np.allclose(told[1], spk.predict(feats[1:], wide[1])[0], atol=1e-6)
    assert both.heard_frames(feats, [None, both.stats]).tolist() == [0.0, 0.0]


def test_member_context_must_name_each_member(tmp_path):
    both, _, _ = _two_kinds(tmp_path)
    with np.load(tmp_path / "both.npz") as z:
        arrays = {k: z[k] for k in z.files}
    config = json.loads(str(arrays["config"]))
    for bad in (["speaker"], ["speaker", "planet"]):
        config["member_context"] = bad
        arrays["config"] = np.array(json.dumps(config))
        path = tmp_path / "bad.npz"
        np.savez(path, **arrays)
        with pytest.raises(InputError, match="member_context"):
            ArousalModel.load(path)


def test_a_young_stream_is_answered_by_the_file_members(tmp_path):
    from ser.normalize import StreamNormalizer

    both, (spk, fil), _ = _two_kinds(tmp_path, switch=150.0)
    rng = np.random.default_rng(10)
    stream = StreamNormalizer(both.stats, both.prior_frames)
    answered = []
    for _ in range(4):
        x = rng.normal(size=(100, D)).astype(np.float32)
        stream.running.update(x)
        s = stream.stats()
        p = both.predict([x], s)
        answered.append("file" if np.allclose(p, fil.predict([x], s), atol=1e-6) else
                        "speaker" if np.allclose(p, spk.predict([x], s), atol=1e-6) else "?")
    # heard before each utterance: 0, 100, 200, 300 frames; the switch is at 150
    assert answered == ["file", "file", "speaker", "speaker"]


def test_speaker_answer_both_averages_all_members_where_the_speaker_is_known(tmp_path):
    both, (spk, fil), stats = _two_kinds(tmp_path)
    with np.load(tmp_path / "both.npz") as z:
        arrays = {k: z[k] for k in z.files}
    config = json.loads(str(arrays["config"]))
    config["normalization"]["speaker_answer"] = "both"
    arrays["config"] = np.array(json.dumps(config))
    np.savez(tmp_path / "avg.npz", **arrays)
    avg = ArousalModel.load(tmp_path / "avg.npz")
    rng = np.random.default_rng(11)
    feats = [rng.normal(size=(80, D)).astype(np.float32)]
    own = Stats(feats[0].mean(0), feats[0].std(0) + 0.5, 80.0)
    wide = Stats(own.mean, own.std, 5000.0)
    want = (spk.predict(feats, wide) + fil.predict(feats, wide)) / 2
    assert np.abs(avg.predict(feats, wide) - want).max() < 1e-6  # known speaker: all members
    assert np.abs(avg.predict(feats, own) - fil.predict(feats, own)).max() < 1e-6  # unheard
    assert np.abs(both.predict(feats, wide, answer="both") - want).max() < 1e-6
    config["normalization"]["speaker_answer"] = "most"
    arrays["config"] = np.array(json.dumps(config))
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(InputError, match="speaker_answer"):
        ArousalModel.load(tmp_path / "bad.npz")


def test_keep_offset_sessions_and_group_statistics(tmp_path):
    from ser.normalize import fit_groups, fit_session_groups

    model = ArousalModel.load()
    assert model.keep_offset == 0.0 and model.session() is None
    rng = np.random.default_rng(0)
    feats = [(model.stats.mean + model.stats.std * rng.normal(s, 1.0, (150, D))).astype(np.float32)
             for s in (-1, -1, 1, 1)]
    groups, sessions = ["a", "a", "b", "b"], ["game"] * 4
    plain = fit_groups(feats, groups, prior=model.stats, prior_frames=model.prior_frames)
    got = model.group_stats(feats, groups, sessions)  # keep_offset 0: sessions change nothing
    assert np.allclose(got[0].mean, plain["a"].mean)
    model.keep_offset = 0.25
    session = model.session()
    s1, s2 = model.normalizer(session), model.normalizer(session)
    assert s1.session is s2.session is session and s1.mean_weight == 0.75
    assert model.normalizer().session is None  # a lone stream keeps the model's own rule
    want = fit_session_groups(feats, groups, sessions, model.stats, model.prior_frames, 0.75)
    got = model.group_stats(feats, groups, sessions)
    assert np.allclose(got[0].mean, want["a"].mean) and np.allclose(got[3].std, want["b"].std)
    assert not np.allclose(got[0].mean, plain["a"].mean)
    # the format carries it; a value outside [0, 1) is refused on load
    cfg = dict(model.config)
    cfg["normalization"] = {**cfg["normalization"], "keep_offset": 1.5}
    with pytest.raises(ValueError, match="keep_offset"):
        ArousalModel(cfg, {k: np.asarray(v) for k, v in model.w.items()} | {
            "norm.mean": model.stats.mean, "norm.std": model.stats.std})


def test_networks_without_a_temperature_are_unscaled():
    # a model file's config may leave the temperature out: every member's is then 1
    from ser.runtime import ArousalModel, Networks

    shipped = ArousalModel.load().networks
    config = {k: v for k, v in shipped.config.items() if k != "temperature"}
    bare = Networks(config, shipped.w)
    assert bare.temperatures.tolist() == [1.0] * shipped.members


def test_a_setting_set_on_the_model_reaches_the_part_that_uses_it():
    # --keep-offset sets the model's keep_offset; the Normalisation part must use it
    from ser.runtime import ArousalModel

    rt = ArousalModel.load()
    rt.set_keep_offset(0.4)
    assert rt.normalisation.keep_offset == 0.4
    assert rt.session() is not None  # the children's streams now share one session
    assert rt.normalizer(rt.session()).mean_weight == pytest.approx(0.6)


def test_a_delegated_setting_reads_and_sets_the_parts_own():
    # the helper behind the model's settings (keep_offset, clip, ...), on a class of its own:
    # it runs at import, so the model's properties alone would not show a broken one
    from types import SimpleNamespace

    from ser.runtime import _delegate

    class Holder:
        clip = _delegate("part", "clip")

        def __init__(self):
            self.part = SimpleNamespace(clip=3.0)

    h = Holder()
    assert h.clip == 3.0
    h.clip = 5.0
    assert h.part.clip == 5.0 and h.clip == 5.0 and not hasattr(h.part, "None")
