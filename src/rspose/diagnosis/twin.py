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

The observation noise is drawn by :mod:`.twin_noise`; a twin run by :mod:`.twin_run`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..camera import RollingShutterCamera
from ..geometry import so3_exp, so3_log
from ..model import RSPose
from .blur import DEFAULT_ACROSS_RATIO, DEFAULT_ONSET_PX, DEFAULT_SLOPE
from .config import setting
from .motion import FrameMotion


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
    suspension's at the largest realistic error (a one-off simulation)."""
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
    core = float(setting(cfg, "nominal_core_noise_px") or setting(cfg, "nominal_noise_px"))
    # A config saved before the noise-dof and curvature keys existed ran with Gaussian noise and no
    # curvature: their absence means exactly that (--rediagnose of saved rounds).
    world = nominal_world(ds, core, float(setting(cfg, "motion_window_s")), float(cfg.get("nominal_noise_dof", np.inf)),
                          float(cfg.get("nominal_curvature_window_s") or 0.0))
    return world.with_changes(noise_contamination=float(setting(cfg, "nominal_unstable_share")),
                              noise_contamination_px=float(setting(cfg, "nominal_unstable_px")))
