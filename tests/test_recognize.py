"""The recogniser: file and stream agree, memory is bounded, the model's sense is sane."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from ser import audio
from ser.recognize import FileResult, Recognizer, UtteranceResult

CLIPS = [  # RAVDESS actor 01: neutral, angry (strong), calm, fearful (strong)
    "ravdess/Actor_01/03-01-01-01-01-01-01.flac",
    "ravdess/Actor_01/03-01-05-02-01-01-01.flac",
    "ravdess/Actor_01/03-01-02-01-02-01-01.flac",
    "ravdess/Actor_01/03-01-06-02-02-02-01.flac",
]


@pytest.fixture(scope="module")
def recognizer() -> Recognizer:
    return Recognizer.from_pretrained()


@pytest.fixture(scope="module")
def session(corpora_root) -> np.ndarray:
    """Four real utterances 1.5 s apart, under one steady background noise."""
    rng = np.random.default_rng(0)
    gap = np.zeros(int(1.5 * audio.SR), np.float32)
    parts = [gap]
    for rel in CLIPS:
        parts += [audio.load(corpora_root / rel), gap]
    y = np.concatenate(parts)
    return y + rng.normal(0, 1e-4, len(y)).astype(np.float32)


def _stream(recognizer: Recognizer, y: np.ndarray, chunk: int) -> list[UtteranceResult]:
    stream = recognizer.stream()
    out = []
    for i in range(0, len(y), chunk):
        out += stream.push(y[i:i + chunk])
    return out + stream.flush()


def test_file_and_stream_give_the_same_utterances(recognizer, session, tmp_path):
    path = tmp_path / "session.wav"
    sf.write(path, session, audio.SR, subtype="FLOAT")
    from_file = recognizer.recognize_file(path)
    assert isinstance(from_file, FileResult)
    assert len(from_file.utterances) >= len(CLIPS) - 1
    for chunk in (1600, 7919):  # 100 ms microphone chunks, and an odd size
        streamed = _stream(recognizer, session, chunk)
        assert [(u.start, u.end, u.arousal) for u in streamed] == [
            (u.start, u.end, u.arousal) for u in from_file.utterances
        ]
        np.testing.assert_allclose([u.p_high for u in streamed],
                                   [u.p_high for u in from_file.utterances], atol=1e-6)
    for u in from_file.utterances:
        assert u.arousal == ("high" if u.p_high >= recognizer.threshold else "low")
    assert from_file.duration == pytest.approx(len(session) / audio.SR, abs=1e-3)


def test_a_speakers_normalizer_carries_over_into_each_file(recognizer, session, tmp_path):
    path = tmp_path / "session.wav"
    sf.write(path, session, audio.SR, subtype="FLOAT")
    speaker = recognizer.model.normalizer()
    first = recognizer.recognize_file(path, normalizer=speaker)
    heard = speaker.running.n
    assert first.utterances and heard > 0  # the file's frames went into the speaker's statistics
    recognizer.recognize_file(path, normalizer=speaker)
    assert speaker.running.n == 2 * heard


def test_high_arousal_clips_score_higher_than_low(recognizer, corpora_root):
    p = [recognizer.recognize_file(corpora_root / rel, segment="none").utterances[0].p_high
         for rel in CLIPS]
    # neutral, angry, calm, fearful: the high-arousal pair outscores the low pair
    assert min(p[1], p[3]) > max(p[0], p[2])


def test_stream_keeps_only_the_open_utterance(recognizer):
    stream = recognizer.stream()
    rng = np.random.default_rng(1)
    for _ in range(600):  # one minute of steady quiet noise in 100 ms chunks
        assert stream.push(rng.normal(0, 1e-4, 1600).astype(np.float32)) == []
    assert stream.state["buffered_seconds"] < 1.0
    assert stream.flush() == []


def test_whole_file_as_one_utterance(recognizer, corpora_root):
    result = recognizer.recognize_file(corpora_root / CLIPS[1], segment="none")
    assert len(result.utterances) == 1
    u = result.utterances[0]
    assert u.start == 0.0 and u.end == pytest.approx(result.duration, abs=1e-3)
    assert 0.0 < u.p_high < 1.0
    assert u.arousal == ("high" if u.p_high >= recognizer.threshold else "low")
    # the label follows the threshold, the probability does not: just above p_high it is low,
    # at p_high exactly it is high (>=), and p_high stays the same number either way
    for threshold, label in ((u.p_high + 1e-6, "low"), (u.p_high, "high"), (u.p_high - 1e-6, "high")):
        rec = Recognizer.from_pretrained(threshold=threshold)
        v = rec.recognize_file(corpora_root / CLIPS[1], segment="none").utterances[0]
        assert (v.arousal, v.p_high) == (label, u.p_high), threshold


def test_long_utterances_are_classified_in_windows(corpora_root):
    rec = Recognizer.from_pretrained(max_utterance=1.0)
    y = audio.load(corpora_root / CLIPS[1])  # about 2.4 s of speech
    u = rec.recognize_array(y)
    assert len(u.utterances) >= 2
    assert all(b.start >= a.end - 1e-6 for a, b in zip(u.utterances, u.utterances[1:]))


def test_summary_shares():
    r = FileResult("x.wav", 10.0, [UtteranceResult(0, 1, "high", 0.9),
                                   UtteranceResult(2, 3, "low", 0.1),
                                   UtteranceResult(4, 5, "low", 0.2)])
    assert r.summary() == {"utterances": 3, "high_pct": 33.3, "low_pct": 66.7}
    assert FileResult("y.wav", 1.0).summary() == {"utterances": 0, "high_pct": 0.0, "low_pct": 0.0}


def test_speech_that_never_pauses_is_classified_as_it_comes(corpora_root):
    """Continuous speech (or noise the VAD calls speech) must not grow the buffer."""
    rec = Recognizer.from_pretrained(max_utterance=3.0)
    clips = sorted((corpora_root / "ravdess" / "Actor_05").glob("03-01-0[35]-02-*.flac"))
    voiced = [audio.load(p)[int(0.9 * audio.SR):int(2.4 * audio.SR)] for p in clips]
    y = np.concatenate(voiced * 2)  # 24 s of speech with few pauses of 0.5 s
    stream = rec.stream()
    before_flush, peak = [], 0.0
    for i in range(0, len(y), 1600):
        before_flush += stream.push(y[i:i + 1600])
        peak = max(peak, stream.state["buffered_seconds"])
    results = before_flush + stream.flush()
    assert len(before_flush) >= 5, "windows come out while the speech goes on"
    assert peak < 3.0 + 1.0
    assert all(b.start >= a.end - 1e-6 for a, b in zip(results, results[1:]))
    again = rec.recognize_array(y).utterances
    assert [(u.start, u.end) for u in again] == [(u.start, u.end) for u in results]


def test_an_open_utterance_gives_its_window_as_soon_as_its_speech_fills_it(corpora_root):
    # the open utterance's speech reaches exactly one window (50 frames of 20 ms = 1 s):
    # that window is classified now, not one frame later; the next one waits until it is full
    from types import SimpleNamespace

    rec = Recognizer.from_pretrained(max_utterance=1.0)
    y = audio.load(corpora_root / CLIPS[1])[:2 * audio.SR]
    stream = rec.stream()
    stream._buffer, stream._buffer_start = y.copy(), 0
    stream.segmenter = SimpleNamespace(open_start_frame=0, open_end_frame=50)
    got = stream._classify_long_open()
    assert [(u.start, u.end) for u in got] == [(0.0, 1.0)]
    assert got[0].p_high == pytest.approx(rec.stream().classify(y[:audio.SR], 0.0).p_high, abs=1e-6)
    stream.segmenter = SimpleNamespace(open_start_frame=0, open_end_frame=99)
    assert stream._classify_long_open() == []  # 0.98 s more speech: not yet a window
    stream.segmenter = SimpleNamespace(open_start_frame=0, open_end_frame=100)
    assert [(u.start, u.end) for u in stream._classify_long_open()] == [(1.0, 2.0)]
