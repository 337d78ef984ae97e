"""Non-linear refinement of R, t, v and w (paper III-D, Eq. 8).

Minimises ``sum_i rho(|f (pi(Y_i) - x_i)|^2)`` with
``Y_i = expm([w]_x s_i) (R X_i + t - s_i v)``, ``pi(Y) = (Y1/Y3, Y2/Y3)``,
``x_i`` normalised undistorted image points and ``f`` the focal length in
pixels, so residuals are in pixels. Parameters ``p = (d, t, v, w)`` with
``R = expm([d]_x) R0``; the Jacobian is analytic:

    dY/dt = E,  dY/dv = -s E,  dY/dd = -E expm([d]) [R0 X]_x J_r(d),
    dY/dw = -s E [Z]_x J_r(s w)     (E = expm([w] s), Z = R X + t - s v),

with ``J_r`` the right Jacobian of SO(3). Solved by Levenberg-Marquardt in
numba for plain least squares, ``scipy.optimize.least_squares`` for a robust loss.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from scipy.optimize import least_squares

from .geometry import hat, so3_exp, so3_right_jacobian
from .model import RSPose

if TYPE_CHECKING:
    from .vehicle import VehicleMotion

N_PARAMS = 12


@dataclass
class RefineResult:
    pose: RSPose
    initial_cost: float
    final_cost: float
    n_evaluations: int
    success: bool
    runtime_s: float
    message: str = ""


def _unpack(p: np.ndarray, R0: np.ndarray) -> RSPose:
    return RSPose(so3_exp(p[:3]) @ R0, p[3:6], p[6:9], p[9:12])


FREE_PARAMS = {
    "full": np.ones(12, dtype=bool),                              # R, t, v, w
    "linear": np.r_[np.ones(9, dtype=bool), np.zeros(3, dtype=bool)],  # R, t, v (w = 0)
    "none": np.r_[np.ones(6, dtype=bool), np.zeros(6, dtype=bool)],    # R, t (global shutter)
}


def _expand(p: np.ndarray, free: np.ndarray | None, fixed: np.ndarray | None) -> np.ndarray:
    if free is None:
        return p
    full = fixed.copy()
    full[free] = p
    return full


def residuals(p: np.ndarray, R0: np.ndarray, x: np.ndarray, X: np.ndarray, s: np.ndarray,
              focal: float, free: np.ndarray | None = None, fixed: np.ndarray | None = None) -> np.ndarray:
    """Stacked pixel residuals ``f (pi(Y_i) - x_i)`` (2n,) for parameters ``p``.

    ``p`` holds the 12 parameters ``(d, t, v, w)``, or only those flagged in
    ``free`` (the others taken from ``fixed``).
    """
    p = np.ascontiguousarray(_expand(p, free, fixed), dtype=float)
    r = np.empty(2 * len(X))
    with np.errstate(divide="ignore", invalid="ignore"):
        _residual_kernel(p, np.ascontiguousarray(R0, dtype=float), np.ascontiguousarray(x, dtype=float),
                         np.ascontiguousarray(X, dtype=float), np.ascontiguousarray(s, dtype=float), float(focal), r,
                         False)
    return r


@njit(cache=True, inline="always", error_model="numpy")
def _mm3(A, B, out):
    """out = A @ B for 3x3 arrays (no BLAS call, no allocation)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True, inline="always", error_model="numpy")
def _hat_into(v, out):
    """out = [v]_x (3x3) without allocation."""
    out[0, 0] = 0.0
    out[0, 1] = -v[2]
    out[0, 2] = v[1]
    out[1, 0] = v[2]
    out[1, 1] = 0.0
    out[1, 2] = -v[0]
    out[2, 0] = -v[1]
    out[2, 1] = v[0]
    out[2, 2] = 0.0


@njit(cache=True, error_model="numpy")
def _exp_and_jr(phi, E, Jr):
    """E = expm([phi]_x) and the right Jacobian J_r(phi) (3x3 each)."""
    th2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    th = np.sqrt(th2)
    if th < 1e-5:
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
        c = 1.0 / 6.0 - th2 / 120.0
    else:
        a = np.sin(th) / th
        b = (1.0 - np.cos(th)) / th2
        c = (th - np.sin(th)) / (th2 * th)
    x, y, z = phi[0], phi[1], phi[2]
    # K = [phi]_x and K^2 = phi phi^T - |phi|^2 I, written out.
    K01, K02, K12 = -z, y, -x
    for i in range(3):
        for j in range(3):
            if i == j:
                k = 0.0
            elif i == 0 and j == 1:
                k = K01
            elif i == 0 and j == 2:
                k = K02
            elif i == 1 and j == 2:
                k = K12
            elif i == 1 and j == 0:
                k = -K01
            elif i == 2 and j == 0:
                k = -K02
            else:
                k = -K12
            k2 = phi[i] * phi[j] - (th2 if i == j else 0.0)
            eye = 1.0 if i == j else 0.0
            E[i, j] = eye + a * k + b * k2
            Jr[i, j] = eye - b * k + c * k2


@njit(cache=True, error_model="numpy")
def _jacobian_kernel(p, R0, X, s, focal, J):
    """Fill J (2n, 12) with d residual / d (d, t, v, w); see module docstring."""
    n = X.shape[0]
    Ed = np.empty((3, 3))
    Jrd = np.empty((3, 3))
    _exp_and_jr(p[0:3], Ed, Jrd)
    E = np.empty((3, 3))
    Jrw = np.empty((3, 3))
    phi = np.empty(3)
    A = np.empty((3, 12))
    RX0 = np.empty(3)
    Z = np.empty(3)
    Y = np.empty(3)
    Rd = np.empty((3, 3))  # E Ed [RX0]_x Jrd
    Hm = np.empty((3, 3))
    T1 = np.empty((3, 3))
    T2 = np.empty((3, 3))
    Tm = np.empty((3, 3))
    for i in range(n):
        si = s[i]
        for r in range(3):
            RX0[r] = R0[r, 0] * X[i, 0] + R0[r, 1] * X[i, 1] + R0[r, 2] * X[i, 2]
        for r in range(3):
            Z[r] = Ed[r, 0] * RX0[0] + Ed[r, 1] * RX0[1] + Ed[r, 2] * RX0[2] + p[3 + r] - si * p[6 + r]
        for r in range(3):
            phi[r] = si * p[9 + r]
        _exp_and_jr(phi, E, Jrw)
        for r in range(3):
            Y[r] = E[r, 0] * Z[0] + E[r, 1] * Z[1] + E[r, 2] * Z[2]
        # d/dd: E (-Ed [RX0]_x Jrd)
        _hat_into(RX0, Hm)
        _mm3(Ed, Hm, Tm)
        _mm3(Tm, Jrd, T1)
        _mm3(E, T1, Rd)
        _hat_into(Z, Hm)
        _mm3(E, Hm, Tm)
        _mm3(Tm, Jrw, T2)
        for r in range(3):
            for k in range(3):
                A[r, k] = -Rd[r, k]
                A[r, 3 + k] = E[r, k]
                A[r, 6 + k] = -si * E[r, k]
                A[r, 9 + k] = -si * T2[r, k]
        iz = 1.0 / Y[2]
        for k in range(12):
            J[2 * i, k] = focal * (A[0, k] * iz - Y[0] * iz * iz * A[2, k])
            J[2 * i + 1, k] = focal * (A[1, k] * iz - Y[1] * iz * iz * A[2, k])


@njit(cache=True, error_model="numpy")
def _residual_kernel(p, R0, x, X, s, focal, r, behind_inf):
    """Fill r (2n,) with the pixel residuals of :func:`residuals`; returns 0.5 |r|^2. With
    ``behind_inf`` a point behind the camera (``y_z <= 0``) gets inf residuals and cost; without, the
    plain projection ``y / y_z`` (what :func:`residuals` returns, finite for ``y_z < 0``)."""
    Ed = np.empty((3, 3))
    Jd = np.empty((3, 3))
    _exp_and_jr(p[0:3], Ed, Jd)
    E = np.empty((3, 3))
    Jw = np.empty((3, 3))
    phi = np.empty(3)
    RX0 = np.empty(3)
    Z = np.empty(3)
    cost = 0.0
    for i in range(X.shape[0]):
        si = s[i]
        for k in range(3):
            RX0[k] = R0[k, 0] * X[i, 0] + R0[k, 1] * X[i, 1] + R0[k, 2] * X[i, 2]
        for k in range(3):
            Z[k] = Ed[k, 0] * RX0[0] + Ed[k, 1] * RX0[1] + Ed[k, 2] * RX0[2] + p[3 + k] - si * p[6 + k]
            phi[k] = si * p[9 + k]
        _exp_and_jr(phi, E, Jw)
        y0 = E[0, 0] * Z[0] + E[0, 1] * Z[1] + E[0, 2] * Z[2]
        y1 = E[1, 0] * Z[0] + E[1, 1] * Z[1] + E[1, 2] * Z[2]
        y2 = E[2, 0] * Z[0] + E[2, 1] * Z[1] + E[2, 2] * Z[2]
        if behind_inf and y2 <= 0.0:
            r[2 * i] = np.inf
            r[2 * i + 1] = np.inf
            cost = np.inf
            continue
        r[2 * i] = focal * (y0 / y2 - x[i, 0])
        r[2 * i + 1] = focal * (y1 / y2 - x[i, 1])
        cost += 0.5 * (r[2 * i] * r[2 * i] + r[2 * i + 1] * r[2 * i + 1])
    return cost


@njit(cache=True, error_model="numpy")
def _lm_kernel(p, R0, x, X, s, focal, free, max_evaluations):
    """Levenberg-Marquardt on ``0.5 |r(p)|^2`` over the ``free`` parameters, in place on ``p``.

    Step ``(H + lam diag H) delta = -g`` with ``H = J^T J``, ``g = J^T r`` (free columns, BLAS);
    accepted when the cost drops (then ``lam *= 0.3``), else ``lam *= 10``. Stops when the
    relative cost decrease or the step falls below 1e-12, or after ``max_evaluations``
    residual evaluations. Returns (initial cost, final cost, evaluations, converged).
    """
    n = X.shape[0]
    idx = np.flatnonzero(free)
    m = idx.shape[0]
    r = np.empty(2 * n)
    J = np.empty((2 * n, 12))
    cost = _residual_kernel(p, R0, x, X, s, focal, r, True)
    cost0 = cost
    n_eval = 1
    if not np.isfinite(cost):
        return cost0, cost, n_eval, False
    H = np.empty((m, m))
    g = np.empty(m)
    A = np.empty((m, m))
    trial = p.copy()
    r_new = np.empty(2 * n)
    lam = -1.0
    converged = False
    Jf = np.empty((2 * n, m))
    while n_eval < max_evaluations and not converged:
        _jacobian_kernel(p, R0, X, s, focal, J)
        for i in range(2 * n):
            for a in range(m):
                Jf[i, a] = J[i, idx[a]]
        H[:, :] = Jf.T @ Jf
        g[:] = Jf.T @ r
        if lam < 0.0:
            dmax = 0.0
            for a in range(m):
                dmax = max(dmax, H[a, a])
            lam = 1e-3 if dmax > 0 else 1.0
        gmax = 0.0
        for a in range(m):
            gmax = max(gmax, abs(g[a]))
        if gmax < 1e-14:
            converged = True
            break
        accepted = False
        while n_eval < max_evaluations:
            for a in range(m):
                for b in range(m):
                    A[a, b] = H[a, b]
                A[a, a] = H[a, a] * (1.0 + lam) + 1e-300
            delta = np.linalg.solve(A, -g)
            step2 = 0.0
            p2 = 0.0
            for k in range(12):
                trial[k] = p[k]
            for a in range(m):
                trial[idx[a]] = p[idx[a]] + delta[a]
                step2 += delta[a] * delta[a]
                p2 += p[idx[a]] * p[idx[a]]
            c_new = _residual_kernel(trial, R0, x, X, s, focal, r_new, True)
            n_eval += 1
            if c_new < cost:
                rel = (cost - c_new) / max(cost, 1e-300)
                for k in range(12):
                    p[k] = trial[k]
                for i in range(2 * n):
                    r[i] = r_new[i]
                cost = c_new
                lam = max(lam * 0.3, 1e-12)
                accepted = True
                if rel < 1e-12 or np.sqrt(step2) < 1e-12 * (1.0 + np.sqrt(p2)):
                    converged = True
                break
            lam *= 10.0
            if lam > 1e16 or np.sqrt(step2) < 1e-15 * (1.0 + np.sqrt(p2)):
                converged = True
                break
        if not accepted and not converged:
            break
    return cost0, cost, n_eval, converged


def jacobian(p: np.ndarray, R0: np.ndarray, x: np.ndarray, X: np.ndarray, s: np.ndarray,
             focal: float, free: np.ndarray | None = None, fixed: np.ndarray | None = None) -> np.ndarray:
    """Analytic Jacobian (2n, 12) of :func:`residuals` (only the ``free`` columns if given)."""
    p = np.ascontiguousarray(_expand(p, free, fixed), dtype=float)
    J = np.empty((2 * len(X), N_PARAMS))
    _jacobian_kernel(p, np.ascontiguousarray(R0), np.ascontiguousarray(X), np.ascontiguousarray(s), float(focal), J)
    return J if free is None else J[:, free]


def jacobian_numpy(p: np.ndarray, R0: np.ndarray, x: np.ndarray, X: np.ndarray, s: np.ndarray,
                   focal: float) -> np.ndarray:
    """Reference (vectorised numpy) form of :func:`jacobian`, all 12 columns; used to cross-check."""
    d, t, v, w = p[:3], p[3:6], p[6:9], p[9:12]
    Ed = so3_exp(d)
    RX0 = X @ R0.T
    Z = RX0 @ Ed.T + t - s[:, None] * v
    phi = s[:, None] * w
    E = so3_exp(phi)
    Y = np.einsum("nij,nj->ni", E, Z)
    n = len(X)
    dY = np.empty((n, 3, N_PARAMS))
    dY[:, :, 0:3] = E @ (-Ed @ hat(RX0) @ so3_right_jacobian(d))
    dY[:, :, 3:6] = E
    dY[:, :, 6:9] = -s[:, None, None] * E
    dY[:, :, 9:12] = -s[:, None, None] * (E @ hat(Z) @ so3_right_jacobian(phi))
    inv_z = 1.0 / Y[:, 2]
    dpi = np.zeros((n, 2, 3))
    dpi[:, 0, 0] = inv_z
    dpi[:, 1, 1] = inv_z
    dpi[:, 0, 2] = -Y[:, 0] * inv_z**2
    dpi[:, 1, 2] = -Y[:, 1] * inv_z**2
    return focal * np.einsum("nij,njk->nik", dpi, dY).reshape(2 * n, N_PARAMS)


def refine_rs(
    pose: RSPose,
    x: np.ndarray,
    X: np.ndarray,
    s: np.ndarray,
    *,
    focal_px: float,
    loss: str = "linear",
    loss_scale_px: float = 1.0,
    motion: str = "full",
    max_evaluations: int = 100,
    solver: str = "auto",
    vehicle: "VehicleMotion | None" = None,
) -> RefineResult:
    """Refine ``pose`` on the correspondences (typically the RANSAC inliers).

    ``solver``: 'auto' uses the numba Levenberg-Marquardt (:func:`_lm_kernel`) for the
    linear loss and ``scipy.optimize.least_squares`` otherwise; 'scipy' forces the latter.

    ``motion``: 'full' refines R, t, v, w (paper III-D); 'linear' keeps ``w``
    at its initial value (R, t, v); 'none' refines R, t only (global shutter,
    e.g. readout time 0). ``loss`` is any ``least_squares`` loss ('linear',
    'huber', 'cauchy', ...) with scale ``loss_scale_px``. With fewer residuals
    than parameters the pose is returned unchanged, ``success=False``.

    ``vehicle`` (:class:`rspose.vehicle.VehicleMotion`): the velocity is constrained to
    ``v = lam d + w x o`` (``motion`` 'full' or 'linear'); the refinement then runs over the
    constrained parameters ``q``, ``p = base + B q``, with ``scipy.optimize.least_squares``; with
    ``vehicle.slip_sigma_mps > 0`` over all parameters with the side-slip prior rows (in pixels of
    ``loss_scale_px``) appended. ``final_cost`` is the pixel part only.
    """
    t0 = time.perf_counter()
    if motion not in FREE_PARAMS:
        raise ValueError(f"motion must be one of {sorted(FREE_PARAMS)}, got {motion!r}")
    x = np.asarray(x, dtype=float).reshape(-1, 2)
    X = np.asarray(X, dtype=float).reshape(-1, 3)
    s = np.asarray(s, dtype=float).reshape(-1)
    R0 = pose.R.copy()
    full0 = np.concatenate([np.zeros(3), pose.t, pose.v, pose.w])
    B, base, q0 = selection_basis(motion, full0) if vehicle is None else vehicle.parameters(motion, full0)
    if len(x) * 2 < B.shape[1]:
        return RefineResult(pose.copy(), np.nan, np.nan, 0, False, time.perf_counter() - t0, "too few points")
    r0 = residuals(base + B @ q0, R0, x, X, s, float(focal_px))
    if not np.all(np.isfinite(r0)):
        return RefineResult(pose.copy(), np.inf, np.inf, 0, False, time.perf_counter() - t0,
                            "initial pose puts points behind the camera")
    if solver not in ("auto", "numba", "scipy"):
        raise ValueError(f"solver must be 'auto', 'numba' or 'scipy', got {solver!r}")
    if solver == "numba" and (loss != "linear" or vehicle is not None):
        raise ValueError("solver='numba' implements the linear loss over free parameters only")
    if loss == "linear" and solver != "scipy" and vehicle is None:
        p = np.ascontiguousarray(full0.copy())
        c0, c1, nev, conv = _lm_kernel(p, np.ascontiguousarray(R0), np.ascontiguousarray(x), np.ascontiguousarray(X),
                                       np.ascontiguousarray(s), float(focal_px), FREE_PARAMS[motion],
                                       int(max_evaluations))
        ok = bool(np.isfinite(c1))
        return RefineResult(_unpack(p, R0), float(c0), float(c1), int(nev), ok, time.perf_counter() - t0,
                            "converged" if conv else "evaluation limit")
    A = None
    if vehicle is not None and vehicle.soft:
        A = vehicle.prior_matrix() * (loss_scale_px / vehicle.slip_sigma_mps)

    def res(q):
        p = base + B @ q
        r = residuals(p, R0, x, X, s, float(focal_px))
        return r if A is None else np.r_[r, A @ p]

    def jac(q):
        # Fortran order: the layout a column selection J[:, free] has, so that scipy's factorisations
        # (whose rounding depends on the layout) give the free parameters' refinement bit for bit.
        J = jacobian(base + B @ q, R0, x, X, s, focal_px) @ B
        return np.asfortranarray(J if A is None else np.r_[J, A @ B])

    n_res = len(r0) + (0 if A is None else len(A))
    method = "lm" if loss == "linear" and n_res >= len(q0) else "trf"
    sol = least_squares(res, q0, jac=jac, method=method, loss=loss, f_scale=loss_scale_px, x_scale="jac",
                        max_nfev=max_evaluations, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    p = base + B @ sol.x
    final = 0.5 * float(np.sum(residuals(p, R0, x, X, s, float(focal_px)) ** 2))
    ok = bool(np.isfinite(final)) and sol.status >= 0
    return RefineResult(_unpack(p, R0), 0.5 * float(r0 @ r0), final, int(sol.nfev), ok, time.perf_counter() - t0,
                        sol.message)


def selection_basis(motion: str, full0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(B (12, k), base (12,), q0 (k,))`` of the free parameters of ``motion``: ``p = base + B q`` with
    ``B`` the free columns of the identity, ``base`` the fixed values (zero where free), ``q0 = full0[free]``."""
    free = FREE_PARAMS[motion]
    full0 = np.asarray(full0, dtype=float).reshape(N_PARAMS)
    return np.eye(N_PARAMS)[:, free], np.where(free, 0.0, full0), full0[free]
