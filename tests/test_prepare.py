"""Corpus recipes: the committed manifests match the real corpora; fake trees for the rest."""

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


def recipe(corpus):
    spec = importlib.util.spec_from_file_location(f"prepare_{corpus}", RECIPES / corpus / "prepare.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def prepare(corpus, corpus_dir, out, *extra):
    return recipe(corpus).main(["--corpus-dir", str(corpus_dir), "--out", str(out), *extra])


def tone(path, seconds=0.25, sr=16000):
    path.parent.mkdir(parents=True, exist_ok=True)
    t = np.arange(int(seconds * sr)) / sr
    soundfile.write(str(path), (0.1 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), sr)
    return path


# --- the three corpora we have -------------------------------------------------

EXPECTED = {  # rows, arousal high / low / none, speakers
    "ravdess": (1440, 768, 480, 192, 24),
    "emodb": (535, 267, 222, 46, 10),
    "emovo": (588, 336, 168, 84, 6),
}


@pytest.mark.parametrize("corpus", sorted(EXPECTED))
def test_committed_manifest_is_what_the_recipe_writes(corpus, corpora_root, tmp_path, monkeypatch):
    monkeypatch.delenv(manifest.DATA_ROOT_ENV, raising=False)
    out = tmp_path / f"{corpus}.jsonl"
    assert prepare(corpus, corpora_root / corpus, out, "--data-root", str(corpora_root)) == 0
    assert out.read_text() == (MANIFESTS / f"{corpus}.jsonl").read_text()


@pytest.mark.parametrize("corpus", sorted(EXPECTED))
def test_committed_manifest_counts_and_paths(corpus, corpora_root):
    rows = manifest.read(MANIFESTS / f"{corpus}.jsonl")
    n, high, low, none, speakers = EXPECTED[corpus]
    counts = collections.Counter(r["arousal"] for r in rows)
    assert (len(rows), counts["high"], counts["low"], counts[None]) == (n, high, low, none)
    assert len({r["speaker"] for r in rows}) == speakers
    assert {r["gender"] for r in rows} == {"female", "male"}
    assert all(r["path"].startswith(f"{corpus}/") for r in rows)
    assert all(r["emotion"] != "disgust" or r["arousal"] is None for r in rows)
    for row in rows[:: max(1, n // 25)]:
        path = manifest.resolve(row["path"], MANIFESTS / "x.jsonl", corpora_root)
        assert abs(soundfile.info(str(path)).duration - row["duration"]) < 1e-5


def test_ravdess_fields(corpora_root):
    rows = {r["id"]: r for r in manifest.read(MANIFESTS / "ravdess.jsonl")}
    row = rows["ravdess_03-01-05-01-02-01-12"]
    assert (row["emotion"], row["arousal"], row["gender"], row["speaker"]) == (
        "angry", "high", "female", "ravdess_12")
    assert rows["ravdess_03-01-02-01-01-01-01"]["arousal"] == "low"  # calm
    assert rows["ravdess_03-01-01-01-01-01-01"]["gender"] == "male"


def test_emodb_naturalness_from_erkennung(corpora_root):
    rows = {r["id"]: r for r in manifest.read(MANIFESTS / "emodb.jsonl")}
    # erkennung.txt line 4: 03a01Fa.wav 90,00 75,00 (recognised, natural)
    assert rows["emodb_03a01Fa"]["naturalness"] == 0.75
    assert rows["emodb_03a01Fa"]["emotion"] == "happy"
    genders = {r["speaker"]: r["gender"] for r in rows.values()}
    assert genders["emodb_08"] == "female" and genders["emodb_03"] == "male"
    scores = [r["naturalness"] for r in rows.values()]
    assert all(s is not None and 0.0 <= s <= 1.0 for s in scores)
    assert len(set(scores)) > 10  # varies within the corpus
    assert rows["emodb_03a01Wa"]["arousal"] == "high"
    assert all(r["naturalness"] is None for r in manifest.read(MANIFESTS / "emovo.jsonl"))


def test_emovo_fields(corpora_root):
    rows = {r["id"]: r for r in manifest.read(MANIFESTS / "emovo.jsonl")}
    row = rows["emovo_rab-m2-b1"]
    assert (row["emotion"], row["arousal"], row["gender"], row["language"]) == (
        "angry", "high", "male", "it")


# --- bad input on a copy-free fake tree ----------------------------------------


def test_missing_corpus_dir_is_one_line(tmp_path, capsys):
    assert prepare("ravdess", tmp_path / "nope", tmp_path / "m.jsonl") == 2
    err = capsys.readouterr().err.strip()
    assert err == f"prepare-ravdess: {tmp_path / 'nope'}: no such folder"


def test_bad_names_reported_good_rows_kept(tmp_path, capsys):
    root = tmp_path / "ravdess"
    tone(root / "Actor_01" / "03-01-05-01-01-01-01.wav")
    tone(root / "Actor_01" / "03-01-99-01-01-01-01.wav")
    tone(root / "Actor_01" / "hello.wav")
    tone(root / "Actor_02" / "03-02-03-01-01-01-02.wav")  # song
    (root / "Actor_01" / "notes.txt").write_text("x")
    out = tmp_path / "m.jsonl"
    assert prepare("ravdess", root, out) == 2
    err = capsys.readouterr().err
    assert "03-01-99-01-01-01-01.wav: unknown emotion 99" in err
    assert "hello.wav: name is not" in err
    assert "song" in err and "notes.txt: not audio" in err
    rows = manifest.read(out)
    assert [r["path"] for r in rows] == ["ravdess/Actor_01/03-01-05-01-01-01-01.wav"]


def test_unreadable_audio_is_a_problem(tmp_path, capsys):
    root = tmp_path / "emovo"
    tone(root / "f1" / "gio-f1-b1.wav")
    (root / "f1" / "tri-f1-b1.wav").write_bytes(b"RIFF not really")
    assert prepare("emovo", root, tmp_path / "m.csv") == 2
    assert "tri-f1-b1.wav: unreadable audio" in capsys.readouterr().err
    assert len(manifest.read(tmp_path / "m.csv")) == 1


def test_corpus_outside_data_root(tmp_path, capsys):
    tone(tmp_path / "a" / "emovo" / "f1" / "gio-f1-b1.wav")
    (tmp_path / "b").mkdir()
    code = prepare("emovo", tmp_path / "a" / "emovo", tmp_path / "m.jsonl",
                   "--data-root", str(tmp_path / "b"))
    assert code == 2
    assert "is not inside the data root" in capsys.readouterr().err


def test_emodb_bad_rating_line(tmp_path, capsys):
    root = tmp_path / "emodb"
    tone(root / "wav" / "03a01Fa.wav")
    tone(root / "wav" / "03a01Nc.wav")
    text = "Nr.\tSatz\terkannt\tnatuerlich\n1\xa0 \t03a01Fa.wav\t90,00\xa0 \t75,00\xa0 \n2\t03a01Nc.wav\tviel\t95,00\n"
    (root / "erkennung.txt").write_bytes(text.encode("latin-1"))
    assert prepare("emodb", root, tmp_path / "m.jsonl") == 2
    err = capsys.readouterr().err
    assert f"{root / 'erkennung.txt'}:3: expected" in err
    got = {r["id"]: r["naturalness"] for r in manifest.read(tmp_path / "m.jsonl")}
    assert got == {"emodb_03a01Fa": 0.75, "emodb_03a01Nc": None}
