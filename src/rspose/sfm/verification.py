"""Geometric verification of two-view matches between map frames.

Contract
--------
* :func:`fundamental_inliers` — OpenCV USAC (MAGSAC++) fundamental matrix on
  *undistorted* points expressed in pinhole pixels (``focal * x_norm``);
  returns a bool mask. Deterministic for a given ``seed``. A rolling shutter
  bends epipolar lines, so the threshold should be loose.
* :func:`known_pose_inliers` — Sampson distance (pixels, ``focal`` times the
  normalised value) to the epipolar constraint of the two observations' own
  ``cam_from_world`` poses (per match, so per scanline); exact under the
  rolling-shutter model for map frames whose GPS/INS poses are known.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..geometry import hat


def fundamental_inliers(xn1: np.ndarray, xn2: np.ndarray, focal_px: float, thresh_px: float, seed: int = 0) -> np.ndarray:
    n = len(xn1)
    if n < 8:
        return np.zeros(n, bool)
    cv2.setRNGSeed(int(seed))
    p1 = np.ascontiguousarray(xn1 * focal_px, dtype=np.float64)
    p2 = np.ascontiguousarray(xn2 * focal_px, dtype=np.float64)
    F, mask = cv2.findFundamentalMat(p1, p2, cv2.USAC_MAGSAC, float(thresh_px), 0.9999, 10000)
    if F is None or mask is None:
        return np.zeros(n, bool)
    return mask.ravel().astype(bool)


def sampson_px(xn1, xn2, R1, t1, R2, t2, focal_px: float) -> np.ndarray:
    """Per-match Sampson distance in pixels; poses are per match (n,3,3), (n,3) ``cam_from_world``."""
    R = R2 @ np.swapaxes(R1, 1, 2)  # cam2_from_cam1
    t = t2 - np.einsum("nij,nj->ni", R, t1)
    E = hat(t) @ R
    a = np.c_[xn1, np.ones(len(xn1))]
    b = np.c_[xn2, np.ones(len(xn2))]
    Ea = np.einsum("nij,nj->ni", E, a)
    Etb = np.einsum("nji,nj->ni", E, b)
    num = np.einsum("ni,ni->n", b, Ea)
    den = Ea[:, 0] ** 2 + Ea[:, 1] ** 2 + Etb[:, 0] ** 2 + Etb[:, 1] ** 2
    return focal_px * np.abs(num) / np.sqrt(np.maximum(den, 1e-300))


def known_pose_inliers(xn1, xn2, R1, t1, R2, t2, focal_px: float, thresh_px: float) -> np.ndarray:
    if len(xn1) == 0:
        return np.zeros(0, bool)
    return sampson_px(xn1, xn2, R1, t1, R2, t2, focal_px) <= thresh_px
