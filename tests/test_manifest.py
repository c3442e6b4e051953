"""Manifest reading, writing, validation and path resolution."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ser import manifest
from ser.errors import InputError

ROW = {
    "id": "emodb_03a01Fa",
    "path": "emodb/wav/03a01Fa.wav",
    "duration": 2.0,
    "speaker": "emodb_03",
    "gender": "male",
    "corpus": "emodb",
    "language": "de",
    "emotion": "happy",
    "arousal": "high",
    "valence": "positive",
    "naturalness": 0.75,
}


def rows(n=3):
    out = []
    for i in range(n):
        row = dict(ROW, id=f"x_{i}", path=f"x/{i}.wav")
        out.append(row)
    out[-1].update(emotion="disgust", arousal=None, valence="negative", naturalness=None, gender=None)
    return out


@pytest.mark.parametrize("suffix", [".jsonl", ".csv"])
def test_round_trip(tmp_path, suffix):
    path = tmp_path / f"m{suffix}"
    assert manifest.write(rows(), path) == 3
    back = manifest.read(path)
    assert back == rows()
    assert list(back[0]) == list(manifest.COLUMNS)


def test_jsonl_and_csv_agree(tmp_path):
    manifest.write(rows(), tmp_path / "a.jsonl")
    manifest.write(rows(), tmp_path / "a.csv")
    assert manifest.read(tmp_path / "a.jsonl") == manifest.read(tmp_path / "a.csv")


def write_lines(path, objects):
    path.write_text("".join(json.dumps(o) + "\n" for o in objects), encoding="utf-8")


@pytest.mark.parametrize(
    "change, words",
    [
        ({"arousal": "medium"}, "arousal"),
        ({"gender": "f"}, "gender"),
        ({"duration": -1}, "duration"),
        ({"duration": "long"}, "duration"),
        ({"naturalness": 1.5}, "naturalness"),
        ({"language": "German"}, "language"),
        ({"emotion": "joy"}, "emotion"),
        ({"speaker": None}, "missing speaker"),
        ({"path": ""}, "missing path"),
    ],
)
def test_bad_row_names_file_and_line(tmp_path, change, words):
    path = tmp_path / "bad.jsonl"
    write_lines(path, [dict(ROW, id="a"), dict(ROW, id="b", **change)])
    with pytest.raises(InputError) as err:
        manifest.read(path)
    message = str(err.value)
    assert message.startswith(f"{path}:2: ")
    assert words in message
    assert "\n" not in message


def test_broken_json_and_repeated_id(tmp_path):
    path = tmp_path / "m.jsonl"
    path.write_text(json.dumps(ROW) + "\n{not json\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"m\.jsonl:2: not valid JSON"):
        manifest.read(path)
    write_lines(path, [ROW, ROW])
    with pytest.raises(InputError, match=r"m\.jsonl:2: id 'emodb_03a01Fa' repeats line 1"):
        manifest.read(path)


def test_csv_errors_name_the_line(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("path,arousal\na.wav,high\nb.wav,high,extra\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"m\.csv:3: more cells"):
        manifest.read(path, require=("path",))


def test_csv_header_must_name_each_column_once(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("path,path\na.wav,b.wav\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"m\.csv:1: header"):
        manifest.read(path, require=("path",))


def test_partial_manifest_for_evaluation(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("path,arousal,speaker\na.wav,high,s1\nb.wav,medium,\n", encoding="utf-8")
    with pytest.raises(InputError, match="arousal 'medium'"):
        manifest.read(path, require=("path",))
    got = manifest.read(path, require=("path",), strict=False)
    assert [r["arousal"] for r in got] == ["high", "medium"]
    assert got[1]["speaker"] is None and got[0]["duration"] is None


def test_required_label_column_may_be_null_but_must_exist(tmp_path):
    path = tmp_path / "m.jsonl"
    write_lines(path, [{"path": "a.wav", "arousal": "low"}, {"path": "b.wav", "arousal": None}])
    got = manifest.read(path, require=("path", "arousal"))
    assert [r["arousal"] for r in got] == ["low", None]
    write_lines(path, [{"path": "a.wav", "arousal": "low"}, {"path": "b.wav"}])
    with pytest.raises(InputError, match=r"m\.jsonl:2: missing column arousal"):
        manifest.read(path, require=("path", "arousal"))
    csv_path = tmp_path / "m.csv"
    csv_path.write_text("path,speaker\na.wav,s1\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"m\.csv:2: missing column arousal"):
        manifest.read(csv_path, require=("path", "arousal"))


def test_committed_manifests_read_as_evaluation_input():
    rows = manifest.read(Path(__file__).resolve().parent.parent / "data_manifests" / "emovo.jsonl",
                         require=("path", "arousal"))
    assert sum(r["arousal"] is None for r in rows) == 84  # disgust, kept but unlabelled


def test_unknown_format_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="unknown manifest format"):
        manifest.read(tmp_path / "m.txt")
    with pytest.raises(InputError, match="no such manifest"):
        manifest.read(tmp_path / "none.jsonl")


def test_write_refuses_bad_rows(tmp_path):
    with pytest.raises(InputError, match="row 2"):
        manifest.write([ROW, dict(ROW, id="b", arousal="loud")], tmp_path / "m.jsonl")
    assert not (tmp_path / "m.jsonl").exists()


def test_resolve_order(tmp_path, monkeypatch):
    monkeypatch.delenv(manifest.DATA_ROOT_ENV, raising=False)
    folder = tmp_path / "manifests"
    (folder / "c").mkdir(parents=True)
    (folder / "c" / "a.wav").write_bytes(b"")
    m = folder / "m.jsonl"
    assert manifest.resolve("c/a.wav", m) == folder / "c" / "a.wav"
    assert manifest.resolve("c/a.wav", m, root=tmp_path / "r") == tmp_path / "r" / "c" / "a.wav"
    monkeypatch.setenv(manifest.DATA_ROOT_ENV, str(tmp_path / "env"))
    assert manifest.resolve("c/a.wav", m) == tmp_path / "env" / "c" / "a.wav"
    assert manifest.resolve("c/a.wav", m, root=tmp_path / "r") == tmp_path / "r" / "c" / "a.wav"
    assert manifest.resolve(str(tmp_path / "abs.wav"), m) == tmp_path / "abs.wav"


def test_resolve_default_root_is_shared_corpora(monkeypatch, tmp_path):
    monkeypatch.delenv(manifest.DATA_ROOT_ENV, raising=False)
    monkeypatch.setattr(manifest, "DEFAULT_DATA_ROOT", tmp_path / "corpora")
    (tmp_path / "corpora" / "ravdess").mkdir(parents=True)
    (tmp_path / "corpora" / "ravdess" / "a.flac").write_bytes(b"")
    got = manifest.resolve("ravdess/a.flac", tmp_path / "elsewhere" / "m.jsonl")
    assert got == tmp_path / "corpora" / "ravdess" / "a.flac"
