"""Where the pose and velocity are determined: singular values of the scaled Fisher information.

For the 12 refinement parameters ``p = (d, t, v, w)`` (:mod:`rspose.refine`) the
Fisher information is ``J^T J / sigma^2`` (:func:`rspose.study.crb.fisher_information`).
Its columns have different units; with the column scale

    D = diag(1, 1, 1,  Z, Z, Z,  Z/T, Z/T, Z/T,  1/T, 1/T, 1/T)

(``Z`` a scene depth in metres, ``T`` the readout time) every parameter is in
radians of viewing direction (a rotation, a translation over ``Z``, the
displacement ``v T`` over ``Z``, the rotation ``w T`` during the readout), and
``Js = J D`` has singular values ``sigma_1 >= ... >= sigma_k`` in pixels per
radian. The problem is *determined* when ``sigma_k / sigma_1`` is well above the
machine precision; the right singular vector of ``sigma_k`` (in the scaled
units) is the direction along which the pixels change least.

Models (the columns kept, ``k`` free parameters):

* ``"full"``: ``(d, t, v, w)``, k = 12;
* ``"w0"``: the paper's model with ``w = 0``: ``(d, t, v)``, k = 9;
* ``"vdir"``: the velocity direction known (a camera on a car): ``v = speed u``
  with ``u = v_true / |v_true|``, ``(d, t, speed, w)``, k = 10; the speed column
  is ``J_v u`` and its scale ``Z / T``;
* ``"vdir_w0"``: both, ``(d, t, speed)``, k = 7.
"""

from __future__ import annotations

import numpy as np

from ..model import RSPose
from ..refine import jacobian

MODELS = ("full", "w0", "vdir", "vdir_w0")
PARAM_NAMES = ("dx", "dy", "dz", "tx", "ty", "tz", "vx", "vy", "vz", "wx", "wy", "wz")


def scaled_jacobian(pose: RSPose, x: np.ndarray, X: np.ndarray, s: np.ndarray, focal_px: float,
                    depth_m: float, readout_s: float, model: str = "full") -> tuple[np.ndarray, list[str]]:
    """``(J D, names)``: the Jacobian (2n, k) of the pixel residuals at ``pose`` in the scaled units (module
    docstring) for ``model``, and the names of its k columns."""
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; expected one of {MODELS}")
    p = np.concatenate([np.zeros(3), pose.t, pose.v, pose.w])
    J = jacobian(p, pose.R, x, X, s, focal_px)
    scale = np.r_[np.ones(3), np.full(3, depth_m), np.full(3, depth_m / readout_s), np.full(3, 1 / readout_s)]
    Js = J * scale
    names = list(PARAM_NAMES)
    if model.startswith("vdir"):
        speed = float(np.linalg.norm(pose.v))
        if speed == 0:
            raise ValueError("the velocity direction is undefined for a pose at rest")
        u = pose.v / speed
        Js = np.c_[Js[:, :6], Js[:, 6:9] @ u, Js[:, 9:]]
        names = names[:6] + ["speed"] + names[9:]
    if model.endswith("w0"):
        Js, names = Js[:, :-3], names[:-3]
    return Js, names


def conditioning(pose: RSPose, x: np.ndarray, X: np.ndarray, s: np.ndarray, focal_px: float, depth_m: float,
                 readout_s: float, model: str = "full") -> dict:
    """Singular values of :func:`scaled_jacobian`: ``sigma`` (k,) px/rad descending, ``relative`` =
    ``sigma_k / sigma_1``, ``weakest`` = the unit right singular vector of ``sigma_k`` (k,), ``names``."""
    Js, names = scaled_jacobian(pose, x, X, s, focal_px, depth_m, readout_s, model)
    _, S, Vt = np.linalg.svd(Js, full_matrices=False)
    v = Vt[-1] * np.sign(Vt[-1][np.argmax(np.abs(Vt[-1]))])
    return {"sigma": S, "relative": float(S[-1] / S[0]), "weakest": v, "names": names}


def describe(vec: np.ndarray, names: list[str], k: int = 5) -> str:
    """The ``k`` largest components of a direction, e.g. ``"dx+0.56 ty+0.56 vz+0.54"``."""
    idx = np.argsort(-np.abs(vec))[:k]
    return " ".join(f"{names[i]}{vec[i]:+.2f}" for i in idx)
