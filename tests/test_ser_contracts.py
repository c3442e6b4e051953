"""Small contracts of the speech side that the mutation run found unpinned."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from conftest import need_extra

from ser import features as F
from ser import normalize as N
from ser import runtime, vad
from ser.errors import InputError


def test_vad_bands_follow_the_mel_scale_and_are_at_least_one_bin_wide():
    mel = 2595.0 * np.log10(1.0 + np.array([vad.F_MIN, vad.F_MAX]) / 700.0)
    hz = 700.0 * (10.0 ** (np.linspace(mel[0], mel[1], vad.N_BANDS + 1) / 2595.0) - 1.0)
    want = np.round(hz * vad.N_FFT / vad.SR).astype(int)
    for i in range(1, len(want)):
        want[i] = max(want[i], want[i - 1] + 1)
    edges = vad._band_edges()
    assert edges.tolist() == np.minimum(want, vad.N_FFT // 2 + 1).tolist()
    assert np.all(np.diff(edges) >= 1) and edges[0] == round(vad.F_MIN * vad.N_FFT / vad.SR)
    # each edge frequency maps back to its own band index, a frequency between to the nearest
    edge_hz = edges * vad.SR / vad.N_FFT
    assert [vad._band_index(f) for f in edge_hz] == list(range(len(edges)))
    assert vad._band_index(edge_hz[3] + 0.1 * (edge_hz[4] - edge_hz[3])) == 3


def test_vad_features_are_float32_frames():
    y = np.random.default_rng(0).normal(0, 0.05, 8000).astype(np.float32)
    x = vad.features(y)
    assert x.dtype == np.float32 and x.shape[0] == vad.n_frames(len(y)) and np.isfinite(x).all()


def test_mel_filterbank_is_htk_triangles_as_librosa_builds_them():
    librosa = need_extra("librosa", "dev")

    want = librosa.filters.mel(sr=F.SR, n_fft=F.N_FFT, n_mels=F.N_MELS, fmin=20.0,
                               fmax=F.SR / 2, htk=True, norm=None)
    got = F._mel_filterbank(F.N_MELS, F.N_FFT, F.SR)
    assert got.shape == want.shape and np.abs(got - want).max() < 1e-6


def test_quantiles_equal_numpy_percentiles():
    a = np.random.default_rng(1).normal(size=(37, 4))
    qs = (0.0, 0.1, 0.25, 0.5, 0.9, 1.0)
    want = np.percentile(a, [100 * q for q in qs], axis=0).ravel()
    assert np.allclose(N._quantiles(a, qs), want)


def test_grouped_normalisation_uses_the_mean_weight_and_matches_groups_one_to_one():
    rng = np.random.default_rng(2)
    feats = [rng.normal(3.0, 2.0, size=(200, 2)), rng.normal(-1.0, 0.5, size=(150, 2))]
    prior = N.Stats(np.zeros(2), np.ones(2), 1e4)
    full = N.normalize_grouped(feats, ["a", "b"], prior, 100.0, mean_weight=1.0)
    half = N.normalize_grouped(feats, ["a", "b"], prior, 100.0, mean_weight=0.5)
    assert all(x.dtype == np.float32 for x in full)
    table = N.fit_groups(feats, ["a", "b"], prior, 100.0, mean_weight=0.5)
    assert np.allclose(half[0], table["a"].apply(feats[0]))
    assert not np.allclose(half[0], full[0])
    with pytest.raises(ValueError):
        N.normalize_grouped(feats, ["a"], prior, 100.0)


def test_stats_without_a_prior_ignore_the_mean_weight():
    x = np.random.default_rng(3).normal(2.0, 3.0, size=(500, 3))
    r = N.RunningStats(3)
    r.update(x, active_only=False)
    s = r.stats(None, 0.0, 0.5)
    assert np.allclose(s.mean, x.mean(0)) and np.allclose(s.std, x.std(0), rtol=1e-3)
    assert s.apply(x).dtype == np.float32


def test_softmax_is_stable_for_large_logits():
    p = runtime._softmax(np.array([[1000.0, 0.0], [-1000.0, -999.0]]))
    assert np.isfinite(p).all() and np.allclose(p.sum(1), 1.0)
    assert p[0, 0] == pytest.approx(1.0) and p[1, 1] == pytest.approx(1 / (1 + np.exp(-1)))


def test_unreadable_model_and_bad_keep_offset_name_what_is_wrong(tmp_path):
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError, match=r"broken\.npz: not a "):
        runtime.ArousalModel.load(bad)
    model = runtime.ArousalModel.load()
    for value in (-0.1, 1.0, 2.0):
        with pytest.raises(InputError, match=r"--keep-offset.*must be at least 0 and below 1"):
            model.set_keep_offset(value, "--keep-offset")
    model.set_keep_offset(0.25)
    assert model.keep_offset == 0.25


def test_a_stream_uses_the_normaliser_it_is_given():
    from ser.recognize import Recognizer, UtteranceResult

    rec = Recognizer.from_pretrained()
    mine = rec.model.normalizer()
    stream = rec.stream(mine)
    assert stream.normalizer is mine and rec.stream().normalizer is not mine
    assert stream.push(np.zeros(1600, np.float32)) == [] and stream.state["buffered_seconds"] >= 0
    u = UtteranceResult(1.23456, 2.5, "high", 0.876543)
    assert u.to_dict() == {"start": 1.235, "end": 2.5, "arousal": "high", "p_high": 0.8765}


def test_child_stats_of_a_silent_child_and_the_default_model_offers_safe_actions():
    from ser.hookup import SAFE_ACTIONS, ChildStats, build_model, default_files

    assert ChildStats().as_dict() == {"utterances": 0, "crosstalk": 0, "high_pct": 0.0,
                                      "low_pct": 0.0, "mean_p_high": None}
    s = ChildStats(2, Counter(high=1, low=1), 1.2, crosstalk=3)
    assert s.as_dict() == {"utterances": 2, "crosstalk": 3, "high_pct": 50.0, "low_pct": 50.0,
                           "mean_p_high": 0.6}
    model = build_model(*default_files(), time_limit=2.0)
    state = model.initial_state()
    state.fluents[("arousal", "c1")] = -0.5
    safe = model.safe_steps(state, 0.0)
    assert safe and safe[0].name in SAFE_ACTIONS


def test_recorded_observations_of_another_sensor_reach_the_loop(tmp_path):
    from test_loop import ToyModel

    from planner.loop import EventLog
    from ser.hookup import run_session

    face = tmp_path / "face_c1.jsonl"
    face.write_text('{"t": 12.0, "fluent": "arousal", "value": -0.9, "confidence": 0.9}\n')
    log = EventLog()
    result = run_session(ToyModel(), {}, speed=0, log=log, observation_files={"c1": str(face)})
    seen = list(log.of_type("observation"))
    assert [(e["t"], e["child"], e["value"]) for e in seen] == [(12.0, "c1", -0.9)]
    assert any(e["action"] == "(cheer c1)" for e in log.of_type("dispatch"))
    assert result.summary["completed"]


def test_digital_silence_gives_the_same_vad_features_in_every_frame():
    # a stationary input: every running statistic (means over the last frames included)
    # must already agree with the steady state in the first frame
    x = vad.features(np.zeros(48000, np.float32))
    assert np.array_equal(x, np.repeat(x[:1], len(x), axis=0))
    assert x[0, list(vad.FEATURE_NAMES).index("above_mean")] == 0.0


def test_halfband_filter_passes_speech_and_stops_above_the_new_nyquist():
    h = F._halfband()

    def gain(f):
        return abs(np.sum(h * np.exp(-2j * np.pi * f * np.arange(len(h)) / F.SR)))

    assert len(h) == 11 and h.dtype == np.float32 and np.allclose(h, h[::-1])
    assert h.sum() == pytest.approx(1.0, abs=1e-6)
    assert gain(1000) > 0.95 and gain(6000) < 0.02 and gain(7000) < 0.02


def test_file_summary_shares_of_an_even_split():
    from ser.recognize import FileResult, UtteranceResult

    r = FileResult("x.wav", 9.0, [UtteranceResult(2 * i, 2 * i + 1, a, p) for i, (a, p) in
                                  enumerate([("high", 0.9), ("high", 0.8), ("low", 0.1), ("low", 0.3)])])
    assert r.summary() == {"utterances": 4, "high_pct": 50.0, "low_pct": 50.0}


def test_feature_cache_names_a_bad_file_once_and_counts_files(tmp_path, capsys):
    import soundfile as sf

    good, bad = tmp_path / "good.wav", tmp_path / "bad.wav"
    sf.write(good, np.random.default_rng(5).normal(0, 0.1, 8000).astype(np.float32), 16000)
    bad.write_bytes(b"RIFF not really")
    cache = F.FeatureCache(tmp_path / "cache")
    feats, errors = cache.get([good, bad], progress=True)
    assert feats[0].dtype == np.float32 and feats[1] is None and errors[0] is None
    assert errors[1].startswith(str(bad)) and errors[1].count(str(bad)) == 1
    assert " ?file/s]" in capsys.readouterr().err  # the progress bar counts files
    again, errors_again = cache.get([good, bad])  # from the cache file: the same
    assert np.array_equal(again[0], feats[0]) and errors_again == errors
    empty, _ = F.FeatureCache(tmp_path / "c2").get([bad])
    assert empty == [None]


def test_prior_pseudo_frames_pool_like_real_frames():
    # shrinking towards a prior by k pseudo-frames = pooling with k frames of the prior's
    # mean and variance: pooled mean and pooled second moment, worked out here
    rng = np.random.default_rng(6)
    x = rng.normal(1.0, 2.0, size=(300, 2))
    prior = N.Stats(np.array([-1.0, 4.0]), np.array([0.5, 3.0]), 1e4)
    r = N.RunningStats(2)
    r.update(x, active_only=False)
    k = 200.0
    got = r.stats(prior, k)
    mean = (x.sum(0) + k * prior.mean) / (len(x) + k)
    second = ((x**2).sum(0) + k * (prior.std**2 + prior.mean**2)) / (len(x) + k)
    assert np.allclose(got.mean, mean) and np.allclose(got.std, np.sqrt(second - mean**2))
    assert got.count == len(x)


def test_functionals_of_an_empty_utterance_are_zeros_and_session_groups_match_one_to_one():
    assert np.array_equal(N.functionals(np.zeros((0, 3), np.float32)), np.zeros(15))
    rng = np.random.default_rng(7)
    feats = [rng.normal(size=(50, 2)) for _ in range(3)]
    prior = N.Stats(np.zeros(2), np.ones(2), 1e4)
    table = N.fit_session_groups(feats, ["a", "b", "b"], ["s", "s", "s"], prior, 10.0)
    assert sorted(table) == ["a", "b"]
    with pytest.raises(ValueError):
        N.fit_session_groups(feats, ["a", "b"], ["s", "s", "s"], prior, 10.0)


def test_model_errors_say_exactly_what_is_wrong(tmp_path):
    import json
    import zipfile

    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError, match=r"broken\.npz: not a model file: not a \.npz archive$"):
        runtime.ArousalModel.load(bad)
    with pytest.raises(InputError, match=r"^keep_offset: must be at least 0 and below 1, not 2$"):
        runtime.ArousalModel.load().set_keep_offset(2.0)
    # an anchor weight outside [0, 1] in the model file
    heavy = tmp_path / "heavy.npz"
    with zipfile.ZipFile(runtime.DEFAULT_MODEL) as z:
        arrays = {n[:-4]: np.load(z.open(n), allow_pickle=False) for n in z.namelist()}
    config = json.loads(str(arrays["config"]))
    if not config.get("anchor"):
        pytest.skip("the shipped model has no anchor")
    config["anchor"]["weight"] = 1.5
    arrays["config"] = np.array(json.dumps(config))
    np.savez(heavy, **arrays)
    with pytest.raises(InputError, match=r"heavy\.npz: model file is incomplete or inconsistent "
                                         r"\(anchor\.weight must be in \[0, 1\]\)$"):
        runtime.ArousalModel.load(heavy)


def test_session_inputs_are_checked_against_the_problem(tmp_path):
    from ser.hookup import build_model, default_files, run_session

    model = build_model(*default_files(), time_limit=2.0)
    with pytest.raises(InputError, match=r"^c9: not a child of the problem \(children: c1, c2, c3\)$"):
        run_session(model, {"c9": str(tmp_path / "x.wav")}, speed=0)
    with pytest.raises(InputError, match=r"^--fail: 'fly' is not an action of the domain \(actions: "
                                         r"accommodate-distress, .*, move, pickup, tidy\)$"):
        run_session(model, {}, speed=0, failures=["fly@3"])


def test_a_microphone_file_is_read_one_loop_tick_at_a_time(tmp_path):
    import soundfile as sf
    from test_hookup import SR, FakeRecognizer, session
    from test_loop import ToyModel

    from planner.loop import EventLog, LoopConfig
    from ser.hookup import run_session

    mic = tmp_path / "c1.wav"
    sf.write(mic, session("HH"), SR, subtype="FLOAT")
    seen = []
    for tick in (0.1, 0.3):
        log = EventLog()
        run_session(ToyModel(), {"c1": str(mic)}, speed=0, log=log, recognizer=FakeRecognizer(),
                    config=LoopConfig(tick=tick))
        seen.append([round(x, 6) for e in log.of_type("observation") for x in (e["t"], e["end"])][:4])
    # bursts 0-2 s and 3-5 s, each closed after 0.5 s of silence; the stand-in recogniser
    # sees audio in chunks of one tick, so with 0.3 s chunks a burst ends at a chunk edge
    assert seen[0] == pytest.approx([2.5, 2.0, 5.5, 5.0])  # (t, end) of each observation
    assert seen[1] == pytest.approx([2.7, 2.1, 5.7, 5.1])


def test_active_frames_include_the_frame_exactly_at_the_range_below_the_95th_percentile():
    x = np.zeros((100, len(F.FEATURE_NAMES)), np.float32)
    x[:, N._ENERGY] = N.ACTIVE_RANGE_DB
    x[0, N._ENERGY], x[1, N._ENERGY] = 0.0, -1.0  # p95 is the range: the threshold is 0 dB
    mask = N.active_mask(x)
    assert mask[0] and not mask[1] and mask[2:].all()


def test_failure_specs_for_a_model_without_a_ground_task_are_not_checked():
    from planner.loop import FailureSpec
    from ser.hookup import _check_failures

    assert _check_failures(object(), [FailureSpec.parse("cheer@3")]) is None
