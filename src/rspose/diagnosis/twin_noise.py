"""The twin's keypoint noise: the nominal model and the further models of :class:`.twin.TwinWorld`.

Three further noise models exist:
*unstable features* -- a share of the tracks whose every view is off by a wide Gaussian
(``noise_contamination*``, :func:`unstable_tracks`; the nominal twin takes them from the diagnosis
config, :func:`nominal_twin_world`, off by default); an RMS growing with the SIFT scale of the real
keypoint (``noise_scale_*``); and a share of the noise that every view of a track repeats
(``noise_track_share``, :func:`track_offsets`). The last two are off in every world the diagnosis builds.
"""

from __future__ import annotations

import numpy as np

from .blur import blur_noise_px
from .motion import FrameMotion, project_exact
from .twin import TwinWorld
from .warp import shake_shear, warp_noise_px


def keypoint_noise(rng: np.random.Generator, n: int, rms_px: float, dof: float = float("inf")) -> np.ndarray:
    """(n, 2) keypoint errors of RMS ``rms_px`` per axis: Gaussian, or for finite ``dof > 2`` the
    bivariate Student t ``sqrt((dof - 2) / dof) * rms * z / sqrt(chi2_dof / dof)`` (one scale per keypoint)."""
    if rms_px <= 0 or n == 0:
        return np.zeros((n, 2))
    z = rng.normal(size=(n, 2))
    if not np.isfinite(dof):
        return rms_px * z
    if dof <= 2:
        raise ValueError(f"noise_dof must be > 2 (finite variance), got {dof}")
    w = rng.chisquare(dof, size=(n, 1)) / dof
    return rms_px * np.sqrt((dof - 2.0) / dof) * z / np.sqrt(w)



def keypoint_noise_factor(world: TwinWorld, kp_scale: np.ndarray | None, n: int) -> np.ndarray:
    """(n, 1) factor on the keypoint noise RMS: ``(max(scale, ref) / ref)^exponent`` per keypoint
    (1 where the exponent is 0 or the scales are unknown)."""
    if world.noise_scale_exponent == 0.0 or kp_scale is None:
        return np.ones((n, 1))
    s = np.maximum(np.asarray(kp_scale, float).reshape(-1, 1), world.noise_scale_ref_px)
    return (s / world.noise_scale_ref_px) ** world.noise_scale_exponent



def unstable_tracks(world: TwinWorld, n_points: int, seed: int) -> np.ndarray | None:
    """(n_points,) bool: the map points that are unstable features (share ``noise_contamination``),
    from their own stream of ``seed``; None when the share is 0."""
    if world.noise_contamination <= 0.0:
        return None
    return np.random.default_rng([int(seed), 3]).random(n_points) < world.noise_contamination



def track_offsets(world: TwinWorld, n_points: int, seed: int) -> np.ndarray | None:
    """(n_points, 2) unit-RMS keypoint errors that each map point's observations share (the
    ``noise_track_share`` part of the noise), from their own stream of ``seed``; None when the share is 0."""
    if world.noise_track_share <= 0.0:
        return None
    return keypoint_noise(np.random.default_rng([int(seed), 2]), n_points, 1.0, world.noise_dof)



def noisy_projection(world: TwinWorld, motion: FrameMotion, X: np.ndarray, rng: np.random.Generator,
                      kp_scale: np.ndarray | None = None, shared: np.ndarray | None = None,
                      unstable: np.ndarray | None = None):
    """Exact projection plus keypoint noise. ``unstable`` (n,) bool: observations of unstable-feature
    tracks (:func:`unstable_tracks`), whose noise is the wide Gaussian instead; ``shared`` (n, 2): the
    unit-RMS track errors of these observations' points (:func:`track_offsets`), mixed in with variance
    share ``noise_track_share``; ``kp_scale`` (n,): the SIFT scales of the scale law."""
    xy, _ = project_exact(world.true_camera, motion, X)
    noise = keypoint_noise(rng, len(xy), world.noise_px, world.noise_dof)
    if unstable is not None and len(xy):
        wide = np.asarray(unstable, bool)
        noise[wide] = world.noise_contamination_px * rng.normal(size=(int(wide.sum()), 2))
    if shared is not None:
        c = world.noise_track_share
        noise = np.sqrt(1.0 - c) * noise + np.sqrt(c) * world.noise_px * shared
    noise = noise * keypoint_noise_factor(world, kp_scale, len(xy))
    if world.blur_s > 0 and len(X):
        # Image velocity from a finite difference of the motion over 1 ms.
        xy2, _ = project_exact(world.true_camera, motion.shifted(time_shift=motion.time_shift + 1e-3), X)
        flow = (xy2 - xy) / 1e-3
        speed = np.linalg.norm(flow, axis=1, keepdims=True)
        direction = np.where(speed > 0, flow / np.maximum(speed, 1e-12), 0.0)
        normal = np.c_[-direction[:, 1], direction[:, 0]]
        sigma = blur_noise_px(speed * world.blur_s, world.blur_slope, world.blur_onset_px)
        # From a child stream: the other draws stay common with a world without blur (common random numbers).
        e = rng.spawn(1)[0].normal(size=(len(X), 2))
        noise = noise + sigma * (direction * e[:, :1] + world.blur_across_ratio * normal * e[:, 1:])
    if world.extra_noise_px > 0:
        noise = noise + world.extra_noise_px * rng.normal(size=(len(X), 2))
    if world.warp_noise_px > 0 and motion.extra_rate is not None and len(X):
        shear = shake_shear(world.true_camera, motion.extra_rate, xy)
        sigma = warp_noise_px(shear, world.warp_noise_px, world.warp_half_shear)
        noise = noise + sigma[:, None] * rng.spawn(1)[0].normal(size=(len(X), 2))
    return xy + noise
