"""Configuration of the synthetic study (paper Section IV-A): typed sections, load, quick overrides, hash.

Contract: :class:`StudyConfig` and its sections hold every default (the study
as published); a YAML file (``configs/synthetic.yaml``) only overrides them and
is checked by :func:`rspose.config.build` (an unknown key or a wrong type is a
one-line :class:`ConfigError` naming the key and the file). :func:`load_config`
returns the plain dict of the effective configuration with the keys ``seed,
trials, block_size, protocol, methods, bound, sweeps, claims``; with
``quick=True`` the file's ``quick`` section is merged over it first (one level
deep for dict values) and checked the same way. :func:`run_key` hashes what
determines the numbers of a trial (``seed, block_size, protocol, methods,
bound, sweeps``), not the number of trials, so a longer run reuses the chunks
of a shorter one.
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ..config import ConfigError, build, read_yaml, to_dict

FIGURES = ("fig3", "fig4", "fig5")
SWEEP_PARAMS = ("speed_mps", "noise_px", "angular_rad_s")
Direction = Literal["top_to_bottom", "bottom_to_top", "left_to_right", "right_to_left"]

__all__ = ["ConfigError", "FIGURES", "StudyConfig", "load_config", "run_key", "validate"]


@dataclass
class Protocol:
    """The simulated frames."""

    image_size_px: int = 1000           # square image, SIMPLE_PINHOLE, principal point at the centre
    focal_px: float = 1000.0
    readout_s: float = 0.072
    n_points: int = 1000
    depth_m: list[float] = field(default_factory=lambda: [10.0, 30.0])   # uniform depth along the ray
    outlier_ratio: float = 0.0          # the paper adds no outliers in IV-A
    pose_translation_m: list[float] = field(default_factory=lambda: [0.0, 1.0])   # camera centre per axis (t = -R C)
    pose_rotation_rad: list[float] = field(default_factory=lambda: [-0.01, 0.01])  # rotation vector per axis
    angular_direction: Literal["random"] = "random"   # Fig. 5: direction of w uniform on the sphere
    # horizontal shutter = rows read top to bottom; vertical shutter = columns read left to right.
    shutters: dict[str, Direction] = field(
        default_factory=lambda: {"horizontal": "top_to_bottom", "vertical": "left_to_right"})
    # sideways = along the camera x axis, forward = along the optical (z) axis; v in the camera frame.
    motions: dict[str, list[float]] = field(
        default_factory=lambda: {"sideways": [1.0, 0.0, 0.0], "forward": [0.0, 0.0, 1.0]})
    # column order of the figures, as in the paper: sideways first, then forward.
    settings: list[list[str]] = field(default_factory=lambda: [
        ["horizontal", "sideways"], ["vertical", "sideways"], ["horizontal", "forward"], ["vertical", "forward"]])


@dataclass
class Methods:
    """The estimators. Inlier threshold: ``max(threshold_sigma_multiple sigma, threshold_min_px)``,
    ``3.035 = sqrt(chi2_2(0.99))`` (99 % quantile of the 2-D Gaussian residual norm)."""

    threshold_sigma_multiple: float = 3.035
    threshold_min_px: float = 1.0
    confidence: float = 0.999           # both RANSACs, adaptive stopping
    max_iterations: int = 1000          # cap on minimal samples, the same for the RS and the P3P RANSAC
    rs_lo_rounds: int = 3               # local optimisation of the RS RANSAC
    refine_loss: Literal["linear", "soft_l1", "huber", "cauchy", "arctan"] = "linear"   # paper Eq. 8: least squares
    refine_max_evaluations: int = 100
    reselect_max_rounds: int = 10       # ours (rs_reselect, gs_reselect): cap on the refinements


@dataclass
class Bound:
    draws_per_trial: int = 1            # parameter-error draws from N(0, CRB) per trial (pooled for the median)


@dataclass
class Sweep:
    """One figure: ``param`` over ``values``, the other two parameters ``fixed``."""

    param: Literal["speed_mps", "noise_px", "angular_rad_s"]
    values: list[float]
    fixed: dict[str, float]


def _sweep(param: str, values: list[float], **fixed: float):
    return field(default_factory=lambda: Sweep(param, list(values), dict(fixed)))


@dataclass
class Sweeps:
    fig3: Sweep = _sweep("speed_mps", [0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0], noise_px=0.5, angular_rad_s=0.0)
    fig4: Sweep = _sweep("noise_px", [0.0, 0.5, 1.0, 1.5, 2.0], speed_mps=6.9, angular_rad_s=0.0)
    fig5: Sweep = _sweep("angular_rad_s", [0.0, 0.55, 1.1, 1.65, 2.2, 2.75, 3.3], speed_mps=6.9, noise_px=0.5)


@dataclass
class Claims:
    """Thresholds of the paper's qualitative claims (:mod:`rspose.study.claims`)."""

    flat_max_ratio: float = 1.5         # "flat": every median over the speed sweep <= 1.5 x the median at 0 m/s
    grow_min_ratio: float = 2.0         # "grows": the median at the top speed >= 2 x the median at 0 m/s
    best_tolerance: float = 1.05        # "most accurate": <= 1.05 x the best other method
    best_range_rad_s: list[float] = field(default_factory=lambda: [0.0, 2.2])
    inlier_drop_min: float = 0.70       # GS inlier count at the top speed below (1 - 0.70) x its count at 0 m/s
    inlier_drop_speed_mps: float = 12.0
    # Ours (not the paper's): rs_reselect's median within 1.2 x the accuracy limit at every noisy point.
    reselect_bound_ratio: float = 1.2


@dataclass
class StudyConfig:
    seed: int = 0
    trials: int = 1000                  # trials per sweep point (paper: median over 1000 trials)
    block_size: int = 25                # trials per work chunk (the unit of resuming and of parallel work)
    protocol: Protocol = field(default_factory=Protocol)
    methods: Methods = field(default_factory=Methods)
    bound: Bound = field(default_factory=Bound)
    sweeps: Sweeps = field(default_factory=Sweeps)
    claims: Claims = field(default_factory=Claims)
    quick: dict[str, Any] = field(default_factory=dict)   # overrides of `--quick` (merged one level deep)


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = {**out[k], **v}
        else:
            out[k] = copy.deepcopy(v)
    return out


def validate(cfg: dict[str, Any], source: str = "<config>") -> dict[str, Any]:
    """Raise :class:`ConfigError` naming the first cross-key problem (and ``source``); return ``cfg``."""
    def fail(msg: str):
        raise ConfigError(f"{source}: {msg}")

    if int(cfg["trials"]) < 1 or int(cfg["block_size"]) < 1:
        fail("trials and block_size must be >= 1")
    p = cfg["protocol"]
    for s in p["settings"]:
        if len(s) != 2 or s[0] not in p["shutters"] or s[1] not in p["motions"]:
            fail(f"protocol.settings: {s!r} must be [shutter, motion] from {list(p['shutters'])} x "
                 f"{list(p['motions'])}")
    for fig in FIGURES:
        sw = cfg["sweeps"][fig]
        fixed = set(sw["fixed"]) | {sw["param"]}
        if fixed != set(SWEEP_PARAMS):
            fail(f"sweeps.{fig}: param + fixed must give exactly {SWEEP_PARAMS}, got {sorted(fixed)}")
        vals = [float(v) for v in sw["values"]]
        if not vals or any(v < 0 for v in vals) or sorted(vals) != vals:
            fail(f"sweeps.{fig}.values must be non-negative and ascending")
    if int(cfg["bound"]["draws_per_trial"]) < 1:
        fail("bound.draws_per_trial must be >= 1")
    return cfg


def load_config(path: str | Path, quick: bool = False) -> dict[str, Any]:
    """The effective configuration of the YAML at ``path`` (module docstring); ``quick`` merges its
    ``quick`` section over it."""
    cfg = to_dict(build(StudyConfig, read_yaml(path), str(path)))
    quick_over = cfg.pop("quick")
    source = str(path)
    if quick:
        source = f"{path} (quick)"
        cfg = to_dict(build(StudyConfig, _merge(cfg, quick_over), source))
        cfg.pop("quick")
    return validate(cfg, source)


def run_key(cfg: dict[str, Any]) -> str:
    """12-hex hash of everything that fixes a trial's numbers (not the trial count)."""
    keyed = {k: cfg[k] for k in ("seed", "block_size", "protocol", "methods", "bound", "sweeps")}
    return hashlib.sha256(json.dumps(keyed, sort_keys=True).encode()).hexdigest()[:12]
