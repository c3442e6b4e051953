"""Global, grouped and streaming statistics agree with numpy and guard small groups."""

from __future__ import annotations

import numpy as np
import pytest

from ser import features as F
from ser import normalize as N

D = F.N_FEATURES


def frames(rng, n, shift=0.0, scale=1.0):
    x = rng.normal(shift, scale, size=(n, D)).astype(np.float32)
    x[:, 0] = -20.0  # energy column: all frames active
    return x


def test_running_matches_numpy_and_merges():
    rng = np.random.default_rng(0)
    a, b = frames(rng, 300, 2.0, 3.0), frames(rng, 200, -1.0, 0.5)
    whole = N.RunningStats(D).update(np.concatenate([a, b])).stats()
    merged = N.RunningStats(D).update(a).merge(N.RunningStats(D).update(b)).stats()
    ref = np.concatenate([a, b]).astype(np.float64)
    assert np.allclose(whole.mean, ref.mean(0)) and np.allclose(merged.mean, ref.mean(0))
    assert np.allclose(merged.std[1:], ref.std(0)[1:], rtol=1e-6)
    z = whole.apply(ref)
    assert np.allclose(z[:, 1:].mean(0), 0, atol=1e-5) and np.allclose(z[:, 1:].std(0), 1, atol=1e-4)


def test_silence_does_not_count():
    rng = np.random.default_rng(1)
    x = frames(rng, 100)
    silent = x.copy()
    silent[:, 0] = -100.0
    silent[:, 1:] = 50.0
    mask = N.active_mask(np.concatenate([x, silent]))
    assert mask[:100].all() and not mask[100:].any()


def test_grouped_and_prior_shrinkage():
    rng = np.random.default_rng(2)
    feats = [frames(rng, 500, 5.0), frames(rng, 500, -5.0), frames(rng, 10, 3.0)]
    groups = ["s1", "s2", "tiny"]
    prior = N.fit(feats)
    table = N.fit_groups(feats, groups, prior=prior, prior_frames=100)
    assert table["s1"].mean[1] > 4.0 and table["s2"].mean[1] < -4.0
    # ten frames against a 100-frame prior: pulled most of the way back to the global mean
    assert abs(table["tiny"].mean[1] - prior.mean[1]) < abs(3.0 - prior.mean[1]) / 5
    out = N.normalize_grouped(feats, groups)
    assert abs(out[0][:, 1].mean()) < 1e-4 and abs(out[1][:, 1].mean()) < 1e-4


def test_mean_weight_keeps_part_of_a_one_class_speakers_offset():
    rng = np.random.default_rng(3)
    loud, quiet = frames(rng, 400, 2.0), frames(rng, 400, -2.0)
    prior = N.fit([loud, quiet])
    full = N.fit_groups([loud], ["a"], prior=prior)["a"].apply(loud)
    half = N.fit_groups([loud], ["a"], prior=prior, mean_weight=0.5)["a"].apply(loud)
    assert abs(full[:, 1].mean()) < 1e-3
    assert half[:, 1].mean() > 0.5  # the speaker stays "higher" than average


def test_stream_converges_to_speaker_stats():
    rng = np.random.default_rng(4)
    prior = N.Stats(np.zeros(D), np.ones(D), 1000.0)
    stream = N.StreamNormalizer(prior, prior_frames=200)
    first = stream.push(frames(rng, 100, 4.0))
    assert first[:, 1].mean() > 1.0  # young stream: mostly the prior
    for _ in range(50):
        last = stream.push(frames(rng, 100, 4.0))
    assert abs(last[:, 1].mean()) < 0.3
    assert stream.stats().count == pytest.approx(5100)


def test_stream_with_a_functional_prior_keeps_the_functionals_it_heard():
    # the anchor z-normalises utterance functionals with the stream's own statistics of them
    rng = np.random.default_rng(5)
    prior = N.Stats(np.zeros(D), np.ones(D), 1000.0)
    f_prior = N.Stats(np.zeros(5 * D), np.ones(5 * D), 50.0)
    stream = N.StreamNormalizer(prior, prior_frames=200, functional_prior=f_prior,
                                functional_prior_count=2.0)
    utts = [frames(rng, 80, 3.0) for _ in range(6)]
    for x in utts:
        stream.push(x)
    got = stream.stats().functionals
    heard = np.array([N.functionals(x) for x in utts])
    want = (heard.sum(axis=0) + 2.0 * f_prior.mean) / (len(utts) + 2.0)  # shrunk by 2 utterances
    np.testing.assert_allclose(got.mean, want, rtol=1e-6, atol=1e-9)


def test_empty_without_prior_raises():
    with pytest.raises(ValueError):
        N.RunningStats(D).stats()


def test_session_keeps_a_one_class_speakers_offset_from_its_peers():
    rng = np.random.default_rng(5)
    # the session: a bored child (quiet) and two others, all on the same kind of microphone
    bored, a, b = frames(rng, 400, -1.0), frames(rng, 400, 1.0), frames(rng, 400, 0.5)
    feats, groups = [bored, a, b], ["bored", "a", "b"]
    prior = N.Stats(np.full(D, 10.0), np.ones(D), 1000.0)  # training corpora: another channel
    own = N.fit_groups(feats, groups, prior=prior)
    kept = N.fit_session_groups(feats, groups, ["game"] * 3, prior, mean_weight=0.5)
    assert abs(own["bored"].apply(bored)[:, 1].mean()) < 0.1  # own statistics erase it
    z = kept["bored"].apply(bored)[:, 1].mean()
    assert z < -0.3  # still heard below the other children
    # against the global (other channel) reference, mean_weight would have kept the channel
    glob = N.fit_groups(feats, groups, prior=prior, mean_weight=0.5)
    assert glob["bored"].apply(bored)[:, 1].mean() < -3.0
    # mean_weight 1: only the shrinkage target differs from fit_groups
    full = N.fit_session_groups(feats, groups, ["game"] * 3, prior, 0.0)
    assert np.allclose(full["a"].mean, N.fit_groups([a], ["a"])["a"].mean)


def test_a_group_in_two_sessions_is_refused():
    rng = np.random.default_rng(6)
    x = frames(rng, 50)
    with pytest.raises(ValueError, match="two sessions"):
        N.fit_session_groups([x, x], ["s", "s"], ["day1", "day2"], N.fit([x]))


def test_streams_of_one_session_pool_their_statistics():
    rng = np.random.default_rng(7)
    prior = N.Stats(np.zeros(D), np.ones(D), 1000.0)
    session = N.Session(prior, prior_frames=100)
    quiet = N.StreamNormalizer(prior, 100, mean_weight=0.5, session=session)
    loud = N.StreamNormalizer(prior, 100, mean_weight=0.5, session=session)
    alone = N.StreamNormalizer(prior, 100)
    for _ in range(20):
        x, y = frames(rng, 100, -2.0), frames(rng, 100, 2.0)
        zq = quiet.push(x)
        loud.push(y)
        za = alone.push(x)
    assert session.running.n == pytest.approx(4000)
    assert quiet.running.n == pytest.approx(2000)
    assert zq[:, 1].mean() < -0.7  # half of its offset from the session's mean (0) kept
    assert abs(za[:, 1].mean()) < 0.2  # alone, the stream's own statistics erase it
