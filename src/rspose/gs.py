"""Global-shutter baseline: P3P in LO-RANSAC (pycolmap's ``estimate_absolute_pose``).

The correspondences are given as normalised undistorted image points; they are
handed to pycolmap through an ideal pinhole camera of focal ``focal_px`` and
principal point (0, 0), so the RANSAC threshold stays in pixels. The model is
``x ~ R X + t`` for every observation (``v = w = 0``).
"""

from __future__ import annotations

import time

import numpy as np
import pycolmap

from .model import RSPose
from .ransac import RansacResult


def ransac_gs(
    x: np.ndarray,
    X: np.ndarray,
    *,
    threshold_px: float,
    focal_px: float,
    confidence: float = 0.9999,
    max_iterations: int = 10000,
    seed: int = 0,
    min_inliers: int = 6,
) -> RansacResult:
    """Robust global-shutter pose from normalised ``x`` (n,2) and world ``X`` (n,3)."""
    t0 = time.perf_counter()
    x = np.asarray(x, dtype=float).reshape(-1, 2)
    X = np.asarray(X, dtype=float).reshape(-1, 3)
    n = len(x)
    mask = np.zeros(n, dtype=bool)
    finite = np.isfinite(x).all(1) & np.isfinite(X).all(1)
    if finite.sum() < 4:
        return RansacResult(None, mask, 0, time.perf_counter() - t0)
    idx = np.flatnonzero(finite)
    cam = pycolmap.Camera(model="SIMPLE_PINHOLE", width=1, height=1, params=[float(focal_px), 0.0, 0.0])
    opts = pycolmap.AbsolutePoseEstimationOptions()
    opts.ransac.max_error = float(threshold_px)
    opts.ransac.confidence = float(confidence)
    opts.ransac.max_num_trials = int(max_iterations)
    opts.ransac.min_num_trials = 0
    opts.ransac.random_seed = int(seed) % (2**31)
    res = pycolmap.estimate_absolute_pose(
        np.ascontiguousarray(focal_px * x[idx]), np.ascontiguousarray(X[idx]), cam, opts
    )
    if res is None or int(res["num_inliers"]) < min_inliers:
        return RansacResult(None, mask, 0, time.perf_counter() - t0)
    T = res["cam_from_world"]
    mask[idx] = np.asarray(res["inlier_mask"], dtype=bool)
    pose = RSPose(T.rotation.matrix(), np.asarray(T.translation))
    return RansacResult(pose, mask, -1, time.perf_counter() - t0)
