"""Per-stage statistics of a run, real or twin, as samples per quantity.

Stages in pipeline order and their quantities:

* ``map``          ``map_error_px``: mean reprojection error of each map point;
* ``match``        ``inlier_ratio``: inliers / matches of ``rs_refined`` per query;
* ``localize``     ``residual_rs_px``: RMS inlier residual of the ``rs`` pose per query;
* ``refinement``   ``residual_refined_px``: the same for ``rs_refined``;
* ``ground_truth`` ``dtheta_rad``, ``dt_m``, ``speed_err_kmh`` of ``rs_refined``
  against the GPS/INS (Eq. 10, 11), and ``gt_residual_px``: the median-based
  RMS pixel residual of the matched inliers reprojected with the GPS/INS pose
  of their own scanline (how well the ground truth explains the image).

``inlier_ratio`` enters the gap as the outlier fraction ``1 - ratio`` on a log
scale, so that every quantity's distance is in decades.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .rundata import RunData

STAGES: list[tuple[str, list[str]]] = [
    ("map", ["map_error_px"]),
    ("match", ["inlier_ratio"]),
    ("localize", ["residual_rs_px"]),
    ("refinement", ["residual_refined_px"]),
    ("ground_truth", ["dtheta_rad", "dt_m", "speed_err_kmh", "gt_residual_px"]),
]
# The quantity of the residual gap component (diagnose.decide, residual_component).
RESIDUAL_QUANTITY = "residual_refined_px"
GAP_QUANTITIES = ["dtheta_rad", "dt_m", "speed_err_kmh", "gt_residual_px", "residual_refined_px", "inlier_ratio"]


def residual_rms(run: RunData, f: int, method: str) -> float:
    q = run.queries[f]
    p = q.poses.get(method)
    m = q.inliers.get(method)
    if p is None or m is None or not m.any():
        return np.nan
    cam = run.dataset.camera
    xy = q.xy[m]
    Y = p.transform(run.xyz[q.point[m]], cam.time_of_pixel(xy))
    r = cam.focal_px * np.linalg.norm(Y[:, :2] / Y[:, 2:3] - cam.undistort(xy), axis=1)
    return float(np.sqrt(np.mean(r**2)))


def _gt_residual(run: RunData, f: int) -> float:
    from .twin import ins_motion
    from .twin_run import gt_residual_rms

    q = run.queries[f]
    m = np.zeros(len(q.xy), bool)
    for meth in q.inliers.values():
        m |= meth
    if not m.any():
        return np.nan
    return gt_residual_rms(run.dataset.camera, ins_motion(run.dataset, f), q.xy[m], run.xyz[q.point[m]])


def frame_table_real(run: RunData) -> pd.DataFrame:
    """One row per query frame: the per-frame quantities of the real run."""
    e = run.errors
    rows = []
    for f in run.query_ids:
        ref = e[(e.frame_id == f) & (e.method == "rs_refined")]
        r = ref.iloc[0] if len(ref) else None
        n_m = float(r["n_matches"]) if r is not None else np.nan
        rows.append({
            "frame_id": f,
            "inlier_ratio": float(r["n_inliers"]) / n_m if r is not None and n_m > 0 else np.nan,
            "residual_rs_px": residual_rms(run, f, "rs"),
            "residual_refined_px": residual_rms(run, f, "rs_refined"),
            "dtheta_rad": float(r["dtheta_rad"]) if r is not None else np.nan,
            "dt_m": float(r["dt_m"]) if r is not None else np.nan,
            "speed_err_kmh": float(r["speed_err_kmh"]) if r is not None else np.nan,
            "gt_residual_px": _gt_residual(run, f),
        })
    return pd.DataFrame(rows)


def frame_table_twin(frames: pd.DataFrame) -> pd.DataFrame:
    """The same per-frame quantities from a twin run's rows (one per frame and method)."""
    rows = []
    for f, g in frames.groupby("frame_id"):
        ref = g[g.method == "rs_refined"].iloc[0]
        rs = g[g.method == "rs"].iloc[0]
        rows.append({
            "frame_id": int(f),
            "inlier_ratio": ref["n_inliers"] / ref["n_matches"] if ref["n_matches"] > 0 else np.nan,
            "residual_rs_px": rs["residual_px"],
            "residual_refined_px": ref["residual_px"],
            "dtheta_rad": ref["dtheta_rad"],
            "dt_m": ref["dt_m"],
            "speed_err_kmh": ref["speed_err_kmh"],
            "gt_residual_px": ref["gt_residual_px"],
        })
    return pd.DataFrame(rows)


def samples(table: pd.DataFrame, map_error_px: np.ndarray, frames: list[int] | None = None) -> dict[str, np.ndarray]:
    t = table if frames is None else table[table.frame_id.isin(frames)]
    out = {q: t[q].to_numpy(float) for q in t.columns if q != "frame_id"}
    out["map_error_px"] = np.asarray(map_error_px, float)
    return out
