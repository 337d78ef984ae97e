"""Per-frame effects the GPS/INS does not record, fitted to each frame's images: ``timestamp_jitter``
and ``mount_vibration``.

Both are random from frame to frame, so neither has one parameter vector that a consistency fit or
a held-out test could take; they are ``noise`` effects whose magnitude is the spread of per-frame
fits. The map is triangulated once from the real map observations through the GPS/INS world of the
declared model (``ctx.base``), and every fit frame ``f`` gets its own robust (Cauchy, scale
``loss_scale_px``) fit of a small vector ``x_f`` to its query observations, the map held fixed:

* ``timestamp_jitter``: ``x_f = delta_f`` s, the frame's true motion is the reported one at
  ``s + delta_f`` (``delta_f = -e_f`` for a declared time ``true + e_f``). A constant offset and a
  linear drift are an INS time offset and an INS clock drift, not jitter: ``delta_f`` is
  detrended by a least-squares line in the frame time, and ``sigma^2 = sum e_f^2 / (n - 2) -
  mean(var_f)``, ``var_f`` the fit's own variance ``s_f^2 (J^T W J)^-1`` (its noise).
* ``mount_vibration``: ``x_f = (r_f, w_f)``: a rotation ``exp([r_f])`` of the camera about its
  centre and an extra constant rate ``w_f`` (rad/s, camera axes) over the readout about it. The
  rate the images show is the rate over the readout of a vibration ``phi(t)``; a least-squares
  constant rate over a readout ``T`` keeps, of a mode of frequency ``f`` and rate amplitude ``A``,
  ``w = A g(f)`` with (``k = 2 pi f``, ``h = T / 2``)

      g(f) = (24 / (T^3 k)) (sin(k h) / k^2 - h cos(k h) / k)     (-> 1 as f -> 0)

  so with the renderer's modes (frequencies log-uniform in ``VIBRATION_BAND_HZ``, equal rate
  amplitudes) ``E|w_f|^2 = kappa M^2``, ``kappa`` the mean of ``g^2`` over the band in log f
  (:func:`vibration_rate_kept`). ``M^2 = (mean |w_f|^2 - mean tr(cov w_f)) / kappa``.

The intervals: the 5-95 % bootstrap over the fit frames of the statistic.
"""

from __future__ import annotations

import numpy as np

from ...geometry import so3_exp
from ...render.effects import VIBRATION_BAND_HZ
from ...sfm.triangulation import triangulate
from .base import Fit, FitContext
from .geometric import fd_jacobian, irls_gauss_newton

JITTER_STEP_S, JITTER_BOUND_S = 1e-4, 0.05
VIBRATION_STEP = np.array([1e-5] * 3 + [1e-3] * 3)       # rad, rad/s
VIBRATION_BOUND = np.array([0.05] * 3 + [3.0] * 3)
BOOTSTRAP = 400


def vibration_rate_kept(readout_s: float, band_hz=VIBRATION_BAND_HZ, n: int = 200) -> float:
    """``kappa``: the share of a vibration's mean square rate that a constant rate fitted over a
    readout of ``readout_s`` keeps, for modes log-uniform in ``band_hz`` (module docstring)."""
    f = np.exp(np.linspace(np.log(band_hz[0]), np.log(band_hz[1]), n))
    k, h, T = 2 * np.pi * f, 0.5 * readout_s, readout_s
    g = 24.0 / (T**3 * k) * (np.sin(k * h) / k**2 - h * np.cos(k * h) / k)
    return float(np.trapezoid(g**2, np.log(f)) / np.log(band_hz[1] / band_hz[0]))


def _frame_fits(ctx: FitContext, motion_of, n_params: int, step, bound) -> tuple[list, np.ndarray, np.ndarray]:
    """Per fit frame: the robust fit ``x_f`` of its query observations (the map fixed, triangulated
    through ``ctx.base``) under the motion ``motion_of(base motion, x)``, and its covariance."""
    prob, world, scale = ctx.problem, ctx.base, ctx.cfg.loss_scale_px
    cam = world.true_camera
    frames, xs, covs = [], [], []
    if prob.n_points == 0:
        return frames, np.zeros((0, n_params)), np.zeros((0, n_params, n_params))
    R, t, xn = prob.rays(world, prob.map_frame, prob.map_xy)
    X = triangulate(prob.map_point, xn, R, t, prob.n_points, iterations=3)
    for f in prob.frames:
        sel = prob.q_frame == f
        if sel.sum() < 3 * n_params:
            continue
        xy, P = prob.q_xy[sel], X[prob.q_point[sel]]
        s = cam.time_of_pixel(xy)
        base = world.true_motion[int(f)]

        def fun(x):
            Rf, tf = motion_of(base, x).cam_from_world(s)
            r = cam.img_from_cam(np.einsum("nij,nj->ni", Rf, P) + tf) - xy
            return np.where(np.isfinite(r), r, 50.0).ravel()

        x = irls_gauss_newton(fun, np.zeros(n_params), step, bound, scale)
        r = fun(x)
        J = fd_jacobian(fun, x, step)
        w = 1.0 / (1.0 + (r / scale) ** 2)
        H = (J * w[:, None]).T @ J
        s2 = float((w * r**2).sum() / max(len(r) - n_params, 1))
        try:
            cov = s2 * np.linalg.inv(H)
        except np.linalg.LinAlgError:
            continue
        frames.append(int(f))
        xs.append(x)
        covs.append(cov)
    return frames, np.asarray(xs, float).reshape(-1, n_params), np.asarray(covs, float).reshape(-1, n_params, n_params)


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
    frames, x, cov = _frame_fits(ctx, lambda m, d: m.shifted(time_shift=m.time_shift + float(d[0])), 1,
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
    frames, x, cov = _frame_fits(ctx, _vibration_motion, 6, VIBRATION_STEP, VIBRATION_BOUND)
    if len(frames) < 4:
        return Fit(effect.name, np.array([0.0]), 0.0, (0.0, 0.0), note="too few fitted frames")
    kappa = vibration_rate_kept(ctx.run.dataset.camera.readout_time_s)
    sq = np.sum(x[:, 3:] ** 2, axis=1)
    tr = np.trace(cov[:, 3:, 3:], axis1=1, axis2=2)

    def stat(i):
        return float(np.sqrt(max(np.mean(sq[i]) - np.mean(tr[i]), 0.0) / kappa))

    m = stat(np.arange(len(frames)))
    return Fit(effect.name, np.array([m]), m, _bootstrap(stat, len(frames)),
               note=f"per-frame unrecorded rates over {len(frames)} frames: rms {np.sqrt(np.mean(sq)):.3g} rad/s, "
                    f"fit noise {np.sqrt(np.mean(tr)):.3g} rad/s, kept share of the rate's mean square {kappa:.3f}")
