"""Per-frame effects the GPS/INS does not record, fitted to each frame's images: ``timestamp_jitter``
and ``mount_vibration``.

Both are random from frame to frame, so neither has one parameter vector that a consistency fit or
a held-out test could take; they are ``noise`` effects whose magnitude is the spread of per-frame
fits. The map is triangulated from the real map observations through the GPS/INS world of the
declared model (``ctx.base``), and again with every map frame's own fit to it (the map frames have
the effect too); every fit frame ``f`` then gets its own robust (Cauchy, scale ``loss_scale_px``)
fit of a small vector ``x_f`` to its query observations, the map held fixed:

* ``timestamp_jitter``: ``x_f = delta_f`` s, the frame's true motion is the reported one at
  ``s + delta_f`` (``delta_f = -e_f`` for a declared time ``true + e_f``). A constant offset and a
  linear drift are an INS time offset and an INS clock drift, not jitter: ``delta_f`` is
  detrended by a least-squares line in the frame time, and ``sigma^2 = sum e_f^2 / (n - 2) -
  mean(var_f)``, ``var_f`` the fit's own variance ``s_f^2 (J^T W J)^-1`` (its noise).
* ``mount_vibration``: ``x_f = (r_f, w_f)``: a rotation ``exp([r_f])`` of the camera about its
  centre and an extra constant rate ``w_f`` (rad/s, camera axes) over the readout about it. The
  rate the images show is the least-squares rate of the vibration ``phi(t)`` over the frame's
  observation times ``s_i``; of a mode of frequency ``f`` (``k = 2 pi f``), rate amplitude 1 and
  a uniform phase it keeps the mean square ``(a^2 + b^2) / k^2``, ``a, b = sum (s_i - mean s)
  (sin, cos)(k s_i) / sum (s_i - mean s)^2`` (-> 1 as f -> 0). With the renderer's modes
  (frequencies log-uniform in ``VIBRATION_BAND_HZ``, equal rate amplitudes) the frame keeps
  ``kappa_f``, that mean over the band in log f (:func:`vibration_rate_kept`), of ``M^2``:
  ``M^2 = sum_f (|w_f|^2 - tr cov w_f) / sum_f kappa_f``.

The intervals: the 5-95 % bootstrap over the fit frames of the statistic; the vibration's also
holds, in log space, the spread of the kept share between draws of the modes
(:func:`vibration_draw_spread`), which is common to every frame of a sequence.
"""

from __future__ import annotations

import numpy as np

from ...geometry import so3_exp
from ...render.effects import VIBRATION_BAND_HZ, VIBRATION_MODES
from ...sfm.triangulation import triangulate
from .base import Z90, Fit, FitContext
from .geometric import fd_jacobian, irls_gauss_newton

JITTER_STEP_S, JITTER_BOUND_S = 1e-4, 0.05
VIBRATION_STEP = np.array([1e-5] * 3 + [1e-3] * 3)       # rad, rad/s
VIBRATION_BOUND = np.array([0.05] * 3 + [3.0] * 3)
BOOTSTRAP = 400


def vibration_rate_kept(times: np.ndarray, band_hz=VIBRATION_BAND_HZ, n: int = 200) -> float:
    """``kappa``: the share of a vibration's mean square rate that a least-squares constant rate
    over observations at ``times`` (s) keeps, for modes log-uniform in ``band_hz`` and uniform
    phases: per frequency, ``(a^2 + b^2) / k^2`` with ``a, b = sum (s - mean s) (sin, cos)(k s) /
    sum (s - mean s)^2``, ``k = 2 pi f``, averaged over log f (module docstring)."""
    return float(np.mean(_kept(times, band_hz, n)))


def _kept(times, band_hz, n: int) -> np.ndarray:
    """The kept mean square ``(a^2 + b^2) / k^2`` at ``n`` frequencies evenly spaced in log f."""
    s = np.asarray(times, float)
    u = s - s.mean()
    S = float(u @ u)
    f = np.exp((np.arange(n) + 0.5) / n * np.log(band_hz[1] / band_hz[0]) + np.log(band_hz[0]))
    if S <= 0:
        return np.zeros(n)
    k = 2 * np.pi * f
    a = np.sin(np.outer(k, s)) @ u / S
    b = np.cos(np.outer(k, s)) @ u / S
    return (a**2 + b**2) / k**2


def vibration_draw_spread(times, band_hz=VIBRATION_BAND_HZ, modes: int = VIBRATION_MODES, n: int = 200) -> float:
    """Relative sd of the kept share of one draw of ``modes`` modes (frequencies log-uniform in the
    band) about ``kappa``: ``sd(g^2) / (mean(g^2) sqrt(modes))``. The modes are one draw for the
    whole sequence, so this spread is common to all frames and no bootstrap over frames sees it."""
    g2 = _kept(times, band_hz, n)
    return float(np.std(g2) / max(np.mean(g2), 1e-300) / np.sqrt(modes))


def _fit_one(cam, motion, motion_of, xy, P, n_params, step, bound, scale):
    """The robust fit ``x`` of one frame's observations ``xy`` of the points ``P`` under
    ``motion_of(motion, x)``, and its covariance ``s^2 (J^T W J)^-1`` (None if singular)."""
    s = cam.time_of_pixel(xy)

    def fun(x):
        Rf, tf = motion_of(motion, x).cam_from_world(s)
        r = cam.img_from_cam(np.einsum("nij,nj->ni", Rf, P) + tf) - xy
        return np.where(np.isfinite(r), r, 50.0).ravel()

    x = irls_gauss_newton(fun, np.zeros(n_params), step, bound, scale)
    r = fun(x)
    J = fd_jacobian(fun, x, step)
    w = 1.0 / (1.0 + (r / scale) ** 2)
    H = (J * w[:, None]).T @ J
    s2 = float((w * r**2).sum() / max(len(r) - n_params, 1))
    try:
        return x, s2 * np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return x, None


def _frame_fits(ctx: FitContext, motion_of, n_params: int, step, bound) -> tuple[list, np.ndarray, np.ndarray, list]:
    """Per fit frame: the robust fit ``x_f`` of its query observations under the motion
    ``motion_of(base motion, x)``, the map fixed, and its covariance. The map frames have the
    effect too, so the map is triangulated twice: through ``ctx.base``, then through the map
    frames' own fits to their observations of that map (one alternation of a bundle adjustment
    over the per-frame parameters). Also each fitted frame's observation times."""
    prob, world, scale = ctx.problem, ctx.base, ctx.cfg.loss_scale_px
    cam = world.true_camera
    frames, xs, covs, times = [], [], [], []
    if prob.n_points == 0:
        return frames, np.zeros((0, n_params)), np.zeros((0, n_params, n_params)), times
    args = (n_params, step, bound, scale)

    def points(w):
        R, t, xn = prob.rays(w, prob.map_frame, prob.map_xy)
        return triangulate(prob.map_point, xn, R, t, prob.n_points, iterations=3)

    X = points(world)
    refined = dict(world.true_motion)
    for f in np.unique(prob.map_frame):
        sel = prob.map_frame == f
        if sel.sum() >= 3 * n_params:
            x, _ = _fit_one(cam, world.true_motion[int(f)], motion_of, prob.map_xy[sel], X[prob.map_point[sel]], *args)
            refined[int(f)] = motion_of(world.true_motion[int(f)], x)
    X = points(world.with_changes(true_motion=refined))
    for f in prob.frames:
        sel = prob.q_frame == f
        if sel.sum() < 3 * n_params:
            continue
        x, cov = _fit_one(cam, world.true_motion[int(f)], motion_of, prob.q_xy[sel], X[prob.q_point[sel]], *args)
        if cov is None:
            continue
        frames.append(int(f))
        xs.append(x)
        covs.append(cov)
        times.append(cam.time_of_pixel(prob.q_xy[sel]))
    return (frames, np.asarray(xs, float).reshape(-1, n_params), np.asarray(covs, float).reshape(-1, n_params, n_params),
            times)


def _bootstrap(stat, n: int, seed: int = 0) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    bs = np.array([stat(rng.integers(0, n, n)) for _ in range(BOOTSTRAP)])
    return float(np.quantile(bs, 0.05)), float(np.quantile(bs, 0.95))


def jitter_sigma(times: np.ndarray, delta: np.ndarray, var: np.ndarray) -> float:
    """``sqrt(max(sum e^2 / (n - 2) - mean(var), 0))``, ``e`` the residuals of ``delta`` about its
    least-squares line in ``times`` (module docstring)."""
    A = np.c_[np.ones_like(times), times - times.mean()]
    coef, *_ = np.linalg.lstsq(A, delta, rcond=None)
    e = delta - A @ coef
    return float(np.sqrt(max(float(e @ e) / max(len(e) - 2, 1) - float(np.mean(var)), 0.0)))


def fit_timestamp_jitter_effect(ctx: FitContext, effect) -> Fit:
    """The registry's fitter of ``timestamp_jitter`` (module docstring)."""
    frames, x, cov, _ = _frame_fits(ctx, lambda m, d: m.shifted(time_shift=m.time_shift + float(d[0])), 1,
                                    JITTER_STEP_S, JITTER_BOUND_S)
    if len(frames) < 4:
        return Fit(effect.name, np.array([0.0]), 0.0, (0.0, 0.0), note="too few fitted frames")
    ds = ctx.run.dataset
    t = np.array([ds.t_first_row(f) for f in frames])
    d, v = x[:, 0], cov[:, 0, 0]
    sig = jitter_sigma(t, d, v)
    iv = _bootstrap(lambda i: jitter_sigma(t[i], d[i], v[i]), len(frames))
    return Fit(effect.name, np.array([sig]), sig, iv,
               note=f"per-frame time offsets over {len(frames)} frames: detrended sd "
                    f"{np.std(d, ddof=1) * 1e3:.3g} ms, fit noise {np.sqrt(np.mean(v)) * 1e3:.3g} ms")


def _vibration_motion(m, x):
    return m.shifted(extra_rate=np.asarray(x[3:], float), rate_centre=None, left=(so3_exp(np.asarray(x[:3], float)),
                                                                                   np.zeros(3)))


def fit_mount_vibration_effect(ctx: FitContext, effect) -> Fit:
    """The registry's fitter of ``mount_vibration`` (module docstring)."""
    frames, x, cov, times = _frame_fits(ctx, _vibration_motion, 6, VIBRATION_STEP, VIBRATION_BOUND)
    if len(frames) < 4:
        return Fit(effect.name, np.array([0.0]), 0.0, (0.0, 0.0), note="too few fitted frames")
    kappa = np.array([vibration_rate_kept(t) for t in times])
    sq = np.sum(x[:, 3:] ** 2, axis=1)
    tr = np.trace(cov[:, 3:, 3:], axis1=1, axis2=2)

    def stat(i):
        return float(np.sqrt(max(np.sum(sq[i] - tr[i]), 0.0) / np.sum(kappa[i])))

    m = stat(np.arange(len(frames)))
    lo, hi = _bootstrap(stat, len(frames))
    # The mode draw's spread of the kept share (M ~ kappa^-1/2: half its relative sd in log M),
    # added in log space to the bootstrap's.
    d = Z90 * 0.5 * vibration_draw_spread(np.concatenate(times))
    if m > 0 and lo > 0:
        lo, hi = m * np.exp(-np.hypot(np.log(m / lo), d)), m * np.exp(np.hypot(np.log(hi / m), d))
    else:
        hi = hi * np.exp(d)
    return Fit(effect.name, np.array([m]), m, (float(lo), float(hi)),
               note=f"per-frame unrecorded rates over {len(frames)} frames: rms {np.sqrt(np.mean(sq)):.3g} rad/s, "
                    f"fit noise {np.sqrt(np.mean(tr)):.3g} rad/s, kept share of the rate's mean square "
                    f"{np.mean(kappa):.3f}")
