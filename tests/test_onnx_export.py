"""`ser-export --onnx`: onnxruntime on the exported graph against the numpy runtime."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import need_extra

from ser import audio, features
from ser.cli.export import main
from ser.runtime import DEFAULT_MODEL, ArousalModel
from ser.segment import segment
from ser.vad import GMMVad

EXAMPLES = Path(__file__).resolve().parent.parent / "ser" / "assets" / "examples"
CORPUS_CLIPS = ["emodb/wav/03a01Fa.wav", "ravdess/Actor_02/03-01-05-02-01-01-02.flac",
                "emovo/f1/dis-f1-b1.flac"]


def _ort():
    need_extra("onnx", "onnx")
    return need_extra("onnxruntime", "onnx")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    ort = _ort()
    out = tmp_path_factory.mktemp("onnx") / "model.onnx"
    assert main([str(DEFAULT_MODEL), "--onnx", str(out)]) == 0
    return ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]), out


def _utterances(corpora_root) -> list[np.ndarray]:
    """Features of real speech: the demo sessions cut by the VAD, and corpus clips whole."""
    vad = GMMVad.default()
    found = []
    for name in ("c1.flac", "c2.flac"):
        y = audio.load(EXAMPLES / name)
        for u in segment(vad.decide(y))[:4]:
            found.append(features.extract(y[int(u.start * audio.SR):int(u.end * audio.SR)]))
    for rel in CORPUS_CLIPS:
        path = corpora_root / rel
        if path.exists():
            found.append(features.extract(audio.load(path)))
    return found


def test_onnxruntime_matches_the_numpy_runtime_on_real_clips(exported, corpora_root):
    session, _ = exported
    model = ArousalModel.load()
    kinds = json.loads(session.get_modelmeta().custom_metadata_map["ser.member_context"])
    assert kinds == list(model.member_context)
    utterances = _utterances(corpora_root)
    assert len(utterances) >= 8
    worst = 0.0
    for f in utterances:
        x = model.prepare(f)[None]
        members = session.run(["arousal"], {"x": x})[0]  # (K, 1, 2)
        assert members.shape == (model.members, 1, 2)
        for kind in ("speaker", "file", "both"):
            picked = [k for k, c in enumerate(kinds) if kind in (c, "both")]
            ours = members[picked, 0].mean(axis=0)
            theirs = model.predict([f], None, answer=kind)[0]
            worst = max(worst, float(np.abs(ours - theirs).max()))
    assert worst <= 1e-5, worst


def test_the_graph_carries_what_its_caller_needs(exported):
    session, _ = exported
    meta = session.get_modelmeta().custom_metadata_map
    model = ArousalModel.load()
    assert json.loads(meta["ser.classes"]) == ["low", "high"]
    np.testing.assert_allclose(json.loads(meta["ser.norm_mean"]), model.stats.mean)
    config = json.loads(meta["ser.config"])
    assert config["decimate"] == model.decimate and config["clip"] == model.clip
    (inp,) = session.get_inputs()
    assert inp.name == "x" and inp.shape[2] == len(model.stats.mean)


def test_a_batch_of_equal_lengths_is_each_row_alone(exported):
    session, _ = exported
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3, 40, 54)).astype(np.float32)
    together = session.run(["arousal"], {"x": x})[0]
    for row in range(3):
        alone = session.run(["arousal"], {"x": x[row:row + 1]})[0]
        np.testing.assert_allclose(together[:, row], alone[:, 0], atol=1e-6)


def test_bad_arguments_are_one_line(tmp_path, capsys):
    assert main([str(DEFAULT_MODEL), "--onnx", str(tmp_path / "m.txt")]) == 2
    assert "must end in .onnx" in capsys.readouterr().err
    notes = tmp_path / "notes.txt"
    notes.write_text("not a model")
    assert main([str(notes), "--onnx", str(tmp_path / "m.onnx")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(notes) in err and not (tmp_path / "m.onnx").exists()


def test_without_the_onnx_extra_it_names_the_extra(tmp_path):
    code = ("import sys; sys.modules['onnx'] = None; from ser.cli.export import main; "
            f"sys.exit(main(['--onnx', {str(tmp_path / 'm.onnx')!r}]))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stderr.strip() == ("ser-export: onnx: not installed; ser-export --onnx needs "
                                   "the [onnx] extra: pip install 'squirrel-ser[onnx]'")
