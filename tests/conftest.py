"""Shared fixtures."""

import importlib.util
from pathlib import Path

import pytest


def load_script(name: str):
    """``scripts/<name>.py`` as a module (scripts/ is not a package)."""
    path = Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def validate_diagnosis():
    return load_script("validate_diagnosis")


@pytest.fixture(scope="session")
def calibrate_intervals():
    return load_script("calibrate_intervals")
