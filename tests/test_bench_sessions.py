"""bench/bench_sessions.py: the median-F0 split, the scoring of detections, the recordings."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import soundfile

REPO = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("bench_sessions", REPO / "bench" / "bench_sessions.py")
bs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bs)


def _voice(f0: float, seconds: float = 1.0, sr: int = 16000) -> np.ndarray:
    """A buzzy harmonic tone with a little vibrato: voiced frames at about ``f0``."""
    t = np.arange(int(seconds * sr)) / sr
    phase = 2 * np.pi * f0 * (t + 0.002 * np.sin(2 * np.pi * 5 * t))
    return (0.1 * sum(np.sin(k * phase) / k for k in range(1, 8))).astype(np.float32)


def test_median_f0_split_calls_the_upper_half_high():
    segments = [_voice(f) for f in (120, 260, 140, 240, 130, 250)]
    assert bs.f0_split(segments).tolist() == [0, 1, 0, 1, 0, 1]


def test_score_takes_the_most_overlapping_detection_and_counts_misses():
    truth = [(1.0, 3.0, "high"), (4.0, 6.0, "low"), (7.0, 9.0, "low"), (10.0, 12.0, "high")]
    detected = [(0.9, 3.1), (3.9, 5.0), (5.0, 6.2), (7.1, 8.0)]  # the last utterance is missed
    answers = np.array([0.9, 0.2, 0.8, 0.1])
    ua, missed = bs.score(truth, detected, answers)
    # high: 1 of 2 (the missed one is wrong); low: 2 of 2 (4-6 s takes 3.9-5.0 s, not 5.0-6.2 s)
    assert missed == 1 and ua == pytest.approx((0.5 + 1.0) / 2)
    late, _ = bs.score(truth, detected, answers, heard_from=4.0)  # 4 s of speech before 7 s
    assert late == pytest.approx((0.0 + 1.0) / 2)


def test_recording_holds_the_clips_at_the_times_it_returns(tmp_path):
    clips = []
    for n, (f0, label) in enumerate([(120, "low"), (250, "high"), (130, "low")]):
        path = tmp_path / f"c{n}.wav"
        soundfile.write(path, _voice(f0, 1.5), 16000)
        clips.append(({"arousal": label, "duration": 1.5}, path, 2.0))
    truth = bs.build("spk", clips, "pink", tmp_path / "rec.wav")
    y, sr = soundfile.read(tmp_path / "rec.wav")
    assert sr == 16000 and [t[2] for t in truth] == ["low", "high", "low"]
    assert truth[0][0] == pytest.approx(3.0) and truth[1][0] == pytest.approx(6.5)
    assert len(y) / sr == pytest.approx(truth[-1][1] + 1.0, abs=1e-3)
    speech = y[int(truth[1][0] * sr):int(truth[1][1] * sr)]
    pause = y[int(truth[0][1] * sr) + 100:int(truth[1][0] * sr) - 100]
    snr = 10 * np.log10(np.mean(speech**2) / np.mean(pause**2))
    assert 13 < snr < 17  # pink noise at 15 dB below the speech


def test_plan_refuses_speakers_of_one_class_or_too_little_speech(tmp_path):
    rows = [({"arousal": "high", "duration": 5.0}, tmp_path / f"{n}.wav") for n in range(60)]
    assert bs.plan(rows, "one-class") is None
    rows += [({"arousal": "low", "duration": 5.0}, tmp_path / f"l{n}.wav") for n in range(60)]
    got = bs.plan(rows, "both")
    total = 1.0 + sum(p + r["duration"] for r, _, p in got)
    assert bs.MIN_SECONDS <= total <= bs.MAX_SECONDS
    assert bs.plan(rows[:5] + rows[60:65], "short") is None  # about 80 s with the pauses
