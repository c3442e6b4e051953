"""ser-segment: output contract, bad files reported one line each, runtime imports."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from ser.cli import segment as cli


@pytest.fixture(scope="module")
def speech_file(corpora_root, tmp_path_factory):
    """Two RAVDESS utterances (benchmark speaker) 1.5 s apart, at 44.1 kHz stereo."""
    from ser import audio

    files = sorted((corpora_root / "ravdess" / "Actor_01").glob("*.flac"))[:2]
    ys = [audio.load(f) for f in files]
    y = np.concatenate([ys[0], np.zeros(24000, np.float32), ys[1]])
    y44 = audio.resample(y, 16000, 44100)
    p = tmp_path_factory.mktemp("cli") / "two.wav"
    sf.write(p, np.stack([y44, y44], axis=1), 44100, subtype="PCM_24")
    return p


def run(capsys, *args):
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_text_output(capsys, speech_file):
    code, out, err = run(capsys, speech_file)
    assert code == 0 and err == ""
    lines = out.splitlines()
    m = re.fullmatch(r"(.+): duration (\d+\.\d{3}) s, speech ratio (\d\.\d{3}), (\d+) utterances?",
                     lines[0])
    assert m and m.group(1) == str(speech_file) and int(m.group(4)) == 2
    assert all(re.fullmatch(r"  \d+\.\d{3} \d+\.\d{3}", line) for line in lines[1:])
    assert len(lines) == 3


def test_json_output_and_frames(capsys, speech_file):
    code, out, _ = run(capsys, "--json", "--frames", speech_file)
    assert code == 0
    r = json.loads(out)
    assert set(r) == {"file", "duration", "utterances", "speech_ratio", "frames"}
    assert r["file"] == str(speech_file)
    assert len(r["utterances"]) == 2
    first, second = r["utterances"]
    assert first["end"] <= second["start"] - 0.5 and second["end"] <= r["duration"] + 0.02
    assert all(u["end"] - u["start"] >= 1.0 for u in r["utterances"])
    assert set(r["frames"]) <= {"0", "1"}
    assert len(r["frames"]) == int(np.ceil(r["duration"] / 0.02 - 1e-9))
    assert r["speech_ratio"] == pytest.approx(r["frames"].count("1") / len(r["frames"]), abs=1e-3)
    code, out, _ = run(capsys, "--json", speech_file)
    assert "frames" not in json.loads(out)


def test_parameters(capsys, speech_file):
    code, out, _ = run(capsys, "--json", "--min-silence", "5", speech_file)
    assert len(json.loads(out)["utterances"]) == 1  # the 1.5 s gap is bridged
    code, out, _ = run(capsys, "--json", "--min-utterance", "10", speech_file)
    assert json.loads(out)["utterances"] == []


def test_bad_files_one_line_each_others_still_processed(capsys, tmp_path, speech_file):
    (tmp_path / "empty.wav").write_bytes(b"")
    (tmp_path / "text.wav").write_text("not audio at all " * 20)
    sf.write(tmp_path / "one.wav", np.zeros(1, np.float32), 16000)
    nan = np.zeros(16000, np.float32)
    nan[100] = np.nan
    sf.write(tmp_path / "nan.wav", nan, 16000, subtype="FLOAT")
    sf.write(tmp_path / "silent.wav", np.zeros(32000, np.float32), 16000)
    clipped = np.clip(np.sin(np.arange(32000) / 5.0) * 3, -1, 1).astype(np.float32)
    sf.write(tmp_path / "clipped.wav", clipped, 16000)
    (tmp_path / "no_audio").mkdir()
    bad = ["missing.wav", "empty.wav", "text.wav", "one.wav", "nan.wav", "no_audio"]
    args = [tmp_path / b for b in bad] + [speech_file, tmp_path / "silent.wav",
                                          tmp_path / "clipped.wav"]
    code, out, err = run(capsys, "--json", *args)
    assert code == 2
    err_lines = err.splitlines()
    assert len([e for e in err_lines if "warning" not in e]) == len(bad)
    assert all(e.startswith("ser-segment: ") for e in err_lines)
    assert any("clipped" in e and "warning" in e for e in err_lines)
    results = [json.loads(line) for line in out.splitlines()]
    assert [r["file"] for r in results] == [str(speech_file), str(tmp_path / "silent.wav"),
                                            str(tmp_path / "clipped.wav")]
    assert results[1]["utterances"] == [] and results[1]["speech_ratio"] == 0.0


def test_command_line_no_traceback_and_no_heavy_imports(tmp_path):
    code = ("import sys, ser.cli.segment; "
            "heavy = [m for m in ('scipy', 'sklearn', 'torch', 'librosa') if m in sys.modules]; "
            "print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    p = subprocess.run([sys.executable, "-m", "ser.cli.segment", str(tmp_path / "nope.wav")],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip() == f"ser-segment: {tmp_path / 'nope.wav'}: no such file"
