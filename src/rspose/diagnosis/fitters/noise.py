"""Noise effects of the observations and the poses: ``image_noise`` and ``ins_noise``.

``image_noise`` from the ratio rho of the median per-frame RMS refined inlier residual, real over
twin (nominal noise): independent noises add in quadrature in the mean square, so the extra keypoint
noise is ``f = sigma0 sqrt(rho^2 - 1)`` px per axis (``sigma0 = nominal_noise_px``) and the
magnitude the detector response's inverse of ``f`` (:func:`..effects.image_noise_grey`).
``ins_noise`` from the scatter of the refined camera centres around the GPS/INS (about their mean,
which a lever arm would shift), net of the twin's own scatter.
"""

from __future__ import annotations

import numpy as np

from ..config import setting
from ..effects import image_noise_grey
from ..rundata import RunData
from ..stats import residual_rms
from .base import Z90, Fit, FitContext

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
    real = np.array([residual_rms(run, f, "rs_refined") for f in frames], float)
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
    cal = Z90 * float(setting(params, "image_noise_calibration_log_sd")) / float(
        setting(params, "image_noise_exponent"))
    wide = (g * np.exp(-np.hypot(np.log(g / lo), cal)), g * np.exp(np.hypot(np.log(hi / g), cal)))
    return Fit("image_noise", np.array([g]), g, (float(wide[0]), float(wide[1])), note=note,
               detection_interval=(lo, hi))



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


def fit_image_noise_effect(ctx: FitContext, effect) -> Fit:
    """The registry's fitter of ``image_noise``: :func:`fit_image_noise` against the twin's residuals."""
    return fit_image_noise(ctx.run, ctx.frames, ctx.twin.residual_rms_px, ctx.cfg.nominal_noise_px,
                           ctx.cfg.as_dict())


def fit_ins_noise_effect(ctx: FitContext, effect) -> Fit:
    """The registry's fitter of ``ins_noise``: :func:`fit_ins_noise` net of the twin's scatter."""
    return fit_ins_noise(ctx.run, ctx.frames, ctx.twin.centre_scatter_m)
