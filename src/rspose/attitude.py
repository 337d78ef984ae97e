"""The attitude check: a camera on a car is never far from upright.

A car's up axis (the normal of the road under its wheels) stays near the world's vertical: road
grades and the body's roll and pitch on its suspension tilt it by at most a few tens of degrees.
With ``u_c`` the car's up axis in the camera frame (``R_cam_from_ins up_in_ins``, a calibration)
and ``u_w`` the world's vertical (the mean of the car's up axis over the map frames' GPS/INS poses),
a pose ``cam_from_world = (R, t)`` tilts the car by

    tilt(R) = arccos( (R u_w) . u_c ),

and it is plausible when ``tilt(R) <= max_tilt_rad``. The check is on the first scanline's rotation
(``R`` of :mod:`rspose.model`); a frame's rotation within the readout (``|w| T``, a few mrad) is far
below any bound used.

An estimate turned by pi about the optical axis (the camera upside down, which a texture symmetric
under a half turn makes look right) has a tilt near pi. :func:`rspose.ransac.ransac_rs` and :func:`rspose.gs.ransac_gs` discard such candidate
models before scoring (as they do models above the speed bound), and :func:`rspose.localize.localize_frame`
gives status ``implausible`` to a refined estimate above the bound.

:meth:`Attitude.as_array` packs the check for the compiled RANSAC: ``(u_w, u_c, cos(max_tilt_rad))``;
:data:`NO_ATTITUDE` is the check that passes every rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NO_ATTITUDE = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 1.0, -2.0])   # cos >= -2 always holds


@dataclass(frozen=True, eq=False)
class Attitude:
    """``up_in_world`` ``u_w`` and ``up_in_cam`` ``u_c`` (unit, normalised here, read-only) and the
    bound ``max_tilt_rad`` in (0, pi] of the check (module docstring; at pi every rotation passes)."""

    up_in_world: np.ndarray
    up_in_cam: np.ndarray
    max_tilt_rad: float

    def __post_init__(self) -> None:
        for name in ("up_in_world", "up_in_cam"):
            a = np.asarray(getattr(self, name), dtype=float).reshape(3)
            n = np.linalg.norm(a)
            if not (np.isfinite(n) and n > 0):
                raise ValueError(f"{name} must be a finite nonzero 3-vector")
            a = a / n
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if not (0 < self.max_tilt_rad <= np.pi):
            raise ValueError(f"max_tilt_rad must be in (0, pi], got {self.max_tilt_rad}")
        object.__setattr__(self, "max_tilt_rad", float(self.max_tilt_rad))

    def tilt_rad(self, R_cam_from_world: np.ndarray) -> float:
        """The car's tilt from the vertical at rotation ``R`` (radians, in [0, pi])."""
        c = float(np.asarray(R_cam_from_world, dtype=float).reshape(3, 3) @ self.up_in_world @ self.up_in_cam)
        return float(np.arccos(np.clip(c, -1.0, 1.0)))

    def plausible(self, R_cam_from_world: np.ndarray) -> bool:
        return self.tilt_rad(R_cam_from_world) <= self.max_tilt_rad

    def to_dict(self) -> dict:
        """The plain form written to the localize stage's ``summary.json`` (:meth:`from_dict` reads it)."""
        return {"up_in_world": self.up_in_world.tolist(), "up_in_cam": self.up_in_cam.tolist(),
                "max_tilt_rad": self.max_tilt_rad}

    @classmethod
    def from_dict(cls, d: dict | None) -> "Attitude | None":
        """The check of :meth:`to_dict`'s form; None for None or an empty mapping."""
        return cls(d["up_in_world"], d["up_in_cam"], float(d["max_tilt_rad"])) if d else None

    def as_array(self) -> np.ndarray:
        """``(u_w, u_c, cos(max_tilt_rad))`` (7,), the compiled RANSAC's form of the check; a bound
        of pi is :data:`NO_ATTITUDE`'s -2 (every rotation passes, whatever the rounding)."""
        c = -2.0 if self.max_tilt_rad >= np.pi else float(np.cos(self.max_tilt_rad))
        return np.concatenate([self.up_in_world, self.up_in_cam, [c]])


def attitude_array(attitude: Attitude | None) -> np.ndarray:
    """:meth:`Attitude.as_array`, or a copy of :data:`NO_ATTITUDE` for None (contiguous, writable
    float64: one compiled signature)."""
    return np.array(NO_ATTITUDE if attitude is None else attitude.as_array(), dtype=float, order="C")
