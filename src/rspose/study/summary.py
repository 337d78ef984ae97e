"""Medians per (figure, setting, sweep value, method), with the accuracy limit beside them.

A trial whose method failed (status other than ``ok``) counts as an infinite
error, so a median is finite only while fewer than half of the trials fail.
The bound columns are the medians of the ``crb`` draws at that sweep point
(pooled over trials and draws); ``ratio_*`` = method median / bound median.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from . import BOUND, METHODS

KEYS = ["figure", "setting", "shutter", "motion", "sweep_param", "sweep_value", "value_index"]
SUMMARY_COLUMNS = KEYS + [
    "method", "n_trials", "n_failed", "median_rot_err_rad", "median_trans_err_m", "median_inliers",
    "bound_rot_rad", "bound_trans_m", "ratio_rot", "ratio_trans", "median_runtime_ms", "threshold_px",
]


def _failed_inf(df: pd.DataFrame, col: str) -> np.ndarray:
    v = df[col].to_numpy(dtype=float).copy()
    v[(df["status"] != "ok").to_numpy() | ~np.isfinite(v)] = np.inf
    return v


def summarize(trials: pd.DataFrame) -> pd.DataFrame:
    """One row per (figure, setting, sweep value, method in METHODS); see module docstring."""
    bound = (trials[trials["method"] == BOUND].groupby(KEYS)[["rot_err_rad", "trans_err_m"]].median()
             .rename(columns={"rot_err_rad": "bound_rot_rad", "trans_err_m": "bound_trans_m"}))
    rows = []
    for key, g in trials[trials["method"].isin(METHODS)].groupby(KEYS + ["method"], sort=False):
        rows.append({
            **dict(zip(KEYS + ["method"], key)),
            "n_trials": int(g["trial"].nunique()),
            "n_failed": int((g["status"] != "ok").sum()),
            "median_rot_err_rad": float(np.median(_failed_inf(g, "rot_err_rad"))),
            "median_trans_err_m": float(np.median(_failed_inf(g, "trans_err_m"))),
            "median_inliers": float(np.median(g["n_inliers"])),
            "median_runtime_ms": 1e3 * float(np.median(g["runtime_s"])),
            "threshold_px": float(g["threshold_px"].iloc[0]),
        })
    out = pd.DataFrame(rows).join(bound, on=KEYS)
    with np.errstate(divide="ignore", invalid="ignore"):
        out["ratio_rot"] = np.where(out["bound_rot_rad"] > 0, out["median_rot_err_rad"] / out["bound_rot_rad"], np.nan)
        out["ratio_trans"] = np.where(out["bound_trans_m"] > 0, out["median_trans_err_m"] / out["bound_trans_m"],
                                      np.nan)
    order = {m: i for i, m in enumerate(METHODS)}
    out = out.assign(_m=out["method"].map(order)).sort_values(["figure", "value_index", "_m"], kind="stable")
    setting_order = {s: i for i, s in enumerate(dict.fromkeys(trials["setting"]))}
    out = (out.assign(_s=out["setting"].map(setting_order))
           .sort_values(["figure", "_s", "value_index", "_m"]).drop(columns=["_m", "_s"]))
    return out[SUMMARY_COLUMNS].reset_index(drop=True)


def timing_table(trials: pd.DataFrame) -> pd.DataFrame:
    """Per method: mean and median runtime per trial (ms) and the number of trials timed."""
    g = trials.groupby("method")["runtime_s"]
    return pd.DataFrame({"mean_ms": 1e3 * g.mean(), "median_ms": 1e3 * g.median(), "p95_ms": 1e3 * g.quantile(0.95),
                         "n": g.size()}).reindex([m for m in (*METHODS, BOUND) if m in g.groups])
