"""The vehicle-motion constraint: a camera on a car moves along the car's forward axis.

A car without side slip moves its body origin (the INS origin, ideally on the rear axle) along its
forward axis ``f`` (INS frame, declared by the dataset's ``platform``). With ``cam_from_ins = (R_ci,
t_ci)`` the forward axis in the camera frame is ``d = R_ci f`` and the INS origin sits at ``o = t_ci``
in the camera frame. In the model ``X_cam = expm([w]_x s) (R X + t - s v)`` of :mod:`rspose.model` the
camera centre moves with ``v`` and the camera turns with ``-w`` (both in the first scanline's frame),
so the INS origin moves with ``v - w x o``; no side slip means

    v = lam d + w x o,          lam the signed speed of the INS origin (m/s).

The constraint is linear in ``(lam, w)``: the refinement and the bound replace the 12 parameters
``p = (dr, t, v, w)`` of :mod:`rspose.refine` by ``q`` with ``p = base + B q``:

* ``motion="full"``: ``q = (dr, t, lam, w)`` (10), ``B`` maps ``lam`` to ``v = lam d`` and ``w`` to
  ``(v, w) = (w x o, w)``; ``base = 0``.
* ``motion="linear"`` (``w`` kept at ``w0``): ``q = (dr, t, lam)`` (7), ``base = (0, 0, w0 x o, w0)``.

The RANSAC ignores the lever term (its models have ``w = 0``): ``v = lam d``.

Side slip. A real car's body also pitches and bounces on its suspension and slips in turns, so the
INS origin's velocity leaves ``d`` by a few m/s x mrad. With ``slip_sigma_mps > 0`` the constraint is
soft: the refinement keeps all 12 parameters and adds the prior residuals

    r_prior = sigma_ref / slip_sigma_mps * E^T (v - w x o),       E = [e1 e2] (3 x 2), an orthonormal basis of d^perp,

(``sigma_ref`` the pixel scale of the refinement's loss, so that the prior weighs as a Gaussian of
standard deviation ``slip_sigma_mps`` per axis against pixel residuals of that scale); the bound adds
its information ``A^T A / slip_sigma_mps^2``, ``A = E^T [0, 0, I, [o]_x]`` (columns ``dr, t, v, w``).
``slip_sigma_mps = 0`` is the hard constraint above.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import hat
from .refine import selection_basis

MOTIONS = ("full", "linear")


@dataclass(frozen=True)
class VehicleMotion:
    """``direction`` ``d`` (unit, camera frame) and ``ins_origin_in_cam`` ``o`` (m) of the constraint."""

    direction: np.ndarray
    ins_origin_in_cam: np.ndarray
    slip_sigma_mps: float = 0.0

    def __post_init__(self) -> None:
        d = np.asarray(self.direction, dtype=float).reshape(3)
        o = np.asarray(self.ins_origin_in_cam, dtype=float).reshape(3)
        n = np.linalg.norm(d)
        if not (np.isfinite(n) and n > 0 and np.all(np.isfinite(o))):
            raise ValueError("the vehicle's direction must be a finite nonzero 3-vector and its origin finite")
        if not (np.isfinite(self.slip_sigma_mps) and self.slip_sigma_mps >= 0):
            raise ValueError(f"slip_sigma_mps must be finite and >= 0, got {self.slip_sigma_mps}")
        object.__setattr__(self, "direction", d / n)
        object.__setattr__(self, "ins_origin_in_cam", o)
        object.__setattr__(self, "slip_sigma_mps", float(self.slip_sigma_mps))

    @classmethod
    def from_cam_from_ins(cls, R_cam_from_ins: np.ndarray, t_cam_from_ins: np.ndarray,
                          forward_in_ins=(1.0, 0.0, 0.0), slip_sigma_mps: float = 0.0) -> "VehicleMotion":
        """The constraint of a car whose forward axis is ``forward_in_ins`` (INS frame)."""
        R = np.asarray(R_cam_from_ins, dtype=float).reshape(3, 3)
        return cls(R @ np.asarray(forward_in_ins, dtype=float).reshape(3), np.asarray(t_cam_from_ins, dtype=float),
                   slip_sigma_mps)

    def to_dict(self) -> dict:
        """The plain form written to the localize stage's ``summary.json`` (:meth:`from_dict` reads it)."""
        return {"direction_in_cam": self.direction.tolist(), "ins_origin_in_cam": self.ins_origin_in_cam.tolist(),
                "slip_sigma_mps": self.slip_sigma_mps}

    @classmethod
    def from_dict(cls, d: dict | None) -> "VehicleMotion | None":
        """The constraint of :meth:`to_dict`'s form; None for None or an empty mapping."""
        return cls(d["direction_in_cam"], d["ins_origin_in_cam"], float(d.get("slip_sigma_mps", 0.0))) if d else None

    @property
    def soft(self) -> bool:
        """True when the constraint is a prior (``slip_sigma_mps > 0``)."""
        return self.slip_sigma_mps > 0

    def prior_matrix(self) -> np.ndarray:
        """``A`` (2, 12): ``E^T (v - w x o) = A p`` for the 12 parameters ``p = (dr, t, v, w)``."""
        d = self.direction
        a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(a, d)
        e1 /= np.linalg.norm(e1)
        E = np.c_[e1, np.cross(d, e1)]
        A = np.zeros((2, 12))
        A[:, 6:9] = E.T
        A[:, 9:12] = E.T @ hat(self.ins_origin_in_cam)     # -w x o = o x w = [o]_x w
        return A

    def prior_information(self) -> np.ndarray:
        """``A^T A / slip_sigma_mps^2`` (12, 12); zero for the hard constraint."""
        if not self.soft:
            return np.zeros((12, 12))
        A = self.prior_matrix()
        return A.T @ A / self.slip_sigma_mps**2

    def velocity(self, lam: float, w: np.ndarray) -> np.ndarray:
        """``v = lam d + w x o``."""
        return lam * self.direction + np.cross(np.asarray(w, dtype=float), self.ins_origin_in_cam)

    def speed(self, v: np.ndarray, w: np.ndarray) -> float:
        """``lam = d . (v - w x o)``: the signed speed of the INS origin along ``d``."""
        return float(self.direction @ (np.asarray(v, float) - np.cross(np.asarray(w, float), self.ins_origin_in_cam)))

    def parameters(self, motion: str, full0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(B (12, k), base (12,), q0 (k,))`` of the constrained parameters (module docstring) at the
        12 parameters ``full0 = (dr, t, v, w)``; ``q0`` projects ``full0`` on the constraint."""
        if motion not in MOTIONS:
            raise ValueError(f"the vehicle-motion constraint needs motion 'full' or 'linear', got {motion!r}")
        full0 = np.asarray(full0, dtype=float).reshape(12)
        if self.soft:          # every parameter of the motion model free; the prior is added separately
            return selection_basis(motion, full0)
        d, o = self.direction, self.ins_origin_in_cam
        t0, v0, w0 = full0[3:6], full0[6:9], full0[9:12]
        lam0 = self.speed(v0, w0)
        k = 10 if motion == "full" else 7
        B = np.zeros((12, k))
        B[0:6, 0:6] = np.eye(6)
        B[6:9, 6] = d
        base = np.zeros(12)
        if motion == "full":
            B[6:9, 7:10] = -hat(o)       # w x o = -[o]_x w
            B[9:12, 7:10] = np.eye(3)
            q0 = np.r_[full0[0:3], t0, lam0, w0]
        else:
            base[6:9] = np.cross(w0, o)
            base[9:12] = w0
            q0 = np.r_[full0[0:3], t0, lam0]
        return B, base, q0
