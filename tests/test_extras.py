"""The base install is the runtime: what needs an extra says which, in one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
HEAVY = ("torch", "torchaudio", "sklearn", "scikit-learn", "scipy", "librosa", "nvidia")


def _without(modules: tuple[str, ...], code: str) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter where importing ``modules`` fails, as on a
    base install."""
    block = "; ".join(f"sys.modules[{m!r}] = None" for m in modules)
    return subprocess.run([sys.executable, "-c", f"import sys; {block}; {code}"],
                          capture_output=True, text=True, cwd=REPO, timeout=300)


def test_the_base_dependencies_are_the_runtime_only():
    tomllib = pytest.importorskip("tomllib", reason="reading pyproject.toml needs Python 3.11")
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    base = " ".join(project["dependencies"]).lower()
    assert not [name for name in HEAVY if name in base]
    extras = project["optional-dependencies"]
    assert {"train", "dev", "bench", "onnx"} <= set(extras)
    train = " ".join(extras["train"]).lower()
    assert "torch" in train and "scikit-learn" in train and "pyyaml" in train
    assert "onnxruntime" in " ".join(extras["onnx"])
    # CI installs [dev]: it must bring what the torch and onnx tests need, so none skips there
    assert any(d.replace(" ", "").startswith("squirrel-ser[") and "train" in d and "onnx" in d
               for d in extras["dev"])
    assert "torchaudio" not in " ".join(sum(extras.values(), [])).lower()


@pytest.mark.parametrize("missing", ["torch", "yaml", "sklearn"])
def test_ser_train_without_the_train_extra_names_it(missing, tmp_path):
    done = _without((missing,), "from ser.cli.train import main; "
                                "sys.exit(main(['recipes/aggregate/train.yaml', '--output', "
                                f"{str(tmp_path)!r}]))")
    assert done.returncode == 2, done.stderr
    line = done.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert line == (f"ser-train: {missing}: not installed; ser-train needs the [train] extra: "
                    "pip install 'squirrel-ser[train]'")


@pytest.mark.parametrize("script, args, name", [
    ("recipes/protocols.py", ["loso", "--corpus", "emodb"], "protocols"),
    ("recipes/vad/train_vad.py", [], "train_vad"),
])
def test_training_recipes_without_the_train_extra_name_it(script, args, name, tmp_path):
    argv = [script, *args] + (["--out", str(tmp_path)] if name == "protocols" else [])
    done = _without(("torch", "sklearn"),
                    f"import runpy; sys.argv = {argv!r}; runpy.run_path({script!r}, "
                    "run_name='__main__')")
    assert done.returncode == 2, done.stderr
    line = done.stderr.strip()
    assert "\n" not in line and line.startswith(f"{name}: ")
    assert "pip install 'squirrel-ser[train]'" in line
