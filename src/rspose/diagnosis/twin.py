"""The twin: the synthetic study's simulation instantiated on one dataset.

TwinWorld model (:class:`TwinWorld`): per frame, the *true* camera motion that
generates the observations and the *reported* motion (what the GPS/INS says,
used to build the map and to score the estimates), the true camera (that
projects) and the declared one (that the estimator assumes), and the pixel
noise. The nominal world is what the declared model claims: true = reported =
the paper's constant-velocity motion fitted to the INS over a window of
``+-motion_window_s`` around each frame's mid-readout -- with
``nominal_curvature_window_s`` > 0 bent over the readout by the angular
acceleration the GPS/INS records (:func:`angular_accel_of`: a drive's suspension,
which the estimator's constant angular velocity cannot follow) -- true = declared camera,
isotropic keypoint noise of RMS ``nominal_noise_px`` per axis: Gaussian, or with
``noise_dof = nu`` a bivariate Student t (a Gaussian whose variance varies from
keypoint to keypoint as ``nu / chi2_nu``), scaled to the same RMS. Detector
errors are heavy-tailed -- most keypoints are precise, some sloppy -- so a
Gaussian of the right RMS has too large a median: on clean renders it
over-predicts the median-based map and ground-truth residuals by ~0.2 decades
while matching the RMS-based query residuals.

Three further noise models exist for experiments (``scripts/residual_structure.py --twin-models``):
*unstable features* -- a share of the tracks whose every view is off by a wide Gaussian
(``noise_contamination*``, :func:`unstable_tracks`; the nominal twin takes them from the diagnosis
config, :func:`nominal_twin_world`, off by default); an RMS growing with the SIFT scale of the real
keypoint (``noise_scale_*``); and a share of the noise that every view of a track repeats
(``noise_track_share``, :func:`track_offsets`). The last two are off in every world the diagnosis builds.

A twin run (:func:`run_twin`) replaces every real observation of a map point
by its exact rolling-shutter projection through the world (plus noise), keeps
the real query matches that no method took as an inlier as they are (the same
outliers), then runs the *same* map triangulation and localisation as the
pipeline and scores the estimates against the reported motion exactly as the
evaluate stage does (Eq. 10, 11 and the speed).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from ..camera import RollingShutterCamera
from ..geometry import so3_exp, so3_log
from ..localize import localize_frame
from ..metrics import scanline_errors
from ..model import MPS_TO_KMH, RSPose
from ..sfm.triangulation import triangulate_filtered
from .blur import DEFAULT_ACROSS_RATIO, DEFAULT_ONSET_PX, DEFAULT_SLOPE, blur_noise_px
from .motion import FrameMotion, project_exact
from .rundata import METHODS, QueryData, RunData
from .warp import shake_shear, warp_noise_px


@dataclass
class TwinWorld:
    true_camera: RollingShutterCamera
    declared_camera: RollingShutterCamera
    true_motion: dict[int, FrameMotion]
    reported_motion: dict[int, FrameMotion]
    noise_px: float
    noise_dof: float = float("inf")   # Student-t degrees of freedom of the keypoint noise (inf: Gaussian)
    # Motion blur (the motion_blur effect): exposure blur_s; a feature smeared over L = |image velocity| blur_s
    # px gets extra noise blur_slope max(L - blur_onset_px, 0) along the image motion and blur_across_ratio
    # times that across it (:mod:`.blur`, measured on paired renders).
    blur_s: float = 0.0
    blur_slope: float = DEFAULT_SLOPE
    blur_onset_px: float = DEFAULT_ONSET_PX
    blur_across_ratio: float = DEFAULT_ACROSS_RATIO
    # Extra isotropic Gaussian keypoint noise, px per axis (the image_noise effect), independent of noise_px.
    extra_noise_px: float = 0.0
    # Keypoint noise growing with the SIFT scale of the real keypoint an observation stands for:
    # RMS noise_px * (max(scale, ref) / ref)^exponent (exponent 0: the same for every keypoint).
    noise_scale_ref_px: float = 1.0
    noise_scale_exponent: float = 0.0
    # Share of the keypoint noise variance that a track repeats in every view (a feature's detector
    # error is a property of its appearance): noise = sqrt(1 - c) e_obs + sqrt(c) b_point.
    noise_track_share: float = 0.0
    # Unstable features: a share of the tracks (map points) whose every observation has instead a
    # Gaussian error of RMS noise_contamination_px per axis (a feature whose image position depends on
    # the view, e.g. at an occlusion), drawn from the track stream of :func:`unstable_tracks`.
    noise_contamination: float = 0.0
    noise_contamination_px: float = 0.0
    # Keypoint noise of a sheared image (the angular_velocity effect): extra isotropic Gaussian noise of
    # warp_noise_px * shear / (shear + warp_half_shear) px per axis, the shear that of the frame's extra
    # rate (:func:`.warp.shake_shear`), drawn from a child stream (the other draws stay common with a
    # world without it); 0 turns it off.
    warp_noise_px: float = 0.0
    warp_half_shear: float = 0.01
    label: str = "nominal"
    params: dict = field(default_factory=dict)

    def with_changes(self, **kw) -> "TwinWorld":
        return replace(self, **kw)


def smooth_motion(ds, frame_id: int, window_s: float) -> FrameMotion:
    """Constant-velocity motion of a frame from the INS: pose at mid-readout, rates over +-window."""
    T = ds.camera.readout_time_s
    t0 = ds.t_first_row(frame_id)
    s_mid = 0.5 * T
    tm = t0 + s_mid
    ta = max(tm - window_s, ds.trajectory.t_min)
    tb = min(tm + window_s, ds.trajectory.t_max)
    (Rm,), (tmv,) = ds.cam_from_world(np.array([tm]), clamp=True)
    (Ra, Rb), _ = ds.cam_from_world(np.array([ta, tb]), clamp=True)
    Ca, Cb = ds.camera_centers(np.array([ta, tb]), clamp=True)
    # Rates in the camera frame: R(s) = expm([w] (s - s_mid)) R_mid, C(s) = C_mid + (s - s_mid) R_mid^T v.
    w = so3_log(Rb @ Ra.T) / (tb - ta)
    w_cam = w  # left-multiplied rotation increments are expressed in the camera frame
    v = Rm @ (Cb - Ca) / (tb - ta)
    # First-scanline form (see rspose.model): R0 = E(-s_mid) R_mid, t0 = E(-s_mid)(t_mid + s_mid v), v0 = E(-s_mid) v.
    E = so3_exp(-s_mid * w_cam)
    base = RSPose(E @ Rm, E @ (tmv + s_mid * v), E @ v, w_cam)
    return FrameMotion(base, s_mid)


def angular_accel_of(ds, frame_id: int, window_s: float, n_samples: int = 21) -> np.ndarray:
    """The GPS/INS rotation's curvature at a frame's mid-readout ``t_m``, rad/s^2, camera axes: the
    least-squares ``alpha`` of ``log(R(t_m + tau) R(t_m)^T) = w tau + alpha tau^2 / 2`` over ``tau`` in
    +-``window_s`` (clipped to the recording; ``n_samples`` samples).

    A quadratic over +-0.1 s keeps about 80 % of the over-readout curvature of a 1-3 Hz suspension
    and only the even part of a motion: the shake effect (an odd, tapered rate ramp) has none, and
    the curvature a Gauss-Markov GPS/INS error puts in a fit over that window is about a third of the
    suspension's at the largest realistic error (one-off simulation, session 15)."""
    t_m = ds.t_first_row(frame_id) + 0.5 * ds.camera.readout_time_s
    tau = np.linspace(-window_s, window_s, n_samples)
    tau = tau[(t_m + tau >= ds.trajectory.t_min) & (t_m + tau <= ds.trajectory.t_max)]
    if len(tau) < 5 or np.ptp(tau) < window_s:
        return np.zeros(3)
    (Rm,), _ = ds.cam_from_world(np.array([t_m]), clamp=True)
    Rs, _ = ds.cam_from_world(t_m + tau, clamp=True)
    logs = so3_log(Rs @ Rm.T)
    A = np.c_[tau, 0.5 * tau**2]
    coef, *_ = np.linalg.lstsq(A, logs, rcond=None)
    return coef[1]


def per_frame_excess_vectors(ds, frames: list[int], window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, what the GPS/INS records beyond the constant-velocity motion of the twin:
    ``(rates (n,3) rad/s, camera axes; accels (n,) m/s^2, body x)``.

    Rate: the least-squares constant rate of the rotation over the readout,
    ``w = sum_s s log(R(s) R(0)^T) / sum_s s^2`` (9 samples), minus the +-``window_s`` rate of
    :func:`smooth_motion`. Acceleration: the second difference of the camera centre over the
    readout along the body x axis, minus that over +-``window_s`` (slow speed changes of the drive)."""
    T = ds.camera.readout_time_s or 0.072
    rates, accels = [], []
    R_ci = ds.cam_from_ins[0]
    for f in frames:
        t0 = ds.t_first_row(f)
        sm = smooth_motion(ds, f, window_s)
        s = np.linspace(0.0, T, 9)
        Rs, _ = ds.cam_from_world(t0 + s, clamp=True)
        logs = so3_log(Rs @ Rs[0].T)
        w = (s[:, None] * logs).sum(0) / (s * s).sum()
        rates.append(w - sm.base.w)
        C = ds.camera_centers(t0 + np.array([0.0, T / 2, T]), clamp=True)
        a_world = (C[2] - 2 * C[1] + C[0]) / (T / 2) ** 2
        R_wc, _ = ds.world_from_cam(np.array([t0 + T / 2]), clamp=True)
        a_body = R_ci.T @ (R_wc[0].T @ a_world)
        Cw = ds.camera_centers(t0 + T / 2 + np.array([-window_s, 0.0, window_s]), clamp=True)
        aw_world = (Cw[2] - 2 * Cw[1] + Cw[0]) / window_s**2
        aw_body = R_ci.T @ (R_wc[0].T @ aw_world)
        accels.append(a_body[0] - aw_body[0])
    return np.asarray(rates, float).reshape(-1, 3), np.asarray(accels, float)


def ins_motion(ds, frame_id: int) -> FrameMotion:
    """The reported motion of a frame exactly as the pipeline uses it: the interpolated GPS/INS."""
    t0 = ds.t_first_row(frame_id)
    return FrameMotion(lambda s: ds.cam_from_world(t0 + s, clamp=True), 0.5 * ds.camera.readout_time_s)


def ins_world(ds, noise_px: float, noise_dof: float = float("inf")) -> TwinWorld:
    """True = reported = the GPS/INS per scanline, true = declared camera (the hypothesis of no effect)."""
    motion = {int(f): ins_motion(ds, int(f)) for f in ds.frame_ids}
    return TwinWorld(ds.camera, ds.camera, motion, dict(motion), float(noise_px), float(noise_dof), label="ins")


def nominal_world(ds, noise_px: float, window_s: float = 0.1, noise_dof: float = float("inf"),
                  curvature_window_s: float = 0.0) -> TwinWorld:
    """:func:`smooth_motion` per frame; with ``curvature_window_s`` > 0 the rotation also bends over
    the readout as the GPS/INS records (:func:`angular_accel_of`, ``FrameMotion.angular_accel``)."""
    motion = {int(f): smooth_motion(ds, int(f), window_s) for f in ds.frame_ids}
    if curvature_window_s and ds.camera.readout_time_s:
        for f, m in motion.items():
            m.angular_accel = angular_accel_of(ds, f, curvature_window_s)
    return TwinWorld(ds.camera, ds.camera, motion, dict(motion), float(noise_px), float(noise_dof))


def nominal_twin_world(ds, cfg: dict) -> TwinWorld:
    """The diagnosis's nominal twin world from its config: :func:`nominal_world` with the core keypoint
    noise ``nominal_core_noise_px`` (default ``nominal_noise_px``) of ``nominal_noise_dof``, and the
    unstable features ``nominal_unstable_share`` / ``nominal_unstable_px`` (default none)."""
    core = float(cfg.get("nominal_core_noise_px") or cfg["nominal_noise_px"])
    world = nominal_world(ds, core, float(cfg.get("motion_window_s", 0.1)), float(cfg.get("nominal_noise_dof", np.inf)),
                          float(cfg.get("nominal_curvature_window_s") or 0.0))
    return world.with_changes(noise_contamination=float(cfg.get("nominal_unstable_share", 0.0)),
                              noise_contamination_px=float(cfg.get("nominal_unstable_px", 0.0)))


def keypoint_noise(rng: np.random.Generator, n: int, rms_px: float, dof: float = float("inf")) -> np.ndarray:
    """(n, 2) keypoint errors of RMS ``rms_px`` per axis: Gaussian, or for finite ``dof > 2`` the
    bivariate Student t ``sqrt((dof - 2) / dof) * rms * z / sqrt(chi2_dof / dof)`` (one scale per keypoint)."""
    if rms_px <= 0 or n == 0:
        return np.zeros((n, 2))
    z = rng.normal(size=(n, 2))
    if not np.isfinite(dof):
        return rms_px * z
    if dof <= 2:
        raise ValueError(f"noise_dof must be > 2 (finite variance), got {dof}")
    w = rng.chisquare(dof, size=(n, 1)) / dof
    return rms_px * np.sqrt((dof - 2.0) / dof) * z / np.sqrt(w)


def keypoint_noise_factor(world: TwinWorld, kp_scale: np.ndarray | None, n: int) -> np.ndarray:
    """(n, 1) factor on the keypoint noise RMS: ``(max(scale, ref) / ref)^exponent`` per keypoint
    (1 where the exponent is 0 or the scales are unknown)."""
    if world.noise_scale_exponent == 0.0 or kp_scale is None:
        return np.ones((n, 1))
    s = np.maximum(np.asarray(kp_scale, float).reshape(-1, 1), world.noise_scale_ref_px)
    return (s / world.noise_scale_ref_px) ** world.noise_scale_exponent


def unstable_tracks(world: TwinWorld, n_points: int, seed: int) -> np.ndarray | None:
    """(n_points,) bool: the map points that are unstable features (share ``noise_contamination``),
    from their own stream of ``seed``; None when the share is 0."""
    if world.noise_contamination <= 0.0:
        return None
    return np.random.default_rng([int(seed), 3]).random(n_points) < world.noise_contamination


def track_offsets(world: TwinWorld, n_points: int, seed: int) -> np.ndarray | None:
    """(n_points, 2) unit-RMS keypoint errors that each map point's observations share (the
    ``noise_track_share`` part of the noise), from their own stream of ``seed``; None when the share is 0."""
    if world.noise_track_share <= 0.0:
        return None
    return keypoint_noise(np.random.default_rng([int(seed), 2]), n_points, 1.0, world.noise_dof)


def _noisy_projection(world: TwinWorld, motion: FrameMotion, X: np.ndarray, rng: np.random.Generator,
                      kp_scale: np.ndarray | None = None, shared: np.ndarray | None = None,
                      unstable: np.ndarray | None = None):
    """Exact projection plus keypoint noise. ``unstable`` (n,) bool: observations of unstable-feature
    tracks (:func:`unstable_tracks`), whose noise is the wide Gaussian instead; ``shared`` (n, 2): the
    unit-RMS track errors of these observations' points (:func:`track_offsets`), mixed in with variance
    share ``noise_track_share``; ``kp_scale`` (n,): the SIFT scales of the scale law."""
    xy, _ = project_exact(world.true_camera, motion, X)
    noise = keypoint_noise(rng, len(xy), world.noise_px, world.noise_dof)
    if unstable is not None and len(xy):
        wide = np.asarray(unstable, bool)
        noise[wide] = world.noise_contamination_px * rng.normal(size=(int(wide.sum()), 2))
    if shared is not None:
        c = world.noise_track_share
        noise = np.sqrt(1.0 - c) * noise + np.sqrt(c) * world.noise_px * shared
    noise = noise * keypoint_noise_factor(world, kp_scale, len(xy))
    if world.blur_s > 0 and len(X):
        # Image velocity from a finite difference of the motion over 1 ms.
        xy2, _ = project_exact(world.true_camera, motion.shifted(time_shift=motion.time_shift + 1e-3), X)
        flow = (xy2 - xy) / 1e-3
        speed = np.linalg.norm(flow, axis=1, keepdims=True)
        direction = np.where(speed > 0, flow / np.maximum(speed, 1e-12), 0.0)
        normal = np.c_[-direction[:, 1], direction[:, 0]]
        sigma = blur_noise_px(speed * world.blur_s, world.blur_slope, world.blur_onset_px)
        # From a child stream: the other draws stay common with a world without blur (common random numbers).
        e = rng.spawn(1)[0].normal(size=(len(X), 2))
        noise = noise + sigma * (direction * e[:, :1] + world.blur_across_ratio * normal * e[:, 1:])
    if world.extra_noise_px > 0:
        noise = noise + world.extra_noise_px * rng.normal(size=(len(X), 2))
    if world.warp_noise_px > 0 and motion.extra_rate is not None and len(X):
        shear = shake_shear(world.true_camera, motion.extra_rate, xy)
        sigma = warp_noise_px(shear, world.warp_noise_px, world.warp_half_shear)
        noise = noise + sigma[:, None] * rng.spawn(1)[0].normal(size=(len(X), 2))
    return xy + noise


def speed_of(motion: FrameMotion, s: float, h: float = 1e-3) -> float:
    """|dC/ds| of a motion's camera centre at time ``s`` (central difference)."""
    R, t = motion.cam_from_world(np.array([s - h, s + h]))
    C = -np.einsum("nji,nj->ni", R, t)
    return float(np.linalg.norm(C[1] - C[0]) / (2 * h))


def triangulate_map(run: RunData, world: TwinWorld, rng: np.random.Generator, map_cfg: dict,
                    shared: np.ndarray | None = None, unstable: np.ndarray | None = None):
    """Twin map: the real tracks re-observed through the world, triangulated with the reported motion
    (``shared``, ``unstable``: the track errors of :func:`track_offsets` and the unstable tracks of
    :func:`unstable_tracks`, per real point)."""
    cam = world.declared_camera
    xyz = run.xyz
    xy = np.full((len(run.obs_point), 2), np.nan)
    for f in np.unique(run.obs_frame):
        sel = np.flatnonzero(run.obs_frame == f)
        xy[sel] = _noisy_projection(world, world.true_motion[int(f)], xyz[run.obs_point[sel]], rng,
                                    None if run.obs_scale is None else run.obs_scale[sel],
                                    None if shared is None else shared[run.obs_point[sel]],
                                    None if unstable is None else unstable[run.obs_point[sel]])
    idx = np.flatnonzero(cam.in_image(xy))
    tri, new_id = triangulate_tracks(run.obs_point[idx], run.obs_frame[idx], xy[idx], cam, world.reported_motion,
                                     len(xyz), map_cfg)
    return tri, new_id, xy, idx


def triangulate_tracks(point: np.ndarray, frame: np.ndarray, xy: np.ndarray, cam: RollingShutterCamera,
                       motion: dict[int, FrameMotion], n_points: int, map_cfg: dict):
    """The map stage's triangulation (``triangulate_filtered`` with the map config) of observations
    ``xy`` of real points ``point`` in frames ``frame``, through ``cam`` at the per-scanline poses of
    ``motion``. Returns ``(tri, new_id)``: new_id maps a real point index to its index in ``tri``
    (-1 where it was dropped)."""
    R = np.empty((len(xy), 3, 3))
    t = np.empty((len(xy), 3))
    s = cam.time_of_pixel(xy)
    for f in np.unique(frame):
        sel = frame == f
        R[sel], t[sel] = motion[int(f)].cam_from_world(s[sel])
    tri = triangulate_filtered(point, cam.undistort(xy), xy, R, t, cam,
                               max_reproj_px=float(map_cfg.get("max_reproj_px", 1.0)),
                               min_angle_deg=float(map_cfg.get("min_angle_deg", 1.0)),
                               min_track_length=int(map_cfg.get("min_track_length", 2)))
    new_id = np.full(n_points, -1)
    sel = tri.obs_point >= 0
    new_id[point[sel]] = tri.obs_point[sel]
    return tri, new_id


def pose_errors(pose, cam: RollingShutterCamera, R_gt, t_gt, s_eval, speed_gt_mps: float) -> dict:
    """The evaluate stage's errors of an estimate against ground-truth poses at ``s_eval``: mean
    rotation angle, mean camera-centre distance (Eq. 10, 11) and the speed error (NaN for a global
    shutter); all NaN when there is no estimate."""
    if pose is None:
        return {"dtheta_rad": np.nan, "dt_m": np.nan, "speed_err_kmh": np.nan}
    dth, dt = scanline_errors(pose, R_gt, t_gt, s_eval)
    return {"dtheta_rad": dth, "dt_m": dt,
            "speed_err_kmh": abs(pose.speed_mps - speed_gt_mps) * MPS_TO_KMH if cam.readout_time_s > 0 else np.nan}


def localize_twin_frame(run: RunData, world: TwinWorld, f: int, X_map: np.ndarray, new_id: np.ndarray,
                        rng: np.random.Generator, cfg: dict, seed: int, n_scanlines: int = 64,
                        collect: list | None = None, synth: dict | None = None,
                        shared: np.ndarray | None = None, unstable: np.ndarray | None = None) -> list[dict]:
    q = run.queries[f]
    cam = world.declared_camera
    rows = []
    keep = new_id[q.point] >= 0 if len(q.point) else np.zeros(0, bool)
    inl = q.inlier_union()
    xy = q.xy.copy()
    if inl.any():
        xy[inl] = _noisy_projection(world, world.true_motion[f], run.xyz[q.point[inl]], rng,
                                    None if q.scale is None else q.scale[inl],
                                    None if shared is None else shared[q.point[inl]],
                                    None if unstable is None else unstable[q.point[inl]])
    keep &= np.isfinite(xy).all(axis=1)
    xy = xy[keep]
    X = X_map[new_id[q.point[keep]]] if keep.any() else np.zeros((0, 3))
    x_n = cam.undistort(xy)
    s = cam.time_of_pixel(xy)
    rep = world.reported_motion[f]
    s_eval = cam.scanline_times(n_scanlines) if cam.readout_time_s > 0 else np.zeros(1)
    R_gt, t_gt = rep.cam_from_world(s_eval)
    speed_gt = speed_of(rep, 0.5 * cam.readout_time_s)
    gt_res = gt_residual_rms(cam, rep, xy[inl[keep]], X[inl[keep]])
    qd = QueryData(f, xy, new_id[q.point[keep]], scale=None if q.scale is None else q.scale[keep]) \
        if synth is not None else None
    for m in METHODS:
        r = localize_frame(m, x_n, X, s, cam, cfg, seed=seed)
        if qd is not None:
            qd.inliers[m] = r.inliers
            qd.poses[m] = r.pose
        row = {"frame_id": f, "method": m, "status": r.status, "n_matches": len(xy), "n_inliers": r.n_inliers,
               "gt_residual_px": gt_res,
               "speed_est_kmh": r.pose.speed_kmh if r.pose is not None else np.nan,
               "speed_gt_kmh": speed_gt * MPS_TO_KMH}
        row.update(pose_errors(r.pose, cam, R_gt, t_gt, s_eval, speed_gt))
        if r.pose is not None:
            Y = r.pose.transform(X[r.inliers], s[r.inliers])
            res = cam.focal_px * np.linalg.norm(Y[:, :2] / Y[:, 2:3] - x_n[r.inliers], axis=1)
            if collect is not None and m == "rs_refined":
                collect.append(residual_profile(cam, r.pose, xy[r.inliers], X[r.inliers]))
            row["residual_px"] = float(np.sqrt(np.mean(res**2))) if len(res) else np.nan
        else:
            row["residual_px"] = np.nan
        rows.append(row)
    if qd is not None:
        synth[f] = qd
    return rows


def gt_residual_rms(cam: RollingShutterCamera, motion: FrameMotion, xy: np.ndarray, X: np.ndarray) -> float:
    """RMS raw-pixel residual of observations ``xy`` of points ``X`` at the reported (GPS/INS) motion."""
    if len(xy) == 0:
        return np.nan
    R, t = motion.cam_from_world(cam.time_of_pixel(xy))
    r = cam.img_from_cam(np.einsum("nij,nj->ni", R, X) + t) - xy
    d2 = np.sum(r**2, axis=1)
    d2 = d2[np.isfinite(d2)]
    return float(np.sqrt(np.median(d2))) if len(d2) else np.nan


def residual_profile(cam: RollingShutterCamera, pose: RSPose, xy: np.ndarray, X: np.ndarray) -> dict:
    """Residual vectors (px) of a pose on its inliers with their row, column, radius and depth."""
    s = cam.time_of_pixel(xy)
    Y = pose.transform(X, s)
    r = cam.focal_px * (Y[:, :2] / Y[:, 2:3] - cam.undistort(xy))
    pp = np.array([cam.width / 2.0, cam.height / 2.0])
    return {"r": r, "row": xy[:, 1], "col": xy[:, 0], "radius": np.linalg.norm(xy - pp, axis=1), "depth": Y[:, 2]}


def merge_profiles(profiles: list[dict]) -> dict:
    keys = ("r", "row", "col", "radius", "depth")
    if not profiles:
        return {"r": np.zeros((0, 2)), "row": np.zeros(0), "col": np.zeros(0), "radius": np.zeros(0), "depth": np.zeros(0)}
    return {k: np.concatenate([p[k] for p in profiles]) for k in keys}


@dataclass
class TwinRun:
    frames: pd.DataFrame      # one row per query frame and method
    map_error_px: np.ndarray  # per twin map point
    map_kept: float           # fraction of real points the twin map keeps
    residuals: dict | None = None


def twin_rng(seed: int, frame_id: int | None = None) -> np.random.Generator:
    """The random stream of a twin run's map (``frame_id`` None) or of one query frame."""
    return np.random.default_rng([int(seed), 0] if frame_id is None else [int(seed), 1, int(frame_id)])


def run_twin(run: RunData, world: TwinWorld, seed: int, frames: list[int] | None = None,
             map_cfg: dict | None = None, loc_cfg: dict | None = None, perfect_map: bool = False) -> TwinRun:
    """One twin run; ``perfect_map`` localises against the scene points themselves (a hybrid run).

    Random numbers are common across runs of the same ``seed``: the map and every
    query frame draw from their own stream (:func:`twin_rng`), so a run on a subset
    of the frames, or in another world, sees the same noise on the frames it shares
    with a run of the nominal world, and their difference is the world's alone.
    """
    shared = track_offsets(world, len(run.xyz), seed)
    unstable = unstable_tracks(world, len(run.xyz), seed)
    if perfect_map:
        X_map, new_id, err = run.xyz, np.arange(len(run.xyz)), np.zeros(len(run.xyz))
    else:
        tri, new_id, _, _ = triangulate_map(run, world, twin_rng(seed), map_cfg or {}, shared, unstable)
        X_map, err = tri.xyz, tri.error_px
    rows: list[dict] = []
    prof: list[dict] = []
    for f in frames if frames is not None else run.query_ids:
        rows += localize_twin_frame(run, world, f, X_map, new_id, twin_rng(seed, f), loc_cfg or run.localize_cfg,
                                    seed + f, collect=prof, shared=shared, unstable=unstable)
    return TwinRun(pd.DataFrame(rows), err, float(np.mean(new_id >= 0)) if len(new_id) else 0.0,
                   merge_profiles(prof))


def synthesize_run(run: RunData, world: TwinWorld, seed: int, map_cfg: dict | None = None) -> RunData:
    """A complete 'real' run made by the world: its map, matches, estimates and errors.

    The observations of the real run's tracks and matches are regenerated
    through ``world`` (true motion and camera), the map is triangulated with the
    reported motion and the declared camera, and every query is localised and
    scored, exactly as a twin run. Used to test the diagnosis on data whose
    effects are known.
    """
    shared = track_offsets(world, len(run.xyz), seed)
    unstable = unstable_tracks(world, len(run.xyz), seed)
    tri, new_id, xy, idx = triangulate_map(run, world, twin_rng(seed), map_cfg or {}, shared, unstable)
    kept = tri.obs_point >= 0
    synth: dict = {}
    rows: list[dict] = []
    for f in run.query_ids:
        rows += localize_twin_frame(run, world, f, tri.xyz, new_id, twin_rng(seed, f), run.localize_cfg, seed + f,
                                    synth=synth, shared=shared, unstable=unstable)
    return RunData(run.dataset, tri.xyz, tri.error_px, tri.obs_point[kept], run.obs_frame[idx[kept]],
                   xy[idx[kept]], synth, pd.DataFrame(rows), dict(run.localize_cfg),
                   None if run.obs_scale is None else run.obs_scale[idx[kept]])
