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
