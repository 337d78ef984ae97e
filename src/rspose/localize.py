"""Localise one image from its 2D-3D correspondences with one of the paper's methods.

Methods (paper IV-A):

* ``rs``         5-point rolling-shutter RANSAC (R, t, v; w = 0), no refinement.
* ``rs_refined`` the same, then non-linear refinement of R, t, v, w on its inliers.
* ``gs_refined`` P3P LO-RANSAC (global shutter), then the same refinement on its inliers.

Beyond the paper (:mod:`rspose.reselect`):

* ``rs_reselect`` the 5-point RANSAC, then refinement of R, t, v, w with the inliers re-selected
  under the refined full model and refined again until the set is stable (at most
  ``reselect_max_rounds`` refinements; ``info["reselect_rounds"]``).
* ``gs_reselect`` the same from the P3P LO-RANSAC.

With a global-shutter camera (readout time 0) the velocity is unobservable:
every method then uses P3P and refines R, t only, and ``gs_model`` is True.
A frame with fewer than ``min_matches`` correspondences is not attempted
(status ``too_few_matches``, the paper's rule).

Statuses of a frame with an estimate (``pose`` set): ``ok``; ``implausible``
(after refinement ``|v| > max_speed_mps`` or ``|w| > max_angular_rate_rad_s``, or with an
``attitude`` check a car tilted beyond its bound, :mod:`rspose.attitude`);
``ill_conditioned`` (the per-frame bound, :func:`rspose.bound.frame_bound`, says
the pose is not determined: a numerically singular information matrix, or a
bound above ``max_crb_dtheta_rad``, ``max_crb_dt_m`` or ``max_crb_speed_kmh``).
``not_converged`` (a re-selecting method whose inlier set was still changing after
``reselect_max_rounds`` refinements; the last estimate is kept). Precedence:
implausible, not_converged, ill_conditioned. Without an estimate: ``too_few_matches``,
``ransac_failed``, ``refinement_failed``, ``too_few_inliers``. The bound of a
frame with an estimate is in ``result.bound`` (computed at the estimate from
its inliers; not counted in ``runtime_s``). The RS RANSAC discards candidate
models with ``|v| > ransac_max_speed_mps`` before scoring (:mod:`rspose.ransac`), and both
RANSACs those that fail the ``attitude`` check; cheirality is tested at each observation's own
scanline time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import config as _config
from .attitude import Attitude
from .bound import FrameBound, frame_bound
from .camera import RollingShutterCamera
from .gs import ransac_gs
from .model import RSPose
from .ransac import RansacResult, ransac_rs
from .refine import RefineResult, refine_rs
from .reselect import full_model_inliers, reselect_refine
from .vehicle import VehicleMotion

PAPER_METHODS = ("rs", "rs_refined", "gs_refined")
RESELECT_METHODS = ("rs_reselect", "gs_reselect")
METHODS = PAPER_METHODS + RESELECT_METHODS
P3P_METHODS = ("gs_refined", "gs_reselect")       # start from the P3P RANSAC
STATUS_OK = "ok"
STATUS_ILL = "ill_conditioned"
STATUS_IMPLAUSIBLE = "implausible"
STATUS_NOT_CONVERGED = "not_converged"
ESTIMATED = (STATUS_OK, STATUS_ILL, STATUS_IMPLAUSIBLE, STATUS_NOT_CONVERGED)   # statuses with a pose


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
    reselect_max_rounds: int = 10                  # refinements of a re-selecting method (cap)
    # Physical plausibility (library: off, so the synthetic study up to 3.3 rad/s is unchanged;
    # the pipeline sets a road vehicle's bounds in rspose.stages.config.LocalizeConfig).
    max_speed_mps: float = float("inf")            # status "implausible" (|v| after refinement)
    ransac_max_speed_mps: float = float("inf")     # RS RANSAC model check: faster candidates discarded
    max_angular_rate_rad_s: float = float("inf")   # status "implausible" after refinement
    # Conditioning (status "ill_conditioned"): a singular information matrix always; bound thresholds
    # off in the library (the pipeline sets them). rcond: rspose.bound.SINGULAR_RCOND.
    max_crb_dtheta_rad: float = float("inf")
    max_crb_dt_m: float = float("inf")
    max_crb_speed_kmh: float = float("inf")
    singular_rcond: float = 1e-10
    bound_draws: int = 100                         # seeded draws of the per-frame bound's medians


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
    bound: FrameBound | None = None      # per-frame Cramer-Rao bound (with an estimate)
    refinement: RefineResult | None = None   # the first refinement of ``ransac`` (the paper's once-only one)

    @property
    def n_inliers(self) -> int:
        return int(np.count_nonzero(self.inliers))

    @property
    def ok(self) -> bool:
        return self.status == STATUS_OK


def localize_frame(
    method: str,
    x: np.ndarray,
    X: np.ndarray,
    s: np.ndarray,
    camera: RollingShutterCamera,
    cfg: LocalizerOptions | dict[str, Any] | None = None,
    seed: int = 0,
    ransac: RansacResult | None = None,
    vehicle: VehicleMotion | None = None,
    refinement: RefineResult | None = None,
    attitude: Attitude | None = None,
) -> LocalizationResult:
    """Localise one image: ``x`` (n,2) normalised undistorted, ``X`` (n,3) world, ``s`` (n,) seconds.

    ``ransac``: a robust estimate of the same correspondences to start from
    instead of running RANSAC again (``rs_refined`` can reuse the ``rs``
    result: they share the 5-point RANSAC); its runtime is counted in this
    result's ``runtime_s``. ``rs``, ``rs_refined`` and ``rs_reselect`` can share the 5-point
    RANSAC, ``gs_refined`` and ``gs_reselect`` the P3P one.
    ``refinement``: the first refinement of that estimate on its inliers with the same options
    (``result.refinement`` of a refining method of the same family), which the method uses instead
    of running it again; its runtime is counted too. ``cfg``: :class:`LocalizerOptions` or a dict
    of some of its fields.

    ``vehicle`` (:class:`rspose.vehicle.VehicleMotion`): the vehicle-motion constraint
    ``v = lam d + w x o`` in the RANSAC (the known-direction solver, with the model check at
    ``min(ransac_max_speed_mps, max_speed_mps)``), the refinement and the bound; ignored for a
    global-shutter camera. ``result.info["vehicle_motion"]`` says whether it was used.
    ``attitude`` (:class:`rspose.attitude.Attitude`): the RANSACs discard candidate models that tilt
    the car beyond its bound, and a refined estimate beyond it is ``implausible``
    (``result.info["tilt_rad"]``); used with a global shutter too.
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
    if gs_model:
        vehicle = None
    info: dict[str, Any] = {"vehicle_motion": vehicle is not None}

    def fail(status: str, **extra) -> LocalizationResult:
        return LocalizationResult(method, status, None, none, time.perf_counter() - t0, gs_model, n,
                                  {**info, **extra})

    if n < c.min_matches:
        return fail("too_few_matches")
    focal = camera.focal_px
    thr = c.threshold_px
    use_p3p = gs_model or method in P3P_METHODS
    vdir = None if vehicle is None else vehicle.direction
    model_check = c.ransac_max_speed_mps if vehicle is None else min(c.ransac_max_speed_mps, c.max_speed_mps)
    if refinement is not None:
        if ransac is None:
            raise ValueError("refinement= needs the ransac= it was computed from")
        t0 -= refinement.runtime_s
    if ransac is not None:
        rr = ransac
        t0 -= rr.runtime_s
    elif use_p3p:
        rr: RansacResult = ransac_gs(x, X, threshold_px=thr, focal_px=focal, confidence=c.confidence,
                                     max_iterations=c.max_iterations, seed=seed, min_inliers=c.min_inliers,
                                     attitude=attitude)
    else:
        rr = ransac_rs(x, X, s, threshold_px=thr, focal_px=focal, confidence=c.confidence,
                       max_iterations=c.max_iterations, seed=seed, lo_rounds=c.lo_rounds,
                       min_inliers=c.min_inliers, max_speed_mps=model_check, velocity_direction=vdir,
                       attitude=attitude)
    if rr.pose is None:
        res = fail("ransac_failed", ransac_iterations=rr.n_iterations)
        res.ransac = rr
        return res
    info.update(ransac_iterations=rr.n_iterations, ransac_inliers=rr.n_inliers, ransac_runtime_s=rr.runtime_s)
    pose, inliers = rr.pose, rr.inliers
    converged, first = True, None
    if method != "rs" or gs_model:
        refine_kw = dict(focal_px=focal, loss=c.refine_loss, loss_scale_px=c.refine_loss_scale_px,
                         motion="none" if gs_model else "full", max_evaluations=c.refine_max_evaluations,
                         vehicle=vehicle)
        first = refinement if refinement is not None else refine_rs(pose, x[inliers], X[inliers], s[inliers],
                                                                    **refine_kw)
        if method in RESELECT_METHODS:
            rs_ = reselect_refine(pose, inliers, x, X, s, threshold_px=thr, max_rounds=c.reselect_max_rounds,
                                  min_inliers=c.min_inliers, first=first, **refine_kw)
            ref, converged = rs_.last, rs_.converged
            info.update(reselect_rounds=rs_.rounds, reselect_converged=rs_.converged)
            ok_refine = rs_.success
        else:
            ref = first
            ok_refine = ref.success
        info.update(refine_cost_initial=ref.initial_cost, refine_cost_final=ref.final_cost,
                    refine_evaluations=ref.n_evaluations)
        if not ok_refine:
            res = fail("refinement_failed")
            res.ransac, res.refinement = rr, first
            return res
        pose = rs_.pose if method in RESELECT_METHODS else ref.pose
        inliers = full_model_inliers(pose, x, X, s, thr / focal)
    if np.count_nonzero(inliers) < c.min_inliers:
        res = fail("too_few_inliers")
        res.ransac, res.refinement = rr, first
        return res
    runtime = time.perf_counter() - t0
    motion = "none" if gs_model else ("linear" if method == "rs" else "full")
    scan_s = camera.scanline_times() if not gs_model else np.zeros(1)
    bound = frame_bound(pose, x[inliers], X[inliers], s[inliers], focal, scan_s, motion=motion,
                        n_draws=c.bound_draws, seed=seed, singular_rcond=c.singular_rcond, vehicle=vehicle)
    if attitude is not None:
        info["tilt_rad"] = attitude.tilt_rad(pose.R)
    status = frame_status(pose, bound, c, gs_model, attitude)
    if not converged and status != STATUS_IMPLAUSIBLE:
        status = STATUS_NOT_CONVERGED
    return LocalizationResult(method, status, pose, inliers, runtime, gs_model, n, info, rr, bound, first)


def frame_status(pose: RSPose, bound: FrameBound, c: LocalizerOptions, gs_model: bool = False,
                 attitude: Attitude | None = None) -> str:
    """``implausible``, ``ill_conditioned`` or ``ok`` for an estimate (module docstring)."""
    if not gs_model and (np.linalg.norm(pose.v) > c.max_speed_mps or np.linalg.norm(pose.w) > c.max_angular_rate_rad_s):
        return STATUS_IMPLAUSIBLE
    if attitude is not None and not attitude.plausible(pose.R):
        return STATUS_IMPLAUSIBLE
    if bound.singular or bound.dtheta_rad > c.max_crb_dtheta_rad or bound.dt_m > c.max_crb_dt_m \
            or (np.isfinite(bound.speed_kmh) and bound.speed_kmh > c.max_crb_speed_kmh) \
            or not (np.isfinite(bound.dtheta_rad) and np.isfinite(bound.dt_m)):
        return STATUS_ILL
    return STATUS_OK
