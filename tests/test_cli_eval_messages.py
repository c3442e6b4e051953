"""ser-eval as a new user meets it: no corpora, empty manifests, JSON, training data."""

from __future__ import annotations

import json

import numpy as np
import pytest
import soundfile as sf

from ser import evaluate as ev
from ser.cli.evaluate import main

ROWS = ["emodb/wav/03a01Fa.wav,high,emodb_03", "emodb/wav/03a01Nc.wav,low,emodb_03",
        "emodb/wav/03a01Wa.wav,high,emodb_03"]


def _strict_json(text: str):
    def refuse(name):
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SER_CACHE", str(tmp_path / "cache"))


def test_without_the_corpora_one_line_with_the_hint_and_no_json(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("SER_DATA_ROOT", raising=False)
    manifest = tmp_path / "m.csv"
    manifest.write_text("path,arousal,speaker\n" + "\n".join(ROWS) + "\n")
    code = main([str(manifest), "--json", "--data-root", str(tmp_path / "nowhere")])
    out, err = capsys.readouterr()
    assert code == 2 and out == "", "nothing readable: no JSON at all (it would hold NaN)"
    lines = err.splitlines()
    assert len(lines) == 2, err
    assert "3 of 3 files not found" in lines[0]
    assert "--data-root" in lines[0] and "$SER_DATA_ROOT" in lines[0]
    first = str(tmp_path / "nowhere" / "emodb" / "wav" / "03a01Fa.wav")
    assert lines[0].count(first) == 1
    assert lines[1] == (f"ser-eval: {manifest}: none of its 3 labelled files could be read: "
                        "nothing to score")


def test_some_files_missing_are_counted_once_and_the_rest_scored(tmp_path, capsys):
    for name, level in (("a.wav", 0.5), ("b.wav", 0.05)):
        t = np.arange(32000) / 16000
        sf.write(tmp_path / name, (level * np.sin(2 * np.pi * 200 * t)).astype(np.float32), 16000)
    manifest = tmp_path / "m.csv"
    manifest.write_text("path,arousal,speaker\na.wav,high,s1\nb.wav,low,s1\n"
                        + "\n".join(ROWS) + "\n")
    code = main([str(manifest), "--json", "--data-root", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 2
    result = _strict_json(out)
    assert result["n"] == 2 and result["in_training"] == 0
    assert sum("not found" in line for line in err.splitlines()) == 1
    assert "warning" not in err


@pytest.mark.parametrize("text, problem", [
    ("", "empty manifest"),
    ("path,arousal\n", "empty manifest"),
    ("path,arousal\na.wav,maybe\n", "no row has an arousal label high or low"),
])
def test_a_manifest_with_nothing_to_score_is_an_error(text, problem, tmp_path, capsys):
    manifest = tmp_path / "m.csv"
    manifest.write_text(text)
    code = main([str(manifest), "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.strip().startswith(f"ser-eval: {manifest}: {problem}")


def test_it_warns_when_the_files_are_the_models_training_data(corpora_root, tmp_path, capsys):
    manifest = tmp_path / "mine.csv"
    manifest.write_text("path,arousal,speaker\n" + "\n".join(ROWS) + "\n")
    code = main([str(manifest), "--json", "--data-root", str(corpora_root)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert _strict_json(out)["in_training"] == 3
    assert err.strip() == ("ser-eval: warning: 3 of 3 files are in the model's training data "
                           "(data_manifests/emodb.jsonl): these scores are not held-out")


def test_training_manifests_that_are_not_here_are_judged_by_name(tmp_path):
    config = {"training": {"config": {"data": {"train": ["data_manifests/nosuch.jsonl"]}}}}
    scored = {"/x/a.wav": {"path": "a.wav"}, "/x/b.wav": {"path": "b.wav"}}
    assert ev.in_training(config, scored, tmp_path / "nosuch.jsonl") == (
        2, ["data_manifests/nosuch.jsonl"])
    assert ev.in_training(config, scored, tmp_path / "other.jsonl") == (0, [])
    assert ev.in_training({}, scored, tmp_path / "other.jsonl") == (0, [])
    # by corpus: the corpus column, or the first folder of the row's path
    scored = {"/x/a.wav": {"path": "nosuch/a.wav"}, "/x/b.wav": {"path": "b.wav"},
              "/y/c.wav": {"path": "/abs/c.wav", "corpus": "nosuch"}}
    assert ev.in_training(config, scored, tmp_path / "mine.csv") == (
        2, ["data_manifests/nosuch.jsonl"])
