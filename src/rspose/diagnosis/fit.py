"""Fitting an effect's magnitude from the real data.

Geometric and discrete effects: under the hypothesis "effect E with
parameters theta is the truth", the real observations were made by the world
``E(theta)`` applied to the GPS/INS. The map is re-triangulated from the real
map observations with that world's true cameras and motion, and the real
query observations (the matches any method took as inliers, on the *fit*
frames only) are reprojected through it; ``theta`` minimises the robust
(Cauchy, scale ``loss_scale_px``) sum of squared pixel residuals of both sets:

    theta* = argmin sum_i rho(|xy_i - img_from_cam_theta(cam_from_world_theta(s_i) X_i(theta))|^2)

in raw pixels of the hypothesised camera (so that hypotheses that rescale
the normalised coordinates, focal length or distortion, compare fairly).

The fit is bounded to twice the effect's realistic range. The 90 % interval comes from a frame-clustered sandwich covariance
``H^-1 (sum_f g_f g_f^T) H^-1`` of the robust objective (observations of one
frame are not independent), ``theta* +- 1.645 sigma``; for a vector effect the
interval is on its norm.

Per-frame motion effects (``angular_velocity``, ``acceleration``) are read off
the GPS/INS: per frame, the rate (or acceleration) over the readout minus the
constant-velocity rate of a +-window fit; the magnitude is their RMS, the
interval a bootstrap over frames. Their held-out test asks whether the images
agree with that recording: the robust cost of the query observations under the
twin's constant-velocity motion against the cost under the constant-velocity
motion plus each frame's recorded excess (:func:`motion_frame_costs`), every
query frame held out (nothing is fitted to the images).

Noise effects: ``image_noise`` from the ratio rho of the median per-frame RMS
refined inlier residual, real over twin (nominal noise): independent noises add
in quadrature in the mean square, so the extra keypoint noise is
``f = sigma0 sqrt(rho^2 - 1)`` px per axis (``sigma0 = nominal_noise_px``) and
the magnitude the detector response's inverse of ``f``
(:func:`.effects.image_noise_grey`); ``motion_blur`` from the excess of the
residual variance along the image motion over the variance across it, matched
to twin runs with the measured blur law (:mod:`.blur`, :func:`fit_motion_blur`);
``ins_noise`` from the scatter of the refined camera centres around the
GPS/INS (about their mean, which a lever arm would shift), net of the twin's
own scatter.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..geometry import so3_log
from ..sfm.triangulation import triangulate
from .effects import CATALOGUE, DEFAULT_EXPONENT as DEFAULT_IMAGE_NOISE_EXPONENT, EffectModel, image_noise_grey
from .rundata import RunData
from .stats import _residual_rms
from .twin import TwinWorld, ins_world, nominal_world, per_frame_excess_vectors, smooth_motion

Z90 = 1.6448536269514722


@dataclass
class Fit:
    name: str
    theta: np.ndarray
    magnitude: float
    interval: tuple[float, float]
    cost_ratio: float = 1.0          # robust cost after / before (geometric effects)
    note: str = ""
    direction: np.ndarray | None = None  # weighted residual change along the fit (geometric effects)
    at_bound: bool = False               # the fit stopped at the search bound (a model mismatch)
    held_gain: float = float("nan")      # held-out robust cost reduction, relative (geometric, discrete, per-frame)
    held_z: float = float("nan")         # ... its frame-level t statistic
    held_folds: tuple | None = None      # the t of each cross-fitting fold alone (fit half -> held half, reverse)
    attenuation: float = 1.0             # bootstrap attenuation removed from the magnitude (:mod:`.bias`)
    detection_interval: tuple | None = None  # the raw statistic's interval, when the magnitude's is an inverted response

    def identifiable(self, realistic_max: float) -> bool:
        """The data pin the magnitude down: a finite 90 % interval no wider than twice the realistic
        maximum, and a fit inside the search bounds."""
        lo, hi = self.interval
        return bool(np.isfinite(lo) and np.isfinite(hi) and (hi - lo) <= 2.0 * realistic_max and not self.at_bound)

    def significant(self) -> bool:
        """The 90 % interval excludes zero: that of the raw statistic when there is one
        (``detection_interval``: presence is tested on the statistic; the bias-corrected magnitude's
        interval maps the statistic's spread through a response that is flat near zero)."""
        lo, hi = self.detection_interval or self.interval
        return bool((lo > 0 and hi > 0) or (lo < 0 and hi < 0))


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

    def _poses(self, world: TwinWorld, frames, xy):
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
        R, t, xn = self._poses(world, self.map_frame, self.map_xy)
        X = triangulate(self.map_point, xn, R, t, self.n_points, iterations=3)
        out, frames = [], []
        for (Ro, to, xy, pt, fr) in ((R, t, self.map_xy, self.map_point, self.map_frame),
                                     (*self._poses(world, self.q_frame, self.q_xy)[:2], self.q_xy, self.q_point,
                                      self.q_frame)):
            Y = np.einsum("nij,nj->ni", Ro, X[pt]) + to
            # Raw-pixel residuals through the hypothesised (true) camera: comparable across hypotheses.
            r = cam.img_from_cam(Y) - xy
            r = np.where(np.isfinite(r), r, 50.0)
            out.append(r.ravel())
            frames.append(np.repeat(fr, 2))
        return np.concatenate(out), np.concatenate(frames)


def _robust_cost(r: np.ndarray, scale: float) -> np.ndarray:
    return scale**2 * np.log1p((r / scale) ** 2)


def _fd_jacobian(fun, theta, step, r=None):
    cols = []
    for k in range(len(theta)):
        d = np.zeros(len(theta))
        d[k] = step
        cols.append((fun(theta + d) - fun(theta - d)) / (2 * step))
    return np.stack(cols, axis=1)


def _irls_gauss_newton(fun, x0, step, bound, scale, iterations: int = 12, rtol: float = 1e-6):
    """Minimise sum rho(r_i(theta)) (Cauchy) by iteratively reweighted Gauss-Newton with a backtracking step.

    Stops when a step lowers the cost by less than ``rtol`` of it: the fits converge in about three
    steps, and the later ones moved the cost by 1e-7 of itself (``theta`` by far less than its sd) at
    the price of half the residual evaluations."""
    theta = np.asarray(x0, dtype=float).copy()
    r = fun(theta)
    cost = float(_robust_cost(r, scale).sum())
    for _ in range(iterations):
        cost_before = cost
        J = _fd_jacobian(fun, theta, step)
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
            cc = float(_robust_cost(rc, scale).sum())
            if cc < cost:
                theta, r, cost, improved = cand, rc, cc, True
                break
            delta *= 0.5
        if not improved or np.max(np.abs(delta)) < 1e-4 * step or cost_before - cost < rtol * cost_before:
            break
    return theta


def fit_geometric(problem: ConsistencyProblem, effect: EffectModel, base: TwinWorld, ds, loss_scale_px: float,
                  rng_seed: int = 0) -> Fit:
    def world_of(theta):
        return effect.apply(base, np.asarray(theta, float), ds, np.random.default_rng(rng_seed))

    def fun(theta):
        return problem.residuals(world_of(theta))[0]

    x0 = np.zeros(effect.n_params)
    r0 = fun(x0)
    c0 = float(_robust_cost(r0, loss_scale_px).sum())
    lo, hi = effect.realistic_range
    step = max(abs(hi), 1e-6) * 1e-3
    # Bounded to twice the realistic range: beyond it the data cannot tell an effect from a
    # reparametrisation of the map (e.g. a lever arm on a straight drive).
    bound = 2.0 * hi
    theta = _irls_gauss_newton(fun, x0, step, bound, loss_scale_px)
    r, frames = problem.residuals(world_of(theta))
    c1 = float(_robust_cost(r, loss_scale_px).sum())
    # Frame-clustered sandwich covariance of theta.
    J = np.empty((len(r), effect.n_params))
    for k in range(effect.n_params):
        d = np.zeros(effect.n_params)
        d[k] = step
        J[:, k] = (fun(theta + d) - fun(theta - d)) / (2 * step)
    wgt = 1.0 / (1.0 + (r / loss_scale_px) ** 2)      # IRLS weights of the Cauchy loss
    H = (J * wgt[:, None]).T @ J
    g_obs = J * (wgt * r)[:, None]
    B = np.zeros((effect.n_params, effect.n_params))
    for f in np.unique(frames):
        gf = g_obs[frames == f].sum(axis=0)
        B += np.outer(gf, gf)
    try:
        Hinv = np.linalg.inv(H)
        cov = Hinv @ B @ Hinv
    except np.linalg.LinAlgError:
        cov = np.full((effect.n_params, effect.n_params), np.inf)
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
    at_bound = bool(np.any(np.abs(theta) >= 0.99 * bound))
    return Fit(effect.name, theta, mag, interval, c1 / max(c0, 1e-300), direction=direction, at_bound=at_bound,
               note="fit at the search bound" if at_bound else "")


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
    c = _robust_cost(r, loss_scale_px)
    return np.array([c[fr == f].sum() for f in problem.frames])


def consistency_test(c0: np.ndarray, c1: np.ndarray) -> tuple[float, float]:
    """Held-out evidence from per-frame costs before (``c0``) and after (``c1``) the fit:
    ``d_f = c0_f - c1_f``, ``g_f = d_f / c0_f``; the relative gain ``sum d_f / sum c0_f`` and the
    t statistic ``mean(g) / (sd(g) / sqrt(n))`` over the frames (observations of one frame are not
    independent; frames nearly are). NaN with fewer than two frames."""
    c0, c1 = np.asarray(c0, float), np.asarray(c1, float)
    if len(c0) < 2:
        return float("nan"), float("nan")
    gain = float((c0 - c1).sum() / max(c0.sum(), 1e-300))
    g = (c0 - c1) / np.maximum(c0, 1e-300)      # per-frame relative gains: comparable across frames
    sd = float(np.std(g, ddof=1))
    z = float(np.mean(g) / (sd / np.sqrt(len(g)))) if sd > 0 else (np.inf if np.mean(g) > 0 else 0.0)
    return gain, z


def held_out_consistency(problem: ConsistencyProblem, effect: EffectModel, base: TwinWorld, ds, theta,
                         loss_scale_px: float, rng_seed: int = 0) -> tuple[float, float]:
    """Held-out test of a fit made on other frames: :func:`consistency_test` of the frame costs of
    ``problem``'s (held-out) frames. A fit that only absorbs the noise of its own frames gains nothing
    here."""
    if len(problem.frames) < 2 or problem.n_points == 0:
        return float("nan"), float("nan")
    return consistency_test(*frame_costs(problem, effect, base, ds, theta, loss_scale_px, rng_seed))


def correlation(a: Fit, b: Fit) -> float | None:
    """Correlation of two geometric fits: |cos| of their residual directions (1 = indistinguishable)."""
    if a.direction is None or b.direction is None or len(a.direction) != len(b.direction):
        return None
    na, nb = np.linalg.norm(a.direction), np.linalg.norm(b.direction)
    if na == 0 or nb == 0:
        return None
    return float(abs(a.direction @ b.direction) / (na * nb))


def fit_discrete(problem: ConsistencyProblem, effect: EffectModel, base: TwinWorld, ds, loss_scale_px: float) -> Fit:
    costs = {}
    for code in (0.0, 1.0, 2.0):
        w = effect.apply(base, np.array([code]), ds, np.random.default_rng(0))
        costs[code] = float(_robust_cost(problem.residuals(w)[0], loss_scale_px).sum())
    best = min(costs, key=costs.get)
    return Fit(effect.name, np.array([best]), best, (best, best), costs[best] / max(costs[0.0], 1e-300),
               note=f"robust costs by code: {costs}")


def per_frame_excess(ds, frames: list[int], window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per frame: |angular rate over the readout - window rate| and the forward acceleration excess
    (:func:`per_frame_excess_vectors`)."""
    rates, accels = per_frame_excess_vectors(ds, frames, window_s)
    return np.linalg.norm(rates, axis=1), accels


def recorded_motion_world(ds, name: str, noise_px: float, window_s: float, noise_dof: float = float("inf")) -> TwinWorld:
    """The hypothesis "the motion the GPS/INS records beyond constant velocity is real", for one
    per-frame effect: every frame's true (and reported) motion is the twin's constant-velocity
    motion plus that frame's recorded excess (:func:`per_frame_excess_vectors`): for
    ``angular_velocity`` an extra rate ``w_f`` about the GPS/INS origin (a shake turns the vehicle),
    for ``acceleration`` an extra ``0.5 a_f tau^2`` along the body x axis."""
    base = nominal_world(ds, noise_px, window_s, noise_dof)
    frames = [int(f) for f in ds.frame_ids]
    rates, accels = per_frame_excess_vectors(ds, frames, window_s)
    centre = np.asarray(ds.cam_from_ins[1], float)
    R_ci = np.asarray(ds.cam_from_ins[0], float)
    motion = {}
    for f, w, a in zip(frames, rates, accels):
        m = base.true_motion[f]
        if name == "angular_velocity":
            motion[f] = m.shifted(extra_rate=w, rate_centre=centre)
        elif name == "acceleration":
            motion[f] = m.shifted(extra_accel=R_ci @ np.array([a, 0.0, 0.0]))
        else:
            raise ValueError(f"{name!r} is not a per-frame motion effect")
    return base.with_changes(true_motion=motion, reported_motion=dict(motion), label=f"recorded {name}")


def motion_frame_costs(problem: "ConsistencyProblem", names, ds, noise_px: float, window_s: float,
                       loss_scale_px: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per frame of ``problem``: the robust cost of its query observations under the twin's
    constant-velocity motion (``C_f(0)``, computed once) and, for each per-frame effect of ``names``,
    under the motion the GPS/INS records for it (``C_f(1)``, :func:`recorded_motion_world`), the
    map re-triangulated in each."""
    c0 = problem_frame_costs(problem, nominal_world(ds, noise_px, window_s), loss_scale_px)
    return c0, {n: problem_frame_costs(problem, recorded_motion_world(ds, n, noise_px, window_s), loss_scale_px)
                for n in names}


def _bootstrap_rms(x: np.ndarray, rng: np.random.Generator, n: int = 400) -> tuple[float, tuple[float, float]]:
    x = np.asarray(x, float)
    rms = float(np.sqrt(np.mean(x**2))) if len(x) else 0.0
    if len(x) < 2:
        return rms, (rms, rms)
    bs = np.sqrt(np.mean(rng.choice(x, size=(n, len(x))) ** 2, axis=1))
    return rms, (float(np.quantile(bs, 0.05)), float(np.quantile(bs, 0.95)))


def fit_per_frame(name: str, ds, frames: list[int], window_s: float, seed: int = 0) -> Fit:
    rates, accels = per_frame_excess(ds, frames, window_s)
    rng = np.random.default_rng(seed)
    x = rates if name == "angular_velocity" else accels
    mag, iv = _bootstrap_rms(x, rng)
    return Fit(name, np.array([mag]), mag, iv)


def inlier_residuals(run: RunData, frames: list[int], method: str = "rs_refined"):
    """Residual vectors (px) of the real refined poses on their inliers, with the image flow direction."""
    cam = run.dataset.camera
    res, flow = [], []
    for f in frames:
        q = run.queries[f]
        p = q.poses.get(method)
        if p is None or not q.inliers[method].any():
            continue
        m = q.inliers[method]
        xy = q.xy[m]
        X = run.xyz[q.point[m]]
        s = cam.time_of_pixel(xy)
        Y = p.transform(X, s)
        r = cam.focal_px * (Y[:, :2] / Y[:, 2:3] - cam.undistort(xy))
        # Image motion direction from the estimated velocity (finite difference of the projection).
        h = 1e-3
        Y2 = p.transform(X, s + h)
        fl = cam.focal_px * (Y2[:, :2] / Y2[:, 2:3] - Y[:, :2] / Y[:, 2:3]) / h
        res.append(r)
        flow.append(fl)
    if not res:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(res), np.concatenate(flow)


def residual_excess_px(real_rms_px, twin_rms_px, nominal_px: float) -> tuple[float, float]:
    """(rho, f): rho the ratio of the median per-frame RMS residuals, real over nominal twin (NaN
    frames dropped), and ``f = nominal_px sqrt(max(rho^2 - 1, 0))`` the extra keypoint noise it
    implies, px per axis (independent noises add in the mean square)."""
    r = np.asarray(real_rms_px, float)
    t = np.asarray(twin_rms_px, float)
    rho = float(np.median(r[np.isfinite(r)]) / np.median(t[np.isfinite(t)]))
    return rho, float(nominal_px * np.sqrt(max(rho**2 - 1.0, 0.0)))


def fit_image_noise(run: RunData, frames: list[int], twin_rms_px: np.ndarray, nominal_px: float,
                    params: dict | None = None, n_boot: int = 400) -> Fit:
    """Extra sensor noise (grey levels) from the per-frame RMS refined inlier residuals of the real
    run on ``frames`` against the twin's (``twin_rms_px``, nominal noise; see the module docstring).

    Presence is tested on the 5-95 % bootstrap interval over the real and the twin frames
    (``detection_interval``). The reported interval adds, in log space, the drive-to-drive scatter
    of the detector response about its power law (``image_noise_calibration_log_sd``, sd of log f,
    which is ``1 / p`` times larger in log g): a flat response (p ~ 0.35) turns a 9 % scatter in
    the residuals into 25 % in grey levels."""
    real = np.array([_residual_rms(run, f, "rs_refined") for f in frames], float)
    real = real[np.isfinite(real)]
    twin = np.asarray(twin_rms_px, float)
    twin = twin[np.isfinite(twin)]
    if len(real) < 2 or len(twin) < 2:
        return Fit("image_noise", np.array([0.0]), 0.0, (0.0, 0.0), note="too few localised frames")

    def grey(r, t):
        return float(image_noise_grey(residual_excess_px(r, t, nominal_px)[1], params))

    g = grey(real, twin)
    rng = np.random.default_rng(0)
    bs = np.array([grey(rng.choice(real, len(real)), rng.choice(twin, len(twin))) for _ in range(n_boot)])
    lo, hi = float(np.quantile(bs, 0.05)), float(np.quantile(bs, 0.95))
    note = f"residual RMS ratio real/twin {residual_excess_px(real, twin, nominal_px)[0]:.3f}"
    if g <= 0 or lo <= 0:
        return Fit("image_noise", np.array([g]), g, (0.0, hi), note=note, detection_interval=(lo, hi))
    p = params or {}
    cal = Z90 * float(p.get("image_noise_calibration_log_sd", 0.0)) / float(
        p.get("image_noise_exponent", DEFAULT_IMAGE_NOISE_EXPONENT))
    wide = (g * np.exp(-np.hypot(np.log(g / lo), cal)), g * np.exp(np.hypot(np.log(hi / g), cal)))
    return Fit("image_noise", np.array([g]), g, (float(wide[0]), float(wide[1])), note=note,
               detection_interval=(lo, hi))


# The motion-blur fit's twin runs: exposures that blur a feature at the median image speed of the real
# inliers over these lengths (px).
BLUR_TWIN_LENGTHS_PX = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)


class BlurAnisotropy(NamedTuple):
    """:func:`blur_anisotropy` of one run: the speed-bin edges (px/s), the per-bin mean of
    ``a^2 - c^2`` and count, the per-observation values and bin indices (-1: outside every bin), and
    the median image speed of all the inliers."""
    edges: np.ndarray
    mean: np.ndarray
    count: np.ndarray
    excess: np.ndarray
    bin: np.ndarray
    median_speed: float


def blur_anisotropy(run: RunData, frames: list[int], edges: np.ndarray | None = None,
                    n_bins: int = 6) -> BlurAnisotropy:
    """The statistic the motion-blur fit matches: per bin of image speed ``|u|`` (px/s), the mean of
    ``a^2 - c^2`` over the refined inliers of ``frames``, ``a`` and ``c`` their residual components
    along and across ``u`` (isotropic noise adds nothing to it; noise along the image motion does).
    The bins are the quantiles of the speeds above 1 px/s unless ``edges`` are given."""
    r, fl = inlier_residuals(run, frames)
    sp = np.linalg.norm(fl, axis=1)
    ok = sp > 1.0
    d = fl[ok] / sp[ok, None]
    along = np.einsum("ni,ni->n", r[ok], d)
    across = d[:, 0] * r[ok, 1] - d[:, 1] * r[ok, 0]
    e, v = along**2 - across**2, sp[ok]
    if edges is None:
        edges = np.quantile(v, np.linspace(0.0, 1.0, n_bins + 1)) if len(v) else np.zeros(n_bins + 1)
        edges[-1] = np.inf
    b = np.searchsorted(edges, v, side="right") - 1
    b[(b < 0) | (b >= len(edges) - 1)] = -1
    k = len(edges) - 1
    count = np.bincount(b[b >= 0], minlength=k).astype(float)
    total = np.bincount(b[b >= 0], weights=e[b >= 0], minlength=k)
    mean = np.where(count > 0, total / np.maximum(count, 1.0), np.nan)
    return BlurAnisotropy(edges, mean, count, e, b, float(np.median(sp)) if len(sp) else np.nan)


def fit_motion_blur(run: RunData, frames: list[int], blur_twin=None, n_boot: int = 200,
                    lengths_px=BLUR_TWIN_LENGTHS_PX) -> Fit:
    """Exposure time (s) from the real residuals' excess along the image motion, calibrated by twin runs.

    ``blur_twin(tau)`` is a synthesized run of the twin with an exposure ``tau`` (the blur law of
    :mod:`.blur`), every call with the same random numbers. The statistic :func:`blur_anisotropy`, in
    the real run's speed bins, is computed for the real run and for the twin at 0 and at the
    exposures that blur a feature at the median real image speed over ``lengths_px`` (it depends on
    the blur length, not on the exposure). A twin regenerates the real run's observations, so its map
    carries the blur of the map views and its inliers the same 2 px cut, which a closed-form
    inversion of the law would miss.

    ``tau`` and its 90 % interval come from :func:`blur_chi_square_fit` on ``D``, the real statistic
    minus the twin's at 0, whose variance is taken over ``n_boot`` Poisson-bootstrap replicates of
    the real and the twin's observations (seeded). At the largest exposure run the fit is at its
    bound. Without ``blur_twin`` there is nothing to calibrate against: 0."""
    if blur_twin is None:
        return Fit("motion_blur", np.array([0.0]), 0.0, (0.0, 0.0), note="no twin to calibrate against")
    real = blur_anisotropy(run, frames)
    if (real.count >= 20).sum() < 2:
        return Fit("motion_blur", np.array([0.0]), 0.0, (0.0, 0.0), note="no image motion")
    grid = np.r_[0.0, np.asarray(lengths_px, float) / max(real.median_speed, 1e-9)]
    stats = [blur_anisotropy(blur_twin(float(t)), frames, real.edges) for t in grid]
    twin = np.array([st.mean for st in stats])   # (grid, bins)
    k = len(real.edges) - 1
    rng = np.random.default_rng(0)

    def replicates(e_obs, b_obs):
        """Poisson-bootstrap replicates (n_boot, bins) of the per-bin means."""
        inside = b_obs >= 0
        w = rng.poisson(1.0, size=(n_boot, int(inside.sum()))).astype(float)
        return np.array([np.bincount(b_obs[inside], weights=wi * e_obs[inside], minlength=k)
                         / np.maximum(np.bincount(b_obs[inside], weights=wi, minlength=k), 1.0) for wi in w])

    # D = real - twin at 0: both are draws, so both are resampled.
    d_reps = replicates(real.excess, real.bin) - replicates(stats[0].excess, stats[0].bin)
    tau, interval, n_used = blur_chi_square_fit(grid, twin, real.mean, np.var(d_reps, axis=0), real.count)
    if n_used == 0:
        return Fit("motion_blur", np.array([0.0]), 0.0, (0.0, 0.0), note="no speed bin with a twin statistic")
    return Fit("motion_blur", np.array([tau]), tau, interval, at_bound=tau >= grid[-1] - 1e-9,
               note=f"twin-calibrated anisotropy, {n_used} speed bins, exposures 0-{grid[-1]:.3g} s")


def blur_chi_square_fit(grid, twin, s_real, var, n_real, min_count: int = 20, n_fine: int = 2000):
    """``(tau, (lo, hi), n_bins_used)``: the exposure that minimises
    ``chi2(tau) = sum_b (D_b - D_b(tau))^2 / var_b`` over the bins with >= ``min_count`` real
    observations, a positive variance and a finite statistic in every twin run.

    ``grid`` (g,) exposures of the twin runs (``grid[0] = 0``), ``twin`` (g, bins) their statistic,
    ``s_real`` (bins,) the real one, ``var`` (bins,) the variance of ``D = s_real - twin[0]``.
    ``D(tau)`` is the twin's increase over ``twin[0]``, a monotone cubic in ``tau^2`` through the
    runs (the excess grows like a variance). Bins a twin run leaves empty (NaN) carry no weight. The
    interval is where ``chi2`` lies within 2.706 (90 %, one parameter) of its minimum, times the
    reduced chi-square of the minimum where that exceeds 1 (the misfit widens it). With no usable
    bin: ``(0, (0, 0), 0)``."""
    from scipy.interpolate import PchipInterpolator

    grid, twin, s_real, var = (np.asarray(v, float) for v in (grid, twin, s_real, var))
    use = (np.asarray(n_real) >= min_count) & np.isfinite(twin).all(axis=0) & np.isfinite(s_real) & (var > 0)
    if not use.any():
        return 0.0, (0.0, 0.0), 0
    wt = np.where(use, 1.0 / np.where(use, var, 1.0), 0.0)
    fine = np.linspace(0.0, grid[-1], n_fine + 1)
    model = PchipInterpolator(grid**2, np.where(use, np.nan_to_num(twin - twin[0]), 0.0), axis=0)(fine**2)
    d = np.where(use, np.nan_to_num(s_real - twin[0]), 0.0)
    cost = ((d[None, :] - model) ** 2 * wt[None, :]).sum(axis=1)
    best = int(np.argmin(cost))
    birge = max(1.0, float(cost[best]) / max(int(use.sum()) - 1, 1))
    inside = fine[cost <= cost[best] + 2.706 * birge]
    return float(fine[best]), (float(inside.min()), float(inside.max())), int(use.sum())


def centre_errors(run: RunData, frames: list[int], method: str = "rs_refined") -> np.ndarray:
    """TwinWorld-frame camera-centre errors (estimate - GPS/INS) at mid-readout, (n,3)."""
    ds = run.dataset
    out = []
    for f in frames:
        p = run.queries[f].poses.get(method)
        if p is None:
            continue
        sm = 0.5 * ds.camera.readout_time_s
        C_est = p.center(np.array([sm]))[0]
        C_gt = ds.camera_centers(np.array([ds.t_first_row(f) + sm]), clamp=True)[0]
        out.append(C_est - C_gt)
    return np.asarray(out).reshape(-1, 3)


OUTLIER_FACTOR = 9.0   # a frame whose |d|^2 exceeds this x median(|d|^2) is rejected (Gaussian: p = 1e-4)


def clipped_sigma_3d(sq_norms: np.ndarray, factor: float = OUTLIER_FACTOR) -> float:
    """Per-axis sigma of isotropic 3-D Gaussian deviations from their squared norms ``|d|^2``:
    ``sigma^2 = mean(|d|^2) / 3`` over the frames with ``|d|^2 <= factor * median(|d|^2)``.

    For Gaussian deviations the cut is at chi2_3 > 21.3 (9 x its median 2.366), which rejects one
    frame in 10^4, so the statistic keeps the efficiency of the mean of squares; a frame localised
    many sigma off, which would dominate that mean, is dropped."""
    x = np.asarray(sq_norms, float)
    x = x[np.isfinite(x)]
    if not len(x):
        return 0.0
    keep = x <= factor * np.median(x)
    return float(np.sqrt(np.mean(x[keep]) / 3.0))


def fit_ins_noise(run: RunData, frames: list[int], twin_scatter_m: float) -> Fit:
    """GPS/INS noise as the centre scatter in excess of the twin's:
    ``sigma = sqrt(max(s_real^2 - s_twin^2, 0))``, with ``s_real`` the :func:`clipped_sigma_3d` of the
    refined centres' deviations from their median (``twin_scatter_m`` must be the same statistic).

    The raw statistic, attenuated (the map absorbs most of the error): :func:`.bias.bootstrap_ins_noise`
    corrects it. Interval: chi-square-like with ``n / 4`` effective samples (2 s correlation)."""
    e = centre_errors(run, frames)
    if len(e) < 3:
        return Fit("ins_noise", np.array([0.0]), 0.0, (0.0, 0.0), note="too few localised frames")
    dev = e - np.median(e, axis=0)
    s_real = clipped_sigma_3d(np.sum(dev**2, axis=1))
    sig = float(np.sqrt(max(s_real**2 - twin_scatter_m**2, 0.0)))
    n_eff = max(len(e) / 4.0, 2.0)
    half = Z90 / np.sqrt(2 * n_eff)
    return Fit("ins_noise", np.array([sig]), sig, (sig * max(0.0, 1 - half), sig * (1 + half)))


def _pool_folds(fit: Fit, *folds: tuple[np.ndarray, np.ndarray]) -> None:
    """The held-out evidence of ``fit`` from the frame costs (before, after) of one or two folds:
    one :func:`consistency_test` over all their frames, and each fold's own t when there are two."""
    if len(folds) > 1:
        fit.held_folds = tuple(consistency_test(c0, c1)[1] for c0, c1 in folds)
    fit.held_gain, fit.held_z = consistency_test(np.concatenate([c0 for c0, _ in folds]),
                                                 np.concatenate([c1 for _, c1 in folds]))


def fit_all(run: RunData, fit_frames: list[int], cfg: dict, twin_stats: dict,
            held_frames: list[int] | None = None) -> dict[str, Fit]:
    """Fit every effect of the catalogue on the fit frames. With ``held_frames``, geometric,
    discrete and per-frame motion fits get held-out evidence (``held_gain``, ``held_z``): two-fold cross-fitting, the
    fit of each half tested on the other half's frames (:func:`frame_costs`) and the per-frame
    costs of both folds pooled in one :func:`consistency_test`. Every frame's gain is measured by a
    fit that did not see it, and the test has all query frames behind it, not half. The reported
    magnitude and interval are those of the fit-half fit (whose gap shrink is measured on the
    held-out half). ``cross_fit: false`` tests the fit-half fit on the held-out half only."""
    ds = run.dataset
    base = ins_world(ds, cfg["nominal_noise_px"], cfg.get("nominal_noise_dof", float("inf")))
    prob = ConsistencyProblem(run, fit_frames, seed=cfg.get("seed", 0))
    held = ConsistencyProblem(run, held_frames, seed=cfg.get("seed", 0)) if held_frames else None
    cross = bool(cfg.get("cross_fit", True))
    testable = held is not None and len(held.frames) >= 2 and held.n_points > 0
    other_half = len(prob.frames) >= 2 and prob.n_points > 0
    # Nothing of a per-frame motion effect is fitted to the images (it is read off the GPS/INS), so
    # every query frame is held out: both halves' frame costs are pooled, as the cross-fitting does.
    motion = [n for n, e in CATALOGUE.items() if e.kind == "per_frame"]
    motion_costs = []
    if testable and motion and not ds.camera.is_global_shutter:
        args = (ds, cfg["nominal_noise_px"], cfg["motion_window_s"], cfg["loss_scale_px"])
        motion_costs = [motion_frame_costs(p, motion, *args) for p in ([held, prob] if other_half else [held])]
    fits: dict[str, Fit] = {}
    for name, eff in CATALOGUE.items():
        if eff.kind == "geometric":
            if ds.camera.is_global_shutter and name == "readout_time_error":
                fits[name] = Fit(name, np.zeros(1), 0.0, (0.0, 0.0), note="global shutter: readout is 0")
                continue
            fits[name] = fit_geometric(prob, eff, base, ds, cfg["loss_scale_px"])
        elif eff.kind == "discrete":
            if ds.camera.is_global_shutter:
                fits[name] = Fit(name, np.zeros(1), 0.0, (0.0, 0.0), note="global shutter")
                continue
            fits[name] = fit_discrete(prob, eff, base, ds, cfg["loss_scale_px"])
        elif eff.kind == "per_frame":
            fits[name] = fit_per_frame(name, ds, fit_frames, cfg["motion_window_s"])
        elif name == "image_noise":
            fits[name] = fit_image_noise(run, fit_frames, twin_stats["residual_rms_px"], cfg["nominal_noise_px"],
                                         cfg)
        elif name == "motion_blur":
            fits[name] = fit_motion_blur(run, fit_frames, twin_stats.get("blur_twin"))
        elif name == "ins_noise":
            fits[name] = fit_ins_noise(run, fit_frames, twin_stats["centre_scatter_m"])
        if not testable:
            continue
        if eff.kind == "per_frame":
            if motion_costs:
                _pool_folds(fits[name], *[(c0, c1[name]) for c0, c1 in motion_costs])
        elif eff.kind in ("geometric", "discrete"):
            folds = [frame_costs(held, eff, base, ds, fits[name].theta, cfg["loss_scale_px"])]
            if cross and other_half:
                other = fit_geometric(held, eff, base, ds, cfg["loss_scale_px"]) if eff.kind == "geometric" else \
                    fit_discrete(held, eff, base, ds, cfg["loss_scale_px"])
                folds.append(frame_costs(prob, eff, base, ds, other.theta, cfg["loss_scale_px"]))
            _pool_folds(fits[name], *folds)
    return fits
