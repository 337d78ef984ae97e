"""Geometric and discrete effects: the consistency fit of the real observations.

Under the hypothesis "effect E with parameters theta is the truth", the real observations were
made by the world ``E(theta)`` applied to the GPS/INS. The map is re-triangulated from the real map
observations with that world's true cameras and motion, and the real query observations (the
matches any method took as inliers, on the *fit* frames only) are reprojected through it; ``theta``
minimises the robust (Cauchy, scale ``loss_scale_px``) sum of squared pixel residuals of both sets:

    theta* = argmin sum_i rho(|xy_i - img_from_cam_theta(cam_from_world_theta(s_i) X_i(theta))|^2)

in raw pixels of the hypothesised camera (so that hypotheses that rescale the normalised
coordinates, focal length or distortion, compare fairly).

The fit is bounded to twice the effect's realistic range. The 90 % interval comes from a
frame-clustered sandwich covariance ``H^-1 (sum_f g_f g_f^T) H^-1`` of the robust objective
(observations of one frame are not independent), ``theta* +- 1.645 sigma``; for a vector effect
the interval is on its norm. A discrete effect (``rs_direction``) takes the code of least cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...sfm.triangulation import triangulate
from ..effects import EffectModel
from ..rundata import RunData
from ..twin import TwinWorld
from .base import Z90, Fit, FitContext, consistency_test, robust_cost

class ConsistencyProblem:
    """Residuals of the real observations under a hypothesised world (see module docstring)."""

    def __init__(self, run: RunData, fit_frames: list[int], max_map_obs: int = 40000, seed: int = 0):
        self.run = run
        self.frames = list(fit_frames)
        rng = np.random.default_rng(seed)
        # A subsample of whole tracks keeps the cost bounded on big maps.
        P = len(run.xyz)
        pts = np.arange(P)
        if len(run.obs_point) > max_map_obs:
            per = max(1, len(run.obs_point) // P)
            # At most every point: with short tracks (under 2 observations on average, or a
            # fractional mean length) max_map_obs // per can exceed the number of points.
            pts = rng.choice(P, size=min(P, max(100, max_map_obs // per)), replace=False)
        keep = np.isin(run.obs_point, pts)
        remap = np.full(P, -1)
        remap[np.unique(run.obs_point[keep])] = np.arange(len(np.unique(run.obs_point[keep])))
        self.map_point = remap[run.obs_point[keep]]
        self.map_frame = run.obs_frame[keep]
        self.map_xy = run.obs_xy[keep]
        self.n_points = int(self.map_point.max()) + 1 if len(self.map_point) else 0
        qp, qf, qxy = [], [], []
        for f in self.frames:
            q = run.queries[f]
            m = run.queries[f].inlier_union() & (remap[q.point] >= 0 if len(q.point) else np.zeros(0, bool))
            qp.append(remap[q.point[m]])
            qf.append(np.full(m.sum(), f))
            qxy.append(q.xy[m])
        self.q_point = np.concatenate(qp) if qp else np.zeros(0, int)
        self.q_frame = np.concatenate(qf) if qf else np.zeros(0, int)
        self.q_xy = np.concatenate(qxy) if qxy else np.zeros((0, 2))

    def rays(self, world: TwinWorld, frames, xy):
        """Per observation (``frames``, raw pixels ``xy``) under ``world``: ``cam_from_world`` at its
        own time, ``R`` (n,3,3), ``t`` (n,3), and its normalised undistorted ray (n,2)."""
        cam = world.true_camera
        s = cam.time_of_pixel(xy)
        R = np.empty((len(xy), 3, 3))
        t = np.empty((len(xy), 3))
        for f in np.unique(frames):
            sel = frames == f
            R[sel], t[sel] = world.true_motion[int(f)].cam_from_world(s[sel])
        return R, t, cam.undistort(xy)

    def residuals(self, world: TwinWorld) -> tuple[np.ndarray, np.ndarray]:
        """Pixel residual vector (2 per observation) and the frame of each residual pair."""
        if self.n_points == 0:
            return np.zeros(0), np.zeros(0, int)
        cam = world.true_camera
        R, t, xn = self.rays(world, self.map_frame, self.map_xy)
        X = triangulate(self.map_point, xn, R, t, self.n_points, iterations=3)
        out, frames = [], []
        for (Ro, to, xy, pt, fr) in ((R, t, self.map_xy, self.map_point, self.map_frame),
                                     (*self.rays(world, self.q_frame, self.q_xy)[:2], self.q_xy, self.q_point,
                                      self.q_frame)):
            Y = np.einsum("nij,nj->ni", Ro, X[pt]) + to
            # Raw-pixel residuals through the hypothesised (true) camera: comparable across hypotheses.
            r = cam.img_from_cam(Y) - xy
            r = np.where(np.isfinite(r), r, 50.0)
            out.append(r.ravel())
            frames.append(np.repeat(fr, 2))
        return np.concatenate(out), np.concatenate(frames)



def fd_jacobian(fun, theta, step, r=None):
    """Central differences of ``fun`` at ``theta``, one column per parameter (``step``: one step
    for all or one per parameter)."""
    steps = np.broadcast_to(np.asarray(step, float), (len(theta),))
    cols = []
    for k in range(len(theta)):
        d = np.zeros(len(theta))
        d[k] = steps[k]
        cols.append((fun(theta + d) - fun(theta - d)) / (2 * steps[k]))
    return np.stack(cols, axis=1)



def irls_gauss_newton(fun, x0, step, bound, scale, iterations: int = 12, rtol: float = 1e-6):
    """Minimise sum rho(r_i(theta)) (Cauchy) by iteratively reweighted Gauss-Newton with a backtracking step.

    Stops when a step lowers the cost by less than ``rtol`` of it: the fits converge in about three
    steps, and the later ones moved the cost by 1e-7 of itself (``theta`` by far less than its sd) at
    the price of half the residual evaluations."""
    theta = np.asarray(x0, dtype=float).copy()
    r = fun(theta)
    cost = float(robust_cost(r, scale).sum())
    for _ in range(iterations):
        cost_before = cost
        J = fd_jacobian(fun, theta, step)
        w = 1.0 / (1.0 + (r / scale) ** 2)
        H = (J * w[:, None]).T @ J
        g = (J * w[:, None]).T @ r
        try:
            delta = -np.linalg.solve(H + 1e-12 * np.trace(H) * np.eye(len(theta)), g)
        except np.linalg.LinAlgError:
            break
        improved = False
        for _ in range(6):
            cand = np.clip(theta + delta, -bound, bound)
            rc = fun(cand)
            cc = float(robust_cost(rc, scale).sum())
            if cc < cost:
                theta, r, cost, improved = cand, rc, cc, True
                break
            delta *= 0.5
        if not improved or np.all(np.abs(delta) < 1e-4 * np.asarray(step)) or cost_before - cost < rtol * cost_before:
            break
    return theta



@dataclass
class ConsistencyFit:
    """A consistency fit of a parameter vector: its value, the frame-clustered sandwich covariance,
    the Cauchy-weighted Jacobian's information ``H = J^T W J``, the Jacobian ``J`` and weights ``W``
    at the fit, the robust costs before (all parameters 0) and after, and whether it stopped at a
    search bound."""
    theta: np.ndarray
    cov: np.ndarray
    information: np.ndarray
    jacobian: np.ndarray
    weights: np.ndarray
    cost_before: float
    cost_after: float
    at_bound: bool


def consistency_fit(problem: ConsistencyProblem, world_of, n_params: int, step, bound, loss_scale_px: float,
                    x0=None) -> ConsistencyFit:
    """``theta* = argmin sum rho(r(world_of(theta)))`` over ``|theta_k| <= bound_k`` (module
    docstring) from ``x0`` (default 0), with the frame-clustered sandwich covariance
    ``H^-1 (sum_f g_f g_f^T) H^-1``, ``H = J^T W J``, ``g_f = sum_{i in f} W_i r_i J_i``; ``step``
    and ``bound``: one value for all parameters or one per parameter. Any forward model works: a
    world that applies several effects in sequence gives their joint fit."""
    def fun(theta):
        return problem.residuals(world_of(theta))[0]

    zero = np.zeros(n_params)
    c0 = float(robust_cost(fun(zero), loss_scale_px).sum())
    theta = irls_gauss_newton(fun, zero if x0 is None else np.asarray(x0, float), step, bound, loss_scale_px)
    r, frames = problem.residuals(world_of(theta))
    c1 = float(robust_cost(r, loss_scale_px).sum())
    J = fd_jacobian(fun, theta, step)
    wgt = 1.0 / (1.0 + (r / loss_scale_px) ** 2)      # IRLS weights of the Cauchy loss
    H = (J * wgt[:, None]).T @ J
    g_obs = J * (wgt * r)[:, None]
    B = np.zeros((n_params, n_params))
    for f in np.unique(frames):
        gf = g_obs[frames == f].sum(axis=0)
        B += np.outer(gf, gf)
    try:
        Hinv = np.linalg.inv(H)
        cov = Hinv @ B @ Hinv
    except np.linalg.LinAlgError:
        cov = np.full((n_params, n_params), np.inf)
    at_bound = bool(np.any(np.abs(theta) >= 0.99 * np.asarray(bound, float)))
    return ConsistencyFit(theta, cov, H, J, wgt, c0, c1, at_bound)


def search_step_and_bound(effect: EffectModel) -> tuple[float, float]:
    """The finite-difference step (1e-3 of the realistic maximum) and the search bound of an
    effect's parameters: twice its realistic range, beyond which the data cannot tell an effect
    from a reparametrisation of the map (e.g. a lever arm on a straight drive)."""
    hi = effect.realistic_range[1]
    return max(abs(hi), 1e-6) * 1e-3, 2.0 * hi


def fit_geometric(problem: ConsistencyProblem, effect: EffectModel, base: TwinWorld, ds, loss_scale_px: float,
                  rng_seed: int = 0) -> Fit:
    def world_of(theta):
        return effect.apply(base, np.asarray(theta, float), ds, np.random.default_rng(rng_seed))

    step, bound = search_step_and_bound(effect)
    cf = consistency_fit(problem, world_of, effect.n_params, step, bound, loss_scale_px)
    theta, cov, J, wgt = cf.theta, cf.cov, cf.jacobian, cf.weights
    mag = effect.magnitude(theta)
    u_dir = theta / np.linalg.norm(theta) if np.linalg.norm(theta) > 0 else np.eye(effect.n_params)[0]
    direction = np.sqrt(wgt) * (J @ u_dir)
    if effect.n_params == 1:
        sd = float(np.sqrt(max(cov[0, 0], 0.0)))
        interval = (mag - Z90 * sd, mag + Z90 * sd)
    else:
        u = theta / max(np.linalg.norm(theta), 1e-300)
        sd = float(np.sqrt(max(u @ cov @ u, 0.0)))
        interval = (max(0.0, mag - Z90 * sd), mag + Z90 * sd)
    return Fit(effect.name, theta, mag, interval, cf.cost_after / max(cf.cost_before, 1e-300), direction=direction,
               at_bound=cf.at_bound, note="fit at the search bound" if cf.at_bound else "", cov=cov)



def fit_discrete(problem: ConsistencyProblem, effect: EffectModel, base: TwinWorld, ds, loss_scale_px: float) -> Fit:
    costs = {}
    for code in (0.0, 1.0, 2.0):
        w = effect.apply(base, np.array([code]), ds, np.random.default_rng(0))
        costs[code] = float(robust_cost(problem.residuals(w)[0], loss_scale_px).sum())
    best = min(costs, key=costs.get)
    return Fit(effect.name, np.array([best]), best, (best, best), costs[best] / max(costs[0.0], 1e-300),
               note=f"robust costs by code: {costs}")



def frame_costs(problem: ConsistencyProblem, effect: EffectModel, base: TwinWorld, ds, theta,
                loss_scale_px: float, rng_seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Per frame ``f`` of ``problem``: the robust cost ``C_f(0)`` of its query observations (the map
    re-triangulated in each world) under the declared model and ``C_f(theta)`` under the fit."""
    zero = np.zeros(effect.n_params) if effect.kind != "discrete" else np.array([0.0])
    c0, c1 = (problem_frame_costs(problem, effect.apply(base, th, ds, np.random.default_rng(rng_seed)), loss_scale_px)
              for th in (zero, np.asarray(theta, float)))
    return c0, c1



def problem_frame_costs(problem: ConsistencyProblem, world: TwinWorld, loss_scale_px: float) -> np.ndarray:
    """Per frame of ``problem``: the robust cost of its query observations under ``world`` (the
    map re-triangulated in it)."""
    r, fr = problem.residuals(world)
    c = robust_cost(r, loss_scale_px)
    return np.array([c[fr == f].sum() for f in problem.frames])



def held_out_consistency(problem: ConsistencyProblem, effect: EffectModel, base: TwinWorld, ds, theta,
                         loss_scale_px: float, rng_seed: int = 0) -> tuple[float, float]:
    """Held-out test of a fit made on other frames: :func:`consistency_test` of the frame costs of
    ``problem``'s (held-out) frames. A fit that only absorbs the noise of its own frames gains nothing
    here."""
    if len(problem.frames) < 2 or problem.n_points == 0:
        return float("nan"), float("nan")
    return consistency_test(*frame_costs(problem, effect, base, ds, theta, loss_scale_px, rng_seed))


def fit_geometric_effect(ctx: FitContext, effect: EffectModel) -> Fit:
    """The registry's fitter of a geometric effect: :func:`fit_geometric` on the fit frames."""
    return fit_geometric(ctx.problem, effect, ctx.base, ctx.run.dataset, ctx.cfg.loss_scale_px)


def refit_geometric_effect(ctx: FitContext, problem: ConsistencyProblem, effect: EffectModel) -> Fit:
    """The same fit on the frames of ``problem`` (the other cross-fitting fold)."""
    return fit_geometric(problem, effect, ctx.base, ctx.run.dataset, ctx.cfg.loss_scale_px)


def fit_discrete_effect(ctx: FitContext, effect: EffectModel) -> Fit:
    """The registry's fitter of a discrete effect: :func:`fit_discrete` on the fit frames."""
    return fit_discrete(ctx.problem, effect, ctx.base, ctx.run.dataset, ctx.cfg.loss_scale_px)


def refit_discrete_effect(ctx: FitContext, problem: ConsistencyProblem, effect: EffectModel) -> Fit:
    """The same fit on the frames of ``problem`` (the other cross-fitting fold)."""
    return fit_discrete(problem, effect, ctx.base, ctx.run.dataset, ctx.cfg.loss_scale_px)
