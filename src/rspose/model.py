"""The rolling-shutter motion model (paper Eq. 1, 2 and 9).

An observation made ``s`` seconds after the first scanline sees the world point
``X`` (``point3D_in_world``) at

    X_cam(s) = expm([w]_x s) @ (R @ X + t - s v)

``(R, t)`` is ``cam_from_world`` of the first scanline, ``v`` the linear and
``w`` the angular velocity of the camera, both expressed in the camera frame of
the first scanline; the camera centre at time ``s`` is ``C(s) = R^T (s v - t)``
so the speed is ``|v|`` (m/s).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geometry import so3_exp

MPS_TO_KMH = 3.6


@dataclass
class RSPose:
    """Pose and velocity of a rolling-shutter camera (see module docstring)."""

    R: np.ndarray
    t: np.ndarray
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    w: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        self.R = np.asarray(self.R, dtype=float).reshape(3, 3)
        self.t = np.asarray(self.t, dtype=float).reshape(3)
        self.v = np.asarray(self.v, dtype=float).reshape(3)
        self.w = np.asarray(self.w, dtype=float).reshape(3)

    @staticmethod
    def identity() -> "RSPose":
        return RSPose(np.eye(3), np.zeros(3))

    def copy(self) -> "RSPose":
        return RSPose(self.R.copy(), self.t.copy(), self.v.copy(), self.w.copy())

    @property
    def speed_mps(self) -> float:
        return float(np.linalg.norm(self.v))

    @property
    def speed_kmh(self) -> float:
        return MPS_TO_KMH * self.speed_mps

    def cam_from_world(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Per-scanline ``cam_from_world`` at times ``s``: ``R_s = expm([w]s) R``, ``t_s = expm([w]s)(t - s v)``.

        ``s`` scalar -> (3,3), (3,); ``s`` (n,) -> (n,3,3), (n,3).
        """
        s_arr = np.asarray(s, dtype=float)
        E = so3_exp(s_arr[..., None] * self.w)
        # One (3n, 3) @ (3, 3) product instead of n small ones (much faster in numpy).
        R_s = (E.reshape(-1, 3) @ self.R).reshape(E.shape)
        u = self.t - s_arr[..., None] * self.v
        t_s = (E * u[..., None, :]).sum(axis=-1)
        return R_s, t_s

    def center(self, s: np.ndarray | float) -> np.ndarray:
        """Camera centre in world coordinates at times ``s``: ``C(s) = R^T (s v - t)``."""
        s_arr = np.asarray(s, dtype=float)
        return (s_arr[..., None] * self.v - self.t) @ self.R

    def transform(self, X: np.ndarray, s: np.ndarray) -> np.ndarray:
        """``X_cam_i = expm([w]_x s_i) (R X_i + t - s_i v)`` for points (n,3) and times (n,)."""
        X = np.asarray(X, dtype=float)
        s = np.asarray(s, dtype=float)
        Y = X @ self.R.T + self.t - s[:, None] * self.v
        if np.any(self.w):
            E = so3_exp(s[:, None] * self.w)
            Y = np.einsum("nij,nj->ni", E, Y)
        return Y

    def as_vector(self) -> np.ndarray:
        """Flat ``(R row-major 9, t 3, v 3, w 3)``."""
        return np.concatenate([self.R.ravel(), self.t, self.v, self.w])
