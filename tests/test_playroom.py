"""The playroom bench's scene builders: the rooms it reports on are what they claim."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import soundfile as sf

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench import playroom as pr  # noqa: E402
from bench import vad_testset as vt  # noqa: E402


def test_room_response_decays_by_60_db_at_its_rt60_with_the_stated_direct_ratio():
    rt60 = 0.5
    h = pr.room_response(rt60, np.random.default_rng(0)).astype(np.float64)
    assert len(h) == int(rt60 * 16000)
    assert abs(np.sum(h ** 2) - 1) < 1e-5
    direct, tail = h[0] ** 2, np.sum(h[1:] ** 2)
    assert abs(10 * np.log10(direct / tail) - (-5.0)) < 0.01
    # the tail's envelope: energy in the first and the last 50 ms, 60 dB apart over rt60
    w = 800
    first, last = np.mean(h[1:1 + w] ** 2), np.mean(h[-w:] ** 2)
    drop = 10 * np.log10(first / last)
    assert 50 < drop < 62


def test_a_session_is_labelled_after_its_transform(tmp_path):
    t = np.arange(16000) / 16000
    y = (0.3 * np.sin(2 * np.pi * 200 * t)).astype(np.float32)
    f = tmp_path / "u.wav"
    sf.write(f, np.concatenate([y, np.zeros(8000, np.float32)]), 16000)
    plain = vt.build_session([f], np.random.default_rng(0))
    silent_half = vt.build_session([f], np.random.default_rng(0),
                                   transform=lambda x: np.where(np.arange(len(x)) < 8000, 0, x))
    assert plain.labels.sum() > 40
    # the transform silenced the first half second: its 25 frames are no longer speech
    assert plain.labels.sum() - silent_half.labels.sum() >= 24
    assert np.abs(silent_half.y).max() > 0


def test_child_like_raises_the_pitch_by_the_semitones_asked():
    t = np.arange(16000) / 16000
    y = np.sin(2 * np.pi * 200 * t).astype(np.float32)
    up = pr.child_like(12.0)(y)
    spec = np.abs(np.fft.rfft(up[2000:14000] * np.hanning(12000)))
    peak_hz = np.argmax(spec) * 16000 / 12000
    assert abs(peak_hz - 400) < 5
    assert pr.child_like(0.0) is None
