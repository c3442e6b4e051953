"""Metrics by hand, and ser-eval end to end (JSON, CSV, bad files, real corpus)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from ser import evaluate as ev
from ser.cli.evaluate import main as eval_main


def test_ua_wa_f1_by_hand():
    y = [0, 0, 0, 0, 1, 1]
    p = [0, 0, 0, 1, 1, 0]
    s = ev.scores(y, p)
    assert s["confusion"] == [[3, 1], [1, 1]]
    assert s["ua"] == pytest.approx((3 / 4 + 1 / 2) / 2)
    assert s["wa"] == pytest.approx(4 / 6)
    f_low = 2 * (3 / 4) * (3 / 4) / (3 / 4 + 3 / 4)
    f_high = 2 * 0.5 * 0.5 / 1.0
    assert s["f1"] == pytest.approx((f_low + f_high) / 2)


def test_ua_with_one_class_present_and_ece():
    s = ev.scores([1, 1, 1], [1, 0, 1])
    assert s["ua"] == pytest.approx(2 / 3)
    assert ev.ece([0.9] * 10, [1] * 9 + [0]) == pytest.approx(0.0, abs=1e-9)
    assert ev.ece([0.99] * 10, [1] * 5 + [0] * 5) == pytest.approx(0.49, abs=1e-6)


def test_report_per_corpus():
    rep = ev.report([0, 1, 0, 1], [0.1, 0.9, 0.8, 0.7], ["a", "a", "b", "b"])
    assert rep["per_corpus"]["a"]["ua"] == 1.0 and rep["per_corpus"]["b"]["ua"] == 0.5
    assert "corpus" in ev.format_report(rep)


def _tone(f0, amp, seconds=0.8):
    t = np.arange(int(seconds * 16000)) / 16000
    return (amp * np.sin(2 * np.pi * f0 * t)).astype(np.float32)


def test_speaker_bootstrap_draws_whole_speakers():
    # speaker "a" is all right, "b" has its two low files heard high
    y = [0, 0, 1, 1, 0, 0, 1, 1]
    p = [0.1, 0.2, 0.9, 0.8, 0.7, 0.6, 0.9, 0.8]
    spk = ["a"] * 4 + ["b"] * 4
    lo, hi = ev.speaker_bootstrap(y, p, spk, n_boot=500)
    # draws are {a, a} (UA 1.0), {b, b} (0.5) or {a, b} (0.75): the interval spans them
    assert lo == pytest.approx(0.5) and hi == pytest.approx(1.0)
    assert ev.speaker_bootstrap(y, p, spk, n_boot=500) == (lo, hi)  # seeded
    assert ev.speaker_bootstrap(y, p, spk, p_other=p, n_boot=200) == (0.0, 0.0)
    better = [0.1, 0.2, 0.9, 0.8, 0.3, 0.6, 0.9, 0.8]  # one of b's errors fixed
    lo, hi = ev.speaker_bootstrap(y, better, spk, p_other=p, n_boot=500)
    assert lo == pytest.approx(0.0) and hi > 0.0
    with pytest.raises(ValueError, match="differ in length"):
        ev.speaker_bootstrap(y, p[:-1], spk)


def test_cli_json_csv_and_unreadable(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    sf.write(tmp_path / "a.wav", _tone(300, 0.5), 16000)
    sf.write(tmp_path / "b.wav", _tone(120, 0.05), 16000)
    (tmp_path / "broken.wav").write_bytes(b"RIFF....nonsense")
    manifest = tmp_path / "m.csv"
    manifest.write_text("path,arousal,speaker\na.wav,high,s1\nb.wav,low,s1\n"
                        "broken.wav,high,s2\nb.wav,maybe,s1\n")
    code = eval_main([str(manifest), "--json"])
    out = capsys.readouterr()
    assert code == 2  # one file failed: reported, skipped, non-zero at the end
    assert "broken.wav" in out.err
    result = json.loads(out.out)
    assert result["n"] == 2 and result["failed"] == 1 and result["skipped_unlabelled"] == 1
    assert set(result) >= {"ua", "wa", "f1", "n", "per_corpus"}
    assert list(result["per_corpus"]) == ["m"]
    # the readable files alone: exit 0, readable table
    manifest.write_text("path,arousal\na.wav,high\nb.wav,low\n")
    assert eval_main([str(manifest), "--adapt", "none"]) == 0
    text = capsys.readouterr().out
    assert "UA" in text and "confusion" in text


def test_cli_bad_manifest_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "ser.cli.evaluate", str(tmp_path / "none.jsonl")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "ser-eval" in r.stderr
    assert "Traceback" not in r.stderr


def test_shipped_model_on_real_emodb_sample(corpora_root, tmp_path, monkeypatch):
    """Sanity of the shipped model on 40 EmoDB files (seen in training: not a benchmark)."""
    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    from ser import manifest as mf

    rows = mf.read(mf.REPO_ROOT / "data_manifests" / "emodb.jsonl")
    rows = [r for r in rows if r["arousal"] in ("high", "low")][::12]
    sample = tmp_path / "emodb_sample.jsonl"
    sample.write_text("".join(json.dumps(r) + "\n" for r in rows))
    result = ev.evaluate_manifest(sample, data_root=corpora_root)
    assert not result.failures
    assert result.result["n"] == len(rows) and result.result["ua"] > 0.8


def test_rows_without_speaker_are_normalised_with_their_corpus(tmp_path, monkeypatch):
    """One file's own statistics would erase its arousal: a missing speaker falls
    back to the corpus (the column, else the manifest), never to the file."""
    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    for i, (f0, amp) in enumerate([(300, 0.5), (220, 0.3), (120, 0.05), (150, 0.1)]):
        sf.write(tmp_path / f"{i}.wav", _tone(f0, amp, 1.2), 16000)
    labels = ["high", "high", "low", "low"]
    bare = tmp_path / "bare.csv"
    bare.write_text("path,arousal\n" + "".join(f"{i}.wav,{a}\n" for i, a in enumerate(labels)))
    grouped = tmp_path / "grouped.csv"
    grouped.write_text("path,arousal,speaker\n"
                       + "".join(f"{i}.wav,{a},all\n" for i, a in enumerate(labels)))
    per_file = tmp_path / "per_file.csv"
    per_file.write_text("path,arousal,speaker\n"
                        + "".join(f"{i}.wav,{a},s{i}\n" for i, a in enumerate(labels)))
    got = ev.evaluate_manifest(bare)
    assert got.grouped_by_corpus == 4
    assert got.result["ece"] == pytest.approx(ev.evaluate_manifest(grouped).result["ece"])
    assert got.result["ece"] != pytest.approx(ev.evaluate_manifest(per_file).result["ece"])
    assert ev.evaluate_manifest(grouped).grouped_by_corpus == 0


def test_corpus_groups_tell_the_model_nothing_of_the_speaker(tmp_path, monkeypatch):
    """Rows without a speaker share their corpus's statistics, but those are no
    speaker's: the model is told it heard none of the speaker (its file members answer)."""
    from ser.runtime import ArousalModel

    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    for i in range(4):
        sf.write(tmp_path / f"{i}.wav", _tone(150 + 40 * i, 0.1 + 0.1 * i, 2.0), 16000)
    m = tmp_path / "m.csv"
    m.write_text("path,arousal,speaker\n0.wav,high,a\n1.wav,low,a\n2.wav,high,\n3.wav,low,\n")
    model = ArousalModel.load()
    seen = {}
    original = model.p_high

    def spy(feats, stats=None, heard=None):
        seen["heard"], seen["want"] = heard, model.heard_frames(feats, stats)
        return original(feats, stats, heard)

    model.p_high = spy
    assert ev.evaluate_manifest(m, model=model).result["n"] == 4
    heard, want = seen["heard"], seen["want"]
    assert heard[2] == heard[3] == 0.0 and want[2] > 0  # the corpus group has frames
    assert heard[0] == want[0] > 0 and heard[1] == want[1] > 0  # speaker a's other file


def test_keep_offset_keeps_a_quiet_speaker_below_a_loud_one(tmp_path, monkeypatch, capsys):
    """Two speakers of one class each: their own statistics make them alike; keeping
    half of each one's offset from the corpus's pooled statistics keeps them apart."""
    from ser.features import FEATURE_NAMES
    from ser.normalize import active_mask
    from ser.runtime import ArousalModel

    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))
    rows = []
    for i in range(3):
        sf.write(tmp_path / f"loud{i}.wav", _tone(260 + 20 * i, 0.5, 1.5), 16000)
        sf.write(tmp_path / f"quiet{i}.wav", _tone(110 + 10 * i, 0.03, 1.5), 16000)
        rows += [f"loud{i}.wav,high,loud", f"quiet{i}.wav,low,quiet"]
    m = tmp_path / "m.csv"
    m.write_text("path,arousal,speaker\n" + "\n".join(rows) + "\n")
    energy = FEATURE_NAMES.index("log_energy")

    def loudness(keep):  # mean normalised energy of the loud and the quiet speaker
        model = ArousalModel.load()
        model.keep_offset = keep
        seen = {}
        original = model.p_high

        def spy(feats, stats=None, heard=None):
            seen["z"] = [s.apply(x)[active_mask(x), energy].mean() for x, s in zip(feats, stats)]
            return original(feats, stats, heard)

        model.p_high = spy
        assert ev.evaluate_manifest(m, model=model).result["n"] == 6
        z = np.array(seen["z"])
        return z[0::2].mean(), z[1::2].mean()

    loud0, quiet0 = loudness(0.0)
    loud, quiet = loudness(0.5)
    assert loud - quiet > (loud0 - quiet0) + 0.5  # the loud speaker stays louder
    assert loud > loud0 and quiet < quiet0
    assert eval_main([str(m), "--json", "--keep-offset", "0.5"]) == 0
    assert json.loads(capsys.readouterr().out)["keep_offset"] == 0.5
    r = subprocess.run([sys.executable, "-m", "ser.cli.evaluate", str(m), "--keep-offset", "1"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "keep-offset" in r.stderr and "Traceback" not in r.stderr
