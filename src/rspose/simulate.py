"""Synthetic rolling-shutter correspondences with exact projection.

A point is generated from its raw pixel ``xy`` and its depth ``d`` along the
ray at the time of that pixel, ``s = time_of_pixel(xy)``:
``X_cam = d * (undistort(xy), 1)`` and, inverting the model,
``X = R^T (expm(-[w] s) X_cam - t + s v)``. The observation is then ``xy``
plus Gaussian pixel noise, and its time is computed from the *noisy* pixel,
as it would be from a measured keypoint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import RollingShutterCamera
from .geometry import random_rotation, so3_exp
from .model import RSPose


@dataclass
class Correspondences:
    """2D-3D correspondences of one image."""

    xy: np.ndarray          # (n,2) raw pixels (noisy)
    x: np.ndarray           # (n,2) normalised undistorted
    X: np.ndarray           # (n,3) point3D_in_world
    s: np.ndarray           # (n,) observation times from the noisy raw pixels
    is_inlier: np.ndarray   # (n,) bool, False for injected outliers


def points_from_pixels(camera: RollingShutterCamera, pose: RSPose, xy: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """World points seen exactly at raw pixels ``xy`` (n,2) with camera-frame depth ``depth`` (n,)."""
    s = camera.time_of_pixel(xy)
    xn = camera.undistort(xy)
    X_cam = np.c_[xn, np.ones(len(xn))] * np.asarray(depth, dtype=float)[:, None]
    E = so3_exp(s[:, None] * pose.w)
    Z = np.einsum("nji,nj->ni", E, X_cam)  # E^T X_cam
    return (Z - pose.t + s[:, None] * pose.v) @ pose.R


def make_correspondences(
    rng: np.random.Generator,
    camera: RollingShutterCamera,
    pose: RSPose,
    n_points: int,
    *,
    depth: tuple[float, float] = (10.0, 30.0),
    noise_px: float = 0.0,
    outlier_ratio: float = 0.0,
    margin_px: float = 1.0,
) -> Correspondences:
    """``n_points`` uniformly over the image, depths uniform in ``depth``, noise and outliers added."""
    W, H = camera.width, camera.height
    xy_true = np.c_[rng.uniform(margin_px, W - margin_px, n_points), rng.uniform(margin_px, H - margin_px, n_points)]
    d = rng.uniform(depth[0], depth[1], n_points)
    X = points_from_pixels(camera, pose, xy_true, d)
    xy = xy_true + rng.normal(scale=noise_px, size=xy_true.shape) if noise_px > 0 else xy_true.copy()
    is_inlier = np.ones(n_points, dtype=bool)
    n_out = int(round(outlier_ratio * n_points))
    if n_out:
        out = rng.choice(n_points, n_out, replace=False)
        xy[out] = np.c_[rng.uniform(0, W, n_out), rng.uniform(0, H, n_out)]
        is_inlier[out] = False
    return Correspondences(xy, camera.undistort(xy), X, camera.time_of_pixel(xy), is_inlier)


def random_pose(
    rng: np.random.Generator, speed_mps: tuple[float, float] = (0.0, 30.0), angular_rad_s: float = 0.0
) -> RSPose:
    """Haar-random rotation, translation ~ N(0, 5^2), velocity of uniform direction and speed, ``|w|`` given."""
    v = rng.normal(size=3)
    v *= rng.uniform(*speed_mps) / np.linalg.norm(v)
    w = rng.normal(size=3)
    w *= angular_rad_s / np.linalg.norm(w)
    return RSPose(random_rotation(rng), rng.normal(scale=5.0, size=3), v, w)


def paper_camera(direction: str = "top_to_bottom", size: int = 1000, focal: float = 1000.0,
                readout_s: float = 0.072) -> RollingShutterCamera:
    """The paper's synthetic camera: ``size`` x ``size`` pixels, focal ``focal``, 72 ms readout."""
    return RollingShutterCamera.create("SIMPLE_PINHOLE", size, size, [focal, size / 2, size / 2], readout_s, direction)
