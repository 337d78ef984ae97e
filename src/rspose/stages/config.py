"""Pipeline configuration: ``configs/pipeline.yaml`` plus ``section.key=value`` overrides.

Contract
--------
:func:`load_config` returns a plain dict with the sections ``features``,
``map``, ``match``, ``localize``, ``evaluate``, ``report`` and the integer
``seed``; unknown top-level sections raise :class:`ConfigError`.
:func:`stage_config` returns what a stage's cache key depends on: its own
section plus ``seed``. Executor settings (workers, scheduler) never enter a
cache key, since they do not change results.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

SECTIONS = ("features", "map", "match", "localize", "evaluate", "report")
DEFAULT_CONFIG = Path(__file__).resolve().parents[3] / "configs" / "pipeline.yaml"


class ConfigError(ValueError):
    """Invalid pipeline configuration."""


def load_config(path: str | Path | None = None, overrides: list[str] | None = None) -> dict:
    path = Path(path) if path else DEFAULT_CONFIG
    try:
        cfg = yaml.safe_load(path.read_text()) or {}
    except OSError as e:
        raise ConfigError(f"cannot read pipeline config {path}: {e}") from e
    if not isinstance(cfg, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    unknown = set(cfg) - set(SECTIONS) - {"seed"}
    if unknown:
        raise ConfigError(f"{path}: unknown sections {sorted(unknown)}; expected {SECTIONS} and seed")
    for s in SECTIONS:
        cfg.setdefault(s, {})
        if not isinstance(cfg[s], dict):
            raise ConfigError(f"{path}: section {s!r} must be a mapping")
    cfg.setdefault("seed", 0)
    for ov in overrides or []:
        set_value(cfg, ov)
    return cfg


def set_value(cfg: dict, assignment: str) -> None:
    """Apply ``a.b.c=value`` (value parsed as YAML) in place."""
    if "=" not in assignment:
        raise ConfigError(f"override {assignment!r} must look like section.key=value")
    dotted, raw = assignment.split("=", 1)
    keys = dotted.strip().split(".")
    node = cfg
    for k in keys[:-1]:
        if not isinstance(node.get(k), dict):
            raise ConfigError(f"override {assignment!r}: {k!r} is not a section")
        node = node[k]
    node[keys[-1]] = yaml.safe_load(raw)


def with_values(cfg: dict, **assignments: Any) -> dict:
    """Copy of ``cfg`` with ``section__key=value`` style keyword overrides (for tests)."""
    out = copy.deepcopy(cfg)
    for dotted, value in assignments.items():
        keys = dotted.split("__")
        node = out
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    return out


def stage_config(cfg: dict, section: str) -> dict:
    return {"seed": int(cfg.get("seed", 0)), section: copy.deepcopy(cfg.get(section, {}))}
