"""tests/optional.py: a missing optional dependency skips locally and fails under CI=true."""

from __future__ import annotations

import json

import pytest

from tests.optional import require


def test_missing_module_skips_locally_and_fails_under_ci(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no_such_module_h13 is not installed"):
        require("no_such_module_h13", "pip install it")
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI=true but no_such_module_h13 is not installed"):
        require("no_such_module_h13", "pip install it")
    assert require("json", "(stdlib)") is json
