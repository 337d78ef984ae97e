"""Global-shutter baseline: P3P in LO-RANSAC.

The correspondences are normalised undistorted image points ``x`` (n,2) and
world points ``X`` (n,3); the model is ``x ~ pi(R X + t)`` for every
observation (``v = w = 0``), the threshold is in pixels (``threshold_px /
focal_px`` in normalised units).

Two backends:

* ``"numba"`` (default): our P3P (:mod:`rspose.solvers.p3p`) in the same
  LO-RANSAC as :func:`rspose.ransac.ransac_rs`: uniform seeded 3-point
  samples, every solution scored with the inlier rule of ``ransac.py`` (in
  front of the camera and ``|pi(Y) - x| < threshold``, MSAC tie-break) in
  random point order with early rejection (by default Wald's SPRT, with the
  stopping rule that accounts for its false rejections, ``(1 - w^3)^k_0
  (1 - w^3 (1 - 1/A))^k_1 < 1 - confidence``; see :mod:`rspose.ransac`;
  ``sprt=False``: the previous rate rule and ``(1 - w^3)^k < 1 - confidence``),
  Gauss-Newton on ``(R, t)`` over the inliers whenever a better model is
  found, and a final polish.
* ``"pycolmap"``: pycolmap's ``estimate_absolute_pose`` (P3P LO-RANSAC) through
  an ideal pinhole camera of focal ``focal_px`` and principal point (0, 0);
  it does not report its iteration count (``n_iterations = -1``).
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from .model import RSPose
from .ransac import (SPRT_A, RansacResult, _inlier_mask, _log_miss, _sample, _score, _score_sprt, _sprt_delta,
                     _sprt_design)
from .solvers.p3p import MAX_SOLUTIONS, WORK_SIZE, p3p_solve

SAMPLE_SIZE = 3
BACKENDS = ("numba", "pycolmap")


@njit(cache=True, error_model="numpy")
def _gauss_newton_rt(x, X, mask, R, t, iters):
    """Gauss-Newton on the reprojection error of ``x ~ pi(R X + t)`` over ``mask``.

    Parameters ``(d, t)`` with ``R <- expm([d]_x) R`` re-linearised each step;
    ``dY/dd = -[R X]_x``, ``dY/dt = I``. Updates R, t in place; stops early once
    the step is negligible.
    """
    n = x.shape[0]
    H = np.empty((6, 6))
    g = np.empty(6)
    J0 = np.empty(6)
    J1 = np.empty(6)
    E = np.empty((3, 3))
    Rn = np.empty((3, 3))
    for _ in range(iters):
        for a in range(6):
            g[a] = 0.0
            for b in range(6):
                H[a, b] = 0.0
        m = 0
        for i in range(n):
            if not mask[i]:
                continue
            rx0 = R[0, 0] * X[i, 0] + R[0, 1] * X[i, 1] + R[0, 2] * X[i, 2]
            rx1 = R[1, 0] * X[i, 0] + R[1, 1] * X[i, 1] + R[1, 2] * X[i, 2]
            rx2 = R[2, 0] * X[i, 0] + R[2, 1] * X[i, 1] + R[2, 2] * X[i, 2]
            y0 = rx0 + t[0]
            y1 = rx1 + t[1]
            y2 = rx2 + t[2]
            if y2 <= 0.0:
                continue
            m += 1
            iz = 1.0 / y2
            r0 = y0 * iz - x[i, 0]
            r1 = y1 * iz - x[i, 1]
            a0 = -y0 * iz * iz
            a1 = -y1 * iz * iz
            # dpi/dY = [[iz, 0, a0], [0, iz, a1]];  dY/dd = -[RX]_x.
            J0[0] = a0 * rx1
            J0[1] = iz * rx2 - a0 * rx0
            J0[2] = -iz * rx1
            J1[0] = -iz * rx2 + a1 * rx1
            J1[1] = -a1 * rx0
            J1[2] = iz * rx0
            J0[3] = iz
            J0[4] = 0.0
            J0[5] = a0
            J1[3] = 0.0
            J1[4] = iz
            J1[5] = a1
            for a in range(6):
                g[a] += J0[a] * r0 + J1[a] * r1
                for b in range(a, 6):
                    H[a, b] += J0[a] * J0[b] + J1[a] * J1[b]
        if m < 4:
            return
        for a in range(6):
            for b in range(a):
                H[a, b] = H[b, a]
            H[a, a] *= 1.0 + 1e-9
        delta = np.linalg.solve(H, -g)
        if not np.all(np.isfinite(delta)):
            return
        th = np.sqrt(delta[0] ** 2 + delta[1] ** 2 + delta[2] ** 2)
        kx, ky, kz = delta[0], delta[1], delta[2]
        if th > 1e-12:
            sa = np.sin(th) / th
            sb = (1.0 - np.cos(th)) / (th * th)
        else:
            sa = 1.0
            sb = 0.5
        E[0, 0] = 1.0 - sb * (ky * ky + kz * kz)
        E[0, 1] = -sa * kz + sb * kx * ky
        E[0, 2] = sa * ky + sb * kx * kz
        E[1, 0] = sa * kz + sb * kx * ky
        E[1, 1] = 1.0 - sb * (kx * kx + kz * kz)
        E[1, 2] = -sa * kx + sb * ky * kz
        E[2, 0] = -sa * ky + sb * kx * kz
        E[2, 1] = sa * kx + sb * ky * kz
        E[2, 2] = 1.0 - sb * (kx * kx + ky * ky)
        for a in range(3):
            for b in range(3):
                Rn[a, b] = E[a, 0] * R[0, b] + E[a, 1] * R[1, b] + E[a, 2] * R[2, b]
        R[:, :] = Rn
        dt = 0.0
        tn = 0.0
        for k in range(3):
            t[k] += delta[3 + k]
            dt += delta[3 + k] ** 2
            tn += t[k] ** 2
        if th < 1e-13 and dt < 1e-26 * (1.0 + tn):
            return  # converged


@njit(cache=True, error_model="numpy")
def _lo_step_rt(x, X, s0, v0, thr2, mask, bestR, bestt, best_count, best_cost, iters, bail_count, rel_gain):
    """One local-optimisation step on (R, t): Gauss-Newton on the best model's inliers, kept if it scores better.

    Returns (accepted, best_count, best_cost); the best model is updated in place when accepted.
    """
    _inlier_mask(x, X, s0, bestR, bestt, v0, thr2, mask)
    Rl = bestR.copy()
    tl = bestt.copy()
    _gauss_newton_rt(x, X, mask, Rl, tl, iters)
    c, cost = _score(x, X, s0, Rl, tl, v0, thr2, bail_count)
    if c > best_count or (c == best_count and cost < best_cost - rel_gain * abs(best_cost)):
        bestR[:, :] = Rl
        bestt[:] = tl
        return True, c, cost
    return False, best_count, best_cost


@njit(cache=True, error_model="numpy")
def _required_iterations_p3(w, confidence, max_iter):
    """Smallest k with ``(1 - w^3)^k < 1 - confidence``, capped at ``max_iter``."""
    if w <= 0.0:
        return max_iter
    p = w**SAMPLE_SIZE
    if p >= 1.0:
        return 1
    denom = np.log1p(-p)
    if denom == 0.0:
        return max_iter
    k = np.log(1.0 - confidence) / denom
    if not np.isfinite(k) or k > max_iter:
        return max_iter
    return int(np.ceil(k))


@njit(cache=True, error_model="numpy")
def _prepare(x, X, seed, rel_tol):
    """Finite rows of (x, X) in a seeded random order (the early rejection in ``_score`` needs it).

    Returns (order, xf, Xf, degenerate): ``degenerate`` when fewer than 4 rows are
    finite or the finite world points are collinear / coincident (every point
    within ``rel_tol`` times the spread of the line through the first point and
    the point farthest from it).
    """
    n = x.shape[0]
    keep = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):
        ok = True
        for k in range(2):
            if not np.isfinite(x[i, k]):
                ok = False
        for k in range(3):
            if not np.isfinite(X[i, k]):
                ok = False
        if ok:
            keep[m] = i
            m += 1
    np.random.seed(seed)
    perm = np.random.permutation(m)
    order = np.empty(m, dtype=np.int64)
    xf = np.empty((m, 2))
    Xf = np.empty((m, 3))
    for j in range(m):
        i = keep[perm[j]]
        order[j] = i
        xf[j, 0] = x[i, 0]
        xf[j, 1] = x[i, 1]
        Xf[j, 0] = X[i, 0]
        Xf[j, 1] = X[i, 1]
        Xf[j, 2] = X[i, 2]
    if m < 4:
        return order, xf, Xf, True
    # Collinearity: distance of every point from the line through Xf[0] and the farthest point.
    far = 0
    dmax = 0.0
    for j in range(m):
        d = (Xf[j, 0] - Xf[0, 0]) ** 2 + (Xf[j, 1] - Xf[0, 1]) ** 2 + (Xf[j, 2] - Xf[0, 2]) ** 2
        if d > dmax:
            dmax = d
            far = j
    if not (dmax > 0.0):
        return order, xf, Xf, True
    u0 = Xf[far, 0] - Xf[0, 0]
    u1 = Xf[far, 1] - Xf[0, 1]
    u2 = Xf[far, 2] - Xf[0, 2]
    off = 0.0
    for j in range(m):
        a0 = Xf[j, 0] - Xf[0, 0]
        a1 = Xf[j, 1] - Xf[0, 1]
        a2 = Xf[j, 2] - Xf[0, 2]
        c0 = a1 * u2 - a2 * u1
        c1 = a2 * u0 - a0 * u2
        c2 = a0 * u1 - a1 * u0
        off = max(off, c0 * c0 + c1 * c1 + c2 * c2)   # = |u|^2 dist^2
    return order, xf, Xf, off <= rel_tol * rel_tol * dmax * dmax


@njit(cache=True, error_model="numpy")
def _ransac_p3p(x, X, thr, max_iter, confidence, seed, lo_rounds, bestR, bestt, sprt):
    np.random.seed(seed)
    n = x.shape[0]
    thr2 = thr * thr
    s0 = np.zeros(n)       # the shared scoring helpers take times and a velocity: both zero here
    v0 = np.zeros(3)
    Rs = np.empty((MAX_SOLUTIONS, 3, 3))
    ts = np.empty((MAX_SOLUTIONS, 3))
    work = np.empty(WORK_SIZE)
    idx = np.empty(SAMPLE_SIZE, dtype=np.int64)
    xs = np.empty((SAMPLE_SIZE, 2))
    Xs = np.empty((SAMPLE_SIZE, 3))
    best_count = 0
    best_cost = np.inf
    mask = np.zeros(n, dtype=np.bool_)
    required = max_iter
    it = 0
    n_hyp = 0
    # SPRT state (see rspose.ransac): delta estimate, samples scored without / with the test.
    log_eta = np.log(1.0 - confidence)
    log_A = np.log(SPRT_A)
    delta_sum = 0.0
    delta_n = 0.0
    delta = _sprt_delta(delta_sum, delta_n)
    k_plain = 0
    k_sprt = 0
    n_sc = 1
    c_sc = 0
    while it < max_iter:
        if sprt:
            if _log_miss(best_count / n, SAMPLE_SIZE, k_plain, k_sprt) <= log_eta:
                break
        elif it >= required:
            break
        it += 1
        _sample(n, idx, SAMPLE_SIZE)
        for j in range(SAMPLE_SIZE):
            xs[j, 0] = x[idx[j], 0]
            xs[j, 1] = x[idx[j], 1]
            Xs[j, 0] = X[idx[j], 0]
            Xs[j, 1] = X[idx[j], 1]
            Xs[j, 2] = X[idx[j], 2]
        nsol = p3p_solve(xs, Xs, Rs, ts, work)
        improved = False
        use, log_in, log_out = _sprt_design(best_count, n, delta)
        if use and sprt:
            k_sprt += 1
        else:
            k_plain += 1
        for q in range(nsol):
            n_hyp += 1
            if sprt:
                c, cost, n_sc, c_sc = _score_sprt(x, X, s0, Rs[q], ts[q], v0, thr2, best_count, use,
                                                  log_in, log_out, log_A)
            else:
                c, cost = _score(x, X, s0, Rs[q], ts[q], v0, thr2, best_count)
            if c > best_count or (c == best_count and c > 0 and cost < best_cost):
                best_count = c
                best_cost = cost
                bestR[:, :] = Rs[q]
                bestt[:] = ts[q]
                improved = True
            elif sprt:
                delta_sum += c_sc / n_sc
                delta_n += 1.0
        if sprt:
            delta = _sprt_delta(delta_sum, delta_n)
        if improved and lo_rounds > 0 and best_count >= 4:
            for _ in range(lo_rounds):
                ok, best_count, best_cost = _lo_step_rt(x, X, s0, v0, thr2, mask, bestR, bestt, best_count,
                                                        best_cost, 3, best_count, 0.0)
                if not ok:
                    break
        if improved:
            required = _required_iterations_p3(best_count / n, confidence, max_iter)
    if best_count >= 4 and lo_rounds > 0:
        # Final polish: iterate inlier set <-> Gauss-Newton until the score stops improving.
        for _ in range(10):
            ok, best_count, best_cost = _lo_step_rt(x, X, s0, v0, thr2, mask, bestR, bestt, best_count, best_cost,
                                                    5, 0, 1e-12)
            if not ok:
                break
    if best_count > 0:
        _inlier_mask(x, X, s0, bestR, bestt, v0, thr2, mask)
    return best_count, it, n_hyp, mask


def ransac_gs(
    x: np.ndarray,
    X: np.ndarray,
    *,
    threshold_px: float,
    focal_px: float,
    confidence: float = 0.9999,
    max_iterations: int = 10000,
    seed: int = 0,
    min_inliers: int = 6,
    backend: str = "numba",
    sprt: bool = True,
) -> RansacResult:
    """Robust global-shutter pose from normalised ``x`` (n,2) and world ``X`` (n,3).

    Returns ``pose=None`` (and an all-False mask) when fewer than 4 finite
    correspondences are given, the world points are collinear (numba backend),
    or no model reaches ``min_inliers``. ``backend`` is ``"numba"`` (default) or
    ``"pycolmap"`` (see the module docstring). ``sprt`` (numba backend): early
    rejection by Wald's SPRT with the matching stopping rule; ``False`` restores
    the previous scoring exactly.
    """
    if backend == "pycolmap":
        return _ransac_gs_pycolmap(x, X, threshold_px=threshold_px, focal_px=focal_px, confidence=confidence,
                                   max_iterations=max_iterations, seed=seed, min_inliers=min_inliers)
    if backend != "numba":
        raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
    t0 = time.perf_counter()
    x = np.asarray(x, dtype=float).reshape(-1, 2)
    X = np.asarray(X, dtype=float).reshape(-1, 3)
    n = len(x)
    if len(X) != n:
        raise ValueError(f"x, X lengths differ: {n}, {len(X)}")
    if threshold_px <= 0 or focal_px <= 0:
        raise ValueError("threshold_px and focal_px must be positive")
    mask = np.zeros(n, dtype=bool)
    seed31 = int(seed) % (2**31)
    # Finite rows in random order (required by the early rejection in _score); collinearity check.
    perm_seed = (seed31 + 7919) % (2**31)   # not the sampling stream's seed
    idx, xf, Xf, degenerate = _prepare(np.ascontiguousarray(x), np.ascontiguousarray(X), perm_seed, 1e-9)
    if degenerate:
        return RansacResult(None, mask, 0, time.perf_counter() - t0)
    R = np.eye(3)
    t = np.zeros(3)
    count, iters, n_hyp, mask_f = _ransac_p3p(
        xf, Xf, threshold_px / focal_px, int(max_iterations), float(confidence), seed31, 3, R, t, bool(sprt),
    )
    if count < min_inliers:
        return RansacResult(None, mask, int(iters), time.perf_counter() - t0, int(n_hyp))
    mask[idx] = mask_f
    return RansacResult(RSPose(R, t), mask, int(iters), time.perf_counter() - t0, int(n_hyp))


def _ransac_gs_pycolmap(x, X, *, threshold_px, focal_px, confidence, max_iterations, seed, min_inliers):
    """The previous implementation: pycolmap's ``estimate_absolute_pose``."""
    import pycolmap

    t0 = time.perf_counter()
    x = np.asarray(x, dtype=float).reshape(-1, 2)
    X = np.asarray(X, dtype=float).reshape(-1, 3)
    n = len(x)
    mask = np.zeros(n, dtype=bool)
    finite = np.isfinite(x).all(1) & np.isfinite(X).all(1)
    if finite.sum() < 4:
        return RansacResult(None, mask, 0, time.perf_counter() - t0)
    idx = np.flatnonzero(finite)
    cam = pycolmap.Camera(model="SIMPLE_PINHOLE", width=1, height=1, params=[float(focal_px), 0.0, 0.0])
    opts = pycolmap.AbsolutePoseEstimationOptions()
    opts.ransac.max_error = float(threshold_px)
    opts.ransac.confidence = float(confidence)
    opts.ransac.max_num_trials = int(max_iterations)
    opts.ransac.min_num_trials = 0
    opts.ransac.random_seed = int(seed) % (2**31)
    res = pycolmap.estimate_absolute_pose(
        np.ascontiguousarray(focal_px * x[idx]), np.ascontiguousarray(X[idx]), cam, opts
    )
    if res is None or int(res["num_inliers"]) < min_inliers:
        return RansacResult(None, mask, 0, time.perf_counter() - t0)
    T = res["cam_from_world"]
    mask[idx] = np.asarray(res["inlier_mask"], dtype=bool)
    pose = RSPose(T.rotation.matrix(), np.asarray(T.translation))
    return RansacResult(pose, mask, -1, time.perf_counter() - t0)
