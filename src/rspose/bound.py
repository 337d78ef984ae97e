"""The accuracy limit of one localised frame: Cramer-Rao bound at the estimated pose.

For a frame localised with pose ``pose`` from inliers ``x`` (n,2), ``X`` (n,3),
``s`` (n,), the refinement problem's parameters ``p = (d, t, v, w)``
(:mod:`rspose.refine`) restricted to those the method estimates (``motion``:
``"full"`` 12, ``"linear"`` 9 = R, t, v, ``"none"`` 6 = R, t) have the Fisher information

    F = J_f^T J_f / sigma^2,        CRB = F^{-1}   (p_f x p_f, the other parameters fixed),

``J_f`` the analytic Jacobian's free columns at the estimate. The pixel noise
is estimated from the residuals ``r`` (2n,) at the estimate as

    sigma^2 = sum r^2 / (2n - p_f)        (RMS with 2n - p_f degrees of freedom).

``rcond`` is the reciprocal condition number of ``F`` in correlation form
(columns scaled to unit diagonal, so units do not matter); ``rcond < singular_rcond``
means the information is numerically singular: some direction of the pose is
not determined by the observations (a planar scene moving across the image
has an exact null direction of the full model, docs/pipeline.md). The bound
is turned into the paper's errors (Eq. 10/11 over ``scan_s``; over ``BOUND_SCANLINES`` evenly spaced
times between its first and last when it has more: the medians then differ from those over every
scanline by < 0.5 % (measured at 1944 scanlines and 0.6 rad/s), far below the draws' own Monte Carlo
spread of ~10 %;
:func:`rspose.metrics.scanline_errors`) by the median over ``n_draws`` seeded
draws ``dp ~ N(0, CRB)`` (:func:`rspose.study.crb.bound_errors`), and into a
speed error by the median of ``3.6 | |v + dv| - |v| |`` km/h over as many
draws of the ``v`` block.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import RSPose
from .refine import N_PARAMS, jacobian, residuals, selection_basis
from .study.crb import bound_errors
from .vehicle import VehicleMotion

SINGULAR_RCOND = 1e-10   # below: the information matrix is treated as singular
BOUND_SCANLINES = 129    # the Eq. 10/11 means of the bound's draws: on this many evenly spaced scanlines


@dataclass(frozen=True)
class FrameBound:
    """Per-frame bound: ``dtheta_rad``, ``dt_m`` (Eq. 10/11 medians), ``speed_kmh`` (NaN without
    velocity); ``sigma_px`` the noise estimate, ``dof`` = 2n - p, ``rcond`` of the information;
    ``singular`` when ``rcond < singular_rcond`` (then the three errors are inf)."""

    dtheta_rad: float
    dt_m: float
    speed_kmh: float
    sigma_px: float
    dof: int
    rcond: float
    singular: bool
    cov: np.ndarray | None = None   # (12, 12), zero rows/columns for fixed parameters


def noise_sigma(pose: RSPose, x: np.ndarray, X: np.ndarray, s: np.ndarray, focal_px: float, n_params: int) -> float:
    """RMS pixel residual with ``2n - n_params`` degrees of freedom (NaN when there are none)."""
    p = np.concatenate([np.zeros(3), pose.t, pose.v, pose.w])
    r = residuals(p, pose.R, x, X, s, focal_px)
    dof = r.size - n_params
    return float(np.sqrt(np.sum(r * r) / dof)) if dof > 0 else float("nan")


def parameter_basis(pose: RSPose, motion: str, vehicle: VehicleMotion | None = None) -> np.ndarray:
    """``B`` (12, k): the estimated parameters ``q`` enter the 12 ``p = (dr, t, v, w)`` as ``dp = B dq``
    (the free columns of the identity, or the vehicle-motion constraint's basis)."""
    full = np.concatenate([np.zeros(3), pose.t, pose.v, pose.w])
    return (selection_basis(motion, full) if vehicle is None else vehicle.parameters(motion, full))[0]


def crb_free(pose: RSPose, x: np.ndarray, X: np.ndarray, s: np.ndarray, focal_px: float, sigma_px: float,
             motion: str = "full", vehicle: VehicleMotion | None = None) -> tuple[np.ndarray, float]:
    """(CRB (12, 12) = ``B F_q^-1 B^T``, zeros for the fixed parameters; rcond of ``F_q``), with
    ``F_q = (J B)^T (J B) / sigma^2`` and ``B`` from :func:`parameter_basis`."""
    B = parameter_basis(pose, motion, vehicle)
    p = np.concatenate([np.zeros(3), pose.t, pose.v, pose.w])
    J = jacobian(p, pose.R, x, X, s, focal_px) @ B
    F = J.T @ J / sigma_px**2
    if vehicle is not None and vehicle.soft:
        F = F + B.T @ vehicle.prior_information() @ B
    d = np.sqrt(np.diag(F))
    cov = np.zeros((N_PARAMS, N_PARAMS))
    if not np.all(d > 0) or not np.all(np.isfinite(F)):
        return cov, 0.0
    C = F / np.outer(d, d)
    ev = np.linalg.eigvalsh(C)
    rcond = float(max(ev[0], 0.0) / ev[-1])
    if rcond > 0:
        Ci = np.linalg.inv(C) / np.outer(d, d)
        cov = B @ (0.5 * (Ci + Ci.T)) @ B.T
    return cov, rcond


def frame_bound(pose: RSPose, x: np.ndarray, X: np.ndarray, s: np.ndarray, focal_px: float, scan_s: np.ndarray,
                motion: str = "full", n_draws: int = 100, seed: int = 0, sigma_px: float | None = None,
                singular_rcond: float = SINGULAR_RCOND, vehicle: VehicleMotion | None = None) -> FrameBound:
    """The bound of one frame (module docstring); ``sigma_px`` None = estimated from the residuals;
    ``vehicle``: the bound of the vehicle-motion-constrained problem (:mod:`rspose.vehicle`)."""
    x = np.asarray(x, float).reshape(-1, 2)
    X = np.asarray(X, float).reshape(-1, 3)
    s = np.asarray(s, float).reshape(-1)
    n_free = parameter_basis(pose, motion, vehicle).shape[1]
    dof = 2 * len(x) - n_free
    sig = noise_sigma(pose, x, X, s, focal_px, n_free) if sigma_px is None else float(sigma_px)
    nan = float("nan")
    if not np.isfinite(sig) or dof <= 0:
        return FrameBound(nan, nan, nan, sig, dof, 0.0, True)
    if sig == 0.0:
        sig = 1e-12   # noise-free data: the bound is ~0, the conditioning still counts
    cov, rcond = crb_free(pose, x, X, s, focal_px, sig, motion, vehicle)
    if rcond < singular_rcond:
        return FrameBound(np.inf, np.inf, np.inf if motion != "none" else nan, sig, dof, rcond, True, cov)
    rng = np.random.default_rng(seed)
    scan = np.asarray(scan_s, float).reshape(-1)
    if len(scan) > BOUND_SCANLINES:
        scan = np.linspace(scan[0], scan[-1], BOUND_SCANLINES)
    e = bound_errors(rng, pose, cov, scan, n_draws=n_draws)
    speed = nan
    if motion != "none":
        Cv = cov[6:9, 6:9]
        dv = rng.multivariate_normal(np.zeros(3), Cv, size=n_draws, method="eigh")
        speed = float(np.median(3.6 * np.abs(np.linalg.norm(pose.v + dv, axis=1) - np.linalg.norm(pose.v))))
    return FrameBound(float(np.median(e[:, 0])), float(np.median(e[:, 1])), speed, sig, dof, rcond, False, cov)
