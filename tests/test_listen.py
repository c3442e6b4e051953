"""The listening stage: level descriptors, wearer gate, listener, cross-talk, band limits."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from ser import audio, segment, vad
from ser.errors import InputError
from ser.listen import Listener, bandwidth, levels
from ser.listen.crosstalk import CrossTalk
from ser.listen.wearer import WearerGate, with_lags

EXAMPLES = Path(__file__).resolve().parent.parent / "ser" / "assets" / "examples"


def _clip(name: str) -> np.ndarray:
    return audio.load(EXAMPLES / f"{name}.flac")


def _spans(name: str) -> list[tuple[float, float]]:
    meta = json.loads((EXAMPLES / "sessions.json").read_text())
    return [(c["start"], c["end"]) for c in meta[name]["clips"]]


def _level(y: np.ndarray, spans) -> float:
    mask = np.zeros(len(y), bool)
    for a, b in spans:
        mask[int(a * audio.SR):int(b * audio.SR)] = True
    return float(np.mean(y[mask].astype(np.float64) ** 2))


def _talk_without_pause(name: str, n: int, shift: float) -> np.ndarray:
    """A clip's speech with its pauses cut, looped to ``n`` samples from ``shift`` s on."""
    y = _clip(name)
    speech = np.concatenate([y[int(a * audio.SR):int(b * audio.SR)] for a, b in _spans(name)])
    e = levels.frame_energy(speech)
    keep = np.repeat(e > e.max() * 1e-4, vad.FRAME)[:len(speech)]  # within 40 dB of the peak
    speech = speech[keep]
    k = int(shift * audio.SR)
    return np.resize(np.roll(speech, -k), n).astype(np.float32)


@pytest.fixture(scope="module")
def playroom():
    """c1 wears the microphone; c2 and c3 talk at once without pause, together 15 dB
    below c1's level (the issue's playroom), plus faint noise.  Returns the mix and the reference:
    the utterances the VAD finds in c1's own signal with the same noise."""
    y1 = _clip("c1")
    n = len(y1)
    speech = np.repeat(vad.GMMVad.default().decide(y1), vad.FRAME)[:n]
    p1 = float(np.mean(y1[speech].astype(np.float64) ** 2))  # c1's active speech level
    bg = np.zeros(n, np.float32)
    for name, shift in (("c2", 0.0), ("c3", 5.0)):
        part = _talk_without_pause(name, n, shift)
        bg += part / np.float32(np.sqrt(np.mean(part.astype(np.float64) ** 2)))
    bg *= np.float32(np.sqrt(p1 / np.mean(bg.astype(np.float64) ** 2) / 10 ** 1.5))
    rng = np.random.default_rng(0)
    noise = rng.standard_normal(n).astype(np.float32) * np.float32(np.sqrt(p1) * 10 ** (-40 / 20))
    ref = segment.segment(vad.GMMVad.default().decide((y1 + noise).astype(np.float32)))
    assert len(ref) == len(_spans("c1"))
    return (y1 + bg + noise).astype(np.float32), [(u.start, u.end) for u in ref]

def _matched(utts, spans, iou: float = 0.5) -> int:
    hits = 0
    for a, b in spans:
        for u in utts:
            inter = min(b, u.end) - max(a, u.start)
            if inter > 0 and inter / (max(b, u.end) - min(a, u.start)) >= iou:
                hits += 1
                break
    return hits


def _inside_pauses(utts, spans) -> int:
    """Utterances that overlap none of the wearer's own speech."""
    return sum(all(min(b, u.end) - max(a, u.start) <= 0 for a, b in spans) for u in utts)


# ------------------------------------------------------------------ the wearer, not the room


def _frame_f1(pred: np.ndarray, truth: np.ndarray) -> float:
    tp = np.sum(pred & truth)
    return float(2 * tp / max(1, 2 * tp + np.sum(pred & ~truth) + np.sum(~pred & truth)))


def test_listener_hears_the_wearer_far_better_than_the_vad_alone(playroom):
    # a short scene (57 s) of one corpus's voices: harder than the bench's, where the gate
    # reaches frame F1 0.88 at 15 dB; here it must still clearly beat the VAD alone
    y, spans = playroom
    truth = vad.GMMVad.default().decide(_clip("c1"))
    gated, alone = Listener().decide(y), Listener(wearer=False).decide(y)
    assert _frame_f1(gated, truth) >= 0.65
    assert _frame_f1(gated, truth) >= _frame_f1(alone, truth) + 0.2
    assert _matched(segment.segment(gated), spans) >= _matched(segment.segment(alone), spans) + 3


def test_anyone_is_the_vad_itself(playroom):
    y, _ = playroom
    assert np.array_equal(Listener(wearer=False).decide(y[:16000 * 20]),
                          vad.GMMVad.default().decide(y[:16000 * 20]))


def test_quiet_room_keeps_every_vad_utterance():
    # alone in a quiet room the gate must not cost the wearer's soft (low-arousal) speech
    y = _clip("c1")
    ref = segment.segment(vad.GMMVad.default().decide(y))
    utts = segment.segment(Listener().decide(y))
    assert _matched(utts, [(u.start, u.end) for u in ref], iou=0.8) == len(ref)


@pytest.mark.parametrize("gain_db", [-30.0, 30.0])
def test_decisions_do_not_depend_on_gain(playroom, gain_db):
    # a recording peaking at -6 dBFS over room tone at -60 dBFS; much quieter rooms reach
    # the VAD's digital-silence floor (-123 dBFS per FFT bin) at -30 dB, and a few
    # decisions move there
    y, _ = playroom
    y = y[:16000 * 30] * np.float32(0.5 / np.abs(y).max())
    y = y + np.random.default_rng(5).standard_normal(len(y)).astype(np.float32) * np.float32(1e-3)
    ref = Listener().decide(y)
    assert np.array_equal(Listener().decide(y * np.float32(10 ** (gain_db / 20))), ref)


def test_a_dc_offset_moves_no_decision_after_the_start(playroom):
    # cheap recorders add an offset; only the step from the zero padding before the
    # first sample (the first 80 ms) may move a decision
    y, _ = playroom
    y = y[:16000 * 30]
    ref = Listener().decide(y)
    moved = Listener().decide(y + np.float32(0.02 * np.abs(y).max()))
    assert np.array_equal(moved[4:], ref[4:])


def test_stream_equals_batch_for_any_chunking(playroom):
    y, _ = playroom
    y = y[:16000 * 25]
    lis = Listener()
    ref = lis.decide(y)
    rng = np.random.default_rng(3)
    for _ in range(3):
        s, out, i = lis.stream(), [], 0
        while i < len(y):
            k = int(rng.integers(1, 9000))
            out.append(s.push(y[i:i + k]))
            i += k
        out.append(s.flush())
        assert np.array_equal(np.concatenate(out), ref)
    assert len(ref) == vad.n_frames(len(y))


def test_level_descriptors_stream_equals_batch():
    rng = np.random.default_rng(1)
    y = (rng.standard_normal(16000 * 8) * np.repeat(rng.random(400) ** 3, 320)).astype(np.float32)
    d = rng.random(vad.n_frames(len(y))) < 0.6
    ref = levels.descriptors(y, d)
    e = levels.frame_energy(y)
    ls, out, i, j = levels.LevelStream(), [], 0, 0
    while i < len(e) or j < len(d):
        k, kd = int(rng.integers(0, 120)), int(rng.integers(0, 120))
        out.append(ls.push(e[i:i + k], d[j:j + kd]))
        i, j = i + k, j + kd
    out.append(ls.flush())
    got = np.concatenate(out)
    assert got.shape == (len(d), len(levels.NAMES))
    assert np.array_equal(got, ref)


def test_level_descriptors_are_relative():
    rng = np.random.default_rng(2)
    y = (rng.standard_normal(16000 * 6) * np.repeat(rng.random(300), 320)).astype(np.float32)
    d = rng.random(vad.n_frames(len(y))) < 0.5
    a = levels.descriptors(y, d)
    b = levels.descriptors(y * np.float32(100.0), d)
    assert np.abs(a - b).max() < 1e-3


def test_share_counts_speech_over_the_last_four_seconds():
    d = np.zeros(400, bool)
    d[100:300] = True
    rows = levels.descriptors(np.ones(400 * 320, np.float32) * 0.1, d)
    share = rows[:, levels.NAMES.index("speech_share")]
    assert share[99] == 0.0
    assert share[299] == pytest.approx(200 / 200)
    assert share[399] == pytest.approx(100 / 200)


def test_with_lags_looks_back_and_streams_alike():
    rows = np.arange(20, dtype=np.float32).reshape(10, 2)
    x = with_lags(rows, (1, 3))
    assert x.shape == (10, 6)
    assert np.array_equal(x[5], [10, 11, 8, 9, 4, 5])
    assert np.array_equal(x[0], [0, 1, 0, 1, 0, 1])  # the first row stands in for the past
    gate = WearerGate.default()
    lagged = with_lags(np.repeat(rows, 5, axis=1)[:, :len(levels.NAMES)], gate.lags)
    s = gate.stream()
    r = np.repeat(rows, 5, axis=1)[:, :len(levels.NAMES)]
    assert np.array_equal(np.concatenate([s.push(r[:4]), s.push(r[4:])]), gate.decide(lagged))


def test_gate_never_passes_a_frame_the_vad_rejected():
    gate = WearerGate.default()
    rng = np.random.default_rng(4)
    rows = rng.normal(0, 10, (500, len(levels.NAMES))).astype(np.float32)
    rows[:, levels.NAMES.index("vad")] = 0.0
    assert not gate.decide(with_lags(rows, gate.lags)).any()


def test_gate_file_errors_are_one_line(tmp_path):
    bad = tmp_path / "gate.npz"
    bad.write_text("not numpy")
    with pytest.raises(InputError, match="not a wearer-gate file"):
        WearerGate.load(bad)
    np.savez(tmp_path / "partial.npz", feature_names=np.array(levels.NAMES))
    with pytest.raises(InputError, match="lacks"):
        WearerGate.load(tmp_path / "partial.npz")


# ------------------------------------------------------------------ cross-talk


def _mics(gains_db=(-12.0, -15.0)):
    """Two children taking turns (c2 is silent while c1 speaks); each voice leaks into
    the other microphone, 3 ms late."""
    y1, y2 = _clip("c1"), _clip("c2")
    n = min(len(y1), len(y2))
    y1, y2 = y1[:n], y2[:n].copy()
    for a, b in _spans("c1"):
        y2[int(a * audio.SR):int(b * audio.SR)] = 0.0
    d = 48
    leak = [np.float32(10 ** (g / 20)) for g in gains_db]
    m1 = y1 + leak[0] * np.concatenate([np.zeros(d, np.float32), y2[:-d]])
    m2 = y2 + leak[1] * np.concatenate([np.zeros(d, np.float32), y1[:-d]])
    return m1.astype(np.float32), m2.astype(np.float32)


def test_a_leaked_utterance_goes_to_the_microphone_it_leaked_from():
    m1, m2 = _mics()
    ct = CrossTalk()
    ct.add("a")
    ct.add("b")
    ct.push("a", m1)
    ct.push("b", m2)
    s1 = _spans("c1")[0]
    c1 = _spans("c1")
    gaps = [(b0, a1) for (_, b0), (a1, _) in zip(c1[:-1], c1[1:])]  # c1 silent, c2 may talk
    s2 = next((max(a, g0), min(b, g1)) for a, b in _spans("c2") for g0, g1 in gaps
              if min(b, g1) - max(a, g0) > 1.0)
    a = ct.attribute("b", *s1)  # c1's utterance as heard, leaked, on b
    assert a.owner == "a" and a.crosstalk and a.share < 0.1  # hardly a frame of b's own
    assert a.level_db["a"] > a.level_db["b"] + 10
    assert not ct.attribute("a", *s1).crosstalk
    assert ct.attribute("a", *s2).owner == "b"


def _delayed(y: np.ndarray, gain_db: float, d: int = 48) -> np.ndarray:
    return np.concatenate([np.zeros(d, np.float32), y[:-d]]) * np.float32(10 ** (gain_db / 20))


def _scaled(y: np.ndarray, db: float) -> np.ndarray:
    return (y * np.float32(10 ** (db / 20))).astype(np.float32)


def test_a_wearer_talked_over_keeps_their_utterances():
    # c2 talks without pause, 8 dB louder than c1, and leaks 12 dB down into c1's
    # microphone: few of c1's frames rise 6 dB above that leak, but those few are c1's
    y1 = _clip("c1")
    y2 = _talk_without_pause("c2", len(y1), 0.0)
    y2 = _scaled(y2, 10 * np.log10(_level(y1, _spans("c1")) / np.mean(y2.astype(np.float64) ** 2))
                 + 8.0)
    ct = CrossTalk()
    for name, y in (("a", y1 + _delayed(y2, -12)), ("b", y2 + _delayed(y1, -12))):
        ct.add(name)
        ct.push(name, y)
    heard = [ct.attribute("a", *span) for span in _spans("c1")[2:]]  # leaks known by then
    assert all(a.owner == "a" for a in heard)
    assert min(a.share for a in heard) < 0.3  # a minority of own frames is enough


def test_of_two_others_talking_at_once_the_longer_talker_owns_it():
    # c's wearer is silent; on c, c1 talks through 13.4-17.3 s while c2 breaks in for
    # one second, 8 dB louder: more of the leaked energy is c2's, more of the time c1's
    y1, y2 = _clip("c1"), _clip("c2")
    n = min(len(y1), len(y2))
    y1, y2 = y1[:n], _scaled(y2[:n], 8.0)
    cut = np.zeros(n, bool)
    cut[int(13.0 * audio.SR):int(17.6 * audio.SR)] = True
    cut[int(15.0 * audio.SR):int(16.0 * audio.SR)] = False
    y2[cut] = 0.0
    quiet = np.random.default_rng(3).standard_normal(n).astype(np.float32) * np.float32(1e-4)
    ct = CrossTalk()
    mics = {"a": y1 + _delayed(y2, -12), "b": y2 + _delayed(y1, -12),
            "c": quiet + _delayed(y1, -12) + _delayed(y2, -12, 64)}
    for name, y in mics.items():
        ct.add(name)
        ct.push(name, y)
    a = ct.attribute("c", 13.4, 17.3)
    assert a.crosstalk and a.owner == "a"
    assert a.level_db["b"] > a.level_db["a"]  # not the louder one over the utterance


def test_the_only_talker_keeps_their_first_utterance():
    # c2 says nothing; their microphone hears c1 10 dB down. Before any of c2's own voice
    # was heard, c1's leak into c2 once looked like c2's voice reaching c1 at +10 dB
    y1 = _clip("c1")
    leak = np.concatenate([np.zeros(48, np.float32), y1[:-48]]) * np.float32(10 ** (-10 / 20))
    ct = CrossTalk()
    ct.add("a")
    ct.add("b")
    ct.push("a", y1)
    ct.push("b", leak + np.random.default_rng(0).standard_normal(len(y1)).astype(np.float32)
            * np.float32(1e-4))
    first = segment.segment(vad.GMMVad.default().decide(y1))[0]  # as the stream closes it
    assert ct.attribute("a", first.start, first.end).owner == "a"
    assert ct.attribute("b", first.start, first.end).owner == "a"


def test_attribution_with_one_microphone_or_missing_audio_stays():
    ct = CrossTalk()
    ct.add("a")
    ct.push("a", np.ones(16000, np.float32))
    assert ct.attribute("a", 0.1, 0.5).owner == "a"
    ct.add("b")  # b has heard nothing yet: nothing to compare
    assert ct.attribute("a", 0.1, 0.5).owner == "a"


def test_levels_are_kept_for_a_bounded_time():
    ct = CrossTalk(keep_seconds=2.0)
    mic = ct.add("a")
    for _ in range(10):
        ct.push("a", np.ones(16000, np.float32))
    assert mic.frames == 500
    assert len(mic._e) == 100
    assert mic.window(0, 10) is None


def test_multistream_keeps_each_childs_own_utterances_only():
    from ser.recognize import Recognizer

    m1, m2 = _mics(gains_db=(-10.0, -10.0))
    rec = Recognizer.from_pretrained(wearer=False)  # the VAD alone hears the leaks too
    ms = rec.streams(["a", "b"])
    out = []
    step = 1600
    for i in range(0, len(m1), step):
        out += ms.push({"a": m1[i:i + step], "b": m2[i:i + step]})
    out += ms.flush()
    c1 = _spans("c1")
    spans = {"a": c1, "b": _spans("c2")}
    assert out
    for mic, r in out:
        own = any(min(b, r.end) - max(a, r.start) > 0 for a, b in spans[mic])
        if mic == "b":  # c2 is silent inside c1's spans
            own = own and not any(a <= r.start and r.end <= b for a, b in c1)
        assert own, (mic, r)
    dropped = [a for a in ms.attributions if a.crosstalk]
    assert dropped  # the leaks were heard and given away
    # what was given away was never classified on that stream
    assert ms.streams["a"].utterances + ms.streams["b"].utterances == len(out)


# ------------------------------------------------------------------ band limits and level


def test_band_limited_input_is_told_apart(tmp_path):
    y = _clip("c1")[:16000 * 20]
    assert not bandwidth.detect(y).narrow
    from bench import vad_testset as vt

    assert bandwidth.detect(vt.band_limit(y, "8k")).narrow
    assert bandwidth.detect(vt.band_limit(y, "telephone")).narrow
    p = tmp_path / "tel8k.wav"
    sf.write(p, audio.resample(y, 16000, 8000), 8000)
    band = bandwidth.scan_file(p)
    assert band.narrow and "8000 Hz" in band.why


def test_narrow_band_copy_is_segmented_like_the_original():
    from bench import vad_testset as vt

    y = _clip("c1")
    full = segment.segment(Listener().decide(y))
    spans = [(u.start, u.end) for u in full]
    narrow = segment.segment(Listener(narrow=True).decide(vt.band_limit(y, "8k")))
    assert _matched(narrow, spans) >= _matched(full, spans) - 1


def test_float_file_past_full_scale_is_scaled_not_clipped(tmp_path):
    y = _clip("c1")[:16000 * 12]
    loud = tmp_path / "loud.wav"
    sf.write(loud, y * 200.0, 16000, subtype="FLOAT")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        z = audio.load(loud)
    kinds = [type(w.message).__name__ for w in caught]
    assert "ScaledWarning" in kinds and "ClippingWarning" not in kinds
    assert np.abs(z).max() == pytest.approx(audio.FLOAT_PEAK, rel=1e-3)
    assert np.allclose(z * (np.abs(y).max() / np.abs(z).max()), y, atol=1e-5)
    assert np.array_equal(Listener().decide(z), Listener().decide(y))
