"""The local image shear a rolling-shutter shake causes, the variable of the twin's warp-noise model.

A camera turning at ``w`` (rad/s, camera axes) moves the normalised image point ``(x, y)`` at the
rotational image velocity

    flow(x, w) = ( w_y (1 + x^2) - w_x x y - w_z y ,
                  -w_x (1 + y^2) + w_y x y + w_z x )

so consecutive scanlines, exposed ``T / n_scanlines`` apart, are displaced against each other by
``f |flow|`` times that: the image is locally sheared by

    shear(x) = f |flow(x, w)| T / n_scanlines      (px per px, dimensionless).

SIFT localises a sheared feature off the projection of its 3-D point; the twin adds keypoint noise
that grows with the shear (:func:`warp_noise_px`, measured by ``scripts/measure_shake_warp_noise.py``).
"""

from __future__ import annotations

import numpy as np

from ..camera import RollingShutterCamera

REF_SHEAR = 0.05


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


def warp_noise_px(shear: np.ndarray, px_at_ref: float, exponent: float) -> np.ndarray:
    """(n,) extra keypoint noise per axis, ``px_at_ref (shear / REF_SHEAR)^exponent`` (0 where shear is 0)."""
    shear = np.asarray(shear, float)
    if px_at_ref <= 0:
        return np.zeros_like(shear)
    return px_at_ref * np.power(np.maximum(shear, 0.0) / REF_SHEAR, exponent)
