"""Error measures of the paper (Eq. 10 and 11) and speed.

For scanline times ``s_n`` (seconds after the first scanline) with ground-truth
``cam_from_world`` poses ``(R_n, t_n)`` and the estimate's per-scanline poses
``(R~_n, t~_n)`` (:meth:`rspose.model.RSPose.cam_from_world`):

    d_theta = mean_n  angle(R_n R~_n^T)                 (Eq. 10, radians)
    d_t     = mean_n  |C_n - C~_n|,  C = -R^T t          (Eq. 11, camera centres, metres)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .model import MPS_TO_KMH, RSPose
from .refine import _exp_and_jr


def camera_centers(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``C = -R^T t`` for (n,3,3), (n,3)."""
    return -np.einsum("nji,nj->ni", R, t)


def relative_rotation_angle(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``angle(A_n B_n^T)`` for (n,3,3) stacks, from ``tr(A B^T) = sum(A * B)`` and the
    antisymmetric part of ``A B^T`` (no batched matrix products: fast for many scanlines)."""
    c = 0.5 * ((A * B).sum(axis=(-1, -2)) - 1.0)

    def m(i: int, j: int) -> np.ndarray:  # (A B^T)_ij
        return (A[..., i, :] * B[..., j, :]).sum(axis=-1)

    s0, s1, s2 = m(2, 1) - m(1, 2), m(0, 2) - m(2, 0), m(1, 0) - m(0, 1)
    return np.arctan2(0.5 * np.sqrt(s0 * s0 + s1 * s1 + s2 * s2), c)


def scanline_errors(est: RSPose, gt_R: np.ndarray, gt_t: np.ndarray, s: np.ndarray) -> tuple[float, float]:
    """Mean rotation angle (rad) and mean camera-centre distance (m) over the scanline times ``s``."""
    s = np.asarray(s, dtype=float).reshape(-1)
    gt_R = np.asarray(gt_R, dtype=float).reshape(-1, 3, 3)
    gt_t = np.asarray(gt_t, dtype=float).reshape(-1, 3)
    if not (len(gt_R) == len(gt_t) == len(s)):
        raise ValueError(f"gt_R, gt_t, s lengths differ: {len(gt_R)}, {len(gt_t)}, {len(s)}")
    if len(s) == 0:
        return float("nan"), float("nan")
    dtheta, dt = _scanline_error_sums(np.ascontiguousarray(gt_R), np.ascontiguousarray(gt_t), s,
                                      np.asarray(est.R, dtype=float), np.asarray(est.t, dtype=float),
                                      np.asarray(est.v, dtype=float), np.asarray(est.w, dtype=float))
    return dtheta / len(s), dt / len(s)


@njit(cache=True, error_model="numpy")
def _scanline_error_sums(gR, gt, s, R, t, v, w):
    """Sums over scanlines of ``angle(gR_n R_n^T)`` and ``|C_n - C~_n|`` with the estimate's
    ``R_n = expm([w] s_n) R``, ``t_n = expm([w] s_n)(t - s_n v)`` (the same as
    :meth:`RSPose.cam_from_world`, one scanline at a time, without temporaries)."""
    sum_a = 0.0
    sum_c = 0.0
    E = np.empty((3, 3))
    Jr = np.empty((3, 3))
    phi = np.empty(3)
    Rn = np.empty((3, 3))
    tn = np.empty(3)
    m = np.empty((3, 3))
    for n in range(s.shape[0]):
        for k in range(3):
            phi[k] = w[k] * s[n]
        _exp_and_jr(phi, E, Jr)
        for i in range(3):
            acc = 0.0
            for j in range(3):
                Rn[i, j] = E[i, 0] * R[0, j] + E[i, 1] * R[1, j] + E[i, 2] * R[2, j]
                acc += E[i, j] * (t[j] - s[n] * v[j])
            tn[i] = acc
        # M = gR_n Rn^T: trace and antisymmetric part give the angle stably.
        for i in range(3):
            for j in range(3):
                m[i, j] = gR[n, i, 0] * Rn[j, 0] + gR[n, i, 1] * Rn[j, 1] + gR[n, i, 2] * Rn[j, 2]
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        s0 = m[2, 1] - m[1, 2]
        s1 = m[0, 2] - m[2, 0]
        s2 = m[1, 0] - m[0, 1]
        sum_a += np.arctan2(0.5 * np.sqrt(s0 * s0 + s1 * s1 + s2 * s2), 0.5 * (tr - 1.0))
        # Camera centres C = -R^T t.
        d2 = 0.0
        for j in range(3):
            cg = -(gR[n, 0, j] * gt[n, 0] + gR[n, 1, j] * gt[n, 1] + gR[n, 2, j] * gt[n, 2])
            ce = -(Rn[0, j] * tn[0] + Rn[1, j] * tn[1] + Rn[2, j] * tn[2])
            d2 += (cg - ce) ** 2
        sum_c += np.sqrt(d2)
    return sum_a, sum_c


def rspose_errors(est: RSPose, gt: RSPose, s: np.ndarray) -> tuple[float, float]:
    """:func:`scanline_errors` against a ground truth given in the same motion model."""
    R, t = gt.cam_from_world(np.asarray(s, dtype=float))
    return scanline_errors(est, R, t, s)


def speed_error_kmh(est: RSPose, speed_gt_mps: float) -> float:
    """Absolute speed error ``| |v_est| - speed_gt |`` in km/h."""
    return abs(est.speed_kmh - MPS_TO_KMH * float(speed_gt_mps))


@njit(cache=True, error_model="numpy")
def perturbed_scanline_errors(gR, gt, s, R, t, v, w, DP):
    """``(k, 2)``: :func:`scanline_errors` of the poses at parameter errors ``DP`` (k, 12) =
    ``(d, dt, dv, dw)`` from ``(R, t, v, w)``: ``expm([d]_x) R``, the rest additive (one pass, no
    Python per pose)."""
    out = np.empty((DP.shape[0], 2))
    E = np.empty((3, 3))
    Jr = np.empty((3, 3))
    n = s.shape[0]
    for k in range(DP.shape[0]):
        _exp_and_jr(DP[k, 0:3], E, Jr)
        a, c = _scanline_error_sums(gR, gt, s, E @ R, t + DP[k, 3:6], v + DP[k, 6:9], w + DP[k, 9:12])
        out[k, 0] = a / n
        out[k, 1] = c / n
    return out
