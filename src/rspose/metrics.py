"""Error measures of the paper (Eq. 10 and 11) and speed.

For scanline times ``s_n`` (seconds after the first scanline) with ground-truth
``cam_from_world`` poses ``(R_n, t_n)`` and the estimate's per-scanline poses
``(R~_n, t~_n)`` (:meth:`rspose.model.RSPose.cam_from_world`):

    d_theta = mean_n  angle(R_n R~_n^T)                 (Eq. 10, radians)
    d_t     = mean_n  |C_n - C~_n|,  C = -R^T t          (Eq. 11, camera centres, metres)
"""

from __future__ import annotations

import numpy as np

from .geometry import rotation_angle
from .model import MPS_TO_KMH, RSPose


def camera_centers(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``C = -R^T t`` for (n,3,3), (n,3)."""
    return -np.einsum("nji,nj->ni", R, t)


def scanline_errors(est: RSPose, gt_R: np.ndarray, gt_t: np.ndarray, s: np.ndarray) -> tuple[float, float]:
    """Mean rotation angle (rad) and mean camera-centre distance (m) over the scanline times ``s``."""
    s = np.asarray(s, dtype=float).reshape(-1)
    gt_R = np.asarray(gt_R, dtype=float).reshape(-1, 3, 3)
    gt_t = np.asarray(gt_t, dtype=float).reshape(-1, 3)
    R_e, t_e = est.cam_from_world(s)
    dtheta = rotation_angle(gt_R @ np.swapaxes(R_e, -1, -2))
    dt = np.linalg.norm(camera_centers(gt_R, gt_t) - camera_centers(R_e, t_e), axis=1)
    return float(dtheta.mean()), float(dt.mean())


def rspose_errors(est: RSPose, gt: RSPose, s: np.ndarray) -> tuple[float, float]:
    """:func:`scanline_errors` against a ground truth given in the same motion model."""
    R, t = gt.cam_from_world(np.asarray(s, dtype=float))
    return scanline_errors(est, R, t, s)


def speed_error_kmh(est: RSPose, speed_gt_mps: float) -> float:
    """Absolute speed error ``| |v_est| - speed_gt |`` in km/h."""
    return abs(est.speed_kmh - MPS_TO_KMH * float(speed_gt_mps))
