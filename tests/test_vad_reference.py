"""The GMM VAD's decision stage against a reference written here, and exact decisions pinned.

The reference is the documented rule done the plain way, frame by frame in float64:
edge-pad the LLRs, average them over the past/future context and over the shorter clean
context, blend the two by the frame's cleanliness, and call the frame speech where that
is above the frame's threshold and, where the model has an edge rule, a frame within its
edge context has a speech-band SNR of at least ``edge_snr``. The wearer gating of other work is a later stage; the raw
decisions pinned here are the GMM VAD's own.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ser import audio, vad

CLIP = "ravdess/Actor_01/03-01-05-02-01-01-01.flac"  # angry, strong: one utterance
MARGIN = 1e-4  # frames this close to their threshold may round either way in float32


@pytest.fixture(scope="module")
def model() -> vad.GMMVad:
    return vad.GMMVad.default()


@pytest.fixture(scope="module")
def signal(corpora_root) -> np.ndarray:
    """The clip between 0.5 s silences, under fixed white noise (seed 24, sd 3e-3)."""
    y = audio.load(corpora_root / CLIP)
    pad = np.zeros(8000, np.float32)
    y = np.concatenate([pad, y, pad])
    return (y + np.random.default_rng(24).normal(0, 3e-3, len(y))).astype(np.float32)


def reference(llr, thr, r, past, future, clean, energetic=None, edge=(0, 0)):
    """(decisions, smoothed score minus threshold) by the documented rule."""
    llr = np.asarray(llr, np.float64)
    padded = np.concatenate([np.repeat(llr[:1], past), llr, np.repeat(llr[-1:], future)])
    cp, cf = clean
    out, margin = [], []
    for t in range(len(llr)):
        centre = t + past
        mean = padded[centre - past:centre + future + 1].mean()
        mean_clean = padded[centre - cp:centre + cf + 1].mean()
        score = mean + float(r[t]) * (mean_clean - mean) - float(thr[t])
        if energetic is not None:  # edge-padded like the LLRs
            near = [energetic[min(max(t + j, 0), len(llr) - 1)]
                    for j in range(-edge[0], edge[1] + 1)]
            if not any(near):
                score = -np.inf
        out.append(score > 0)
        margin.append(score)
    return np.array(out, bool), np.array(margin)


def _agree(got, want, margin):
    sure = np.abs(margin) > MARGIN
    assert sure.mean() > 0.95
    np.testing.assert_array_equal(got[sure], want[sure])


def test_shipped_model_decisions_follow_the_reference_rule(model, signal):
    llr, thr, r, en = model.scores(vad.features(signal))
    want, margin = reference(llr, thr, r, model.context_past, model.context_future,
                             model.context_clean, en if model.edge_snr is not None else None,
                             model.edge_context)
    got = model.decide(signal)
    assert len(got) == vad.n_frames(len(signal)) == len(want)
    _agree(got, want, margin)
    # the thresholds here lie on both sides of 0, so the sign of the comparison matters
    assert thr.min() < 0 < thr.max()


def test_exact_decisions_on_a_fixed_signal(model, signal):
    d = model.decide(signal)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], d.astype(int), [0]]))).reshape(-1, 2)
    # one utterance: frames 62 .. 178 (1.24 s .. 3.58 s), as the shipped model decides it
    # (the clean clip's energy labels: frames 76 .. 177)
    assert edges.tolist() == [[62, 179]]
    assert len(d) == 256 and int(d.sum()) == 117


@settings(max_examples=80, deadline=None, derandomize=True)
@given(st.integers(1, 60), st.integers(0, 2**32 - 1), st.integers(0, 6), st.integers(0, 6),
       st.integers(0, 6), st.integers(0, 6), st.booleans(), st.integers(0, 6),
       st.integers(0, 6))
def test_decide_scores_equals_the_reference_for_any_scores(n, seed, past, future, cp, cf,
                                                          edge, ep, ef):
    rng = np.random.default_rng(seed)
    cp, cf, ep, ef = min(cp, past), min(cf, future), min(ep, past), min(ef, future)
    m = vad.GMMVad.default()
    m.context_past, m.context_future, m.context_clean = past, future, (cp, cf)
    m.edge_snr, m.edge_context = (1.0, (ep, ef)) if edge else (None, (0, 0))
    llr = rng.normal(0, 3, n).astype(np.float32)
    thr = rng.uniform(-2, 2, n).astype(np.float32)
    r = rng.uniform(0, 1, n).astype(np.float32)
    en = rng.random(n) < 0.3
    want, margin = reference(llr, thr, r, past, future, (cp, cf), en if edge else None,
                             (ep, ef))
    got = m.decide_scores(llr, thr, r, en if edge else None)
    sure = np.abs(margin) > MARGIN
    np.testing.assert_array_equal(got[sure], want[sure])


@pytest.fixture(scope="module")
def short(model, signal):
    """2 s around the start of speech, and its batch decisions."""
    y = signal[8000:40000]
    return y, model.decide(y)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.lists(st.integers(0, 32000), max_size=25))
def test_stream_equals_batch_for_any_chunking(model, short, cuts):
    """Any split of the audio into chunks (empty, one-sample, odd) gives the batch's decisions."""
    y, batch = short
    s = model.stream()
    bounds = [0, *sorted(cuts), len(y)]
    parts = [s.push(y[a:b]) for a, b in zip(bounds, bounds[1:])]
    parts.append(s.flush())
    assert np.array_equal(np.concatenate(parts), batch)
    assert batch.any() and not batch.all()
