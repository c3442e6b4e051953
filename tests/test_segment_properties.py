"""The segmenter against a plain reference, and batch == stream, for any decisions (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ser.segment import StreamSegmenter, Utterance, segment


def reference(d, frame_seconds, min_silence, min_utterance):
    """Speech runs; runs with fewer than min_silence frames of silence between them joined;
    utterances shorter than min_utterance dropped; frame counts rounded to the nearest."""
    gap = max(1, math.floor(min_silence / frame_seconds + 0.5))
    shortest = max(1, math.floor(min_utterance / frame_seconds + 0.5)) if min_utterance > 0 else 0
    runs, t = [], 0
    while t < len(d):
        if d[t]:
            s = t
            while t < len(d) and d[t]:
                t += 1
            if runs and s - runs[-1][1] < gap:
                runs[-1][1] = t
            else:
                runs.append([s, t])
        else:
            t += 1
    return [Utterance(round(s * frame_seconds, 6), round(e * frame_seconds, 6))
            for s, e in runs if e - s >= shortest]


decisions = st.lists(st.tuples(st.booleans(), st.integers(1, 40)), max_size=30).map(
    lambda runs: np.array([v for v, n in runs for _ in range(n)], bool))


@settings(max_examples=150, deadline=None, derandomize=True)
@given(decisions, st.sampled_from([0.01, 0.02]), st.sampled_from([0.1, 0.2, 0.5]),
       st.sampled_from([0.0, 0.1, 0.3, 1.0]))
def test_segment_equals_the_reference(d, frame_seconds, min_silence, min_utterance):
    assert segment(d, frame_seconds, min_silence, min_utterance) == reference(
        d, frame_seconds, min_silence, min_utterance)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(decisions, st.lists(st.integers(0, 1200), max_size=12))
def test_stream_equals_batch_for_any_chunking(d, cuts):
    seg = StreamSegmenter(0.02, 0.2, 0.3)
    bounds = [0, *sorted(c for c in cuts if c <= len(d)), len(d)]
    out = []
    for a, b in zip(bounds, bounds[1:]):
        out += seg.push(d[a:b])
        assert seg.frames_seen == b
        if seg.open_start_frame is not None:
            assert d[seg.open_start_frame] and seg.open_end_frame <= b and d[seg.open_end_frame - 1]
    out += seg.flush()
    assert out == segment(d, 0.02, 0.2, 0.3)
    assert seg.open_start_frame is None and seg.open_end_frame is None
