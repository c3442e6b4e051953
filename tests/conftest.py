"""Shared fixtures: where ../shared lives, and the rule that CI never skips for it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("SER_SHARED", REPO_ROOT.parent / "shared"))
CORPORA = SHARED / "corpora"
PDDL_BENCH = SHARED / "pddl"


def _need(path: Path) -> Path:
    if path.exists():
        return path
    if os.environ.get("CI"):
        pytest.fail(f"{path} is missing; CI must have ../shared")
    pytest.skip(f"{path} not present on this machine")


@pytest.fixture(scope="session")
def corpora_root() -> Path:
    """../shared/corpora; skips only off CI where it is absent."""
    return _need(CORPORA)


@pytest.fixture(scope="session")
def pddl_bench_root() -> Path:
    """../shared/pddl; skips only off CI where it is absent."""
    return _need(PDDL_BENCH)


def need_extra(module: str, extra: str):
    """Import a module of an optional extra (pyproject's [project.optional-dependencies]).

    Off CI it skips with the reason where the extra is not installed; in CI (env CI set) a
    missing extra fails, so a broken install step cannot turn tests into silent skips.
    Base dependencies (numpy, soundfile, matplotlib...) are plain imports: never skipped.
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        why = f"{module} is missing ({exc}); it comes with pip install -e '.[{extra}]'"
        if os.environ.get("CI"):
            pytest.fail(f"{why}; CI must install the extra")
        pytest.skip(why, allow_module_level=True)
