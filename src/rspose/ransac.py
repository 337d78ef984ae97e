"""One LO-RANSAC driver over estimator parts, with MSAC scoring and Wald's SPRT; its rolling-shutter instance.

Estimator. The driver :func:`lo_ransac` takes an estimator's parts: the
sample size ``m``, the minimal solver (``SOLVER_TYPE``: up to
``max_solutions`` models ``(R, t, v)`` per sample), the count ``min_refit``
from which the local-optimisation refit (``REFIT_TYPE``: Gauss-Newton over an
inlier mask) is tried, and the solver's scratch buffer. An estimator is an
njit function binding its parts into the driver: :func:`_ransac_rs` (the
5-point rolling-shutter solver, paper III-C; :func:`ransac_rs`), :func:`_ransac_vdir`
(the 5-point solver with a known velocity direction, ``v = lam d``, :mod:`rspose.solvers.rs_vdir`;
``ransac_rs(..., velocity_direction=d)``) and :func:`rspose.gs._ransac_p3p` (P3P with ``s = 0``,
``v = 0``; :func:`rspose.gs.ransac_gs`).

Inliers. Correspondence ``i`` is an inlier of ``(R, t, v)`` when
``Y = R X_i + t - s_i v`` has ``Y3 > 0`` and ``|pi(Y) - x_i| < threshold``
(normalised units, ``threshold_px / focal_px``). Of the models of a sample the
one with the most inliers is kept, ties broken by the truncated squared error
(MSAC). Sampling is seeded.

Model check. A model whose velocity exceeds ``max_speed`` (``|v| > max_speed``, world units per
second; ``inf`` = no check), or whose rotation fails the attitude check ``att`` (a car tilted
beyond its bound, :mod:`rspose.attitude`; :data:`rspose.attitude.NO_ATTITUDE` = no check), is
discarded before it is scored, and a local-optimisation refit that fails either is not kept:
physically implausible models cannot win. Cheirality is part of the
inlier test at each observation's own scanline time (``Y3 > 0`` with ``Y`` at ``s_i``).

Local optimisation. Whenever a better model is found and it has at least
``min_refit`` inliers, up to ``lo_rounds`` refits (3 Gauss-Newton steps on its
inliers) are taken and kept while they score better; at the end up to 10
refits of 5 steps each polish the model while its score improves (count up,
or cost down by more than ``1e-12`` relative).

Early rejection. Points are scored in a fixed random order; a model is
dropped as soon as (a) it cannot reach the best count even if every remaining
point is an inlier, or (b) Wald's SPRT (Matas & Chum, ICCV 2005) decides it
is bad: with ``eps`` the best model's inlier ratio and ``delta`` the
probability that a point is consistent with a bad model, the log likelihood
ratio gains ``log(delta / eps)`` per inlier and ``log((1 - delta) / (1 -
eps))`` per other point; the model is rejected once it exceeds ``log A``,
``A = SPRT_A``, so a good model (inlier ratio >= ``eps``) is falsely rejected
with probability ``alpha <= 1 / A``. ``delta`` is the running mean of the
inlier fraction, over the points scored, of every model that did not become the
best (``SPRT_DELTA0`` counted as one model), clipped below at
``SPRT_DELTA_MIN``. While ``delta >= SPRT_DELTA_MAX_FRAC eps`` (or there is no
model yet) the test is skipped and the rate rule is used: after ``k >= 50``
points (every 16th), a count below ``e - 4 sqrt(e) - 4``, ``e = best_count k /
n``, rejects. With ``sprt=False`` only the rate rule is used. ``eps`` and
``delta`` are fixed within one sample's models.

Stopping. With ``w`` the best inlier ratio, ``P = w^m``, ``k_0`` samples scored
without the SPRT and ``k_1`` with it, sampling stops once ``(1 - P)^k_0 (1 -
P (1 - 1 / A))^k_1 < 1 - confidence`` (after ``min_iterations``); without the
SPRT once ``(1 - w^m)^k < 1 - confidence``. ``max_iterations`` caps ``k``.

Design notes and measurements (the choice of ``A``, timings): docs/ransac.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numba import njit, types

from .attitude import Attitude, attitude_array
from .model import RSPose
from .solvers import _rs_kernel as K
from .solvers.refit_rs import gauss_newton_rs
from .solvers.refit_vdir import gauss_newton_vdir
from .solvers.rs_vdir import MAX_SOLUTIONS as VDIR_MAX_SOLUTIONS
from .solvers.rs_vdir import SAMPLE_SIZE as VDIR_SAMPLE_SIZE
from .solvers.rs_vdir import rs_vdir_solve
from .solvers.rs import degenerate_points

SPRT_A = 100.0          # SPRT decision threshold: a good model is falsely rejected with probability <= 1 / A
SPRT_DELTA0 = 0.01      # initial probability that a point is consistent with a bad model
SPRT_DELTA_MIN = 1e-4
SPRT_DELTA_MAX_FRAC = 0.9  # the test is skipped while delta >= this fraction of eps

# Numba signatures of the estimator parts (each part is compiled with it, which checks the interface).
_F1 = types.float64[::1]
_F2 = types.float64[:, ::1]
_F3 = types.float64[:, :, ::1]
SOLVER_TYPE = types.int64(_F2, _F2, _F1, _F3, _F2, _F2, _F1)
"""``solve(xs, Xs, ss, Rs, ts, vs, work) -> n``: the models of one sample into ``Rs[:n], ts[:n], vs[:n]``."""
REFIT_TYPE = types.none(_F2, _F2, _F1, types.boolean[::1], _F2, _F1, _F1, types.int64, _F1)
"""``refit(x, X, s, mask, R, t, v, iters, work)``: ``iters`` Gauss-Newton steps over ``mask``, in place
(``work``: the solver's buffer, which may hold the estimator's constants)."""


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
def _required_iterations(w, m, confidence, max_iter):
    """Smallest ``k`` with ``(1 - w^m)^k < 1 - confidence``, capped at ``max_iter``."""
    if w <= 0.0:
        return max_iter
    p = w**m
    if p >= 1.0:
        return 1
    denom = np.log1p(-p)
    if denom == 0.0:
        return max_iter
    k = np.log(1.0 - confidence) / denom
    if not np.isfinite(k) or k > max_iter:
        return max_iter
    return int(np.ceil(k))


@njit(inline="always", error_model="numpy")
def _upright(R, att):
    """The attitude check (:mod:`rspose.attitude`): ``(R u_w) . u_c >= cos(max_tilt)``, ``att = (u_w, u_c, cos)``."""
    c = 0.0
    for i in range(3):
        c += (R[i, 0] * att[0] + R[i, 1] * att[1] + R[i, 2] * att[2]) * att[3 + i]
    return c >= att[6]


@njit(inline="always", error_model="numpy")
def _lo_step(refit, x, X, s, thr2, mask, bestR, bestt, bestv, best_count, best_cost, iters, bail_count, rel_gain,
             max_speed2, work, att):
    """One local-optimisation step: ``refit`` on the best model's inliers, kept if it scores better.

    Better: more inliers, or as many with a cost below ``best_cost - rel_gain |best_cost|``; a refit
    with ``|v|^2 > max_speed2`` or failing the attitude check ``att`` is not kept.
    Returns (accepted, best_count, best_cost); the best model is updated in place when accepted.
    """
    _inlier_mask(x, X, s, bestR, bestt, bestv, thr2, mask)
    Rl = bestR.copy()
    tl = bestt.copy()
    vl = bestv.copy()
    refit(x, X, s, mask, Rl, tl, vl, iters, work)
    if vl[0] * vl[0] + vl[1] * vl[1] + vl[2] * vl[2] > max_speed2 or not _upright(Rl, att):
        return False, best_count, best_cost
    c, cost = _score(x, X, s, Rl, tl, vl, thr2, bail_count)
    if c > best_count or (c == best_count and cost < best_cost - rel_gain * abs(best_cost)):
        bestR[:, :] = Rl
        bestt[:] = tl
        bestv[:] = vl
        return True, c, cost
    return False, best_count, best_cost


@njit(inline="always", error_model="numpy")
def lo_ransac(x, X, s, thr, max_iter, min_iter, confidence, seed, lo_rounds, bestR, bestt, bestv, sprt,
              sample_size, max_solutions, min_refit, work, solve, refit, max_speed, att):
    """The driver (module docstring). Returns ``(best_count, iterations, hypotheses, inlier mask)``;
    the best model is written into ``bestR, bestt, bestv``. The points must be in random order.

    ``solve`` (``SOLVER_TYPE``) and ``refit`` (``REFIT_TYPE``) are njit functions; the driver is inlined
    into each estimator's binding, which calls them directly and is cached on its own. ``max_speed``
    and ``att``: the model check (module docstring; ``inf`` and ``NO_ATTITUDE`` = none)."""
    np.random.seed(seed)
    n = x.shape[0]
    thr2 = thr * thr
    max_speed2 = max_speed * max_speed
    m = sample_size
    Rs = np.empty((max_solutions, 3, 3))
    ts = np.empty((max_solutions, 3))
    vs = np.zeros((max_solutions, 3))     # solvers without a velocity leave it zero
    idx = np.empty(m, dtype=np.int64)
    xs = np.empty((m, 2))
    Xs = np.empty((m, 3))
    ss = np.empty(m)
    best_count = 0
    best_cost = np.inf
    mask = np.zeros(n, dtype=np.bool_)
    required = max_iter
    it = 0
    n_hyp = 0
    # SPRT state: delta estimate, samples scored without / with the test.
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
            if it >= min_iter and _log_miss(best_count / n, m, k_plain, k_sprt) <= log_eta:
                break
        elif it >= max(required, min_iter):
            break
        it += 1
        _sample(n, idx, m)
        for j in range(m):
            xs[j, 0] = x[idx[j], 0]
            xs[j, 1] = x[idx[j], 1]
            Xs[j, 0] = X[idx[j], 0]
            Xs[j, 1] = X[idx[j], 1]
            Xs[j, 2] = X[idx[j], 2]
            ss[j] = s[idx[j]]
        nsol = solve(xs, Xs, ss, Rs, ts, vs, work)
        improved = False
        use, log_in, log_out = _sprt_design(best_count, n, delta)
        if use and sprt:
            k_sprt += 1
        else:
            k_plain += 1
        for q in range(nsol):
            n_hyp += 1
            if vs[q, 0] * vs[q, 0] + vs[q, 1] * vs[q, 1] + vs[q, 2] * vs[q, 2] > max_speed2 \
                    or not _upright(Rs[q], att):
                continue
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
        if improved and lo_rounds > 0 and best_count >= min_refit:
            for _ in range(lo_rounds):
                ok, best_count, best_cost = _lo_step(refit, x, X, s, thr2, mask, bestR, bestt, bestv, best_count,
                                                     best_cost, 3, best_count, 0.0, max_speed2, work, att)
                if not ok:
                    break
        if improved:
            required = _required_iterations(best_count / n, m, confidence, max_iter)
    if best_count >= min_refit and lo_rounds > 0:
        # Final polish: iterate inlier set <-> refit until the score stops improving.
        for _ in range(10):
            ok, best_count, best_cost = _lo_step(refit, x, X, s, thr2, mask, bestR, bestt, bestv, best_count,
                                                 best_cost, 5, 0, 1e-12, max_speed2, work, att)
            if not ok:
                break
    if best_count > 0:
        _inlier_mask(x, X, s, bestR, bestt, bestv, thr2, mask)
    return best_count, it, n_hyp, mask


# --- the rolling-shutter estimator: 5-point solver (rspose.solvers.rs), Gauss-Newton on (R, t, v) ---

@njit(SOLVER_TYPE, cache=True, error_model="numpy")
def _rs_solve(xs, Xs, ss, Rs, ts, vs, work):
    """The 5-point rolling-shutter minimal solver (:func:`rspose.solvers._rs_kernel.solve_minimal`)."""
    return K.solve_minimal(xs, Xs, ss, Rs, ts, vs)


@njit(REFIT_TYPE, cache=True, error_model="numpy")
def _rs_refit(x, X, s, mask, R, t, v, iters, work):
    """Gauss-Newton on ``(R, t, v)`` (:func:`rspose.solvers.refit_rs.gauss_newton_rs`)."""
    gauss_newton_rs(x, X, s, mask, R, t, v, iters)


SAMPLE_SIZE = 5
MIN_REFIT = 6


@njit(cache=True, error_model="numpy")
def _ransac_rs(x, X, s, thr, max_iter, min_iter, confidence, seed, lo_rounds, bestR, bestt, bestv, sprt,
               max_speed, att):
    """:func:`lo_ransac` with the rolling-shutter parts bound (5 points, up to 8 models, refit from 6)."""
    return lo_ransac(x, X, s, thr, max_iter, min_iter, confidence, seed, lo_rounds, bestR, bestt, bestv, sprt,
                     SAMPLE_SIZE, K.MAX_SOLUTIONS, MIN_REFIT, np.empty(1), _rs_solve, _rs_refit, max_speed, att)


# --- the known-direction estimator: 5-point solver of (R, t, lam) (rspose.solvers.rs_vdir), v = lam d ---

@njit(SOLVER_TYPE, cache=True, error_model="numpy")
def _vdir_solve(xs, Xs, ss, Rs, ts, vs, work):
    """The 5-point solver with the velocity along ``work[0:3]`` (:func:`rspose.solvers.rs_vdir.rs_vdir_solve`)."""
    return rs_vdir_solve(xs, Xs, ss, work[0:3], Rs, ts, vs)


@njit(REFIT_TYPE, cache=True, error_model="numpy")
def _vdir_refit(x, X, s, mask, R, t, v, iters, work):
    """Gauss-Newton on ``(R, t, lam)`` with ``v = lam work[0:3]`` (:func:`rspose.solvers.refit_vdir.gauss_newton_vdir`)."""
    gauss_newton_vdir(x, X, s, mask, R, t, v, iters, work[0:3])


VDIR_MIN_REFIT = 6


@njit(cache=True, error_model="numpy")
def _ransac_vdir(x, X, s, thr, max_iter, min_iter, confidence, seed, lo_rounds, bestR, bestt, bestv, sprt,
                 max_speed, att, d):
    """:func:`lo_ransac` with the known-direction parts bound (5 points, up to 4 models, refit from 6;
    the direction ``d`` travels in the solver's buffer)."""
    work = np.empty(3)
    work[:] = d
    return lo_ransac(x, X, s, thr, max_iter, min_iter, confidence, seed, lo_rounds, bestR, bestt, bestv, sprt,
                     VDIR_SAMPLE_SIZE, VDIR_MAX_SOLUTIONS, VDIR_MIN_REFIT, work, _vdir_solve, _vdir_refit, max_speed,
                     att)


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
    max_speed_mps: float = np.inf,
    velocity_direction: np.ndarray | None = None,
    attitude: Attitude | None = None,
) -> RansacResult:
    """Robust (R, t, v) from correspondences: normalised ``x`` (n,2), world ``X`` (n,3), times ``s`` (n,).

    Returns ``pose=None`` (and an all-False mask) when fewer than 5
    correspondences are given or no model reaches ``min_inliers``. ``sprt``:
    early rejection by Wald's SPRT and the matching stopping rule (module
    docstring); ``False`` restores the previous scoring exactly. ``max_speed_mps``: candidate
    models with ``|v|`` above it are discarded before scoring (the model check; ``inf`` = none).
    ``velocity_direction``: ``d`` (3,) in the camera frame: the model is ``v = lam d``, estimated with
    the known-direction solver (:mod:`rspose.solvers.rs_vdir`) and its refit; None: ``v`` free.
    ``attitude`` (:class:`rspose.attitude.Attitude`): candidate models that tilt the car beyond its
    bound are discarded before scoring too; None: no attitude check.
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
    args = (x[idx], X[idx], s[idx], threshold_px / focal_px, int(max_iterations), int(min_iterations),
            float(confidence), int(seed) % (2**31), int(lo_rounds), R, t, v, bool(sprt), float(max_speed_mps),
            attitude_array(attitude))
    if velocity_direction is None:
        count, iters, n_hyp, mask_f = _ransac_rs(*args)
    else:
        d = np.asarray(velocity_direction, dtype=float).reshape(3)
        if not np.linalg.norm(d) > 0:
            raise ValueError("velocity_direction must be a nonzero 3-vector")
        count, iters, n_hyp, mask_f = _ransac_vdir(*args, np.ascontiguousarray(d / np.linalg.norm(d)))
    mask = empty.copy()
    mask[idx] = mask_f
    pose = RSPose(R, t, v) if count >= min_inliers else None
    if pose is None:
        mask[:] = False
    return RansacResult(pose, mask, int(iters), time.perf_counter() - t0, int(n_hyp))
