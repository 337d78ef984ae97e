"""The local image shear a rolling-shutter shake causes, the variable of the twin's warp-noise model.

A camera turning at ``w`` (rad/s, camera axes) moves the normalised image point ``(x, y)`` at the
rotational image velocity

    flow(x, w) = ( w_y (1 + x^2) - w_x x y - w_z y ,
                  -w_x (1 + y^2) + w_y x y + w_z x )

so consecutive scanlines, exposed ``T / n_scanlines`` apart, are displaced against each other by
``f |flow|`` times that: the image is locally sheared by

    shear(x) = f |flow(x, w)| T / n_scanlines      (px per px, dimensionless).

SIFT localises a sheared feature off the projection of its 3-D point; the twin adds keypoint noise
that grows with the shear and saturates (:func:`warp_noise_px`, measured by
``scripts/measure_shake_warp_noise.py``).
"""

from __future__ import annotations

import numpy as np

from ..camera import RollingShutterCamera


def rotational_flow(xn: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(n, 2) normalised image velocity of points ``xn`` (n, 2) for a camera rate ``w`` (3,)."""
    x, y = xn[:, 0], xn[:, 1]
    wx, wy, wz = (float(c) for c in w)
    return np.c_[wy * (1 + x * x) - wx * x * y - wz * y, -wx * (1 + y * y) + wy * x * y + wz * x]


def shake_shear(cam: RollingShutterCamera, w: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(n,) shear ``f |flow(x, w)| T / n_scanlines`` at raw pixels ``xy`` (n, 2) (0 for a global shutter
    and at non-finite pixels)."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    out = np.zeros(len(xy))
    ok = np.isfinite(xy).all(axis=1)
    if cam.readout_time_s <= 0 or not ok.any():
        return out
    flow = rotational_flow(cam.undistort(xy[ok]), np.asarray(w, float))
    out[ok] = cam.focal_px * np.linalg.norm(flow, axis=1) * cam.readout_time_s / cam.n_scanlines
    return out


def warp_noise_px(shear: np.ndarray, px_max: float, half_shear: float) -> np.ndarray:
    """(n,) extra keypoint noise per axis, ``px_max * shear / (shear + half_shear)``: linear in a small
    shear, ``px_max / 2`` at ``half_shear``, saturating at ``px_max`` (0 where ``px_max`` is 0)."""
    shear = np.maximum(np.asarray(shear, float), 0.0)
    if px_max <= 0:
        return np.zeros_like(shear)
    if half_shear <= 0:
        raise ValueError(f"half_shear must be > 0, got {half_shear}")
    return px_max * shear / (shear + half_shear)
