"""Global-shutter baseline: P3P in LO-RANSAC.

The correspondences are normalised undistorted image points ``x`` (n,2) and
world points ``X`` (n,3); the model is ``x ~ pi(R X + t)`` for every
observation (``v = w = 0``), the threshold is in pixels (``threshold_px /
focal_px`` in normalised units).

Two backends:

* ``"numba"`` (default): our P3P (:mod:`rspose.solvers.p3p`) as an estimator
  of the LO-RANSAC driver :func:`rspose.ransac.lo_ransac` that
  :func:`rspose.ransac.ransac_rs` runs too: uniform seeded 3-point
  samples, every solution scored with the inlier rule of ``ransac.py`` (in
  front of the camera and ``|pi(Y) - x| < threshold``, MSAC tie-break) in
  random point order with early rejection (by default Wald's SPRT, with the
  stopping rule that accounts for its false rejections, ``(1 - w^3)^k_0
  (1 - w^3 (1 - 1/A))^k_1 < 1 - confidence``; see :mod:`rspose.ransac`;
  ``sprt=False``: the previous rate rule and ``(1 - w^3)^k < 1 - confidence``),
  Gauss-Newton on ``(R, t)`` (:mod:`rspose.solvers.refit_gs`) over the
  inliers whenever a better model is found, and a final polish.
* ``"pycolmap"``: pycolmap's ``estimate_absolute_pose`` (P3P LO-RANSAC) through
  an ideal pinhole camera of focal ``focal_px`` and principal point (0, 0);
  it does not report its iteration count (``n_iterations = -1``).
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from .model import RSPose
from .attitude import Attitude, attitude_array
from .ransac import REFIT_TYPE, SOLVER_TYPE, RansacResult, lo_ransac
from .solvers.p3p import MAX_SOLUTIONS, WORK_SIZE, p3p_solve
from .solvers.refit_gs import gauss_newton_gs

BACKENDS = ("numba", "pycolmap")


@njit(SOLVER_TYPE, cache=True, error_model="numpy")
def _p3p_solve(xs, Xs, ss, Rs, ts, vs, work):
    """P3P (:func:`rspose.solvers.p3p.p3p_solve`); ``ss`` unused, ``vs`` left zero."""
    return p3p_solve(xs, Xs, Rs, ts, work)


@njit(REFIT_TYPE, cache=True, error_model="numpy")
def _p3p_refit(x, X, s, mask, R, t, v, iters, work):
    """Gauss-Newton on ``(R, t)`` (:func:`rspose.solvers.refit_gs.gauss_newton_gs`); ``s``, ``v`` unused."""
    gauss_newton_gs(x, X, mask, R, t, iters)


SAMPLE_SIZE = 3
MIN_REFIT = 4


@njit(cache=True, error_model="numpy")
def _ransac_p3p(x, X, thr, max_iter, confidence, seed, lo_rounds, bestR, bestt, sprt, att):
    """:func:`rspose.ransac.lo_ransac` with the P3P parts bound (3 points, up to 4 models, refit from 4,
    ``s = 0``, ``v = 0`` (no speed check), no minimum iteration count; ``att`` the attitude check)."""
    bestv = np.zeros(3)
    return lo_ransac(x, X, np.zeros(x.shape[0]), thr, max_iter, 0, confidence, seed, lo_rounds, bestR, bestt,
                     bestv, sprt, SAMPLE_SIZE, MAX_SOLUTIONS, MIN_REFIT, np.empty(WORK_SIZE), _p3p_solve,
                     _p3p_refit, np.inf, att)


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
    attitude: Attitude | None = None,
) -> RansacResult:
    """Robust global-shutter pose from normalised ``x`` (n,2) and world ``X`` (n,3).

    Returns ``pose=None`` (and an all-False mask) when fewer than 4 finite
    correspondences are given, the world points are collinear (numba backend),
    or no model reaches ``min_inliers``. ``backend`` is ``"numba"`` (default) or
    ``"pycolmap"`` (see the module docstring). ``sprt`` (numba backend): early
    rejection by Wald's SPRT with the matching stopping rule; ``False`` restores
    the previous scoring exactly. ``attitude`` (numba backend; :class:`rspose.attitude.Attitude`):
    candidate models that tilt the car beyond its bound are discarded before scoring.
    """
    if backend == "pycolmap":
        if attitude is not None:
            raise ValueError("the pycolmap backend has no attitude check")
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
        attitude_array(attitude),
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
