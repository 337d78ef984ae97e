"""Configuration of the synthetic study: load, validate, apply the quick overrides, hash.

Contract: :func:`load_config` returns a plain dict with the keys ``seed, trials,
block_size, protocol, methods, bound, sweeps, claims``; with ``quick=True`` the
``quick`` section is merged over it (one level deep for dict values).
:func:`run_key` hashes what determines the numbers of a trial (``seed,
block_size, protocol, methods, bound, sweeps``), not the number of trials, so
a longer run reuses the chunks of a shorter one.
"""

from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path
from typing import Any

import yaml

REQUIRED = ("seed", "trials", "block_size", "protocol", "methods", "bound", "sweeps", "claims")
FIGURES = ("fig3", "fig4", "fig5")
SWEEP_PARAMS = ("speed_mps", "noise_px", "angular_rad_s")


class ConfigError(ValueError):
    """The study configuration is malformed."""


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = {**out[k], **v}
        else:
            out[k] = copy.deepcopy(v)
    return out


def validate(cfg: dict[str, Any]) -> dict[str, Any]:
    """Raise :class:`ConfigError` naming the first problem; return ``cfg``."""
    missing = [k for k in REQUIRED if k not in cfg]
    if missing:
        raise ConfigError(f"synthetic config lacks {missing}")
    if int(cfg["trials"]) < 1 or int(cfg["block_size"]) < 1:
        raise ConfigError("trials and block_size must be >= 1")
    p = cfg["protocol"]
    for s in p["settings"]:
        if len(s) != 2 or s[0] not in p["shutters"] or s[1] not in p["motions"]:
            raise ConfigError(f"setting {s!r} must be [shutter, motion] from {list(p['shutters'])} x {list(p['motions'])}")
    for fig in FIGURES:
        sw = cfg["sweeps"].get(fig)
        if sw is None:
            raise ConfigError(f"sweeps.{fig} missing")
        if sw["param"] not in SWEEP_PARAMS:
            raise ConfigError(f"sweeps.{fig}.param must be one of {SWEEP_PARAMS}")
        fixed = set(sw["fixed"]) | {sw["param"]}
        if fixed != set(SWEEP_PARAMS):
            raise ConfigError(f"sweeps.{fig}: param + fixed must give exactly {SWEEP_PARAMS}, got {sorted(fixed)}")
        vals = [float(v) for v in sw["values"]]
        if not vals or any(v < 0 for v in vals) or sorted(vals) != vals:
            raise ConfigError(f"sweeps.{fig}.values must be non-negative and ascending")
    if int(cfg["bound"]["draws_per_trial"]) < 1:
        raise ConfigError("bound.draws_per_trial must be >= 1")
    return cfg


def load_config(path: str | Path, quick: bool = False) -> dict[str, Any]:
    """Read the YAML at ``path``; ``quick`` merges its ``quick`` section over it."""
    with open(path) as f:
        cfg = yaml.safe_load(f)
    if not isinstance(cfg, dict):
        raise ConfigError(f"{path}: not a mapping")
    quick_over = cfg.pop("quick", {}) or {}
    if quick:
        cfg = _merge(cfg, quick_over)
    return validate(cfg)


def run_key(cfg: dict[str, Any]) -> str:
    """12-hex hash of everything that fixes a trial's numbers (not the trial count)."""
    keyed = {k: cfg[k] for k in ("seed", "block_size", "protocol", "methods", "bound", "sweeps")}
    return hashlib.sha256(json.dumps(keyed, sort_keys=True).encode()).hexdigest()[:12]
