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


@pytest.fixture(autouse=True)
def _no_data_root_env(monkeypatch):
    """Recipes default to $SER_DATA_ROOT; the tests choose their roots themselves."""
    monkeypatch.delenv(manifest.DATA_ROOT_ENV, raising=False)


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


# --- corpora we do not have: tiny fake trees in the official layouts -------------


def run_fake(corpus, root, tmp_path, capsys, expect=0, *extra):
    out = tmp_path / f"{corpus}.jsonl"
    code = prepare(corpus, root, out, *extra)
    err = capsys.readouterr().err
    assert code == expect, err
    return {r["id"]: r for r in manifest.read(out)}, err


def test_iemocap_fake_tree(tmp_path, capsys):
    root = tmp_path / "IEMOCAP_full_release"
    for n in (1, 2):
        session = root / f"Session{n}"
        dialog = f"Ses0{n}F_impro01"
        evaluation = session / "dialog" / "EmoEvaluation"
        (evaluation / "Categorical").mkdir(parents=True)
        (evaluation / "Categorical" / f"{dialog}_e1_cat.txt").write_text("junk\n")
        (evaluation / f"{dialog}.txt").write_text(
            "% [START_TIME - END_TIME] TURN_NAME EMOTION [V, A, D]\n\n"
            f"[6.2901 - 8.2357]\t{dialog}_F000\tneu\t[2.5000, 2.5000, 2.5000]\n"
            "C-E2:\tNeutral;\t()\n"
            f"[10.0100 - 11.3925]\t{dialog}_M000\tfru\t[2.0000, 3.5000, 3.5000]\n"
            f"[14.8872 - 18.0175]\t{dialog}_M001\texc\t[4.0000, 4.0000, 3.0000]\n"
        )
        for turn in ("F000", "M000", "M001"):
            tone(session / "sentences" / "wav" / dialog / f"{dialog}_{turn}.wav")
        (session / "sentences" / "wav" / dialog / f"{dialog}_F000.pk").write_bytes(b"x")
    rows, err = run_fake("iemocap", root, tmp_path, capsys)
    assert len(rows) == 6
    row = rows["iemocap_Ses02F_impro01_M001"]
    assert (row["speaker"], row["gender"], row["emotion"], row["arousal"]) == (
        "iemocap_Ses02M", "male", "excited", "high")
    assert rows["iemocap_Ses01F_impro01_M000"]["arousal"] is None  # frustrated
    assert rows["iemocap_Ses01F_impro01_F000"]["path"] == (
        "IEMOCAP_full_release/Session1/sentences/wav/Ses01F_impro01/Ses01F_impro01_F000.wav")
    assert "_F000.pk: not audio" in err
    # a label without audio and audio without a label are both named
    (root / "Session1" / "sentences" / "wav" / "Ses01F_impro01" / "Ses01F_impro01_M001.wav").unlink()
    tone(root / "Session1" / "sentences" / "wav" / "Ses01F_impro01" / "Ses01F_impro01_F009.wav")
    rows, err = run_fake("iemocap", root, tmp_path, capsys, 2)
    assert len(rows) == 5
    assert "Ses01F_impro01.txt:6: no audio for Ses01F_impro01_M001" in err
    assert "Ses01F_impro01_F009.wav: no summary line" in err


def test_msp_improv_fake_tree(tmp_path, capsys):
    root = tmp_path / "MSP-IMPROV"
    clips = {
        "S01A-F01-P-FM01": ("A", "4.5"), "S01A-M01-S-FM02": ("N", "NaN"),
        "S02H-F02-R-MF01": ("X", "1.0"), "S03S-M02-T-MF03": ("S", "3.0"),
    }
    lines = []
    for clip, (label, natural) in clips.items():
        lines.append(f"UTD-IMPROV-{clip}.avi; {label}; A:3.200000; V:2.000000; D:2.500000 ; N:{natural};")
        lines.append("rater07; Angry; Frustrated; A:4.0; V:2.0; D:3.0; N:4.0;")
        lines.append("")
        sentence, speaker, kind = clip.split("-")[:3]
        session = f"session{int(speaker[1:])}"
        tone(root / session / sentence / kind / f"MSP-IMPROV-{clip}.wav")
        (root / session / sentence / kind / f"MSP-IMPROV-{clip}.avi").write_bytes(b"video")
    (root / "Evalution.txt").write_text("\n".join(lines) + "\n")
    rows, err = run_fake("msp_improv", root, tmp_path, capsys)
    assert len(rows) == 4
    row = rows["msp_improv_S01A-F01-P-FM01"]
    assert (row["speaker"], row["gender"], row["emotion"], row["arousal"], row["naturalness"]) == (
        "msp_improv_F01", "female", "angry", "high", 0.875)
    assert rows["msp_improv_S01A-M01-S-FM02"]["naturalness"] is None
    assert rows["msp_improv_S02H-F02-R-MF01"]["emotion"] is None  # no agreement
    assert rows["msp_improv_S03S-M02-T-MF03"]["arousal"] == "low"
    assert err == ""
    tone(root / "session1" / "S01A" / "P" / "MSP-IMPROV-S01A-X01-P-FM09.wav")
    _, err = run_fake("msp_improv", root, tmp_path, capsys, 2)
    assert "MSP-IMPROV-S01A-X01-P-FM09.wav: name is not" in err


def test_msp_podcast_fake_tree(tmp_path, capsys):
    root = tmp_path / "MSP-Podcast"
    (root / "Labels").mkdir(parents=True)
    (root / "Labels" / "labels_consensus.csv").write_text(
        "FileName,EmoClass,EmoAct,EmoVal,EmoDom,SpkrID,Gender,Split_Set\n"
        "MSP-PODCAST_0001_0008.wav,N,4.2,4.4,4.8,127,Female,Development\n"
        "MSP-PODCAST_0001_0019.wav,A,6.0,2.0,6.2,127,Female,Train\n"
        "MSP-PODCAST_0002_0033.wav,C,4.0,3.0,4.0,Unknown,Unknown,Train\n"
        "MSP-PODCAST_0003_0001.wav,Z,4.0,3.0,4.0,12,Male,Train\n"
    )
    for name in ("0001_0008", "0001_0019", "0002_0033", "0003_0001", "0004_0002"):
        tone(root / "Audios" / f"MSP-PODCAST_{name}.wav")
    rows, err = run_fake("msp_podcast", root, tmp_path, capsys, 2, "--naturalness", "1")
    assert sorted(rows) == ["msp_podcast_MSP-PODCAST_0001_0008", "msp_podcast_MSP-PODCAST_0001_0019",
                            "msp_podcast_MSP-PODCAST_0002_0033"]
    row = rows["msp_podcast_MSP-PODCAST_0002_0033"]
    assert (row["speaker"], row["gender"], row["emotion"], row["arousal"], row["valence"]) == (
        "msp_podcast_unknown-0002", None, "contempt", None, "negative")
    assert rows["msp_podcast_MSP-PODCAST_0001_0019"]["speaker"] == "msp_podcast_127"
    assert all(r["naturalness"] == 1.0 for r in rows.values())
    assert "labels_consensus.csv:5: EmoClass 'Z'" in err
    assert "MSP-PODCAST_0004_0002.wav: no label" in err


def test_msp_podcast_needs_its_label_file(tmp_path, capsys):
    tone(tmp_path / "MSP-Podcast" / "Audios" / "MSP-PODCAST_0001_0008.wav")
    (tmp_path / "MSP-Podcast" / "Labels").mkdir()
    assert prepare("msp_podcast", tmp_path / "MSP-Podcast", tmp_path / "m.jsonl") == 2
    assert "Labels/labels_consensus.csv: no such file" in capsys.readouterr().err


def test_crema_d_fake_tree(tmp_path, capsys):
    root = tmp_path / "CREMA-D"
    for name in ("1001_DFA_ANG_XX", "1001_IEO_SAD_LO", "1002_TIE_DIS_HI", "1091_WSI_NEU_XX"):
        tone(root / "AudioWAV" / f"{name}.wav")
    (root / "VideoDemographics.csv").write_text(
        "ActorID,Age,Sex,Race,Ethnicity\n1001,51,Male,Caucasian,Not Hispanic\n"
        "1002,21,Female,Caucasian,Not Hispanic\n1091,29,Female,Asian,Not Hispanic\n"
        "1076,25,Female,African American,Not Hispanic\n"
    )
    rows, err = run_fake("crema_d", root, tmp_path, capsys)
    assert len(rows) == 4
    assert (rows["crema_d_1001_DFA_ANG_XX"]["gender"], rows["crema_d_1001_DFA_ANG_XX"]["arousal"]) == (
        "male", "high")
    assert rows["crema_d_1002_TIE_DIS_HI"]["arousal"] is None
    assert rows["crema_d_1091_WSI_NEU_XX"]["speaker"] == "crema_d_1091"
    (root / "AudioWAV" / "1076_MTI_SAD_XX.wav").write_bytes(b"")  # the corpus's empty file
    tone(root / "AudioWAV" / "1001_DFA_JOY_XX.wav")
    rows, err = run_fake("crema_d", root, tmp_path, capsys, 2)
    assert len(rows) == 4
    assert "1076_MTI_SAD_XX.wav: unreadable audio" in err
    assert "1001_DFA_JOY_XX.wav: unknown sentence DFA or emotion JOY" in err


def test_savee_fake_tree(tmp_path, capsys):
    root = tmp_path / "SAVEE"
    for speaker, name in (("DC", "a01"), ("DC", "sa15"), ("JE", "su03"), ("KL", "n30")):
        tone(root / "AudioData" / speaker / f"{name}.wav")
    (root / "AudioData" / "Info.txt").write_text("about the corpus")
    rows, err = run_fake("savee", root, tmp_path, capsys)
    assert sorted(rows) == ["savee_DC_a01", "savee_DC_sa15", "savee_JE_su03", "savee_KL_n30"]
    assert rows["savee_DC_sa15"]["emotion"] == "sad" and rows["savee_JE_su03"]["arousal"] == "high"
    assert {r["gender"] for r in rows.values()} == {"male"}
    tone(root / "AudioData" / "XX" / "a01.wav")
    tone(root / "AudioData" / "JK" / "zz01.wav")
    _, err = run_fake("savee", root, tmp_path, capsys, 2)
    assert "XX/a01.wav: folder XX is not a SAVEE speaker" in err
    assert "JK/zz01.wav: name is not" in err


def test_tess_fake_tree(tmp_path, capsys):
    root = tmp_path / "TESS Toronto emotional speech set data"
    for folder, name in (("OAF_angry", "OAF_back_angry"), ("OAF_Pleasant_surprise", "OAF_back_ps"),
                         ("YAF_sad", "YAF_germ_sad"), ("YAF_pleasant_surprised", "YAF_bean_ps")):
        tone(root / folder / f"{name}.wav")
    rows, err = run_fake("tess", root, tmp_path, capsys)
    assert sorted(rows) == ["tess_OAF_back_angry", "tess_OAF_back_ps", "tess_YAF_bean_ps",
                            "tess_YAF_germ_sad"]
    assert rows["tess_OAF_back_ps"]["emotion"] == "surprised"
    assert rows["tess_YAF_germ_sad"]["speaker"] == "tess_YAF"
    tone(root / "YAF_sad" / "YAF_moon_happy.wav")
    _, err = run_fake("tess", root, tmp_path, capsys, 2)
    assert "YAF_moon_happy.wav: file says yaf happy, folder YAF_sad" in err


def test_enterface_fake_tree(tmp_path, capsys):
    root = tmp_path / "enterface database"
    for subject, folder, code, sentence in ((1, "anger", "an", 1), (1, "sadness", "sa", 5),
                                            (16, "disgust", "di", 2)):
        clip = root / f"subject {subject}" / folder / f"sentence {sentence}" / f"s{subject}_{code}_{sentence}"
        tone(clip.with_suffix(".wav"))
        clip.with_suffix(".avi").parent.mkdir(parents=True, exist_ok=True)
        clip.with_suffix(".avi").write_bytes(b"video")
    tone(root / "subject 6" / "fear" / "s6_fe_3.wav")  # subject 6 has no sentence folders
    rows, err = run_fake("enterface", root, tmp_path, capsys)
    assert sorted(rows) == ["enterface_s16_di_2", "enterface_s1_an_1", "enterface_s1_sa_5",
                            "enterface_s6_fe_3"]
    assert rows["enterface_s1_sa_5"]["arousal"] == "low"
    assert rows["enterface_s16_di_2"]["arousal"] is None
    assert rows["enterface_s6_fe_3"]["gender"] is None and rows["enterface_s6_fe_3"]["speaker"] == "enterface_s6"
    video = root / "subject 2" / "fear" / "sentence 1" / "s2_fe_1.avi"
    video.parent.mkdir(parents=True)
    video.write_bytes(b"video")
    tone(root / "subject 3" / "anger" / "sentence 1" / "s4_an_1.wav")
    _, err = run_fake("enterface", root, tmp_path, capsys, 2)
    assert "s2_fe_1.avi: video only" in err
    assert "s4_an_1.wav: subject 4 in folder of subject 3" in err


def test_symlinked_corpus_keeps_paths_under_the_root(tmp_path, capsys):
    real = tmp_path / "disk" / "SAVEE"
    tone(real / "AudioData" / "DC" / "a01.wav")
    (tmp_path / "root").mkdir()
    (tmp_path / "root" / "savee").symlink_to(real)
    out = tmp_path / "m.jsonl"
    assert prepare("savee", tmp_path / "root" / "savee", out) == 0
    assert manifest.read(out)[0]["path"] == "savee/AudioData/DC/a01.wav"


def test_script_runs_from_any_folder(tmp_path, corpora_root):
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != manifest.DATA_ROOT_ENV}
    out = tmp_path / "emovo.csv"
    done = subprocess.run(
        [sys.executable, str(RECIPES / "emovo" / "prepare.py"), "--corpus-dir",
         str(corpora_root / "emovo"), "--out", str(out)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "wrote 588 rows" in done.stdout
    rows = manifest.read(out)
    assert rows == manifest.read(MANIFESTS / "emovo.jsonl")
