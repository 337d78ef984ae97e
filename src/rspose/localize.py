"""Localise one image from its 2D-3D correspondences with one of the paper's methods.

Methods (paper IV-A):

* ``rs``         5-point rolling-shutter RANSAC (R, t, v; w = 0), no refinement.
* ``rs_refined`` the same, then non-linear refinement of R, t, v, w on its inliers.
* ``gs_refined`` P3P LO-RANSAC (global shutter), then the same refinement on its inliers.

With a global-shutter camera (readout time 0) the velocity is unobservable:
every method then uses P3P and refines R, t only, and ``gs_model`` is True.
A frame with fewer than ``min_matches`` correspondences is not attempted
(status ``too_few_matches``, the paper's rule).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import config as _config
from .camera import RollingShutterCamera
from .gs import ransac_gs
from .model import RSPose
from .ransac import RansacResult, ransac_rs
from .refine import refine_rs

METHODS = ("rs", "rs_refined", "gs_refined")


@dataclass(frozen=True)
class LocalizerOptions:
    """Options of :func:`localize_frame`; these defaults are the library's (the pipeline sets its own
    ``threshold_px`` in :class:`rspose.stages.config.LocalizeConfig`)."""

    threshold_px: float = 3.0            # RANSAC inlier threshold, raw pixels
    confidence: float = 0.999
    max_iterations: int = 10000
    lo_rounds: int = 3                   # local optimisation (Gauss-Newton) rounds of the RS RANSAC
    min_matches: int = 20                # paper: frames with fewer matches are not localised
    min_inliers: int = 12
    refine_loss: str = "huber"           # scipy least_squares loss of the refinement
    refine_loss_scale_px: float = 1.0
    refine_max_evaluations: int = 100


def localizer_options(cfg: LocalizerOptions | dict | None) -> LocalizerOptions:
    """``cfg`` as :class:`LocalizerOptions`: a dict overrides the defaults and is checked (an unknown
    key or a wrong type raises :class:`rspose.config.ConfigError`)."""
    if isinstance(cfg, LocalizerOptions):
        return cfg
    return _config.build(LocalizerOptions, dict(cfg or {}), "localizer options")


@dataclass
class LocalizationResult:
    method: str
    status: str                      # "ok" or the reason for failure
    pose: RSPose | None
    inliers: np.ndarray
    runtime_s: float
    gs_model: bool = False
    n_matches: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    ransac: RansacResult | None = None   # the robust estimate this result started from

    @property
    def n_inliers(self) -> int:
        return int(np.count_nonzero(self.inliers))

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _inliers_full_model(pose: RSPose, x, X, s, thr_norm) -> np.ndarray:
    """Inliers of a pose with angular velocity (exact model)."""
    Y = pose.transform(X, s)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = Y[:, :2] / Y[:, 2:3] - x
    return (Y[:, 2] > 0) & (np.einsum("ni,ni->n", r, r) < thr_norm**2)


def localize_frame(
    method: str,
    x: np.ndarray,
    X: np.ndarray,
    s: np.ndarray,
    camera: RollingShutterCamera,
    cfg: LocalizerOptions | dict[str, Any] | None = None,
    seed: int = 0,
    ransac: RansacResult | None = None,
) -> LocalizationResult:
    """Localise one image: ``x`` (n,2) normalised undistorted, ``X`` (n,3) world, ``s`` (n,) seconds.

    ``ransac``: a robust estimate of the same correspondences to start from
    instead of running RANSAC again (``rs_refined`` can reuse the ``rs``
    result: they share the 5-point RANSAC); its runtime is counted in this
    result's ``runtime_s``. ``cfg``: :class:`LocalizerOptions` or a dict of some of its fields.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    c = localizer_options(cfg)
    t0 = time.perf_counter()
    x = np.asarray(x, dtype=float).reshape(-1, 2)
    X = np.asarray(X, dtype=float).reshape(-1, 3)
    s = np.asarray(s, dtype=float).reshape(-1)
    n = len(x)
    gs_model = camera.is_global_shutter
    none = np.zeros(n, dtype=bool)

    def fail(status: str, **info) -> LocalizationResult:
        return LocalizationResult(method, status, None, none, time.perf_counter() - t0, gs_model, n, info)

    if n < c.min_matches:
        return fail("too_few_matches")
    focal = camera.focal_px
    thr = c.threshold_px
    use_p3p = gs_model or method == "gs_refined"
    if ransac is not None:
        rr = ransac
        t0 -= rr.runtime_s
    elif use_p3p:
        rr: RansacResult = ransac_gs(x, X, threshold_px=thr, focal_px=focal, confidence=c.confidence,
                                     max_iterations=c.max_iterations, seed=seed, min_inliers=c.min_inliers)
    else:
        rr = ransac_rs(x, X, s, threshold_px=thr, focal_px=focal, confidence=c.confidence,
                       max_iterations=c.max_iterations, seed=seed, lo_rounds=c.lo_rounds,
                       min_inliers=c.min_inliers)
    if rr.pose is None:
        res = fail("ransac_failed", ransac_iterations=rr.n_iterations)
        res.ransac = rr
        return res
    info: dict[str, Any] = {"ransac_iterations": rr.n_iterations, "ransac_inliers": rr.n_inliers,
                            "ransac_runtime_s": rr.runtime_s}
    pose, inliers = rr.pose, rr.inliers
    if method != "rs" or gs_model:
        ref = refine_rs(pose, x[inliers], X[inliers], s[inliers], focal_px=focal,
                        loss=c.refine_loss, loss_scale_px=c.refine_loss_scale_px,
                        motion="none" if gs_model else "full",
                        max_evaluations=c.refine_max_evaluations)
        info.update(refine_cost_initial=ref.initial_cost, refine_cost_final=ref.final_cost,
                    refine_evaluations=ref.n_evaluations)
        if not ref.success:
            res = fail("refinement_failed", **info)
            res.ransac = rr
            return res
        pose = ref.pose
        inliers = _inliers_full_model(pose, x, X, s, thr / focal)
    if np.count_nonzero(inliers) < c.min_inliers:
        res = fail("too_few_inliers", **info)
        res.ransac = rr
        return res
    return LocalizationResult(method, "ok", pose, inliers, time.perf_counter() - t0, gs_model, n, info, rr)
