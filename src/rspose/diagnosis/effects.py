"""Forward models of the effects, added to a twin :class:`~.twin.TwinWorld` (the registry: :mod:`.registry`).

The definitions follow the renderer's (:mod:`rspose.render.effects`); the
reported motion (the GPS/INS) stays as the dataset gives it and the *true*
motion or camera is changed:

* ``readout_time_error`` e: true readout = declared (1 + e).
* ``lens_distortion`` k: true radial k1 = declared k1 + k.
* ``focal_error`` e: declared focal = true (1 + e), so true = declared / (1 + e).
* ``lever_arm`` d (3,) m: declared cam_from_ins translation = true + d, so
  ``true_cam_from_world = (I, -d) * reported``.
* ``boresight`` a (3,) rad: declared cam_from_ins rotation = expm([a]) true:
  ``true = (E^T, t_d - E^T t_d) * reported`` with ``E = expm([a])``,
  ``t_d`` the declared cam_from_ins translation.
* ``ins_time_offset`` m s: the INS writes the pose of time t at t + m, so the
  true motion at time t is the reported one at t + m.
* ``ins_noise`` sigma m: the reported poses carry a Gauss-Markov error
  (correlation time 2 s, sigma on each position axis, sigma/100 rad on each
  orientation axis); the true motion is the reported one minus that error.
* ``angular_velocity`` M rad/s: each frame turns at an extra constant rate
  during its readout (recorded by the INS in the real data, absent from the
  twin's constant-velocity motion): M times the frame's rate in the pattern
  the GPS/INS records (axes and relative sizes, RMS 1 over the frames), or M
  about a random axis when the recording holds none. A shake turns the
  vehicle, so the camera turns about the GPS/INS origin and its centre moves
  at ``w x`` its offset from it (0.57 m on the rendered rig: up to 0.8 km/h
  at 0.4 rad/s, part of the camera's speed over the readout). The shake also shears the image, and
  SIFT localises a sheared feature off its point's projection: extra keypoint noise of
  ``k_w shear / (shear + s_w)`` px per axis (:mod:`.warp`; ``shake_warp_px``,
  ``shake_warp_half_shear``: a property of the detector and renderer, measured by
  ``scripts/measure_shake_warp_noise.py``; 0 turns it off).
* ``acceleration`` M m/s^2: an extra acceleration M along the body x axis
  during the readout.
* ``image_noise`` g grey levels: extra isotropic Gaussian keypoint noise of
  ``f(g) = k (g / 10)^p`` px per axis on top of the nominal noise
  (:func:`image_noise_px`; ``k = image_noise_px_at_10_grey``,
  ``p = image_noise_exponent``: a property of the detector, measured by
  ``scripts/measure_detector_noise.py``).
* ``motion_blur`` tau s: a feature smeared over ``L = |flow| tau`` px gets extra
  keypoint noise ``k_b max(L - L_0, 0)`` px along the image motion and ``r_b``
  times that across it (:mod:`.blur`; ``blur_noise_slope``,
  ``blur_noise_onset_px``, ``blur_across_ratio``: a property of the detector and
  renderer, measured by ``scripts/measure_blur_response.py``).
* ``rs_direction`` 1 | 2: declared direction is the opposite (1) or the other
  axis (2) of the true one.
* ``principal_point`` (dx, dy) px: declared principal point = true + (dx, dy).
* ``k2`` k: true second radial term = declared + k (OPENCV ``r (1 + k1 r^2 + k2 r^4)``).
* ``tangential`` (p1, p2): true decentring terms = declared + (p1, p2) (OPENCV's
  ``du = 2 p1 u v + p2 (r^2 + 2 u^2)``, ``dv = p1 (r^2 + 2 v^2) + 2 p2 u v``).
* ``aspect`` a: true fy = declared fy (1 + a) (declared fy = fx: true fy / fx - 1 = a).
  A declared model that cannot hold k2, (p1, p2) or fy != fx becomes ``OPENCV``.
* ``timestamp_jitter`` sigma s: every frame's declared first-row time = true + e_f, e_f
  independent ``N(0, sigma^2)`` (drawn from ``rng``): the frame's true motion is the reported
  one at ``s - e_f``.
* ``mount_vibration`` M rad/s: the camera turns on its mount about its centre relative to the
  INS body, ``cam_from_world(t) = exp(-[phi(t)]) * reported``, ``phi(t) = sum_j A_j a_j sin(2 pi
  f_j t + psi_j)`` (camera axes), ``VIBRATION_MODES`` modes drawn from ``rng`` as the renderer
  draws them (unit axes, frequencies log-uniform in ``VIBRATION_BAND_HZ``, uniform phases), rate
  amplitudes ``A_j 2 pi f_j = M sqrt(2 / VIBRATION_MODES)``: rms rate M. The INS records none of it.
* ``ins_clock_drift`` M: the INS stamps the pose of time t at ``t + M (t - t_ref)``, ``t_ref``
  halfway between the first and the last frame's first row: each frame's time offset grows
  linearly from zero at the sequence middle.

Each effect has a parameter vector (``n_params``), its scalar magnitude as
the renderer states it, and a realistic range (used by the validation).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..camera import RollingShutterCamera
from ..geometry import so3_exp
from ..render.effects import OPPOSITE, OTHER_AXIS, VIBRATION_BAND_HZ, VIBRATION_MODES
from .blur import BLUR_KEYS
from .config import DiagnosisConfig, setting
from .motion import FrameMotion
from .twin import TwinWorld, nominal_twin_world, per_frame_excess_vectors

# The recorded shake pattern (apply_angular_velocity): the twin's constant-velocity window, and the RMS excess
# rate under which the GPS/INS is taken to record none (rad/s).
RECORDED_WINDOW_S = DiagnosisConfig.motion_window_s
MIN_RECORDED_RATE = 1e-3

GM_CORRELATION_S = 2.0


@dataclass(frozen=True)
class EffectModel:
    name: str
    n_params: int
    realistic_range: tuple[float, float]   # magnitude range used by the validation
    apply: Callable[[TwinWorld, np.ndarray, "object", np.random.Generator], TwinWorld]  # forward model
    kind: str                              # "geometric" | "per_frame" | "noise" | "discrete"
    unit: str = ""                         # of the magnitude, as the report prints it
    fitter: Callable | None = None         # (FitContext, EffectModel) -> Fit (.fitters)
    refit: Callable | None = None          # (FitContext, ConsistencyProblem, EffectModel) -> Fit: the
                                           #   other cross-fitting fold (geometric, discrete)
    rolling_shutter_only: str = ""         # not fitted on a global shutter: the note it gets there
    vector_frame: str = "camera"           # the axes of a vector effect's parameters

    def magnitude(self, theta: np.ndarray) -> float:
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        return float(np.linalg.norm(theta)) if self.n_params > 1 else float(theta[0])


def camera_with(cam: RollingShutterCamera, *, focal_scale: float = 1.0, k1_add: float = 0.0,
                readout_scale: float = 1.0, direction: str | None = None, k2_add: float = 0.0,
                tangential_add=(0.0, 0.0), principal_shift=(0.0, 0.0), fy_scale: float = 1.0) -> RollingShutterCamera:
    """A copy of ``cam`` with scaled focal length (``fy`` also by ``fy_scale``), added radial k1 and
    k2, added tangential (p1, p2), a principal point moved by ``principal_shift`` px, scaled readout
    or another direction. A model that cannot hold the change becomes COLMAP ``OPENCV``
    ``[fx, fy, cx, cy, k1, k2, p1, p2]``."""
    model = cam.model
    p = [float(v) for v in cam.camera.params]
    if model == "SIMPLE_PINHOLE":
        f, cx, cy, extra = p[0], p[1], p[2], []
        fx = fy = f
    elif model == "PINHOLE":
        fx, fy, cx, cy, extra = p[0], p[1], p[2], p[3], []
    elif model in ("SIMPLE_RADIAL", "RADIAL"):
        fx = fy = p[0]
        cx, cy, extra = p[1], p[2], p[3:]
    else:  # OPENCV, FULL_OPENCV
        fx, fy, cx, cy, extra = p[0], p[1], p[2], p[3], p[4:]
    fx, fy = fx * focal_scale, fy * focal_scale * fy_scale
    cx, cy = cx + float(principal_shift[0]), cy + float(principal_shift[1])
    dp = [float(tangential_add[0]), float(tangential_add[1])]
    if (model in ("SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL") and fx == fy and k1_add == 0.0 and k2_add == 0.0
            and not any(dp)):
        new_model = model
        params = [fx, cx, cy] + list(extra)
    else:
        k = [0.0, 0.0, 0.0, 0.0]
        if model in ("SIMPLE_RADIAL",):
            k[0] = extra[0]
        elif model == "RADIAL":
            k[0], k[1] = extra[0], extra[1]
        elif model in ("OPENCV", "FULL_OPENCV"):
            k = list(extra[:4])
        k[0] += k1_add
        k[1] += k2_add
        k[2] += dp[0]
        k[3] += dp[1]
        if model == "FULL_OPENCV":
            new_model = model
            params = [fx, fy, cx, cy, k[0], k[1], k[2], k[3]] + list(extra[4:])
        else:
            new_model = "OPENCV"
            params = [fx, fy, cx, cy, k[0], k[1], k[2], k[3]]
    return RollingShutterCamera.create(new_model, cam.width, cam.height, params,
                                       cam.readout_time_s * readout_scale, direction or cam.direction)


def left_multiply_all(world: TwinWorld, left_of_frame: Callable[[int], tuple[np.ndarray, np.ndarray]]) -> dict:
    out = {}
    for f, m in world.true_motion.items():
        Rl, tl = left_of_frame(f)
        if m.left is not None:
            R0, t0 = m.left
            Rl, tl = Rl @ R0, Rl @ t0 + tl
        out[f] = m.shifted(left=(Rl, tl))
    return out


def apply_readout_time_error(world, th, ds, rng):
    return world.with_changes(true_camera=camera_with(world.true_camera, readout_scale=1.0 + float(th[0])))


def apply_lens_distortion(world, th, ds, rng):
    return world.with_changes(true_camera=camera_with(world.true_camera, k1_add=float(th[0])))


def apply_focal_error(world, th, ds, rng):
    return world.with_changes(true_camera=camera_with(world.true_camera, focal_scale=1.0 / (1.0 + float(th[0]))))


def apply_lever_arm(world, th, ds, rng):
    d = np.asarray(th, dtype=float)
    return world.with_changes(true_motion=left_multiply_all(world, lambda f: (np.eye(3), -d)))


def apply_boresight(world, th, ds, rng):
    E = so3_exp(np.asarray(th, dtype=float))
    t_d = ds.cam_from_ins[1]
    return world.with_changes(true_motion=left_multiply_all(world, lambda f: (E.T, t_d - E.T @ t_d)))


def apply_ins_time_offset(world, th, ds, rng):
    m = float(th[0])
    return world.with_changes(true_motion={f: mo.shifted(time_shift=mo.time_shift + m)
                                           for f, mo in world.true_motion.items()})


def apply_principal_point(world, th, ds, rng):
    """Declared principal point = true + theta (px, image x and y): true = declared - theta."""
    d = np.asarray(th, dtype=float)
    return world.with_changes(true_camera=camera_with(world.true_camera, principal_shift=(-d[0], -d[1])))


def apply_k2(world, th, ds, rng):
    return world.with_changes(true_camera=camera_with(world.true_camera, k2_add=float(th[0])))


def apply_tangential(world, th, ds, rng):
    return world.with_changes(true_camera=camera_with(world.true_camera, tangential_add=np.asarray(th, float)))


def apply_aspect(world, th, ds, rng):
    return world.with_changes(true_camera=camera_with(world.true_camera, fy_scale=1.0 + float(th[0])))


def clock_reference(ds) -> float:
    """``t_ref`` of ``ins_clock_drift``: halfway between the first and the last frame's first row (s)."""
    times = [ds.t_first_row(int(f)) for f in ds.frame_ids]
    return 0.5 * (min(times) + max(times))


def apply_ins_clock_drift(world, th, ds, rng):
    """The INS stamps the pose of camera time t at ``t + M (t - t_ref)``: frame f's true motion is
    the reported one shifted by ``M (t_f - t_ref)``, ``t_f`` its mid-readout (the shift's change
    over one readout, ``M T``, is below a microsecond at realistic M and is dropped)."""
    m = float(th[0])
    t_ref = clock_reference(ds)
    s_mid = 0.5 * ds.camera.readout_time_s
    return world.with_changes(true_motion={
        f: mo.shifted(time_shift=mo.time_shift + m * (ds.t_first_row(f) + s_mid - t_ref))
        for f, mo in world.true_motion.items()})


def apply_timestamp_jitter(world, th, ds, rng):
    sigma = abs(float(th[0]))
    frames = sorted(world.true_motion)
    e = rng.normal(scale=sigma, size=len(frames)) if sigma else np.zeros(len(frames))
    return world.with_changes(true_motion={f: world.true_motion[f].shifted(time_shift=world.true_motion[f].time_shift - ei)
                                           for f, ei in zip(frames, e)})


def vibration_modes(M: float, rng: np.random.Generator, n: int = VIBRATION_MODES, band=VIBRATION_BAND_HZ):
    """``(axes (n,3), freqs (n,) Hz, phases (n,), amplitudes (n,) rad)`` of a vibration of rms rate ``M``."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    freqs = np.exp(rng.uniform(np.log(band[0]), np.log(band[1]), n))
    phases = rng.uniform(0.0, 2 * np.pi, n)
    return axes, freqs, phases, M * np.sqrt(2.0 / n) / (2 * np.pi * freqs)


def _vibrated(motion, t0: float, modes):
    axes, freqs, phases, amps = modes

    def cam_from_world(s):
        s = np.atleast_1d(np.asarray(s, float))
        R, t = motion.cam_from_world(s)
        phi = (amps[None, :] * np.sin(2 * np.pi * freqs[None, :] * (t0 + s[:, None]) + phases[None, :])) @ axes
        E = so3_exp(-phi)
        return E @ R, np.einsum("nij,nj->ni", E, t)

    return FrameMotion(cam_from_world, motion.s_mid)


def apply_mount_vibration(world, th, ds, rng):
    M = abs(float(th[0]))
    if M == 0:
        return world
    modes = vibration_modes(M, rng)
    return world.with_changes(true_motion={f: _vibrated(m, ds.t_first_row(f), modes)
                                           for f, m in world.true_motion.items()})


def gauss_markov(times: np.ndarray, sigma: float, rng: np.random.Generator, dims: int = 3,
                 tau: float = GM_CORRELATION_S) -> np.ndarray:
    """First-order Gauss-Markov samples at sorted ``times`` with stationary std ``sigma``."""
    out = np.zeros((len(times), dims))
    if len(times) == 0 or sigma == 0:
        return out
    out[0] = rng.normal(scale=sigma, size=dims)
    for i in range(1, len(times)):
        phi = np.exp(-(times[i] - times[i - 1]) / tau)
        out[i] = phi * out[i - 1] + np.sqrt(1 - phi**2) * rng.normal(scale=sigma, size=dims)
    return out


def apply_ins_noise(world, th, ds, rng):
    sigma = abs(float(th[0]))
    frames = sorted(world.true_motion)
    times = np.array([ds.t_first_row(f) for f in frames])
    order = np.argsort(times)
    e_p = np.zeros((len(frames), 3))
    e_r = np.zeros((len(frames), 3))
    e_p[order] = gauss_markov(times[order], sigma, rng)
    e_r[order] = gauss_markov(times[order], sigma / 100.0, rng)
    idx = {f: i for i, f in enumerate(frames)}

    def left(f):
        i = idx[f]
        mo = world.reported_motion[f]
        R_rep = mo.cam_from_world(np.array([mo.s_mid]))[0][0]
        E = so3_exp(e_r[i])
        # reported centre = true + e_p  ->  true cam = E (reported cam + R_rep e_p)
        return E, E @ (R_rep @ e_p[i])

    return world.with_changes(true_motion=left_multiply_all(world, left))


def _random_unit(rng):
    a = rng.normal(size=3)
    return a / np.linalg.norm(a)


def recorded_rate_pattern(ds, frames, window_s: float = RECORDED_WINDOW_S) -> dict[int, np.ndarray] | None:
    """Per frame, the extra rate the GPS/INS records over the readout
    (:func:`.twin.per_frame_excess_vectors`), scaled to an RMS norm of 1 over the frames; None when
    the recording holds no excess to speak of (RMS under ``MIN_RECORDED_RATE``)."""
    frames = [int(f) for f in frames]
    rates, _ = per_frame_excess_vectors(ds, frames, window_s)
    rms = float(np.sqrt(np.mean(np.sum(rates**2, axis=1)))) if len(rates) else 0.0
    if rms < MIN_RECORDED_RATE:
        return None
    return {f: r / rms for f, r in zip(frames, rates)}


def apply_angular_velocity(world, th, ds, rng):
    """Shake of magnitude M: each frame's extra rate is M times its rate in the pattern the GPS/INS
    records (:func:`recorded_rate_pattern`: axes and relative sizes per frame, RMS 1), or about a
    random axis when the recording has none."""
    M = float(th[0])
    centre = np.asarray(ds.cam_from_ins[1], float)   # the GPS/INS origin in camera coordinates
    pattern = recorded_rate_pattern(ds, sorted(world.true_motion),
                                    float(setting(world.params, "motion_window_s")))
    new_true, new_rep = {}, {}
    for f in sorted(world.true_motion):
        rate = M * (pattern[f] if pattern is not None else _random_unit(rng))
        new_true[f] = world.true_motion[f].shifted(extra_rate=rate, rate_centre=centre)
        new_rep[f] = world.reported_motion[f].shifted(extra_rate=rate, rate_centre=centre)  # the INS records it
    return world.with_changes(true_motion=new_true, reported_motion=new_rep,
                              warp_noise_px=float(world.params.get("shake_warp_px", 0.0)),
                              warp_half_shear=float(world.params.get("shake_warp_half_shear", world.warp_half_shear)))


def apply_acceleration(world, th, ds, rng):
    M = float(th[0])
    a_cam = ds.cam_from_ins[0] @ np.array([M, 0.0, 0.0])
    new_true = {f: m.shifted(extra_accel=a_cam) for f, m in world.true_motion.items()}
    new_rep = {f: m.shifted(extra_accel=a_cam) for f, m in world.reported_motion.items()}
    return world.with_changes(true_motion=new_true, reported_motion=new_rep)


# The keypoint response to extra sensor noise, through the pipeline and the fit's statistic
# (scripts/measure_detector_noise.py --through-pipeline, twelve diag drives; the values are DiagnosisConfig's).
# The diagnosis config keys of that response, which a TwinWorld carries in its params.
IMAGE_NOISE_KEYS = ("image_noise_px_at_10_grey", "image_noise_exponent")
# Every diagnosis config key a TwinWorld carries in its params (read by the forward models).
SHAKE_WARP_KEYS = ("shake_warp_px", "shake_warp_half_shear")
TWIN_PARAM_KEYS = IMAGE_NOISE_KEYS + SHAKE_WARP_KEYS + BLUR_KEYS + ("motion_window_s",)


def image_noise_px(grey, params: dict | None = None):
    """Keypoint noise (px per axis) added by ``grey`` levels of extra sensor noise:
    ``f(g) = k (g / 10)^p``."""
    k = float(setting(params, "image_noise_px_at_10_grey"))
    e = float(setting(params, "image_noise_exponent"))
    return k * (np.abs(np.asarray(grey, float)) / 10.0) ** e


def image_noise_grey(px, params: dict | None = None):
    """Inverse of :func:`image_noise_px`: the grey levels that add ``px`` of keypoint noise."""
    k = float(setting(params, "image_noise_px_at_10_grey"))
    e = float(setting(params, "image_noise_exponent"))
    return 10.0 * (np.maximum(np.asarray(px, float), 0.0) / k) ** (1.0 / e)


def apply_image_noise(world, th, ds, rng):
    return world.with_changes(extra_noise_px=float(image_noise_px(float(th[0]), world.params)))


def apply_motion_blur(world, th, ds, rng):
    p = world.params
    return world.with_changes(blur_s=abs(float(th[0])),
                              blur_slope=float(p.get("blur_noise_slope", world.blur_slope)),
                              blur_onset_px=float(p.get("blur_noise_onset_px", world.blur_onset_px)),
                              blur_across_ratio=float(p.get("blur_across_ratio", world.blur_across_ratio)))


def apply_rs_direction(world, th, ds, rng):
    code = int(round(float(th[0])))
    decl = world.declared_camera.direction
    if code == 1:
        true_dir = OPPOSITE[decl]
    elif code == 2:
        true_dir = next(d for d, o in OTHER_AXIS.items() if o == decl)
    else:
        true_dir = decl
    return world.with_changes(true_camera=camera_with(world.true_camera, direction=true_dir))


def nominal_twin_with_params(ds, cfg: dict) -> TwinWorld:
    """The nominal twin of ``ds`` (:func:`.twin.nominal_twin_world`) carrying the config keys its
    forward models read (:data:`TWIN_PARAM_KEYS`) in its ``params``."""
    world = nominal_twin_world(ds, cfg)
    world.params.update({k: cfg[k] for k in TWIN_PARAM_KEYS})
    return world
