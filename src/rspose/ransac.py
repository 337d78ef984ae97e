"""RANSAC with the 5-point rolling-shutter solver (paper III-C), in numba.

Every hypothesis yields up to eight solutions; the one with the most inliers
is kept (ties broken by the truncated squared error, MSAC). A correspondence
``i`` is an inlier of ``(R, t, v)`` when ``Y = R X_i + t - s_i v`` is in front
of the camera and ``|pi(Y) - x_i| < threshold`` in normalised units
(``threshold_px / focal_px``). Sampling is seeded.
Optional local optimisation (LO): whenever a better model is found,
Gauss-Newton steps on the reprojection error of its inliers (same linear-
velocity model) are taken and kept while they improve the score.

Scoring and early rejection (:func:`_score_sprt`, shared with the P3P RANSAC
of :mod:`rspose.gs`). Points are scored in a fixed random order; a hypothesis
is dropped as soon as (a) it cannot reach the best count even if every
remaining point is an inlier, or (b) Wald's sequential probability ratio test
(SPRT; Matas & Chum, "Randomized RANSAC with sequential probability ratio
test", ICCV 2005) decides it is bad: with ``eps`` the inlier ratio of the best
model so far (a lower bound of a good model's) and ``delta`` the probability
that a point is consistent with a bad model, the likelihood ratio
``lambda = prod p(x_r | bad) / p(x_r | good)`` is multiplied by
``delta / eps`` for every inlier and by ``(1 - delta) / (1 - eps)`` for every
other point, and the model is rejected once ``lambda > A``. Wald's bound gives
a good model (inlier ratio >= ``eps``, whatever ``delta`` is) a false-rejection
probability ``alpha <= 1 / A``; we use the fixed ``A = SPRT_A = 100``
(``alpha <= 1 %``) rather than the paper's time-optimal ``A*`` (``A* = 1 +
t_M C / m_S + ln A*``, ``C = (1 - delta) ln((1 - delta) / (1 - eps)) + delta
ln(delta / eps)``, ``t_M`` the solver time in point verifications, ``m_S``
the solutions per sample). Measured at ``eps = 0.1``, ``delta = 0.0025``:
``A*`` ~ 70-110 for the 5-point solver (``t_M`` ~ 3,000-4,400, ``m_S`` ~ 4),
so 100 is near optimal there, and ~15-25 for P3P (``t_M`` ~ 300, ``m_S`` ~
1.8), where the smaller ``A*`` would save < 0.2 us per sample but reject
4-7 % of good models, which costs samples when the iteration cap binds.
``delta`` starts at ``SPRT_DELTA0 = 0.01`` and is the running mean (the start
value counted as one model) of the inlier fraction, over the points scored, of every hypothesis that did not
become the best model (rejected by the SPRT or by (a), or fully scored and
not better), clipped below at ``1e-4``. While ``delta >= 0.9 eps`` (or no
model exists yet) the test cannot discriminate and is skipped; the older
rule is used instead: after k >= 50 points a count more than
``4 sqrt(e) + 4`` below the best model's ``e = best_count k / n`` rejects (this
rule alone is used with ``sprt=False``; its false-rejection probability is far
below 1e-4 and is not accounted for). ``eps`` and ``delta`` are fixed within
one sample's solutions and updated after it.

Adaptive stopping. Sampling stops once the probability of never having drawn
an all-inlier sample whose model survived the test falls below
``1 - confidence``: with ``P = w^m`` (``w`` the best inlier ratio, ``m`` the
sample size), ``k_0`` samples scored without the SPRT and ``k_1`` with it,
``(1 - P)^k_0 (1 - P (1 - 1 / A))^k_1 < 1 - confidence``. So ``confidence``
keeps its meaning (the probability that a good model was found and kept,
assuming an all-inlier sample gives a model with at least the best inlier
ratio); the SPRT costs up to ~1 % more samples. Without the SPRT the rule is
``(1 - w^m)^k < 1 - confidence`` as before. ``max_iterations`` caps ``k``.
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
SPRT_A = 100.0          # SPRT decision threshold: a good model is falsely rejected with probability <= 1 / A
SPRT_DELTA0 = 0.01      # initial probability that a point is consistent with a bad model
SPRT_DELTA_MIN = 1e-4
SPRT_DELTA_MAX_FRAC = 0.9  # the test is skipped while delta >= this fraction of eps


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


@njit(cache=True, inline="always")
def _squared_residual(x, X, s, R, t, v, i):
    """``|pi(R X_i + t - s_i v) - x_i|^2`` (normalised coordinates, no angular velocity); inf when
    the point is behind the camera."""
    y0 = R[0, 0] * X[i, 0] + R[0, 1] * X[i, 1] + R[0, 2] * X[i, 2] + t[0] - s[i] * v[0]
    y1 = R[1, 0] * X[i, 0] + R[1, 1] * X[i, 1] + R[1, 2] * X[i, 2] + t[1] - s[i] * v[1]
    y2 = R[2, 0] * X[i, 0] + R[2, 1] * X[i, 1] + R[2, 2] * X[i, 2] + t[2] - s[i] * v[2]
    if y2 <= 0.0:
        return np.inf
    du = y0 / y2 - x[i, 0]
    dv = y1 / y2 - x[i, 1]
    return du * du + dv * dv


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
        r2 = _squared_residual(x, X, s, R, t, v, i)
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
def _score_sprt(x, X, s, R, t, v, thr2, best_count, use_sprt, log_in, log_out, log_A):
    """:func:`_score` with Wald's SPRT in place of the rate rule when ``use_sprt``.

    ``log_in = log(delta / eps)`` (< 0) is added to the log likelihood ratio for
    every inlier, ``log_out = log((1 - delta) / (1 - eps))`` (> 0) for every other
    point; the model is rejected once the sum exceeds ``log_A``. Returns
    ``(count, cost, n_scored, n_consistent)``: ``count = -1`` (cost ``inf``) when
    rejected, ``n_scored`` / ``n_consistent`` the points scored and the inliers
    among them (for the estimate of ``delta``). Without ``use_sprt`` the early
    rejection is :func:`_score`'s.
    """
    n = x.shape[0]
    count = 0
    cost = 0.0
    llr = 0.0
    for i in range(n):
        r2 = _squared_residual(x, X, s, R, t, v, i)
        if r2 < thr2:
            count += 1
            cost += r2
            llr += log_in
            continue
        cost += thr2
        if count + (n - 1 - i) < best_count:
            return -1, np.inf, i + 1, count
        if use_sprt:
            llr += log_out
            if llr > log_A:
                return -1, np.inf, i + 1, count
        else:
            k = i + 1
            if best_count > 0 and k >= 50 and (k & 15) == 0:
                expect = best_count * k / n
                if count < expect - 4.0 * np.sqrt(expect) - 4.0:
                    return -1, np.inf, k, count
    return count, cost, n, count


@njit(cache=True, error_model="numpy")
def _sprt_design(best_count, n, delta):
    """Test parameters for the current best model: ``(use, log_in, log_out)``.

    ``eps = best_count / n``; the test is used only while ``delta < 0.9 eps``.
    ``eps = 1`` gives ``log_out = inf`` (one outlier rejects: such a model cannot
    beat the best anyway).
    """
    if best_count <= 0:
        return False, 0.0, 0.0
    eps = best_count / n
    if delta >= SPRT_DELTA_MAX_FRAC * eps:
        return False, 0.0, 0.0
    log_in = np.log(delta / eps)
    if eps >= 1.0:
        log_out = np.inf
    else:
        log_out = np.log1p(-delta) - np.log1p(-eps)
    return True, log_in, log_out


@njit(cache=True, error_model="numpy")
def _sprt_delta(delta_sum, delta_n):
    """Running mean of the bad models' inlier fractions (``SPRT_DELTA0`` counted as one), clipped below."""
    d = (SPRT_DELTA0 + delta_sum) / (1.0 + delta_n)
    return max(d, SPRT_DELTA_MIN)


@njit(cache=True, error_model="numpy")
def _log_miss(w, m, k_plain, k_sprt):
    """``log`` of the probability that no all-inlier sample was drawn and kept (module docstring)."""
    if w <= 0.0:
        return 0.0
    p = w**m
    if p >= 1.0:
        # every sample is good: it is missed only if the SPRT rejects it
        return -np.inf if k_plain > 0 else k_sprt * np.log(1.0 / SPRT_A)
    return k_plain * np.log1p(-p) + k_sprt * np.log1p(-p * (1.0 - 1.0 / SPRT_A))


@njit(cache=True, error_model="numpy")
def _inlier_mask(x, X, s, R, t, v, thr2, mask):
    n = x.shape[0]
    for i in range(n):
        mask[i] = _squared_residual(x, X, s, R, t, v, i) < thr2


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
               bestR, bestt, bestv, sprt):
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
    # SPRT state (module docstring): delta estimate, samples scored without / with the test.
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
            if it >= min_iter and _log_miss(best_count / n, SAMPLE_SIZE, k_plain, k_sprt) <= log_eta:
                break
        elif it >= max(required, min_iter):
            break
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
        use, log_in, log_out = _sprt_design(best_count, n, delta)
        if use and sprt:
            k_sprt += 1
        else:
            k_plain += 1
        for q in range(nsol):
            n_hyp += 1
            if sprt:
                c, cost, n_sc, c_sc = _score_sprt(x, X, s, Rs[q], ts[q], vs[q], thr2, best_count, use,
                                                  log_in, log_out, log_A)
            else:
                c, cost = _score(x, X, s, Rs[q], ts[q], vs[q], thr2, best_count)
            if c > best_count or (c == best_count and c > 0 and cost < best_cost):
                best_count = c
                best_cost = cost
                bestR[:, :] = Rs[q]
                bestt[:] = ts[q]
                bestv[:] = vs[q]
                improved = True
            elif sprt:
                delta_sum += c_sc / n_sc
                delta_n += 1.0
        if sprt:
            delta = _sprt_delta(delta_sum, delta_n)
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
    sprt: bool = True,
) -> RansacResult:
    """Robust (R, t, v) from correspondences: normalised ``x`` (n,2), world ``X`` (n,3), times ``s`` (n,).

    Returns ``pose=None`` (and an all-False mask) when fewer than 5
    correspondences are given or no model reaches ``min_inliers``. ``sprt``:
    early rejection by Wald's SPRT and the matching stopping rule (module
    docstring); ``False`` restores the previous scoring exactly.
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
    # Score in random order (required by the early rejection in _score / _score_sprt).
    idx = np.flatnonzero(finite)
    idx = idx[np.random.default_rng(seed).permutation(len(idx))]
    if degenerate_points(x[idx], X[idx]):
        return RansacResult(None, empty, 0, time.perf_counter() - t0)
    R = np.eye(3)
    t = np.zeros(3)
    v = np.zeros(3)
    count, iters, n_hyp, mask_f = _ransac_rs(
        x[idx], X[idx], s[idx], threshold_px / focal_px, int(max_iterations), int(min_iterations),
        float(confidence), int(seed) % (2**31), int(lo_rounds), R, t, v, bool(sprt),
    )
    mask = empty.copy()
    mask[idx] = mask_f
    pose = RSPose(R, t, v) if count >= min_inliers else None
    if pose is None:
        mask[:] = False
    return RansacResult(pose, mask, int(iters), time.perf_counter() - t0, int(n_hyp))
