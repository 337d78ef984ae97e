"""The ``motion_blur`` fit: the residuals' excess along the image motion, calibrated by twin runs.

A blurred feature strays along the image motion (:mod:`..blur`); the statistic
:func:`blur_anisotropy` (mean of ``a^2 - c^2`` per bin of image speed, ``a``, ``c`` the residual
components along and across the motion) of the real run is matched to twin runs at a grid of
exposures (:func:`fit_motion_blur`, :func:`blur_chi_square_fit`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..rundata import RunData
from .base import Fit, FitContext
from .noise import inlier_residuals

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


def fit_motion_blur_effect(ctx: FitContext, effect) -> Fit:
    """The registry's fitter of ``motion_blur``: :func:`fit_motion_blur` against the blur twin."""
    return fit_motion_blur(ctx.run, ctx.frames, ctx.twin.blur_twin)
