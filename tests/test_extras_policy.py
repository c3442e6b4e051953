"""The skip policy: an optional extra may skip off CI, with its reason; in CI it fails."""

from __future__ import annotations

import json

import pytest
from conftest import need_extra


def test_a_present_module_is_returned():
    assert need_extra("json", "dev") is json


def test_a_missing_extra_skips_with_its_reason_off_ci(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match=r"no_such_module_24 is missing.*\.\[bench\]"):
        need_extra("no_such_module_24", "bench")


def test_a_missing_extra_fails_in_ci(monkeypatch):
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI must install the extra"):
        need_extra("no_such_module_24", "bench")
