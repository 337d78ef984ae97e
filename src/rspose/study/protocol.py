"""One trial of the paper's synthetic protocol (Section IV-A) and the sweep points of Figures 3-5.

A trial at sweep point (figure, setting, value) with seed ``k``:

* pose: ``R = expm([r]_x)``, ``r ~ U(pose_rotation_rad)^3``; camera centre
  ``C ~ U(pose_translation_m)^3``, ``t = -R C``; ``v = speed * m`` with ``m`` the
  motion axis of the setting (camera frame), ``w = |w| u`` with ``u`` uniform on
  the sphere;
* scene: ``n_points`` pixels uniform over the image, depth ``U(depth_m)``, exact
  rolling-shutter projection, Gaussian pixel noise (:func:`rspose.simulate.make_correspondences`);
* methods on the same correspondences: ``rs`` (5-point RANSAC), ``rs_refined``
  (the same RANSAC result refined: R, t, v, w on its inliers), ``gs_refined``
  (P3P RANSAC, then the same refinement on its inliers), ours: ``rs_reselect`` and
  ``gs_reselect`` (the same two RANSAC results, refined with the inliers re-selected under
  the full model until the set is stable, :mod:`rspose.reselect`; status ``not_converged``
  at the cap), and the accuracy limit ``crb`` (:mod:`.crb`);
* errors: Eq. 10/11 over all scanlines (:func:`rspose.metrics.scanline_errors`,
  i.e. ``rspose_errors``); ``n_inliers`` is the RANSAC inlier count (the set
  that is refined), for ours the last re-selected set.

RANSAC threshold ``max(threshold_min_px, threshold_sigma_multiple * noise_px)``.
The trial's generator is ``default_rng(seed)``; RS RANSAC uses ``seed``, P3P
RANSAC ``seed + 1``, the bound's draws ``default_rng([seed, 1])``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..camera import RollingShutterCamera
from ..geometry import so3_exp
from ..gs import ransac_gs
from ..metrics import scanline_errors
from ..model import RSPose
from ..ransac import ransac_rs
from ..refine import refine_rs
from ..reselect import reselect_refine
from ..simulate import make_correspondences, paper_camera
from . import BOUND
from .config import FIGURES
from .crb import bound_errors, crb_covariance

TRIAL_COLUMNS = [
    "figure", "setting", "shutter", "motion", "sweep_param", "sweep_value", "value_index",
    "speed_mps", "noise_px", "angular_rad_s", "trial", "seed", "method", "draw", "status",
    "rot_err_rad", "trans_err_m", "n_inliers", "runtime_s", "threshold_px",
]


@dataclass(frozen=True)
class SweepPoint:
    """One x-value of one column of one figure."""

    figure: str
    setting: str            # "<shutter>_<motion>"
    setting_index: int
    shutter: str
    motion: str
    value_index: int
    sweep_param: str
    sweep_value: float
    speed_mps: float
    noise_px: float
    angular_rad_s: float


def sweep_points(cfg: dict[str, Any]) -> list[SweepPoint]:
    """All sweep points, figure by figure, setting by setting, value by value."""
    out = []
    for fig in FIGURES:
        sw = cfg["sweeps"][fig]
        for si, (shutter, motion) in enumerate(cfg["protocol"]["settings"]):
            for vi, val in enumerate(sw["values"]):
                q = {**{k: float(v) for k, v in sw["fixed"].items()}, sw["param"]: float(val)}
                out.append(SweepPoint(fig, f"{shutter}_{motion}", si, shutter, motion, vi, sw["param"],
                                      float(val), q["speed_mps"], q["noise_px"], q["angular_rad_s"]))
    return out


def trial_seed(base_seed: int, point: SweepPoint, trial: int) -> int:
    """A 32-bit seed unique to (base seed, figure, setting, sweep value, trial)."""
    ss = np.random.SeedSequence([int(base_seed), FIGURES.index(point.figure), point.setting_index,
                                 point.value_index, int(trial)])
    return int(ss.generate_state(1, np.uint32)[0])


def threshold_px(methods: dict[str, Any], noise_px: float) -> float:
    """RANSAC inlier threshold in pixels for a given pixel noise."""
    return max(float(methods["threshold_min_px"]), float(methods["threshold_sigma_multiple"]) * noise_px)


def study_camera(protocol: dict[str, Any], shutter: str) -> RollingShutterCamera:
    return paper_camera(protocol["shutters"][shutter], int(protocol["image_size_px"]),
                        float(protocol["focal_px"]), float(protocol["readout_s"]))


def random_trial_pose(rng: np.random.Generator, protocol: dict[str, Any], point: SweepPoint) -> RSPose:
    """The ground truth of a trial (module docstring)."""
    lo, hi = protocol["pose_rotation_rad"]
    R = so3_exp(rng.uniform(lo, hi, 3))
    lo, hi = protocol["pose_translation_m"]
    C = rng.uniform(lo, hi, 3)
    axis = np.asarray(protocol["motions"][point.motion], dtype=float)
    v = point.speed_mps * axis / np.linalg.norm(axis)
    if protocol["angular_direction"] != "random":
        raise ValueError("protocol.angular_direction: only 'random' is implemented")
    u = rng.standard_normal(3)
    w = point.angular_rad_s * u / np.linalg.norm(u)
    return RSPose(R, -R @ C, v, w)


def run_trial(cfg: dict[str, Any], point: SweepPoint, trial: int) -> list[dict[str, Any]]:
    """Rows (see ``TRIAL_COLUMNS``) for the paper's three methods, ours (``rs_reselect``,
    ``gs_reselect``: the same RANSAC estimates, refined with re-selection) and the bound's draws."""
    P, M = cfg["protocol"], cfg["methods"]
    seed = trial_seed(cfg["seed"], point, trial)
    rng = np.random.default_rng(seed)
    cam = study_camera(P, point.shutter)
    focal = float(P["focal_px"])
    gt = random_trial_pose(rng, P, point)
    c = make_correspondences(rng, cam, gt, int(P["n_points"]), depth=tuple(P["depth_m"]),
                             noise_px=point.noise_px, outlier_ratio=float(P["outlier_ratio"]))
    scan_s = cam.scanline_times()
    R_gt, t_gt = gt.cam_from_world(scan_s)
    thr = threshold_px(M, point.noise_px)
    base = {
        "figure": point.figure, "setting": point.setting, "shutter": point.shutter, "motion": point.motion,
        "sweep_param": point.sweep_param, "sweep_value": point.sweep_value, "value_index": point.value_index,
        "speed_mps": point.speed_mps, "noise_px": point.noise_px, "angular_rad_s": point.angular_rad_s,
        "trial": int(trial), "seed": seed, "draw": 0, "threshold_px": thr,
    }
    rows = []

    def add(method: str, pose: RSPose | None, status: str, n_inl: int, runtime: float, draw: int = 0,
            errors: tuple[float, float] | None = None) -> None:
        if errors is None:
            errors = scanline_errors(pose, R_gt, t_gt, scan_s) if pose is not None else (np.nan, np.nan)
        rows.append({**base, "method": method, "draw": draw, "status": status, "rot_err_rad": float(errors[0]),
                     "trans_err_m": float(errors[1]), "n_inliers": int(n_inl), "runtime_s": float(runtime)})

    def refine(pose: RSPose, m: np.ndarray):
        return refine_rs(pose, c.x[m], c.X[m], c.s[m], focal_px=focal, loss=M["refine_loss"],
                         max_evaluations=int(M["refine_max_evaluations"]))

    def reselect(method: str, rr, first, t_first: float) -> None:
        """``method`` from the robust estimate ``rr`` and its paper refinement ``first`` (RANSAC and
        refinement took ``t_first`` seconds; the first round is that refinement, not run again)."""
        if rr.pose is None:
            add(method, None, "ransac_failed", 0, t_first)
            return
        t1 = time.perf_counter()
        res = reselect_refine(rr.pose, rr.inliers, c.x, c.X, c.s, focal_px=focal, threshold_px=thr,
                              max_rounds=int(M["reselect_max_rounds"]), first=first, loss=M["refine_loss"],
                              max_evaluations=int(M["refine_max_evaluations"]))
        status = "ok" if res.converged else ("refinement_failed" if not res.success else "not_converged")
        add(method, res.pose, status, int(res.inliers.sum()), t_first + time.perf_counter() - t1)

    # RS: one RANSAC serves `rs` and `rs_refined`.
    t0 = time.perf_counter()
    rr = ransac_rs(c.x, c.X, c.s, threshold_px=thr, focal_px=focal, confidence=float(M["confidence"]),
                   max_iterations=int(M["max_iterations"]), seed=seed, lo_rounds=int(M["rs_lo_rounds"]))
    t_rs = time.perf_counter() - t0
    ref, t_ref = None, t_rs
    if rr.pose is None:
        add("rs", None, "ransac_failed", 0, t_rs)
        add("rs_refined", None, "ransac_failed", 0, t_rs)
    else:
        add("rs", rr.pose, "ok", rr.n_inliers, t_rs)
        t0 = time.perf_counter()
        ref = refine(rr.pose, rr.inliers)
        t_ref = t_rs + time.perf_counter() - t0
        add("rs_refined", ref.pose, "ok" if ref.success else "refinement_failed", rr.n_inliers, t_ref)
    reselect("rs_reselect", rr, ref, t_ref)

    t0 = time.perf_counter()
    gr = ransac_gs(c.x, c.X, threshold_px=thr, focal_px=focal, confidence=float(M["confidence"]),
                   max_iterations=int(M["max_iterations"]), seed=seed + 1)
    ref = None
    if gr.pose is None:
        add("gs_refined", None, "ransac_failed", 0, time.perf_counter() - t0)
    else:
        ref = refine(gr.pose, gr.inliers)
        add("gs_refined", ref.pose, "ok" if ref.success else "refinement_failed", gr.n_inliers,
            time.perf_counter() - t0)
    reselect("gs_reselect", gr, ref, time.perf_counter() - t0)

    # The accuracy limit at this trial's true pose and points (all are inliers: outlier_ratio is 0).
    t0 = time.perf_counter()
    keep = c.is_inlier
    cov = crb_covariance(gt, c.x[keep], c.X[keep], c.s[keep], focal, point.noise_px)
    errs = bound_errors(np.random.default_rng([seed, 1]), gt, cov, scan_s, int(cfg["bound"]["draws_per_trial"]),
                        scan_poses=(R_gt, t_gt))
    dt = (time.perf_counter() - t0) / len(errs)
    for k, e in enumerate(errs):
        add(BOUND, None, "ok", int(keep.sum()), dt, draw=k, errors=(e[0], e[1]))
    return rows
