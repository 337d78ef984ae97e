"""Render a whole ``rspose-dataset/1`` sequence from a preset (quaternions scalar-first).

Pipeline: preset -> city (:mod:`.city`) -> car drive (:mod:`.drive`) ->
true motion with the motion effects -> true camera and ``cam_from_ins`` ->
every frame ray cast at 4 Hz (:mod:`.raster`) at its true time (timestamp
jitter), with the camera's mount vibration and any moving cars, exposed
(:mod:`.sensor`) and written as PNG -> ``ins.csv`` at 100 Hz from the true
trajectory of the INS body (plus INS noise / clock offset and drift) ->
``frames.csv`` with the declared frame times -> ``dataset.yaml`` with the *declared* calibration and
the platform :data:`.rig.PLATFORM` (format 1.1; it is not part of the
configuration hash: metadata only).
The true values go to ``truth_out`` only (never inside the dataset folder):
``t_first_row_s`` there is the true first-row time of each frame, the
per-scanline ``cam_from_world`` the true camera poses; entries of the effects
added after the first twelve appear only when those effects are given, so a
rendering without them keeps the truth file it always had.

Seeds: every random stream is ``SeedSequence([seed, stream, ...])`` so the
same seed gives the same bytes, whatever the number of workers. An optional
``route_seed`` takes the city and the drive (the route) from its own streams,
the effects' axes from ``seed`` and every noise stream from both
(:func:`noise_stream`): two renders with one ``seed`` and two route seeds are
two recordings of one rig (the same injected calibration error, independent
noise) on two streets. Without it the route comes from ``seed``,
so a rendering without it keeps the bytes it always had.

Resume: images are written atomically; ``<out>.render-state.json`` next to
the folder records a hash of the configuration. A rerun with the same
configuration keeps the finished images and renders the rest.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import shutil
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from copy import deepcopy
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from ..camera import RollingShutterCamera
from ..config import ConfigError, build, read_yaml
from ..dataset.writer import write_metadata
from ..geometry import compose_rigid, invert_rigid, rotmat_to_quat, so3_exp
from .city import CityParams, build_city
from .effects import EffectError, true_direction
from .raster import render_frame
from .readout import BentReadoutCamera
from .rig import PLATFORM, cam_from_ins, make_camera
from .sensor import SensorParams, expose
from .drive import Drive, DriveParams
from .traffic import Traffic
from .vibration import Vibration

PRESET_DIR = Path(__file__).resolve().parents[3] / "configs" / "presets"
STREAM = {"city": 1, "drive": 2, "effects": 3, "noise": 4, "extra_noise": 5, "ins_noise": 6, "calibration": 7,
          "timestamp_jitter": 8, "mount_vibration": 9, "moving_cars": 10}
EFFECT_MARGIN_S = 0.010
EFFECT_TAPER_S = 0.060
INS_NOISE_TAU_S = 2.0
INS_ROT_PER_M = 0.01  # orientation sigma (rad) per metre of position sigma
RENDER_VERSION = 2  # bump when the pixels of a given configuration change (resume must not mix versions)


class PresetError(ConfigError):
    """A preset is missing, or a key or value of it is invalid (one line naming the key and the file)."""


def _rng(seed: int, *stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), *map(int, stream)]))


@dataclass
class CameraSpec:
    width: int = 1944
    height: int = 2592
    hfov_deg: float = 55.0
    k1: float = -0.02
    readout_time_s: float = 0.072
    direction: str = "top_to_bottom"


@dataclass
class RigSpec:
    yaw_deg: float = 0.0
    pitch_deg: float = 4.0
    roll_deg: float = 0.0
    position_in_ins: list[float] = field(default_factory=lambda: [0.35, 0.0, 0.45])


@dataclass
class RenderSpec:
    edge_aa: int = 2
    workers: int = 2
    blur_samples: int = 6


@dataclass
class Preset:
    name: str
    seed: int = 0
    frames: int = 40
    frame_rate_hz: float = 4.0
    first_frame_s: float = 1.0
    ins_rate_hz: float = 100.0
    license: str = ("synthetic, rendered by rspose (scripts/make_dataset.py); textures from sample photographs "
                    "bundled with scikit-image (CC0 / public domain, as documented in skimage.data)")
    camera: CameraSpec = field(default_factory=CameraSpec)
    rig: RigSpec = field(default_factory=RigSpec)
    city: CityParams = field(default_factory=CityParams)
    drive: DriveParams = field(default_factory=DriveParams)
    sensor: SensorParams = field(default_factory=SensorParams)
    render: RenderSpec = field(default_factory=RenderSpec)

    @staticmethod
    def from_dict(d: dict[str, Any], source: str = "<preset>") -> "Preset":
        """A preset from a nested mapping, checked by :func:`rspose.config.build` (``name`` is required)."""
        try:
            return build(Preset, d, source)
        except ConfigError as e:
            raise PresetError(str(e)) from None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def load_preset(name_or_path: str | Path) -> Preset:
    """A preset by name (``configs/presets/<name>.yaml``) or path."""
    p = Path(name_or_path)
    if not p.suffix:
        p = PRESET_DIR / f"{name_or_path}.yaml"
    if not p.is_file():
        avail = sorted(x.stem for x in PRESET_DIR.glob("*.yaml"))
        raise PresetError(f"preset {name_or_path!r} not found (available: {', '.join(avail)})")
    try:
        data = read_yaml(p)
    except ConfigError as e:
        raise PresetError(str(e)) from None
    return Preset.from_dict(data, str(p))


# ------------------------------------------------------------------ the world
def effect_axes(seed: int, n_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The seeded unit vectors of the effects: lever-arm direction (3,), boresight axis (3,) and one
    shake axis per frame (n_frames, 3). A function of the seed alone, so that a validation can
    rebuild the true effect vector of a rendering without rendering it."""
    erng = _rng(seed, STREAM["effects"])
    lever_dir = _unit(erng.normal(size=3))
    bore_axis = _unit(erng.normal(size=3))
    shake_axes = np.array([_unit(v) for v in erng.normal(size=(n_frames, 3))])
    return lever_dir, bore_axis, shake_axes


def calibration_axes(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The seeded unit 2-vectors of the camera-grade effects: the principal-point direction (image
    x, y) and the tangential direction (p1, p2). A function of the seed alone, like :func:`effect_axes`."""
    crng = _rng(seed, STREAM["calibration"])
    return _unit(crng.normal(size=2)), _unit(crng.normal(size=2))


def timestamp_jitter(seed: int, n_frames: int, sigma_s: float, route_seed: int | None = None) -> np.ndarray:
    """Per-frame error ``declared - true`` of ``t_first_row_s`` (s): ``sigma_s`` times seeded N(0, 1)
    (from the route seed too when one is given: :func:`noise_stream`)."""
    return sigma_s * noise_stream(seed, route_seed, STREAM["timestamp_jitter"]).normal(size=n_frames)


def noise_stream(seed: int, route_seed: int | None, *stream: int) -> np.random.Generator:
    """The generator of a noise stream: from ``seed``, and from the route seed too when one is given
    (two recordings of one rig get independent noise; the trailing 1 keeps ``route_seed = 0`` apart
    from no route seed, which SeedSequence's zero padding would not)."""
    return _rng(seed, *stream) if route_seed is None else _rng(seed, *stream, int(route_seed), 1)


def true_camera(c: CameraSpec, f_declared: float, eff: dict[str, float | str], seed: int) -> RollingShutterCamera:
    """The true camera of the effects (:mod:`.effects`) given the declared one (``SIMPLE_RADIAL`` focal
    ``f_declared``, principal point at the centre, k1 ``c.k1``): ``SIMPLE_RADIAL`` unless k2, tangential
    or aspect is on, then ``OPENCV``; a :class:`.readout.BentReadoutCamera` with nonlinear line timing."""
    fx = f_declared / (1 + float(eff.get("focal_error", 0.0)))  # declared = true * (1 + M)
    k1 = c.k1 + float(eff.get("lens_distortion", 0.0))
    readout = c.readout_time_s * (1 + float(eff.get("readout_time_error", 0.0)))
    direction = true_direction(c.direction, eff.get("rs_direction"))
    cx, cy = c.width / 2, c.height / 2
    pp_dir, tan_dir = calibration_axes(seed)
    m_pp = float(eff.get("principal_point", 0.0))
    if m_pp:  # declared = true + M u
        cx, cy = cx - m_pp * pp_dir[0], cy - m_pp * pp_dir[1]
    k2 = float(eff.get("k2", 0.0))
    p1, p2 = float(eff.get("tangential", 0.0)) * tan_dir if eff.get("tangential") else (0.0, 0.0)
    aspect = float(eff.get("aspect", 0.0))
    if k2 or p1 or p2 or aspect:
        model, params = "OPENCV", [fx, fx * (1 + aspect), cx, cy, k1, k2, p1, p2]
    else:
        model, params = "SIMPLE_RADIAL", [fx, cx, cy, k1]
    bend = float(eff.get("nonlinear_line_timing", 0.0))
    if bend:
        base = RollingShutterCamera.create(model, c.width, c.height, params)
        return BentReadoutCamera(base.camera, readout, direction, bend)
    return RollingShutterCamera.create(model, c.width, c.height, params, readout, direction)


def bump_window(tau: np.ndarray, half: float) -> np.ndarray:
    """1 on |tau| <= half, cosine taper to 0 over EFFECT_TAPER_S, C1-smooth."""
    a = np.abs(tau)
    b = np.where(a <= half, 1.0, 0.0)
    m = (a > half) & (a < half + EFFECT_TAPER_S)
    b[m] = 0.5 * (1 + np.cos(np.pi * (a[m] - half) / EFFECT_TAPER_S))
    return b


class Rendering:
    """True and declared quantities of one rendering (see module docstring)."""

    def __init__(self, preset: Preset, seed: int, effects: dict[str, float | str], route_seed: int | None = None):
        self.preset = preset
        self.seed = seed
        self.route_seed = route_seed
        self.effects = effects
        P = preset
        rs = seed if route_seed is None else int(route_seed)
        self.scene = build_city(int(_rng(rs, STREAM["city"]).integers(2**31)), P.city)
        n = P.frames
        need = P.first_frame_s + (n - 1) / P.frame_rate_hz + P.camera.readout_time_s + 1.0
        dp = deepcopy(P.drive)
        dp.duration_s = need
        drive_seed = int(_rng(rs, STREAM["drive"]).integers(2**31))
        for _ in range(8):
            self.drive = Drive(self.scene.xs, self.scene.ys, dp, drive_seed)
            if self.drive.duration >= need:
                break
            dp.length_m *= 1.25
        else:
            raise PresetError(f"could not plan a drive of {need:.1f} s")
        self.t_end = need
        self.frame_ids = np.arange(n)
        self.t_first_row = P.first_frame_s + self.frame_ids / P.frame_rate_hz  # declared (frames.csv)
        # true exposure times: declared = true + e_k (timestamp_jitter)
        self.jitter = timestamp_jitter(seed, n, float(effects["timestamp_jitter"]), route_seed) \
            if effects.get("timestamp_jitter") \
            else None
        self.t_first_row_true = self.t_first_row if self.jitter is None else self.t_first_row - self.jitter

        # cameras: the dataset declares the nominal (preset) calibration; the effects move the truth
        c = P.camera
        eff = effects
        self.camera_declared = make_camera(c.width, c.height, c.hfov_deg, c.k1, c.readout_time_s, c.direction)
        self.camera_true = true_camera(c, float(self.camera_declared.camera.params[0]), eff, seed)
        if self.jitter is not None:
            lo, hi = self.t_first_row_true.min(), self.t_first_row_true.max() + self.camera_true.readout_time_s
            if lo < 0 or hi > self.t_end:
                raise EffectError(f"effect timestamp_jitter: a true frame time leaves the drive [0, {self.t_end:.2f}] s; "
                                  "use a smaller sigma")
        # INS clock: written = t + offset + drift (t - t_ref), t_ref the sequence's middle
        self.t_ref = 0.5 * (self.t_first_row[0] + self.t_first_row[-1])
        self.vibration = Vibration.draw(float(eff["mount_vibration"]), self.noise_rng(STREAM["mount_vibration"])) \
            if eff.get("mount_vibration") else None
        self.traffic = Traffic.draw(int(eff["moving_cars"]), self.drive, self.t_first_row[0], self.t_first_row[-1],
                                    self.noise_rng(STREAM["moving_cars"])) if eff.get("moving_cars") else None
        # rig: declared = nominal; true = nominal corrected by the (unknown) errors
        r = P.rig
        self.cam_from_ins_declared = cam_from_ins(r.yaw_deg, r.pitch_deg, r.roll_deg, r.position_in_ins)
        self.lever_dir, self.bore_axis, self.shake_axes = effect_axes(seed, n)
        R, t = self.cam_from_ins_declared
        # declared t = true t + M u ; declared R = exp(M [a]) true R
        t_true = t - float(eff.get("lever_arm", 0.0)) * self.lever_dir
        R_true = so3_exp(-float(eff.get("boresight", 0.0)) * self.bore_axis) @ R
        self.cam_from_ins_true = (R_true, t_true)
        self.ins_from_cam_true = invert_rigid(*self.cam_from_ins_true)
        self.exposure_s = float(eff.get("motion_blur", 0.0))

    # true motion ----------------------------------------------------------
    def world_from_ins_true(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Drive plus the motion effects (angular_velocity, acceleration)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        R, p = self.drive.world_from_ins(t)
        w_mag = float(self.effects.get("angular_velocity", 0.0))
        a_mag = float(self.effects.get("acceleration", 0.0))
        if w_mag or a_mag:
            T = self.camera_true.readout_time_s
            half = 0.5 * T + EFFECT_MARGIN_S
            mids = self.t_first_row_true + 0.5 * T
            k = np.clip(np.rint((t - mids[0]) * self.preset.frame_rate_hz).astype(int), 0, len(mids) - 1)
            tau = t - mids[k]
            b = bump_window(tau, half)
            if w_mag:
                phi = (w_mag * tau * b)[:, None] * self.shake_axes[k]
                R = R @ so3_exp(phi)
            if a_mag:
                dx = a_mag * 0.5 * tau**2 * b
                p = p + R[:, :, 0] * dx[:, None]
        return R, p

    def world_from_cam_true(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """INS body * true rig, then the mount vibration about the optical centre (if on)."""
        R, p = self.world_from_ins_true(t)
        Ric, tic = self.ins_from_cam_true
        R, C = compose_rigid(R, p, Ric[None], tic[None])
        if self.vibration is not None:
            R = R @ so3_exp(self.vibration.rotvec(t))
        return R, C

    def cam_from_world_true(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return invert_rigid(*self.world_from_cam_true(t))

    def noise_rng(self, *stream: int) -> np.random.Generator:
        """This rendering's :func:`noise_stream`."""
        return noise_stream(self.seed, self.route_seed, *stream)

    # declared INS ---------------------------------------------------------
    def ins_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """INS rows as written: times (with clock offset), positions, quaternions (with noise)."""
        dt = 1.0 / self.preset.ins_rate_hz
        t = np.round(np.arange(0.0, self.t_end + 0.5 * dt, dt), 9)
        R, p = self.world_from_ins_true(t)
        sig = float(self.effects.get("ins_noise", 0.0))
        if sig > 0:
            rng = self.noise_rng(STREAM["ins_noise"])
            rho = np.exp(-dt / INS_NOISE_TAU_S)
            e = np.empty((len(t), 6))
            e[0] = rng.normal(size=6)
            innov = rng.normal(size=(len(t), 6)) * np.sqrt(1 - rho**2)
            for i in range(1, len(t)):
                e[i] = rho * e[i - 1] + innov[i]
            p = p + sig * e[:, :3]
            R = R @ so3_exp(sig * INS_ROT_PER_M * e[:, 3:])
        t_written = t + float(self.effects.get("ins_time_offset", 0.0))
        drift = float(self.effects.get("ins_clock_drift", 0.0))
        if drift:
            t_written = t_written + drift * (t - self.t_ref)
        return t_written, p, rotmat_to_quat(R)

    # truth ----------------------------------------------------------------
    def truth(self) -> dict[str, Any]:
        cam = self.camera_true
        N = cam.n_scanlines
        s = cam.scanline_times()
        F = len(self.frame_ids)
        Rs = np.empty((F, N, 3, 3))
        ts = np.empty((F, N, 3))
        for i, t0 in enumerate(self.t_first_row_true):
            Rs[i], ts[i] = self.cam_from_world_true(t0 + s)
        dt = 1.0 / self.preset.ins_rate_hz
        t_ins = np.round(np.arange(0.0, self.t_end + 0.5 * dt, dt), 9)
        R, p = self.world_from_ins_true(t_ins)
        meta = {
            "format": "rspose-truth/1",
            "preset": self.preset.name,
            "seed": self.seed,
            **({} if self.route_seed is None else {"route_seed": int(self.route_seed)}),
            "effects": self.effects,
            "camera_true": cam.to_dict(),
            "camera_declared": self.camera_declared.to_dict(),
            "cam_from_ins_true": _rigid_dict(self.cam_from_ins_true),
            "cam_from_ins_declared": _rigid_dict(self.cam_from_ins_declared),
            "exposure_s": self.exposure_s,
            "ins_noise": {"position_sigma_m": float(self.effects.get("ins_noise", 0.0)),
                           "orientation_sigma_rad": float(self.effects.get("ins_noise", 0.0)) * INS_ROT_PER_M,
                           "correlation_time_s": INS_NOISE_TAU_S},
            "ins_time_offset_s": float(self.effects.get("ins_time_offset", 0.0)),
            "lever_arm_direction": [float(x) for x in self.lever_dir],
            "boresight_axis": [float(x) for x in self.bore_axis],
            "scanline_times": "scanline j (0-based, along the TRUE readout direction) is exposed at "
                              "t_first_row_s + readout_true * (j + 0.5) / n_scanlines",
            "quaternions": "scalar-first (qw, qx, qy, qz)",
        }
        meta.update(self._new_effects_meta())
        arrays = {}
        if self.jitter is not None:
            arrays = {"t_first_row_declared_s": self.t_first_row, "timestamp_jitter_s": self.jitter}
        return {
            "meta_json": np.array(json.dumps(meta, sort_keys=True)),
            "frame_ids": self.frame_ids,
            "t_first_row_s": self.t_first_row_true,
            **arrays,
            "scanline_s": s,
            "cam_from_world_R": Rs,
            "cam_from_world_t": ts,
            "ins_true_t_s": t_ins,
            "ins_true_position": p,
            "ins_true_quat": rotmat_to_quat(R),
        }


    def _new_effects_meta(self) -> dict[str, Any]:
        """Truth entries of the camera-grade, timing and out-of-catalogue effects, only for those given
        (a rendering without them keeps the truth file it always had)."""
        eff, out = self.effects, {}
        pp_dir, tan_dir = calibration_axes(self.seed)
        if "principal_point" in eff:
            out["principal_point_direction"] = [float(x) for x in pp_dir]
        if "tangential" in eff:
            out["tangential_direction"] = [float(x) for x in tan_dir]
        if "timestamp_jitter" in eff:
            out["t_first_row_s"] = "the TRUE first-row times; frames.csv declares t_first_row_declared_s = true + jitter"
        if "ins_clock_drift" in eff:
            out["ins_clock"] = {"drift": float(eff["ins_clock_drift"]), "t_ref_s": float(self.t_ref),
                                "model": "written = t + ins_time_offset + drift (t - t_ref)"}
        if self.vibration is not None:
            out["mount_vibration"] = self.vibration.to_dict()
        if "nonlinear_line_timing" in eff:
            out["line_timing"] = {"bend": float(eff["nonlinear_line_timing"]),
                                  "model": "s(r) = T (r + bend r (1 - r)), r the linear readout coordinate in [0, 1]"}
        if self.traffic is not None:
            out["moving_cars"] = self.traffic.to_dict()
        return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _rigid_dict(Rt) -> dict[str, list[float]]:
    R, t = Rt
    return {"q_wxyz": [float(x) for x in rotmat_to_quat(R)], "t": [float(x) for x in t]}


def load_truth(path: str | Path) -> dict[str, Any]:
    """Read a ``--truth-out`` file: arrays plus ``meta`` (dict)."""
    with np.load(path, allow_pickle=False) as z:
        out = {k: z[k] for k in z.files}
    out["meta"] = json.loads(str(out.pop("meta_json")))
    return out


# ------------------------------------------------------------------ rendering
_WORLD: Rendering | None = None


def render_image(world: Rendering, k: int) -> np.ndarray:
    """Grey uint8 image of frame index ``k``."""
    P = world.preset
    t0 = float(world.t_first_row_true[k])
    fb = render_frame(world.scene, world.camera_true, lambda s: world.world_from_cam_true(t0 + s),
                      edge_aa=P.render.edge_aa, exposure_s=world.exposure_s, blur_samples=P.render.blur_samples,
                      movers=None if world.traffic is None else (world.traffic, t0))
    extra = float(world.effects.get("image_noise", 0.0))
    return expose(fb.value, P.sensor, world.noise_rng(STREAM["noise"], k), extra,
                  world.noise_rng(STREAM["extra_noise"], k))


def _render_to_file(k: int, path: str) -> tuple[int, float, float]:
    """Render frame index ``k`` to ``path`` atomically; returns (k, wall s, CPU s of this process)."""
    t, c = time.perf_counter(), time.process_time()
    img = render_image(_WORLD, k)
    tmp = path + ".tmp.png"
    cv2.imwrite(tmp, img, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    os.replace(tmp, path)
    return k, time.perf_counter() - t, time.process_time() - c


def config_hash(preset: Preset, seed: int, effects: dict, route_seed: int | None = None) -> str:
    cfg = {"preset": preset.to_dict(), "seed": seed, "effects": effects, "v": RENDER_VERSION}
    if route_seed is not None:
        cfg["route_seed"] = int(route_seed)
    blob = json.dumps(cfg, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def image_name(frame_id: int) -> str:
    return f"{frame_id:06d}.png"


def generate(preset: Preset, out: str | Path, seed: int | None = None, effects: dict | None = None,
             truth_out: str | Path | None = None, workers: int | None = None, force: bool = False,
             progress: bool = True, log=print, route_seed: int | None = None) -> Path:
    """Render the dataset folder ``out`` (see module docstring; ``route_seed`` there). Returns ``out``."""
    global _WORLD
    from tqdm import tqdm

    out = Path(out).resolve()
    effects = dict(effects or {})
    seed = preset.seed if seed is None else int(seed)
    if truth_out is not None:
        tp = Path(truth_out).resolve()
        if tp == out or out in tp.parents:
            raise ValueError(f"--truth-out {tp} must be outside the dataset folder {out}")
    state_file = out.parent / f"{out.name}.render-state.json"
    key = config_hash(preset, seed, effects, route_seed)
    resume = False
    if out.exists() and any(out.iterdir()):
        state = json.loads(state_file.read_text()) if state_file.is_file() else {}
        if state.get("config") == key and not force:
            resume = True
        elif force:
            shutil.rmtree(out)
        else:
            raise FileExistsError(f"{out} exists and was not made by this configuration (preset, seeds, effects); "
                                  "use --force to overwrite")
    (out / "images").mkdir(parents=True, exist_ok=True)
    state_file.write_text(json.dumps({"config": key, "complete": False}))

    t_setup = time.perf_counter()
    world = Rendering(preset, seed, effects, route_seed)
    _WORLD = world
    names = [image_name(int(f)) for f in world.frame_ids]
    todo = [k for k, n in enumerate(names) if not (resume and (out / "images" / n).is_file())]
    log(f"[make_dataset] {preset.name}: {len(names)} frames {world.camera_true.width}x{world.camera_true.height}, "
        f"route {world.drive.sig[-1]:.0f} m planned, {len(world.scene.prims)} primitives, setup "
        f"{time.perf_counter() - t_setup:.1f} s; {len(names) - len(todo)} frames already done")
    for f in out.glob("images/*.tmp.png"):
        f.unlink()
    nw = max(1, int(workers if workers is not None else preset.render.workers))
    times: list[float] = []
    cpu: list[float] = []
    if todo:
        _warm_up(world)
        bar = tqdm(total=len(todo), desc=f"render {preset.name}", unit="frame", disable=not progress)
        if nw == 1:
            for k in todo:
                _, dt, dc = _render_to_file(k, str(out / "images" / names[k]))
                times.append(dt)
                cpu.append(dc)
                bar.write(f"frame {k:4d}: {dt:.2f} s ({dc:.2f} s CPU)")
                bar.update()
        else:
            with ProcessPoolExecutor(nw, mp_context=mp.get_context("fork")) as ex:
                futs = [ex.submit(_render_to_file, k, str(out / "images" / names[k])) for k in todo]
                for fu in as_completed(futs):
                    k, dt, dc = fu.result()
                    times.append(dt)
                    cpu.append(dc)
                    bar.write(f"frame {k:4d}: {dt:.2f} s ({dc:.2f} s CPU)")
                    bar.update()
        bar.close()
        log(f"[make_dataset] per-frame render time: mean {np.mean(times):.2f} s wall, {np.mean(cpu):.2f} s CPU, "
            f"max {np.max(times):.2f} s wall ({nw} worker{'s' if nw > 1 else ''})")

    t_ins, p_ins, q_ins = world.ins_rows()
    write_metadata(out, preset.name, world.camera_declared, world.cam_from_ins_declared, world.frame_ids, names,
                   world.t_first_row, t_ins, p_ins, q_ins, license=preset.license, platform=PLATFORM)
    if truth_out is not None:
        Path(truth_out).parent.mkdir(parents=True, exist_ok=True)
        with open(truth_out, "wb") as fh:
            np.savez_compressed(fh, **world.truth())
    state_file.write_text(json.dumps({"config": key, "complete": True}))
    _WORLD = None
    return out


def _warm_up(world: Rendering) -> None:
    """Compile the kernels in this process (before forking workers)."""
    cam = RollingShutterCamera.create("SIMPLE_RADIAL", 8, 8, [8.0, 4.0, 4.0, 0.0], 0.01)
    t0 = float(world.t_first_row[0])
    render_frame(world.scene, cam, lambda s: world.world_from_cam_true(t0 + s))
