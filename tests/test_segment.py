"""Utterance segmenter: the 0.5 s / 1 s rules, streaming emission, batch == stream."""

from __future__ import annotations

import numpy as np
import pytest

from ser.segment import StreamSegmenter, Utterance, segment, speech_ratio


def frames(*runs: tuple[int, int]) -> np.ndarray:
    """Decisions from (value, n_frames) runs."""
    return np.concatenate([np.full(n, bool(v)) for v, n in runs])


def test_short_silence_bridged_long_silence_splits():
    # 1.2 s speech, 0.48 s gap (bridged), 0.6 s speech, 0.5 s gap (splits), 1.0 s speech
    d = frames((0, 10), (1, 60), (0, 24), (1, 30), (0, 25), (1, 50), (0, 5))
    assert segment(d) == [Utterance(0.2, 2.48), Utterance(2.98, 3.98)]


def test_short_utterances_dropped_exact_one_second_kept():
    d = frames((1, 49), (0, 30), (1, 50), (0, 30))
    assert segment(d) == [Utterance(1.58, 2.58)]


def test_parameters_are_honoured():
    d = frames((1, 30), (0, 10), (1, 30), (0, 40))
    assert segment(d) == [Utterance(0.0, 1.4)]
    assert segment(d, min_silence=0.2) == [Utterance(0.0, 0.6), Utterance(0.8, 1.4)][:0]
    assert segment(d, min_silence=0.2, min_utterance=0.5) == [Utterance(0.0, 0.6),
                                                              Utterance(0.8, 1.4)]
    assert segment(d, frame_seconds=0.01, min_utterance=0.5) == [Utterance(0.0, 0.7)]


def test_empty_and_silent():
    assert segment(np.zeros(0, bool)) == []
    assert segment(np.zeros(500, bool)) == []
    assert speech_ratio(np.zeros(0, bool)) == 0.0
    assert speech_ratio(frames((1, 1), (0, 3))) == 0.25


def test_stream_emits_when_closed_not_before():
    seg = StreamSegmenter()
    assert seg.push(frames((1, 60))) == []
    assert seg.push(frames((0, 24))) == []  # 0.48 s: still open
    assert seg.push(frames((0, 1))) == [Utterance(0.0, 1.2)]  # 0.5 s of silence closes it
    assert seg.push(frames((1, 60))) == []
    assert seg.flush() == [Utterance(1.7, 2.9)]  # end of stream closes it
    assert seg.flush() == []


@pytest.mark.parametrize("seed", range(5))
def test_stream_equals_batch_any_chunking(seed):
    rng = np.random.default_rng(seed)
    runs = [(i % 2, int(rng.integers(1, 80))) for i in range(200)]
    d = frames(*runs)
    batch = segment(d)
    assert batch  # the random runs do form utterances
    seg = StreamSegmenter()
    got, i = [], 0
    while i < len(d):
        k = int(rng.integers(1, 40))
        got += seg.push(d[i:i + k])
        i += k
    got += seg.flush()
    assert got == batch
    for u in batch:
        assert u.duration >= 1.0 - 1e-9


def test_gaps_between_utterances_are_long_and_inside_short():
    rng = np.random.default_rng(9)
    d = rng.random(5000) < 0.9
    d[1000:1030] = False
    utts = segment(d, min_utterance=0.0)
    for a, b in zip(utts, utts[1:]):
        assert b.start - a.end >= 0.5 - 1e-9
    assert len(utts) == 2
