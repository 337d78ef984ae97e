"""Where: the stage at which the real run departs from the twin.

Per stage of :data:`.stats.STAGES` the real and twin statistics side by side and, per quantity,
the distance ``D`` of the real samples from the first twin run's, the noise floor (largest distance
between twin runs, :mod:`.gap`), ``z = D / floor`` and the signed shift (positive: real worse). The
gap stage is the first, in pipeline order, whose ``z_worse`` (the largest z over the quantities in
which the real run is *worse*) reaches ``z_threshold``.
"""

from __future__ import annotations

import numpy as np

from . import gap as G
from .stats import STAGES


def summary(x) -> dict:
    """``{"n", "median", "p90"}`` of the finite values of ``x`` (None when there are none)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"n": 0, "median": None, "p90": None}
    return {"n": int(len(x)), "median": float(np.median(x)), "p90": float(np.quantile(x, 0.9))}


def stage_gaps(real_s: dict, twin_s: list[dict]) -> list[dict]:
    """Per stage of :data:`.stats.STAGES`: real and twin summaries and, per quantity, the distance
    ``D`` of the real samples from the first twin run's, the floor (largest distance between twin
    runs), ``z = D / floor`` and the signed shift (positive: real worse); ``z_max`` over quantities."""
    stages = []
    for stage, quantities in STAGES:
        entry = {"stage": stage, "real": {}, "twin": {}, "gap": {}}
        zmax = 0.0
        for qn in quantities:
            a = real_s[qn]
            fl = G.floor(qn, [t[qn] for t in twin_s])
            d = G.distance(qn, a, twin_s[0][qn])
            z = d / fl if np.isfinite(d) else np.nan
            entry["real"][qn] = summary(a)
            entry["twin"][qn] = summary(np.concatenate([t[qn] for t in twin_s]))
            entry["gap"][qn] = {"distance": d, "floor": fl, "z": z,
                                "shift": G.signed_shift(qn, a, twin_s[0][qn])}
            if np.isfinite(z):
                zmax = max(zmax, z)
        entry["z_max"] = zmax
        stages.append(entry)
    return stages


def z_worse(stage: dict) -> float:
    """A stage's largest z over the quantities in which the real run is *worse* than the twin
    (positive shift): an unmodelled effect degrades a stage; a real run better than the twin is a
    twin miscalibration (for example real keypoint errors correlated across views shrink the map's
    triangulation residuals), not a gap."""
    zs = [g["z"] for g in stage["gap"].values()
          if g.get("shift") is not None and g["shift"] > 0 and g.get("z") is not None and np.isfinite(g["z"])]
    return float(max(zs, default=0.0))


def first_gap_stage(stages: list[dict], z_threshold: float) -> str | None:
    """The first stage, in pipeline order, with ``z_worse >= z_threshold`` (None if there is none)."""
    return next((s["stage"] for s in stages if z_worse(s) >= z_threshold), None)
