"""`ser-loop` end to end: the shipped model, the bundled demo clips, the paper's problem."""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from planner.loop import read_events
from ser.cli.loop import EXAMPLES, main
from ser.hookup import default_files

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module", autouse=True)
def one_blas_thread():
    """What the ser-loop command sets for itself (numpy is already loaded under pytest)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        yield


def run_cli(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """One demo run shared by the tests that only read its outputs."""
    folder = tmp_path_factory.mktemp("demo")
    log, png = folder / "events.jsonl", folder / "timeline.png"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["--demo", "--log", str(log), "--plot", str(png)])
    return {"code": code, "log": log, "png": png, "out": out.getvalue()}


@pytest.fixture(scope="module")
def demo_log(demo):
    assert demo["code"] == 0
    return demo["log"]


def test_demo_runs_the_papers_story(demo_log):
    events = read_events(demo_log)
    obs = [e for e in events if e["type"] == "observation"]
    assert {e["child"] for e in obs} == {"c1", "c2", "c3"}
    summary = events[-1]
    assert summary["type"] == "summary" and summary["completed"]
    c1 = summary["children"]["c1"]
    assert c1["utterances"] >= 6 and c1["low_pct"] > 0
    # c1 drifts below 0 (low arousal): the plan breaks and the robot replans ...
    bored = next(e["t"] for e in obs if e["child"] == "c1" and e["belief"] < 0)
    replans = [e for e in events if e["type"] == "replan" and e["t"] >= bored]
    assert replans and replans[0]["t"] == bored and "arousal c1" in replans[0].get("condition", "")
    # ... and a social action for c1 comes before the next task action
    later = [e["action"] for e in events if e["type"] == "dispatch" and e["t"] >= bored]
    social = next(i for i, a in enumerate(later) if a.startswith("(improve-") and a.endswith(" c1)"))
    task = next(i for i, a in enumerate(later) if a.split()[0] in
                ("(move", "(classify", "(pickup", "(tidy", "(kid_give"))
    assert social < task
    assert all(e["type"] != "plan_unverified" for e in events)


def test_same_files_speed_and_seed_give_the_same_log(demo_log, tmp_path):
    again = tmp_path / "again.jsonl"
    # another process with another string-hash seed: no set-order or clock dependence
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])), "PYTHONHASHSEED": "12345"}
    subprocess.run([sys.executable, "-m", "ser.cli.loop", "--demo", "--quiet", "--log",
                    str(again)], check=True, env=env, cwd=REPO, capture_output=True)
    assert again.read_bytes() == demo_log.read_bytes()


def test_summary_table_plot_and_narrative(demo):
    out = demo["out"]
    assert demo["code"] == 0
    assert "child  utterances  high %  low %" in out and "task completed at" in out
    assert demo["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert demo["png"].stat().st_size > 20_000
    assert "plan v1 (initial)" in out and "start (move kenny" in out
    assert "c1 utterance" in out and "stream lost" in out


def test_injected_failure_is_logged_and_replanned(tmp_path):
    path = tmp_path / "fail.jsonl"
    assert main(["--quiet", "--speed", "0", "--log", str(path), "--fail", "classify@30",
                 "--mic", f"c2={EXAMPLES / 'c2.flac'}"]) == 0
    events = read_events(path)
    failed = [e for e in events if e["type"] == "action_failed"]
    assert len(failed) == 1 and failed[0]["action"].startswith("(classify") and failed[0]["t"] == 30
    assert events[-1]["replans"]["action_failed"] == 1 and events[-1]["completed"]


def test_corrupt_and_short_microphones(tmp_path):
    y, sr = sf.read(EXAMPLES / "c1.flac", dtype="float32")
    corrupt = tmp_path / "c1_corrupt.wav"
    sf.write(corrupt, y[: 20 * sr], sr, subtype="FLOAT")
    raw = bytearray(corrupt.read_bytes())
    bad = np.full(4 * sr, np.nan, np.float32).tobytes()  # NaN samples from 10 s on
    raw[44 + 10 * sr * 4: 44 + 14 * sr * 4] = bad
    corrupt.write_bytes(bytes(raw))
    short = tmp_path / "c2_short.flac"
    sf.write(short, y[: 6 * sr], sr)
    path = tmp_path / "faults.jsonl"
    code = main(["--quiet", "--speed", "0", "--log", str(path), "--mic", f"c1={corrupt}",
                 "--mic", f"c2={short}"])
    assert code == 0
    events = read_events(path)
    lost = {e["child"]: e for e in events if e["type"] == "stream_lost"}
    assert lost["c1"]["why"].startswith("unreadable after") and "NaN" in lost["c1"]["why"]
    assert lost["c2"]["why"].startswith("recording ended at 6.0 s")
    assert 9.0 <= lost["c1"]["t"] <= 10.5
    heard = [e for e in events if e["type"] == "observation" and e["child"] == "c1"]
    assert heard and all(e["t"] <= lost["c1"]["t"] for e in heard)  # kept what came before
    assert events[-1]["completed"] and events[-1]["children"]["c1"]["lost"]


def test_an_unsolvable_problem_stops_says_so_and_exits_1(tmp_path, capsys):
    domain, problem = default_files()
    text = problem.read_text().replace("(object_at toy3 toy3_wp)", "")
    unsolvable = tmp_path / "lost_toy.pddl"
    unsolvable.write_text(text)
    path = tmp_path / "noplan.jsonl"
    code = main(["--quiet", "--speed", "0", "--problem", str(unsolvable), "--log", str(path),
                 "--mic", f"c1={EXAMPLES / 'c1.flac'}"])
    out = capsys.readouterr().out
    assert code == 1 and "proved that no plan reaches the goal" in out
    events = read_events(path)
    no_plan = [e for e in events if e["type"] == "no_plan"]
    assert len(no_plan) == 1 and no_plan[0]["why"] == "unsolvable"
    assert no_plan[0]["then"] == "stop"
    stopped = [e for e in events if e["type"] == "stopped"]
    assert len(stopped) == 1 and "proved" in stopped[0]["why"] and stopped[0]["t"] < 1.0
    assert events[-1]["unsolvable"] and not events[-1]["completed"]
    assert events[-1]["replans"].get("retry", 0) == 0


@pytest.mark.parametrize("args, message", [
    (["--mic", "c1=/nonexistent.flac"], "no such file"),
    (["--mic", "c1"], "CHILD=FILE"),
    (["--mic", f"kenny={EXAMPLES / 'c1.flac'}"], "not a child"),
    (["--demo", "--fail", "classify"], "ACTION@TIME"),
    (["--demo", "--fail", "nosuch@30"], "'nosuch' is not an action of the domain"),
    (["--demo", "--fail", "(classify kenny nosuch)@30"], "is not an action of the domain"),
    (["--demo", "--keep-offset", "1"], "--keep-offset"),
    (["--demo", "--keep-offset", "-0.5"], "--keep-offset"),
])
def test_bad_input_is_one_line_and_exit_2(args, message, capsys):
    code, out, err = run_cli(args, capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_bad_pddl_names_file_line_column(tmp_path, capsys):
    bad = tmp_path / "bad.pddl"
    bad.write_text("(define (problem p) (:domain squirrel_emotion)\n (:init (= (pleasure c1) )))")
    code, _, err = run_cli(["--demo", "--problem", str(bad)], capsys)
    assert code == 2 and "bad.pddl:" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_ctrl_c_print_the_summary_and_keep_the_log(tmp_path, signum):
    path = tmp_path / "term.jsonl"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.Popen([sys.executable, "-m", "ser.cli.loop", "--demo", "--speed", "5",
                             "--quiet", "--log", str(path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if path.exists() and any(json.loads(line)["type"] == "observation"
                                 for line in path.read_text().splitlines() if line.strip()):
            break
        time.sleep(0.2)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "task not completed (interrupted)" in out
    lines = path.read_text().splitlines()
    events = [json.loads(line) for line in lines]  # every line is whole
    kinds = [e["type"] for e in events]
    assert kinds[-1] == "summary" and "interrupted" in kinds
    # after the interruption only the half-heard utterances (not acted on) and the summary
    after = events[kinds.index("interrupted") + 1:-1]
    assert all(e["type"] == "observation" and e["acted_on"] is False for e in after)


def test_another_sensor_feeds_the_same_loop(tmp_path, capsys):
    face = tmp_path / "face_c1.jsonl"
    face.write_text("".join(json.dumps({"t": t, "fluent": "arousal", "value": -0.8,
                                        "confidence": 0.5}) + "\n" for t in (20, 25, 30)))
    path = tmp_path / "face.jsonl"
    code, out, _ = run_cli(["--speed", "0", "--observations", f"c1={face}", "--log", str(path)],
                           capsys)
    assert code == 0 and "c1 arousal observed -0.80 (confidence 0.50)" in out
    events = read_events(path)
    assert sum(e["type"] == "observation" for e in events) == 3
    later = [e["action"] for e in events if e["type"] == "dispatch" and e["t"] > 20]
    assert later[0].startswith("(improve-") and later[0].endswith(" c1)")
