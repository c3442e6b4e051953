"""`ser-infer`: the output contract, bad input, processes, plot, and a torch-free import."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from ser.cli.infer import main

CLIP = "ravdess/Actor_02/03-01-05-02-01-01-02.flac"  # angry, strong


@pytest.fixture(scope="module")
def clip(corpora_root):
    return str(corpora_root / CLIP)


def _run(capsys, *args) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_line_per_file_matches_the_contract(capsys, clip):
    code, out, err = _run(capsys, clip, "--json")
    assert code == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 1
    obj = json.loads(lines[0])
    assert set(obj) == {"file", "duration", "utterances", "summary"}
    assert obj["file"] == clip and obj["duration"] > 3.0
    assert obj["utterances"], "a RAVDESS sentence is one utterance of at least 1 s"
    for u in obj["utterances"]:
        assert set(u) == {"start", "end", "arousal", "p_high"}
        assert 0 <= u["start"] < u["end"] <= obj["duration"] + 1e-3
        assert u["arousal"] in ("high", "low") and 0.0 <= u["p_high"] <= 1.0
        assert (u["arousal"] == "high") == (u["p_high"] >= 0.5)
    s = obj["summary"]
    assert set(s) == {"utterances", "high_pct", "low_pct"}
    assert s["utterances"] == len(obj["utterances"])
    assert s["high_pct"] + s["low_pct"] == pytest.approx(100.0, abs=0.11)


def test_table_and_csv(capsys, clip):
    code, out, _ = _run(capsys, clip)
    assert code == 0
    assert out.splitlines()[0].startswith(f"# {clip}")
    assert "summary:" in out.splitlines()[-1] and "high" in out and "low" in out
    code, out, _ = _run(capsys, clip, "--csv")
    rows = out.strip().splitlines()
    assert code == 0 and rows[0] == "file,start,end,arousal,p_high"
    name, start, end, arousal, p = rows[1].split(",")
    assert name == clip and float(start) < float(end) and arousal in ("high", "low")
    assert 0.0 <= float(p) <= 1.0


def test_segment_none_is_one_utterance_per_file(capsys, clip):
    code, out, _ = _run(capsys, clip, "--json", "--segment", "none")
    obj = json.loads(out)
    assert code == 0 and len(obj["utterances"]) == 1
    assert obj["utterances"][0]["start"] == 0.0


def _bad_files(tmp_path):
    (tmp_path / "empty.wav").write_bytes(b"")
    (tmp_path / "text.wav").write_text("this is not audio\n" * 20)
    sf.write(tmp_path / "nan.wav", np.array([0.0, np.nan, 0.1] * 1000, np.float32), 16000,
             subtype="FLOAT")
    good = tmp_path / "ok.wav"
    sf.write(good, np.zeros(16000, np.float32), 16000)
    with open(tmp_path / "truncated.wav", "wb") as f:
        f.write(good.read_bytes()[:30])
    (tmp_path / "folder").mkdir()
    return ["missing.wav", "empty.wav", "text.wav", "nan.wav", "truncated.wav", "folder"]


def test_bad_inputs_are_one_line_each_and_the_rest_still_runs(capsys, clip, tmp_path):
    bad = [str(tmp_path / name) for name in _bad_files(tmp_path)]
    code, out, err = _run(capsys, bad[0], clip, *bad[1:], "--json")
    assert code == 2  # the convention of every command: some input was unusable
    objs = [json.loads(line) for line in out.strip().splitlines()]
    assert len(objs) == len(bad) + 1
    good = [o for o in objs if "error" not in o]
    assert len(good) == 1 and good[0]["file"] == clip
    errors = {o["file"]: o["error"] for o in objs if "error" in o}
    assert set(errors) == set(bad)
    for path, message in errors.items():
        assert path in message and "\n" not in message
    err_lines = [line for line in err.splitlines() if line.strip()]
    assert len(err_lines) == len(bad) and all(line.startswith("ser-infer: ") for line in err_lines)
    assert "Traceback" not in err


def test_silent_file_is_valid_with_zero_utterances(capsys, tmp_path):
    path = tmp_path / "silence.wav"
    sf.write(path, np.zeros(3 * 16000, np.float32), 16000)
    code, out, _ = _run(capsys, str(path), "--json")
    obj = json.loads(out)
    assert code == 0 and obj["utterances"] == [] and obj["summary"]["utterances"] == 0


def test_bad_model_is_one_line_exit_2(capsys, clip, tmp_path):
    fake = tmp_path / "model.npz"
    fake.write_bytes(b"PK\x03\x04 not really a zip")
    code, out, err = _run(capsys, clip, "--model", str(fake))
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and str(fake) in err


def test_directory_walk_and_jobs_agree(capsys, corpora_root, tmp_path):
    folder = tmp_path / "clips"
    folder.mkdir()
    for rel in ("ravdess/Actor_03/03-01-01-01-01-01-03.flac",
                "ravdess/Actor_03/03-01-05-02-02-01-03.flac"):
        src = corpora_root / rel
        (folder / src.name).write_bytes(src.read_bytes())
    code1, out1, _ = _run(capsys, str(folder), "--json")
    code2, out2, _ = _run(capsys, str(folder), "--json", "--jobs", "2")
    assert code1 == code2 == 0
    assert len(out1.strip().splitlines()) == 2
    assert out1 == out2


def test_plot_writes_a_png(capsys, clip, tmp_path):
    out_png = tmp_path / "arousal.png"
    code, _, _ = _run(capsys, clip, "--plot", str(out_png))
    assert code == 0
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_recogniser_import_is_torch_free():
    probe = (
        "import sys, ser.cli.infer, ser.recognize; r = ser.recognize.Recognizer.from_pretrained();"
        "heavy = [m for m in ('torch', 'sklearn', 'librosa', 'scipy', 'matplotlib')"
        " if m in sys.modules]; print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


EXAMPLES = Path(__file__).resolve().parents[1] / "ser" / "assets" / "examples"


def test_one_stream_carries_the_speakers_statistics_across_files(capsys):
    files = [str(EXAMPLES / "c1.flac"), str(EXAMPLES / "c2.flac")]
    code_a, apart, err = _run(capsys, *files, "--json")
    assert code_a == 0, err
    code_b, joined, err = _run(capsys, *files, "--json", "--one-stream")
    assert code_b == 0, err
    apart = [json.loads(line) for line in apart.splitlines()]
    joined = [json.loads(line) for line in joined.splitlines()]
    assert [d["file"] for d in joined] == files
    # the first file starts from the model's prior either way; the second continues
    # the first's statistics only with --one-stream
    assert joined[0] == apart[0]
    p_apart = [u["p_high"] for u in apart[1]["utterances"]]
    p_joined = [u["p_high"] for u in joined[1]["utterances"]]
    assert len(p_apart) == len(p_joined) > 0
    assert not np.allclose(p_apart, p_joined)
    # the same order twice gives the same answer (one stream, deterministic)
    code_c, again, _ = _run(capsys, *files, "--json", "--one-stream")
    assert code_c == 0 and [json.loads(line) for line in again.splitlines()] == joined


def test_one_stream_refuses_jobs(capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(EXAMPLES / "c1.flac"), "--one-stream", "--jobs", "2"])
    assert exc.value.code == 2
    assert "--one-stream" in capsys.readouterr().err
