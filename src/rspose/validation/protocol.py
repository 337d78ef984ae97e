"""The validation protocol: which trials a round runs, on which drive, at which magnitudes.

``configs/validation.yaml`` (:class:`ValidationProtocol`) lists the drives, each with its published
detection floors (``configs/detection_floors/<drive>.csv``, the 50 % point of each effect's detection
curve, :mod:`rspose.diagnosis.floors`). Every effect is validated on the first drive on which it is
validatable (twice its floor at most the top of its realistic range), or on the drive ``prefer``
names for it if it is validatable there, its magnitudes drawn in [2 x floor, max]; every drive that
validates some effect also gets the control trials (:func:`protocol_plan`). Without a protocol,
magnitudes are uniform in the realistic ranges on one preset (:func:`preset_plan`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .. import config as C
from ..diagnosis.registry import CATALOGUE
from . import REPO_ROOT

# Validation magnitudes (renderer units) per effect: realistic ranges.
RANGES = {name: eff.realistic_range for name, eff in CATALOGUE.items()}
# The scalar effects drawn with either sign (the others are non-negative by definition, or k2 whose
# rendered sign is as drawn too: a lens's k2 has either sign).
SIGNED = ("readout_time_error", "focal_error", "ins_time_offset", "k2", "aspect", "ins_clock_drift")


@dataclass
class Drive:
    """One drive of the protocol: a renderer preset and its published detection floors (a path
    relative to the repository root)."""
    preset: str
    floors: str


@dataclass
class ValidationProtocol:
    """``configs/validation.yaml``: the drives in order and the preferred drive of some effects."""
    drives: list[Drive] = field(default_factory=list)
    prefer: dict[str, str] = field(default_factory=dict)


def load_protocol(path: str | Path) -> ValidationProtocol:
    """The protocol at ``path`` (checked: a missing file, unknown key or wrong type is a one-line error)."""
    return C.load(ValidationProtocol, path)


def draw_magnitude(name: str, rng: np.random.Generator, floors: dict | None = None):
    """A magnitude uniform in the effect's realistic range, or in [2 x floor, max] with ``floors``
    (effect -> floor). For a vector effect, a vector of that norm in a random direction: a synthetic
    trial applies it as drawn, but a rendered trial passes only its norm to the renderer, whose own
    seeded axis sets the direction (:func:`true_theta` gives the vector actually rendered)."""
    lo, hi = RANGES[name]
    if floors and floors.get(name) is not None and np.isfinite(floors[name]):
        lo = max(lo, min(2.0 * floors[name], hi))
    if name == "rs_direction":
        return float(rng.integers(1, 3))
    m = float(rng.uniform(lo, hi))
    if CATALOGUE[name].n_params > 1:
        u = rng.normal(size=CATALOGUE[name].n_params)
        return (m * u / np.linalg.norm(u)).tolist()
    if name in SIGNED and rng.random() < 0.5:
        m = -m
    return m


def true_theta(name: str, value, seed: int) -> np.ndarray:
    """The parameter vector of a rendered trial's effect: for the vector effects the renderer's seeded
    axis or direction (:func:`rspose.render.generate.effect_axes`, :func:`~rspose.render.generate.calibration_axes`)
    times the magnitude, else ``[value]``. The direction of a drawn vector ``value`` plays no part
    (the renderer receives only its norm), so the saved trials' ``value`` is not the rendered vector;
    this is."""
    from rspose.render.generate import calibration_axes, effect_axes

    mag = float(np.linalg.norm(value)) if isinstance(value, list) else float(value)
    if CATALOGUE[name].n_params == 1:
        return np.array([mag])
    if name in ("principal_point", "tangential"):
        # declared principal point = true + M u; true (p1, p2) = declared (0, 0) + M v: theta = M u, M v.
        pp_dir, tan_dir = calibration_axes(seed)
        return mag * (pp_dir if name == "principal_point" else tan_dir)
    lever_dir, bore_axis, _ = effect_axes(seed, 1)
    # declared = true + M u (lever arm); declared R = expm(M [a]) true R (boresight): theta = M u, M a.
    return mag * (lever_dir if name == "lever_arm" else bore_axis)


def load_floors(path: Path) -> pd.DataFrame:
    """A published detection_floors.csv (``#`` lines are its provenance header)."""
    return pd.read_csv(path, comment="#")


def protocol_plan(protocol: ValidationProtocol | dict, effects: list[str], trials: int, control: bool):
    """The trials of the validation protocol (``configs/validation.yaml``): each effect on the first
    drive whose published floors make it validatable (``2 x floor <= max``), or on the drive the
    protocol's ``prefer`` names for it when it is validatable there, its magnitudes drawn in
    [2 x floor, max]; ``trials`` controls on every drive that validates some effect. Returns
    ``(plan, placement)``: plan rows ``(preset, effect or None, floor or None)`` and one placement
    row per effect (its drive or none, and its floor on every drive)."""
    if not isinstance(protocol, ValidationProtocol):
        protocol = C.build(ValidationProtocol, protocol, "<protocol>")
    plan, placement = [], []
    drives = [(d.preset, load_floors(REPO_ROOT / d.floors).set_index("effect")) for d in protocol.drives]
    prefer = dict(protocol.prefer)
    unknown = sorted(set(prefer.values()) - {preset for preset, _ in drives})
    if unknown:
        raise ValueError(f"protocol 'prefer' names drives it does not list: {', '.join(unknown)}")
    used = []
    for name in effects:
        row = {"effect": name, "drive": None, "realistic_max": RANGES[name][1]}
        ok = []
        for preset, fl in drives:
            row[f"floor_{preset}"] = float(fl.detection_floor.get(name, np.nan))
            if name in fl.index and bool(fl.validatable.get(name, False)):
                ok.append(preset)
        row["drive"] = prefer[name] if prefer.get(name) in ok else (ok[0] if ok else None)
        placement.append(row)
        if row["drive"]:
            floor = row[f"floor_{row['drive']}"] if CATALOGUE[name].kind != "discrete" else None
            plan += [(row["drive"], name, floor)] * trials
            used.append(row["drive"])
    controls = [(preset, None, None) for preset, _ in drives if preset in used for _ in range(trials if control else 0)]
    return controls + plan, pd.DataFrame(placement)
