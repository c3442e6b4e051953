"""ASED v1 and emotiontts_open_db recipes on fake trees (the corpora are not in ../shared; checking the
committed manifests against a real copy is a command in data_manifests/README.md, not a test)."""

from __future__ import annotations

import collections
import importlib.util
from pathlib import Path

import numpy as np
import pytest
import soundfile

from ser import manifest

REPO = Path(__file__).resolve().parent.parent
RECIPES = REPO / "recipes"
MANIFESTS = REPO / "data_manifests"


@pytest.fixture(autouse=True)
def _no_data_root_env(monkeypatch):
    monkeypatch.delenv(manifest.DATA_ROOT_ENV, raising=False)


def prepare(corpus, corpus_dir, out, *extra):
    spec = importlib.util.spec_from_file_location(f"prepare_{corpus}", RECIPES / corpus / "prepare.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main(["--corpus-dir", str(corpus_dir), "--out", str(out), *extra])


def tone(path, seconds=0.25, sr=16000):
    path.parent.mkdir(parents=True, exist_ok=True)
    t = np.arange(int(seconds * sr)) / sr
    soundfile.write(str(path), (0.1 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), sr)
    return path


# --- ASED ----------------------------------------------------------------------


def test_ased_fake_tree_labels_from_folder_gender_by_majority(tmp_path, capsys):
    root = tmp_path / "ased"
    tone(root / "01Neutral" / "n1-01-01-01-07.wav")
    tone(root / "05Angry" / "a5-03-01-01-07.wav")
    tone(root / "05Angry" / "a5-03-02-02-07.wav")  # speaker 07's odd gender code
    tone(root / "03Happy" / "h3-02-01-01-07.wav")
    tone(root / "04Sad" / "S4-04-02-02-50.wav")  # upper-case letter, as in the corpus
    tone(root / "04Sad" / "h3-05-01-02-50.wav")  # the name disagrees with its folder
    tone(root / "02Fearful" / "f2-01-01-02-66.wav")  # no speaker 66
    tone(root / "02Fearful" / "fear.wav")
    tone(root / "Other" / "n1-01-01-01-01.wav")
    (root / "README.md").write_text("x")
    out = tmp_path / "ased.jsonl"
    assert prepare("ased", root, out) == 2
    err = capsys.readouterr().err
    assert "f2-01-01-02-66.wav: unknown speaker 66" in err
    assert "fear.wav: name is not" in err
    assert "Other/n1-01-01-01-01.wav: folder Other is not one of the five" in err
    assert "h3-05-01-02-50.wav: name says h3, folder 04Sad: the folder's label kept" in err
    assert "a5-03-02-02-07.wav: gender code 02, but speaker 07's other files say 01" in err
    assert "README.md" not in err
    rows = {r["id"]: r for r in manifest.read(out)}
    assert sorted(rows) == ["ased_a5-03-01-01-07", "ased_a5-03-02-02-07", "ased_h3-02-01-01-07",
                            "ased_h3-05-01-02-50", "ased_n1-01-01-01-07", "ased_s4-04-02-02-50"]
    assert rows["ased_h3-05-01-02-50"]["emotion"] == "sad"
    assert rows["ased_h3-05-01-02-50"]["arousal"] == "low"
    assert {r["gender"] for r in rows.values() if r["speaker"] == "ased_07"} == {"female"}
    assert rows["ased_s4-04-02-02-50"]["gender"] == "male"
    assert (rows["ased_a5-03-01-01-07"]["arousal"], rows["ased_n1-01-01-01-07"]["arousal"]) == (
        "high", "low")
    assert {r["language"] for r in rows.values()} == {"am"}
    assert rows["ased_n1-01-01-01-07"]["path"] == "ased/01Neutral/n1-01-01-01-07.wav"


# --- emotiontts_open_db --------------------------------------------------------


def test_emotiontts_fake_tree_blocks_of_100(tmp_path, capsys):
    root = tmp_path / "Emotional"
    for number in (1, 100, 101, 200, 201, 300, 301, 400):
        tone(root / "emotional-to-emotional" / "nek" / "wav" / f"nek{number:05d}.wav", sr=22050)
    tone(root / "plain-to-emotional" / "ema" / "wav" / "ema00150.wav", sr=22050)
    tone(root / "plain-to-emotional" / "ema" / "wav" / "ema00401.wav")
    tone(root / "plain-to-emotional" / "ema" / "wav" / "emz00001.wav")
    tone(root / "plain-to-emotional" / "emb" / "wav" / "ema00002.wav")  # in another's folder
    (root / "plain-to-emotional" / "ema" / "script").mkdir(parents=True)
    (root / "plain-to-emotional" / "ema" / "script" / "ema00150.txt").write_text("x")
    (root / "README.md").write_text("x")
    (root / "notes.doc").write_text("x")
    out = tmp_path / "ko.csv"
    assert prepare("emotiontts", root, out, "--data-root", str(tmp_path)) == 2
    err = capsys.readouterr().err
    assert "ema00401.wav: file number 401 is outside the emotion blocks 1-400" in err
    assert "emz00001.wav: unknown speaker emz" in err
    assert "emb/wav/ema00002.wav: speaker ema outside its folder" in err
    assert "notes.doc: not audio" in err and "ema00150.txt" not in err and "README" not in err
    rows = {r["id"]: r for r in manifest.read(out)}
    emotion = {k.removeprefix("emotiontts_"): r["emotion"] for k, r in rows.items()}
    assert emotion == {
        "nek00001": "neutral", "nek00100": "neutral", "nek00101": "happy", "nek00200": "happy",
        "nek00201": "sad", "nek00300": "sad", "nek00301": "angry", "nek00400": "angry",
        "ema00150": "happy",
    }
    assert rows["emotiontts_nek00301"]["arousal"] == "high"
    assert rows["emotiontts_nek00201"]["arousal"] == "low"
    assert (rows["emotiontts_nek00001"]["gender"], rows["emotiontts_ema00150"]["gender"]) == (
        "male", "female")
    assert rows["emotiontts_nek00001"]["speaker"] == "emotiontts_nek"
    assert rows["emotiontts_nek00001"]["path"] == "Emotional/emotional-to-emotional/nek/wav/nek00001.wav"
    assert abs(rows["emotiontts_nek00001"]["duration"] - 0.25) < 1e-3


# --- the committed manifests, where the corpora are on this machine ------------------

EXPECTED = {  # rows, arousal high / low, speakers (female, male)
    "ased": (2474, 1482, 992, 65, 25, 40),
    "emotiontts": (300, 150, 150, 15, 7, 8),
}


@pytest.mark.parametrize("corpus", sorted(EXPECTED))
def test_committed_manifest_counts(corpus):
    rows = manifest.read(MANIFESTS / f"{corpus}.jsonl")
    n, high, low, speakers, female, male = EXPECTED[corpus]
    counts = collections.Counter(r["arousal"] for r in rows)
    assert (len(rows), counts["high"], counts["low"]) == (n, high, low)
    genders = collections.Counter(dict({(r["speaker"], r["gender"]) for r in rows}).values())
    assert len({r["speaker"] for r in rows}) == speakers
    assert (genders["female"], genders["male"]) == (female, male)
    assert all(r["path"].startswith(f"{corpus}/") for r in rows)

