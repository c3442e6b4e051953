"""The seam: utterance results -> arousal observations -> the planning loop."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from test_loop import ToyModel

from planner.loop import EventLog, LoopConfig
from ser.errors import InputError
from ser.hookup import (
    ArousalFilter,
    FilterConfig,
    SpeechSensor,
    arousal_value,
    parse_mics,
    run_session,
)
from ser.runtime import ArousalModel

SR = 16000


@dataclass(frozen=True)
class Result:
    start: float
    end: float
    arousal: str
    p_high: float


class LoudnessStream:
    """A stand-in recogniser: loud bursts are high arousal, quiet ones low."""

    def __init__(self):
        self.t = 0.0
        self.start = None
        self.silence = 0.0
        self.peak = 0.0

    def push(self, chunk):
        dur = len(chunk) / SR
        rms = float(np.sqrt(np.mean(chunk ** 2))) if len(chunk) else 0.0
        out = []
        if rms > 0.005:
            self.start = self.t if self.start is None else self.start
            self.silence, self.peak = 0.0, max(self.peak, rms)
        elif self.start is not None:
            self.silence += dur
            if self.silence >= 0.5:
                out.append(self._close(self.t + dur - self.silence))
        self.t += dur
        return out

    def _close(self, end):
        p = 0.95 if self.peak > 0.1 else 0.05
        result = Result(self.start, end, "high" if p >= 0.5 else "low", p)
        self.start, self.peak, self.silence = None, 0.0, 0.0
        return result

    def flush(self):
        return [self._close(self.t - self.silence)] if self.start is not None else []


class FakeRecognizer:
    def stream(self):
        return LoudnessStream()


def session(pattern, seconds_each=2.0, gap=1.0):
    """Audio with one burst per letter: 'H' loud (high), 'L' quiet (low), '.' silence."""
    rng = np.random.default_rng(0)
    parts = []
    for ch in pattern:
        n = int(seconds_each * SR)
        amp = {"H": 0.3, "L": 0.02, ".": 0.0}[ch]
        parts.append((amp * rng.standard_normal(n)).astype(np.float32))
        parts.append(np.zeros(int(gap * SR), np.float32))
    return np.concatenate(parts)


def chunks(y, fail_after=None):
    step = int(0.1 * SR)
    for i in range(0, len(y), step):
        if fail_after is not None and i >= fail_after * SR:
            raise InputError("mic.flac", "corrupt frame at 3.0 s")
        yield y[i:i + step]


def run(mics, fail_after=None, **kw):
    audio = {name: session(p) for name, p in mics.items()}
    log = EventLog()
    result = run_session(ToyModel(work=10.0), {c: c for c in mics}, speed=0, log=log,
                         recognizer=FakeRecognizer(),
                         source_factory=lambda c: chunks(audio[c], fail_after),
                         config=LoopConfig(tick=0.1), **kw)
    return result, log


def test_mapping_is_linear_onto_the_domain_scale():
    assert arousal_value(0.5) == 0.0
    assert arousal_value(1.0) == 1.0 and arousal_value(0.0) == -1.0
    assert arousal_value(0.75) == pytest.approx(0.5)
    assert arousal_value(1.7) == 1.0


def test_filter_gain_is_modest_shrinks_with_evidence_and_grows_with_silence():
    f = ArousalFilter(FilterConfig())
    first = f.gain(1.0, 2.0)
    second = f.gain(2.0, 2.0)
    assert 0.2 < first < 0.35 and second < first
    short = ArousalFilter().gain(1.0, 0.5)
    assert short < first
    late = ArousalFilter()
    late.gain(1.0, 2.0)
    assert late.gain(600.0, 2.0) > first
    # the Kalman gain by hand: P / (P + R / w), P = 0.25 + 0.005 * 1, w = min(1, duration / 2)
    assert first == pytest.approx(0.255 / (0.255 + 0.8))
    assert short == pytest.approx(0.255 / (0.255 + 0.8 / 0.25))
    assert ArousalFilter().gain(1.0, 6.0) == pytest.approx(first)  # longer weighs no more


def test_one_low_utterance_does_not_replan_but_several_do():
    one, log1 = run({"c1": "HL"})
    assert one.summary["replan_count"] == 0 and not list(log1.of_type("action_aborted"))
    several, log2 = run({"c1": "LLLL"})
    # the first low utterance moves the belief off the prediction (a deviation replan, the
    # plan unchanged); the second takes c1 below 0, which breaks the running work's
    # over-all: that work is aborted at once and the new plan cheers c1 first
    replans = [(e["reason"], e["t"]) for e in log2.of_type("replan")]
    assert [r for r, _ in replans] == ["initial", "arousal_deviation", "conditions"]
    beliefs = [e["belief"] for e in log2.of_type("observation")]
    assert beliefs[0] > 0 > beliefs[1]
    aborted = list(log2.of_type("action_aborted"))
    assert [(e["action"], e["t"]) for e in aborted] == [("(work t1)", replans[2][1])]
    dispatched = [(e["t"], e["action"]) for e in log2.of_type("dispatch")]
    later = [(t, a) for t, a in dispatched if t >= replans[2][1]]
    assert later[0] == (replans[2][1], "(cheer c1)")
    assert [a for _, a in dispatched].count("(work t1)") == 2  # aborted, then redone
    assert several.summary["completed"]


def test_per_child_summary_counts_utterances_like_the_papers_table():
    result, _ = run({"c1": "HHHL", "c2": "LL"})
    c1, c2 = result.children["c1"], result.children["c2"]
    assert c1["utterances"] == 4 and c1["high_pct"] == 75.0 and c1["low_pct"] == 25.0
    assert c2["utterances"] == 2 and c2["low_pct"] == 100.0


def test_corrupt_stream_is_marked_lost_and_the_loop_goes_on():
    result, log = run({"c1": "HHHH"}, fail_after=3.0)
    lost = list(log.of_type("stream_lost"))
    assert len(lost) == 1 and "corrupt frame" in lost[0]["why"] and lost[0]["t"] == pytest.approx(3.1)
    assert result.children["c1"]["utterances"] == 1  # the first burst, flushed
    assert result.summary["completed"] and result.summary["children"]["c1"]["lost"]


def test_recording_that_ends_early_is_reported():
    result, log = run({"c1": "H"})
    lost = list(log.of_type("stream_lost"))
    assert lost and lost[0]["why"].startswith("recording ended")
    assert result.summary["completion_time"] == pytest.approx(30.002)


def test_observation_events_carry_the_utterance():
    _, log = run({"c1": "H"})
    obs = next(log.of_type("observation"))
    assert obs["label"] == "high" and obs["p_high"] == 0.95 and obs["value"] == pytest.approx(0.9)
    assert 0 < obs["confidence"] < 0.4 and obs["end"] - obs["start"] == pytest.approx(2.0, abs=0.2)


def test_bad_arguments_are_input_errors():
    assert parse_mics(["C1=a.flac", "c2=b.flac"]) == {"c1": "a.flac", "c2": "b.flac"}
    for bad in (["c1"], ["=a"], ["c1=a", "c1=b"]):
        with pytest.raises(InputError):
            parse_mics(bad)
    with pytest.raises(InputError, match="not a child"):
        run({"kenny": "H"})
    with pytest.raises(InputError, match="ACTION@TIME"):
        run({"c1": "H"}, failures=["work"])


def test_sensor_polls_in_step_with_the_loop_clock():
    y = session("H")
    sensor = SpeechSensor("c1", chunks(y), LoudnessStream())
    assert sensor.poll(0.05) == [] and sensor.audio_t == pytest.approx(0.1)
    sensor.poll(1.0)
    assert sensor.audio_t == pytest.approx(1.0)


def test_interrupt_flushes_the_half_heard_utterance():
    y = session("HHHH")

    class Interrupting(SpeechSensor):
        def poll(self, t):
            if t >= 4.0:
                raise KeyboardInterrupt
            return super().poll(t)

    sensor = Interrupting("c1", chunks(y), LoudnessStream())
    from planner.loop import Loop, SimClock

    log = EventLog()
    summary = Loop(ToyModel(), SimClock(), log, [sensor], LoopConfig()).run()
    assert summary["interrupted"]
    late = [e for e in log.of_type("observation") if e.get("acted_on") is False]
    assert len(late) == 1 and late[0]["start"] == pytest.approx(3.0, abs=0.2)
    assert summary["children"]["c1"]["utterances"] == 2


class SessionModel:
    """Records what the hookup asks of the arousal model's normalisation."""

    def __init__(self, keep_offset=0.0):
        self.keep_offset = keep_offset
        self.normalizers = []

    set_keep_offset = ArousalModel.set_keep_offset  # the real check

    def session(self):
        return object() if self.keep_offset > 0 else None

    def normalizer(self, session=None):
        self.normalizers.append(session)
        return ("normalizer", session)


class SessionRecognizer(FakeRecognizer):
    def __init__(self, model):
        self.model = model
        self.given = []

    def stream(self, normalizer=None):
        self.given.append(normalizer)
        return LoudnessStream()


def test_keep_offset_gives_the_childrens_streams_one_session():
    audio = {"c1": session("HL"), "c2": session("LL")}

    def go(model, **kw):
        rec = SessionRecognizer(model)
        run_session(ToyModel(work=10.0), {c: c for c in audio}, speed=0, recognizer=rec,
                    source_factory=lambda c: chunks(audio[c]), config=LoopConfig(tick=0.1), **kw)
        return rec

    plain = go(SessionModel())
    assert plain.given == [None, None]  # no session: each stream its own, as before
    shared = go(SessionModel(), keep_offset=0.25)
    assert shared.model.keep_offset == 0.25
    (_, s1), (_, s2) = shared.given
    assert s1 is not None and s1 is s2  # both children's streams pool one session
    with pytest.raises(InputError, match="keep-offset"):
        go(SessionModel(), keep_offset=1.0)


class AttributingStream(LoudnessStream):
    """Like a StreamRecognizer: an utterance its sensor does not accept is never classified."""

    accept = None

    def _kept(self, results):
        return [r for r in results if self.accept is None or self.accept(r.start, r.end)]

    def push(self, chunk):
        return self._kept(super().push(chunk))

    def flush(self):
        return self._kept(super().flush())


def test_sensors_sharing_a_crosstalk_arbiter_give_a_leak_to_its_child():
    # b's microphone hears only a's bursts, 15 dB down and 2 ms late: loud enough for b's
    # recogniser to find them, but a's, so b classifies none and notes each one
    from planner.loop import Observation, SensorNote
    from ser.listen.crosstalk import CrossTalk

    y = session("H.H.H")
    leak = np.concatenate([np.zeros(32, np.float32), y[:-32]]) * np.float32(10 ** (-15 / 20))
    ct = CrossTalk()
    a = SpeechSensor("a", chunks(y), AttributingStream(), crosstalk=ct)
    b = SpeechSensor("b", chunks(leak), AttributingStream(), crosstalk=ct)
    out = {"a": [], "b": []}
    for k in range(1, 200):
        for s in (a, b):
            out[s.child] += s.poll(0.1 * k)
    for s in (a, b):
        out[s.child] += s.close(20.0)
    notes = [e for e in out["b"] if isinstance(e, SensorNote)]
    assert [e for e in out["b"] if isinstance(e, Observation)] == []
    assert len(notes) == 3 and all(n.kind == "crosstalk" for n in notes)
    assert b.stats.crosstalk == 3
    assert len([e for e in out["a"] if isinstance(e, Observation)]) == 3
