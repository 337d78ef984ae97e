"""RANSAC with the 5-point rolling-shutter solver (paper III-C), in numba.

Every hypothesis yields up to eight solutions; the one with the most inliers
is kept (ties broken by the truncated squared error, MSAC). A correspondence
``i`` is an inlier of ``(R, t, v)`` when ``Y = R X_i + t - s_i v`` is in front
of the camera and ``|pi(Y) - x_i| < threshold`` in normalised units
(``threshold_px / focal_px``). Sampling is seeded; the loop stops adaptively
once ``(1 - w^5)^k < 1 - confidence`` for the best inlier ratio ``w``.
Optional local optimisation (LO): whenever a better model is found,
Gauss-Newton steps on the reprojection error of its inliers (same linear-
velocity model) are taken and kept while they improve the score.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from .model import RSPose
from .solvers import _rs_kernel as K
from .solvers.rs import degenerate_points

SAMPLE_SIZE = 5


@dataclass
class RansacResult:
    """Outcome of a robust estimation: ``pose`` is None when nothing was found."""

    pose: RSPose | None
    inliers: np.ndarray
    n_iterations: int
    runtime_s: float
    n_hypotheses: int = 0

    @property
    def n_inliers(self) -> int:
        return int(self.inliers.sum())

    @property
    def success(self) -> bool:
        return self.pose is not None


@njit(cache=True, error_model="numpy")
def _score(x, X, s, R, t, v, thr2, best_count):
    """Inlier count and MSAC cost of one model; -1 when it cannot beat ``best_count``.

    Stops early when ``best_count`` is out of reach, or when, after k >= 50
    points, the count is more than ``4 sqrt(e) + 4`` below the ``e = best_count
    k / n`` inliers the best model has at that rate (a tail probability far
    below 1e-4 for a model as good as the best; the points must be in random order)."""
    n = x.shape[0]
    count = 0
    cost = 0.0
    for i in range(n):
        y0 = R[0, 0] * X[i, 0] + R[0, 1] * X[i, 1] + R[0, 2] * X[i, 2] + t[0] - s[i] * v[0]
        y1 = R[1, 0] * X[i, 0] + R[1, 1] * X[i, 1] + R[1, 2] * X[i, 2] + t[1] - s[i] * v[1]
        y2 = R[2, 0] * X[i, 0] + R[2, 1] * X[i, 1] + R[2, 2] * X[i, 2] + t[2] - s[i] * v[2]
        if y2 > 0.0:
            du = y0 / y2 - x[i, 0]
            dv = y1 / y2 - x[i, 1]
            r2 = du * du + dv * dv
            if r2 < thr2:
                count += 1
                cost += r2
                continue
        cost += thr2
        if count + (n - 1 - i) < best_count:
            return -1, np.inf
        # Early rejection (points are scored in random order): after k >= 50 points,
        # a model whose inlier count lies far below the best model's rate cannot win.
        k = i + 1
        if best_count > 0 and k >= 50 and (k & 15) == 0:
            expect = best_count * k / n
            if count < expect - 4.0 * np.sqrt(expect) - 4.0:
                return -1, np.inf
    return count, cost


@njit(cache=True, error_model="numpy")
def _inlier_mask(x, X, s, R, t, v, thr2, mask):
    n = x.shape[0]
    for i in range(n):
        y0 = R[0, 0] * X[i, 0] + R[0, 1] * X[i, 1] + R[0, 2] * X[i, 2] + t[0] - s[i] * v[0]
        y1 = R[1, 0] * X[i, 0] + R[1, 1] * X[i, 1] + R[1, 2] * X[i, 2] + t[1] - s[i] * v[1]
        y2 = R[2, 0] * X[i, 0] + R[2, 1] * X[i, 1] + R[2, 2] * X[i, 2] + t[2] - s[i] * v[2]
        ok = False
        if y2 > 0.0:
            du = y0 / y2 - x[i, 0]
            dv = y1 / y2 - x[i, 1]
            ok = du * du + dv * dv < thr2
        mask[i] = ok


@njit(cache=True, error_model="numpy")
def _gauss_newton_linear(x, X, s, mask, R, t, v, iters):
    """Gauss-Newton on the reprojection error of the linear-velocity model over ``mask``.

    Parameters ``(d, t, v)`` with ``R <- expm([d]_x) R`` re-linearised each step;
    ``dY/dd = -[R X]_x``, ``dY/dt = I``, ``dY/dv = -s I``. Updates R, t, v in place.
    """
    n = x.shape[0]
    H = np.empty((9, 9))
    g = np.empty(9)
    Jrow = np.empty((2, 9))
    for _ in range(iters):
        for a in range(9):
            g[a] = 0.0
            for b in range(9):
                H[a, b] = 0.0
        m = 0
        for i in range(n):
            if not mask[i]:
                continue
            rx0 = R[0, 0] * X[i, 0] + R[0, 1] * X[i, 1] + R[0, 2] * X[i, 2]
            rx1 = R[1, 0] * X[i, 0] + R[1, 1] * X[i, 1] + R[1, 2] * X[i, 2]
            rx2 = R[2, 0] * X[i, 0] + R[2, 1] * X[i, 1] + R[2, 2] * X[i, 2]
            y0 = rx0 + t[0] - s[i] * v[0]
            y1 = rx1 + t[1] - s[i] * v[1]
            y2 = rx2 + t[2] - s[i] * v[2]
            if y2 <= 0.0:
                continue
            m += 1
            iz = 1.0 / y2
            r0 = y0 * iz - x[i, 0]
            r1 = y1 * iz - x[i, 1]
            # dpi/dY rows: (iz, 0, -y0 iz^2), (0, iz, -y1 iz^2); dY/dd = -[RX]_x.
            a0 = -y0 * iz * iz
            a1 = -y1 * iz * iz
            # columns of -[RX]_x: d/dd_k of RX = e_k x RX
            # -[RX]_x = [[0, rx2, -rx1], [-rx2, 0, rx0], [rx1, -rx0, 0]]
            Jrow[0, 0] = a0 * rx1
            Jrow[0, 1] = iz * rx2 - a0 * rx0
            Jrow[0, 2] = -iz * rx1
            Jrow[1, 0] = -iz * rx2 + a1 * rx1
            Jrow[1, 1] = -a1 * rx0
            Jrow[1, 2] = iz * rx0
            Jrow[0, 3] = iz
            Jrow[0, 4] = 0.0
            Jrow[0, 5] = a0
            Jrow[1, 3] = 0.0
            Jrow[1, 4] = iz
            Jrow[1, 5] = a1
            for k in range(3):
                Jrow[0, 6 + k] = -s[i] * Jrow[0, 3 + k]
                Jrow[1, 6 + k] = -s[i] * Jrow[1, 3 + k]
            for a in range(9):
                g[a] += Jrow[0, a] * r0 + Jrow[1, a] * r1
                for b in range(a, 9):
                    H[a, b] += Jrow[0, a] * Jrow[0, b] + Jrow[1, a] * Jrow[1, b]
        if m < 6:
            return
        for a in range(9):
            for b in range(a):
                H[a, b] = H[b, a]
            H[a, a] *= 1.0 + 1e-9
        delta = np.linalg.solve(H, -g)
        if not np.all(np.isfinite(delta)):
            return
        th = np.sqrt(delta[0] ** 2 + delta[1] ** 2 + delta[2] ** 2)
        kx, ky, kz = delta[0], delta[1], delta[2]
        if th > 1e-12:
            a = np.sin(th) / th
            b = (1.0 - np.cos(th)) / (th * th)
        else:
            a = 1.0
            b = 0.5
        E = np.empty((3, 3))
        E[0, 0] = 1.0 + b * (-(ky * ky + kz * kz))
        E[0, 1] = -a * kz + b * kx * ky
        E[0, 2] = a * ky + b * kx * kz
        E[1, 0] = a * kz + b * kx * ky
        E[1, 1] = 1.0 + b * (-(kx * kx + kz * kz))
        E[1, 2] = -a * kx + b * ky * kz
        E[2, 0] = -a * ky + b * kx * kz
        E[2, 1] = a * kx + b * ky * kz
        E[2, 2] = 1.0 + b * (-(kx * kx + ky * ky))
        Rn = E @ R
        R[:, :] = Rn
        for k in range(3):
            t[k] += delta[3 + k]
            v[k] += delta[6 + k]


@njit(cache=True, error_model="numpy")
def _lo_step(x, X, s, thr2, mask, bestR, bestt, bestv, best_count, best_cost, iters, bail_count, rel_gain):
    """One local-optimisation step: Gauss-Newton on the best model's inliers, kept if it scores better.

    Returns (accepted, best_count, best_cost); the best model is updated in place when accepted.
    """
    _inlier_mask(x, X, s, bestR, bestt, bestv, thr2, mask)
    Rl = bestR.copy()
    tl = bestt.copy()
    vl = bestv.copy()
    _gauss_newton_linear(x, X, s, mask, Rl, tl, vl, iters)
    c, cost = _score(x, X, s, Rl, tl, vl, thr2, bail_count)
    if c > best_count or (c == best_count and cost < best_cost - rel_gain * abs(best_cost)):
        bestR[:, :] = Rl
        bestt[:] = tl
        bestv[:] = vl
        return True, c, cost
    return False, best_count, best_cost


@njit(cache=True, error_model="numpy")
def _sample(n, idx, k):
    """k distinct indices of range(n) into idx (partial Fisher-Yates via rejection)."""
    for j in range(k):
        while True:
            c = np.random.randint(0, n)
            dup = False
            for q in range(j):
                if idx[q] == c:
                    dup = True
                    break
            if not dup:
                idx[j] = c
                break


@njit(cache=True, error_model="numpy")
def _required_iterations(w, confidence, max_iter):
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
def _ransac_rs(x, X, s, thr, max_iter, min_iter, confidence, seed, lo_rounds,
               bestR, bestt, bestv):
    np.random.seed(seed)
    n = x.shape[0]
    thr2 = thr * thr
    Rs = np.empty((8, 3, 3))
    ts = np.empty((8, 3))
    vs = np.empty((8, 3))
    idx = np.empty(SAMPLE_SIZE, dtype=np.int64)
    xs = np.empty((SAMPLE_SIZE, 2))
    Xs = np.empty((SAMPLE_SIZE, 3))
    ss = np.empty(SAMPLE_SIZE)
    best_count = 0
    best_cost = np.inf
    mask = np.zeros(n, dtype=np.bool_)
    required = max_iter
    it = 0
    n_hyp = 0
    while it < max(required, min_iter) and it < max_iter:
        it += 1
        _sample(n, idx, SAMPLE_SIZE)
        for j in range(SAMPLE_SIZE):
            xs[j, 0] = x[idx[j], 0]
            xs[j, 1] = x[idx[j], 1]
            Xs[j, 0] = X[idx[j], 0]
            Xs[j, 1] = X[idx[j], 1]
            Xs[j, 2] = X[idx[j], 2]
            ss[j] = s[idx[j]]
        nsol = K.solve_minimal(xs, Xs, ss, Rs, ts, vs)
        improved = False
        for q in range(nsol):
            n_hyp += 1
            c, cost = _score(x, X, s, Rs[q], ts[q], vs[q], thr2, best_count)
            if c > best_count or (c == best_count and c > 0 and cost < best_cost):
                best_count = c
                best_cost = cost
                bestR[:, :] = Rs[q]
                bestt[:] = ts[q]
                bestv[:] = vs[q]
                improved = True
        if improved and lo_rounds > 0 and best_count >= 6:
            # Local optimisation: Gauss-Newton on the inliers of the best model, kept if it scores better.
            for _ in range(lo_rounds):
                ok, best_count, best_cost = _lo_step(x, X, s, thr2, mask, bestR, bestt, bestv, best_count, best_cost,
                                                     3, best_count, 0.0)
                if not ok:
                    break
        if improved:
            required = _required_iterations(best_count / n, confidence, max_iter)
    if best_count >= 6 and lo_rounds > 0:
        # Final polish: iterate inlier set <-> Gauss-Newton until the score stops improving.
        for _ in range(10):
            ok, best_count, best_cost = _lo_step(x, X, s, thr2, mask, bestR, bestt, bestv, best_count, best_cost,
                                                 5, 0, 1e-12)
            if not ok:
                break
    if best_count > 0:
        _inlier_mask(x, X, s, bestR, bestt, bestv, thr2, mask)
    return best_count, it, n_hyp, mask


def ransac_rs(
    x: np.ndarray,
    X: np.ndarray,
    s: np.ndarray,
    *,
    threshold_px: float,
    focal_px: float,
    confidence: float = 0.999,
    max_iterations: int = 10000,
    min_iterations: int = 20,
    seed: int = 0,
    lo_rounds: int = 3,
    min_inliers: int = 6,
) -> RansacResult:
    """Robust (R, t, v) from correspondences: normalised ``x`` (n,2), world ``X`` (n,3), times ``s`` (n,).

    Returns ``pose=None`` (and an all-False mask) when fewer than 5
    correspondences are given or no model reaches ``min_inliers``.
    """
    t0 = time.perf_counter()
    x = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(-1, 2))
    X = np.ascontiguousarray(np.asarray(X, dtype=float).reshape(-1, 3))
    s = np.ascontiguousarray(np.asarray(s, dtype=float).reshape(-1))
    n = x.shape[0]
    if not (len(X) == n and len(s) == n):
        raise ValueError(f"x, X, s lengths differ: {n}, {len(X)}, {len(s)}")
    if threshold_px <= 0 or focal_px <= 0:
        raise ValueError("threshold_px and focal_px must be positive")
    finite = np.isfinite(x).all(1) & np.isfinite(X).all(1) & np.isfinite(s)
    empty = np.zeros(n, dtype=bool)
    if finite.sum() < SAMPLE_SIZE or not np.any(s[finite] != s[finite][0]):
        return RansacResult(None, empty, 0, time.perf_counter() - t0)
    # Score in random order (required by the early rejection in _score).
    idx = np.flatnonzero(finite)
    idx = idx[np.random.default_rng(seed).permutation(len(idx))]
    if degenerate_points(x[idx], X[idx]):
        return RansacResult(None, empty, 0, time.perf_counter() - t0)
    R = np.eye(3)
    t = np.zeros(3)
    v = np.zeros(3)
    count, iters, n_hyp, mask_f = _ransac_rs(
        x[idx], X[idx], s[idx], threshold_px / focal_px, int(max_iterations), int(min_iterations),
        float(confidence), int(seed) % (2**31), int(lo_rounds), R, t, v,
    )
    mask = empty.copy()
    mask[idx] = mask_f
    pose = RSPose(R, t, v) if count >= min_inliers else None
    if pose is None:
        mask[:] = False
    return RansacResult(pose, mask, int(iters), time.perf_counter() - t0, int(n_hyp))
