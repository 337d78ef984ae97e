"""Synthetic rolling-shutter correspondences with exact projection.

A point is generated from its raw pixel ``xy`` and its depth ``d`` along the
ray at the time of that pixel, ``s = time_of_pixel(xy)``:
``X_cam = d * (undistort(xy), 1)`` and, inverting the model,
``X = R^T (expm(-[w] s) X_cam - t + s v)``. The observation is then ``xy``
plus Gaussian pixel noise, and its time is computed from the *noisy* pixel,
as it would be from a measured keypoint.

Scenes (``make_correspondences(scene=...)``): ``"depth"`` (the paper's, the
default) draws ``d`` uniformly in ``depth``; ``"plane"`` puts every point on the
plane ``n . Y = c`` and ``"two_planes"`` each point on one of two parallel
planes ``n . Y = c_k`` (assigned at random), with ``Y = R X + t`` the point in
the camera frame at ``s = 0``, ``n = plane_normal`` and ``c_k = plane_depths``.
From ``Y = expm(-[w] s) X_cam + s v`` and ``X_cam = d b``, ``b = (undistort(xy), 1)``,
the depth that puts the ray on the plane is

    d = (c - s n . v) / (n . expm(-[w] s) b).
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


SCENES = ("depth", "plane", "two_planes")


def depth_to_plane(camera: RollingShutterCamera, pose: RSPose, xy: np.ndarray, normal, offset) -> np.ndarray:
    """Depth along the ray of raw pixels ``xy`` (n,2) to the plane ``normal . Y = offset`` (module docstring).

    ``offset`` is a scalar or one value per pixel (n,); a ray parallel to the plane or hitting it behind the
    camera raises ``ValueError``.
    """
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    s = camera.time_of_pixel(xy)
    b = np.c_[camera.undistort(xy), np.ones(len(xy))]
    E = so3_exp(s[:, None] * pose.w)
    nb = np.einsum("nji,nj,i->n", E, b, n)  # n . E^T b
    d = (np.asarray(offset, dtype=float) - s * (n @ pose.v)) / nb
    if not np.all(np.isfinite(d) & (d > 0)):
        raise ValueError("a ray does not meet the plane in front of the camera")
    return d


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
    scene: str = "depth",
    plane_normal: tuple[float, float, float] = (0.0, 0.0, 1.0),
    plane_depths: tuple[float, ...] = (10.0, 14.0),
) -> Correspondences:
    """``n_points`` uniformly over the image on the ``scene`` (module docstring), noise and outliers added.

    ``scene="depth"``: depths uniform in ``depth`` (the paper's scene; the random draws are the same as
    before the option existed). ``"plane"``: on ``plane_normal . Y = plane_depths[0]``; ``"two_planes"``:
    each point on ``plane_depths[0]`` or ``plane_depths[1]`` with probability 1/2.
    """
    if scene not in SCENES:
        raise ValueError(f"unknown scene {scene!r}; expected one of {SCENES}")
    W, H = camera.width, camera.height
    xy_true = np.c_[rng.uniform(margin_px, W - margin_px, n_points), rng.uniform(margin_px, H - margin_px, n_points)]
    if scene == "depth":
        d = rng.uniform(depth[0], depth[1], n_points)
    elif scene == "plane":
        d = depth_to_plane(camera, pose, xy_true, plane_normal, plane_depths[0])
    else:
        c = np.where(rng.random(n_points) < 0.5, plane_depths[0], plane_depths[1])
        d = depth_to_plane(camera, pose, xy_true, plane_normal, c)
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
