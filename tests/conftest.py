"""Shared fixtures."""

import importlib.util
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def validate_diagnosis():
    """``scripts/validate_diagnosis.py`` as a module (scripts/ is not a package)."""
    path = Path(__file__).resolve().parents[1] / "scripts" / "validate_diagnosis.py"
    spec = importlib.util.spec_from_file_location("validate_diagnosis", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
