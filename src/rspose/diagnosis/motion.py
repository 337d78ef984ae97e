"""Per-frame camera motion as a function of the time ``s`` after the first scanline.

A :class:`FrameMotion` gives ``cam_from_world(s) -> (R (n,3,3), t (n,3))``
for one image. The twin's nominal motion is the paper's model, an
:class:`~rspose.model.RSPose` (constant linear and angular velocity); on real
data the base is the interpolated GPS/INS (a callable ``s -> (R, t)``);
effects perturb either:

* ``extra_rate`` (3,) rad/s, camera axes: an extra rotation
  ``E = expm([extra_rate] (s - s_mid))`` of the camera about its own centre,
  or with ``rate_centre`` ``c`` (3,), a point in camera coordinates, about
  that point: ``X_cam <- E (X_cam - c) + c`` (a shake of the vehicle turns the
  camera about the GPS/INS origin, ``c`` = the translation of
  ``cam_from_ins``, so the camera centre moves too);
* ``angular_accel`` (3,) rad/s^2, camera axes: the rotation's curvature over the readout,
  ``R <- expm([angular_accel] (s - s_mid)^2 / 2) R`` about the camera centre (the drive's
  suspension, which the GPS/INS records; :func:`.twin.angular_accel_of`);
* ``extra_accel`` (3,) m/s^2, camera frame: an extra displacement of the centre
  ``0.5 a (s - s_mid)^2`` (expressed in the camera frame of ``s_mid``);
* ``left`` (R, t): a rigid transform applied on the left,
  ``cam_from_world <- left * cam_from_world`` (a calibration error of
  ``cam_from_ins``: the reported camera is not the true one);
* ``time_shift`` s: ``cam_from_world(s + time_shift)`` (a clock offset).

Exact rolling-shutter projection through any such motion
(:func:`project_exact`) solves ``s = time(xy)``, ``xy = pi(cam_from_world(s) X)``
by fixed-point iteration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..camera import RollingShutterCamera
from ..geometry import so3_exp
from ..model import RSPose


@dataclass
class FrameMotion:
    base: RSPose | Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    s_mid: float = 0.0
    extra_rate: np.ndarray | None = None
    rate_centre: np.ndarray | None = None
    extra_accel: np.ndarray | None = None
    angular_accel: np.ndarray | None = None
    left: tuple[np.ndarray, np.ndarray] | None = None
    time_shift: float = 0.0

    def cam_from_world(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.atleast_1d(np.asarray(s, dtype=float)) + self.time_shift
        R, t = self.base(s) if callable(self.base) else self.base.cam_from_world(s)
        tau = s - self.s_mid
        if self.angular_accel is not None and np.any(self.angular_accel):
            A = so3_exp((0.5 * tau**2)[:, None] * self.angular_accel[None, :])
            R = A @ R
            t = np.einsum("nij,nj->ni", A, t)
        if self.extra_accel is not None and np.any(self.extra_accel):
            # The centre moves by d = 0.5 a tau^2 (camera axes): t <- t - R_s R_mid^T d ~ t - d.
            t = t - 0.5 * (tau**2)[:, None] * self.extra_accel[None, :]
        if self.extra_rate is not None and np.any(self.extra_rate):
            E = so3_exp(tau[:, None] * self.extra_rate[None, :])
            R = E @ R
            if self.rate_centre is None:
                t = np.einsum("nij,nj->ni", E, t)
            else:
                c = np.asarray(self.rate_centre, float)
                t = np.einsum("nij,nj->ni", E, t - c) + c
        if self.left is not None:
            Rl, tl = self.left
            R = Rl @ R
            t = np.einsum("ij,nj->ni", Rl, t) + tl
        return R, t

    def shifted(self, **changes) -> "FrameMotion":
        d = dict(base=self.base, s_mid=self.s_mid, extra_rate=self.extra_rate, rate_centre=self.rate_centre,
                 extra_accel=self.extra_accel, angular_accel=self.angular_accel, left=self.left, time_shift=self.time_shift)
        d.update(changes)
        return FrameMotion(**d)


def project_exact(camera: RollingShutterCamera, motion: FrameMotion, X: np.ndarray,
                  iterations: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Raw pixels (n,2) and times (n,) of world points ``X`` (n,3) seen through ``motion``; NaN if behind."""
    X = np.asarray(X, dtype=float).reshape(-1, 3)
    s = np.full(len(X), 0.5 * camera.readout_time_s)
    xy = np.full((len(X), 2), np.nan)
    for _ in range(iterations if camera.readout_time_s > 0 else 1):
        R, t = motion.cam_from_world(s)
        Y = np.einsum("nij,nj->ni", R, X) + t
        xy = camera.img_from_cam(Y)
        ok = np.isfinite(xy).all(axis=1)
        s = np.where(ok, camera.time_of_pixel(np.where(ok[:, None], xy, 0.0)), s)
    return xy, s


def observation_rays(camera: RollingShutterCamera, motion: FrameMotion, xy: np.ndarray):
    """Per observation: ``cam_from_world`` at its own time and its normalised ray.

    Returns ``R`` (n,3,3), ``t`` (n,3), ``x_norm`` (n,2), ``s`` (n,).
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    s = camera.time_of_pixel(xy)
    R, t = motion.cam_from_world(s)
    return R, t, camera.undistort(xy), s
