"""What every command shares: --help, --version, the exit status, and the rough edges a
new user hits first (empty paths, a bad --plot name, wrong files, warnings)."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from ser import __version__
from ser.cli.common import PLOT_SUFFIXES

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = REPO / "ser" / "assets" / "examples"

def _scripts() -> dict[str, str]:
    """``[project.scripts]`` of pyproject.toml (name = "module:function" lines)."""
    text = (REPO / "pyproject.toml").read_text().split("[project.scripts]", 1)[1]
    section = text.split("\n[", 1)[0]
    pairs = (line.split("=", 1) for line in section.splitlines() if "=" in line)
    return {k.strip(): v.strip().strip('"') for k, v in pairs}


SCRIPTS = _scripts()


def _entry(name: str):
    module, func = SCRIPTS[name].split(":")
    return getattr(importlib.import_module(module), func)


def _call(name: str, args: list[str], capsys) -> tuple[int, str, str]:
    try:
        code = _entry(name)(args)
    except SystemExit as exc:  # argparse's --help / --version / usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_help_is_plain_text_and_states_the_exit_status(name, capsys):
    code, out, _ = _call(name, ["--help"], capsys)
    assert code == 0 and out.startswith("usage: ")
    for markup in ("``", ":class:", ":func:", ":mod:"):
        assert markup not in out, f"{name} --help shows {markup}"
    assert "exit status: 0" in " ".join(out.split())


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_every_command_has_version(name, capsys):
    code, out, _ = _call(name, ["--version"], capsys)
    assert code == 0 and out.strip() == f"{name} {__version__}"


def test_the_package_version_is_one_number():
    import planner

    assert planner.__version__ == __version__


@pytest.mark.parametrize("name", ["ser-infer", "ser-segment"])
def test_a_missing_file_exits_2_in_both_audio_commands(name, tmp_path, capsys):
    code, _, err = _call(name, [str(tmp_path / "nope.wav")], capsys)
    assert code == 2 and err.strip().endswith("nope.wav: no such file")


@pytest.mark.parametrize("name", ["ser-infer", "ser-segment"])
@pytest.mark.parametrize("empty", ["", "  "])
def test_an_empty_path_is_an_error_not_the_current_folder(name, empty, capsys, monkeypatch,
                                                          tmp_path):
    monkeypatch.chdir(tmp_path)
    sf.write(tmp_path / "here.wav", np.zeros(16000, np.float32), 16000)
    code, out, err = _call(name, [empty, "--json"], capsys)
    assert code == 2 and out == ""
    assert err.strip() == f"{name}: {empty!r}: empty path (give a file or a folder)"


def test_ser_segment_walks_folders_like_ser_infer(tmp_path, capsys):
    (tmp_path / "a").mkdir()
    for name in ("a/x.flac", "y.wav"):
        sf.write(tmp_path / name, np.zeros(16000, np.float32), 16000)
    (tmp_path / "notes.txt").write_text("not audio")
    code, out, err = _call("ser-segment", [str(tmp_path), "--json"], capsys)
    assert code == 0, err
    files = [json.loads(line)["file"] for line in out.splitlines()]
    assert files == [str(tmp_path / "a" / "x.flac"), str(tmp_path / "y.wav")]


@pytest.mark.parametrize("plot", ["out.jpgx", "out", "no_such_folder/out.png"])
def test_ser_infer_checks_the_plot_name_before_the_run(plot, tmp_path, capsys):
    code, out, err = _call("ser-infer", [str(EXAMPLES / "c1.flac"), "--plot",
                                         str(tmp_path / plot)], capsys)
    assert code == 2 and out == "", "the run must not start"
    assert err.count("\n") == 1 and "--plot" in err and "Traceback" not in err


def test_ser_loop_checks_the_plot_name_before_the_run(tmp_path, capsys):
    log = tmp_path / "events.jsonl"
    code, out, err = _call("ser-loop", ["--demo", "--log", str(log), "--plot",
                                        str(tmp_path / "timeline.jpgx")], capsys)
    assert code == 2 and out == "" and not log.exists(), "the run must not start"
    assert err.strip().startswith(f"ser-loop: {tmp_path / 'timeline.jpgx'}: --plot writes png")


def test_the_plot_types_are_ones_matplotlib_writes():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure()
    supported = set(fig.canvas.get_supported_filetypes())
    plt.close(fig)
    assert {s[1:] for s in PLOT_SUFFIXES} <= supported


@pytest.fixture
def latin1(tmp_path):
    path = tmp_path / "caf\u00e9.pddl"
    path.write_bytes("; caf\u00e9 au lait\n(define (domain d))\n".encode("latin-1"))
    return path


def test_pddl_plan_names_a_file_that_is_not_utf8(latin1, capsys):
    domain = REPO / "planner" / "domains" / "squirrel_emotion" / "domain.pddl"
    for args in ([str(latin1), str(latin1)], [str(domain), str(latin1)]):
        code, out, err = _call("pddl-plan", args, capsys)
        assert code == 2 and out == ""
        assert err.strip() == f"pddl-plan: {latin1}:1:6: not UTF-8 text (byte 0xe9)"


def test_pddl_validate_names_a_file_that_is_not_utf8(latin1, capsys):
    folder = REPO / "planner" / "domains" / "squirrel_emotion"
    domain, problem = str(folder / "domain.pddl"), str(folder / "problem.pddl")
    for args in ([str(latin1), problem, problem], [domain, str(latin1), problem],
                 [domain, problem, str(latin1)]):
        code, out, err = _call("pddl-validate", args, capsys)
        assert code == 2 and out == ""
        assert err.strip() == f"pddl-validate: {latin1}:1:6: not UTF-8 text (byte 0xe9)"


def test_a_text_file_as_model_says_so_without_numpy_hints(tmp_path, capsys):
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    code, out, err = _call("ser-infer", [str(EXAMPLES / "c1.flac"), "--model", str(notes)],
                           capsys)
    assert code == 2 and out == ""
    assert err.strip() == f"ser-infer: {notes}: not a model file: not a .npz archive"
    code, _, err = _call("ser-segment", [str(EXAMPLES / "c1.flac"), "--vad-model", str(notes)],
                         capsys)
    assert code == 2 and "allow_pickle" not in err and "not a .npz archive" in err


def test_a_text_file_as_audio_is_said_once(tmp_path, capsys):
    notes = tmp_path / "notes.wav"
    notes.write_text("my notes\n" * 10)
    code, _, err = _call("ser-infer", [str(notes)], capsys)
    assert code == 2
    assert err.strip() == f"ser-infer: {notes}: not an audio file (format not recognised)"


def test_the_clipping_warning_is_one_line(tmp_path):
    clipped = tmp_path / "loud.wav"
    y = np.clip(np.sin(np.arange(48000) / 5.0) * 3, -1, 1).astype(np.float32)
    sf.write(clipped, y, 16000)
    done = subprocess.run([sys.executable, "-m", "ser.cli.infer", str(clipped), "--json"],
                          capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == [
        f"ser-infer: warning: {clipped}: 78.39% of samples clipped (processed anyway)"]
