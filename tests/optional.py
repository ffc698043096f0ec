"""Optional dependencies of some test files: skipped locally when missing, required under CI."""

from __future__ import annotations

import importlib
import os
from types import ModuleType

import pytest


def require(module: str, install: str) -> ModuleType:
    """`pytest.importorskip(module)`, except that under CI=true a missing module fails the run,
    so CI can never go green by skipping the tests that need it."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        if os.environ.get("CI", "").strip().lower() == "true":
            pytest.fail(f"CI=true but {module} is not installed ({error}); install it: {install}", pytrace=False)
        pytest.skip(f"{module} is not installed; install it: {install}", allow_module_level=True)
