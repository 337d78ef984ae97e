"""A loaded ``rspose-dataset/1`` (or ``/1.1``) folder with ground-truth poses per scanline.

Quaternions are scalar-first ``(qw, qx, qy, qz)``. Ground truth (format spec):

    world_from_cam(t) = world_from_ins(t) * inverse(cam_from_ins)
    cam_from_world(t) = cam_from_ins * inverse(world_from_ins(t))

with ``world_from_ins(t)`` interpolated in ``ins.csv`` (linear position, slerp
rotation) at the INS clock's reading ``t + ins_time_offset_s`` of the camera time ``t`` (format
1.1's ``ins.time_offset_s``, 0 when absent). Every time this class takes or gives is on the camera
clock (that of ``frames.csv``): ``ins_times`` are the rows' ``t_s - ins_time_offset_s`` and the
trajectory is interpolated over them. ``gt_rspose`` expresses the scanline poses of one frame in the
model ``X_cam = expm([w]_x s) (R X + t - s v)`` of :mod:`rspose.model`:

* ``(R, t)`` = ``cam_from_world`` at the first scanline (``s = 0``);
* ``w`` minimises ``sum_i |log(R(s_i) R^T) - s_i w|^2`` over the readout;
* ``v`` minimises ``sum_i |R (C(s_i) - C(0)) - s_i v|^2`` where ``C(s)`` is the
  GT camera centre (the model has ``C(s) = R^T (s v - t)``).

With a global shutter (readout 0) both come from central differences of the
INS over ``+-GS_DIFF_S`` so that the speed is still meaningful.

``platform`` is the declared vehicle (:class:`~.platform.Platform`, None when the
dataset declares none); ``car_forward_in_cam()`` its forward axis in the camera
frame (declared calibration, not ground truth).
"""

from __future__ import annotations

import hashlib
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd

from ..camera import RollingShutterCamera
from ..geometry import compose_rigid, invert_rigid, quat_to_rotmat, so3_log
from ..model import RSPose
from .platform import Platform
from .reader import RawDataset, read_folder
from .trajectory import InsTrajectory

GS_DIFF_S = 0.01
FIT_SAMPLES = 33


class Dataset:
    """Validated dataset; build with :func:`load_dataset`."""

    def __init__(self, raw: RawDataset):
        self._raw = raw
        self.root: Path = raw.root
        self.name: str = raw.meta["name"]
        self.meta = raw.meta
        self.camera: RollingShutterCamera = raw.camera
        self.frames = pd.DataFrame(
            {
                "frame_id": raw.frame_ids.astype(np.int64),
                "image": list(raw.images),
                "t_first_row_s": raw.t_first_row.astype(float),
            }
        )
        self._row = {int(f): i for i, f in enumerate(raw.frame_ids)}
        self.cam_from_ins: tuple[np.ndarray, np.ndarray] = (quat_to_rotmat(raw.cam_from_ins_quat), raw.cam_from_ins_t.copy())
        self.ins_time_offset_s: float = float(raw.ins_time_offset_s)   # t_ins = t_camera + this
        self.ins_times = raw.ins[:, 0] - self.ins_time_offset_s        # the rows' times on the camera clock
        self.ins_positions = raw.ins[:, 1:4].copy()
        self.ins_quats = raw.ins[:, 4:8] / np.linalg.norm(raw.ins[:, 4:8], axis=1, keepdims=True)
        self.trajectory = InsTrajectory(self.ins_times, self.ins_positions, self.ins_quats)
        self.platform: Platform | None = raw.platform
        self._hash: str | None = None

    def __repr__(self) -> str:
        return f"Dataset({self.name!r}, {len(self.frames)} frames, {self.root})"

    # --------------------------------------------------------------- platform
    def car_forward_in_cam(self) -> np.ndarray | None:
        """The car's forward axis in the camera frame, ``R_cam_from_ins @ forward_in_ins`` (unit (3,)),
        or None when no car is declared.

        It is the direction, in the camera frame, along which the INS origin moves for a car without
        side slip: ``dp/dt = R_world_from_ins (speed f)`` gives ``R_cam_from_world dp/dt = speed
        R_cam_from_ins f``. The camera centre moves along it up to the lever-arm term: in the
        velocity ``v = R_cam_from_world dC/dt`` of :mod:`rspose.model`,
        ``v = speed R_cam_from_ins f + R_cam_from_ins (omega_ins x c_ins)``, with ``omega_ins`` the
        body-frame angular velocity and ``c_ins`` the camera centre in the INS frame."""
        return self._car_axis_in_cam(None if self.platform is None else self.platform.forward_in_ins)

    def _car_axis_in_cam(self, axis_in_ins) -> np.ndarray | None:
        """``R_cam_from_ins @ axis`` (unit) for a declared car, else None (also for ``axis`` None)."""
        if self.platform is None or self.platform.type != "car" or axis_in_ins is None:
            return None
        d = self.cam_from_ins[0] @ axis_in_ins
        return d / np.linalg.norm(d)

    def car_up_in_cam(self) -> np.ndarray | None:
        """The car's up axis in the camera frame, ``R_cam_from_ins @ Platform.up_axis`` (unit (3,)), or None
        when no car is declared or its up axis is undeclared."""
        return self._car_axis_in_cam(None if self.platform is None else self.platform.up_axis)

    def car_up_in_world(self, frame_ids) -> np.ndarray | None:
        """The mean of the car's up axis in the world over ``frame_ids`` (at each frame's first row,
        from ``ins.csv``; unit (3,)), or None without a declared up axis. For the localiser pass the
        map frames only: a query frame's GPS/INS is its ground truth."""
        if self.platform is None or self.platform.type != "car" or self.platform.up_axis is None:
            return None
        ids = np.asarray(frame_ids, dtype=int).reshape(-1)
        if ids.size == 0:
            raise ValueError("car_up_in_world needs at least one frame")
        R, _ = self.world_from_ins(np.array([self.t_first_row(int(f)) for f in ids]), clamp=True)
        u = (np.asarray(R).reshape(-1, 3, 3) @ self.platform.up_axis).sum(0)
        return u / np.linalg.norm(u)

    # ----------------------------------------------------------------- frames
    @property
    def frame_ids(self) -> np.ndarray:
        return self.frames["frame_id"].to_numpy()

    @property
    def map_frame_ids(self) -> np.ndarray:
        """Even frame ids (they build the map)."""
        ids = self.frame_ids
        return ids[ids % 2 == 0]

    @property
    def query_frame_ids(self) -> np.ndarray:
        """Odd frame ids (the queries)."""
        ids = self.frame_ids
        return ids[ids % 2 == 1]

    def _index(self, frame_id: int) -> int:
        try:
            return self._row[int(frame_id)]
        except KeyError:
            raise KeyError(f"dataset {self.name!r} has no frame {frame_id}") from None

    def image_path(self, frame_id: int) -> Path:
        return self.root / self._raw.images_dir / self._raw.images[self._index(frame_id)]

    def read_image(self, frame_id: int) -> np.ndarray:
        """The frame as a grey uint8 (H, W) array (colour is converted, 16 bit is scaled)."""
        import cv2

        path = self.image_path(frame_id)
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise OSError(f"{path}: cannot decode image")
        return img

    def t_first_row(self, frame_id: int) -> float:
        return float(self._raw.t_first_row[self._index(frame_id)])

    def frame_time(self, frame_id: int, s: np.ndarray | float) -> np.ndarray | float:
        """Absolute time ``t_first_row_s + s``."""
        return self.t_first_row(frame_id) + np.asarray(s, dtype=float) if np.ndim(s) else self.t_first_row(frame_id) + float(s)

    # ----------------------------------------------------------- ground truth
    def world_from_ins(self, t: np.ndarray, clamp: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Interpolated ``world_from_ins`` at absolute times ``t``: ``(R (n,3,3), t (n,3))``."""
        return self.trajectory.world_from_ins(t, clamp=clamp)

    def world_from_cam(self, t: np.ndarray, clamp: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """``world_from_ins(t) * inverse(cam_from_ins)``: ``(R (n,3,3), t (n,3))``."""
        R_wi, t_wi = self.world_from_ins(t, clamp)
        R_ic, t_ic = invert_rigid(*self.cam_from_ins)
        return compose_rigid(R_wi, t_wi, R_ic[None], t_ic[None])

    def cam_from_world(self, t: np.ndarray, clamp: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Ground-truth ``cam_from_world`` at absolute times ``t``: ``(R (n,3,3), t (n,3))``."""
        return invert_rigid(*self.world_from_cam(t, clamp))

    def camera_centers(self, t: np.ndarray, clamp: bool = False) -> np.ndarray:
        """Camera centres in world coordinates at absolute times ``t``, (n, 3)."""
        return self.world_from_cam(t, clamp)[1]

    def gt_scanline_poses(self, frame_id: int, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``cam_from_world`` at ``s`` seconds after the first row of ``frame_id``: (n,3,3), (n,3)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return self.cam_from_world(self.t_first_row(frame_id) + s)

    def gt_rspose(self, frame_id: int) -> RSPose:
        """Ground truth in the RS model (see module docstring for the fit)."""
        t0 = self.t_first_row(frame_id)
        T = self.camera.readout_time_s
        R0, tr0 = (a[0] for a in self.cam_from_world(np.array([t0])))
        if T > 0:
            s = np.linspace(0.0, T, FIT_SAMPLES)
            Rs, _ = self.cam_from_world(t0 + s)
            C = self.camera_centers(t0 + s)
            logs = so3_log(Rs @ R0.T)
            den = float(np.sum(s * s))
            w = (s[:, None] * logs).sum(axis=0) / den
            dC = (C - C[0]) @ R0.T
            v = (s[:, None] * dC).sum(axis=0) / den
        else:
            ta, tb = self._diff_window(t0)
            (Ra, Rb), _ = self.cam_from_world(np.array([ta, tb]), clamp=True)
            Ca, Cb = self.camera_centers(np.array([ta, tb]), clamp=True)
            w = so3_log(Rb @ Ra.T) / (tb - ta)
            v = R0 @ (Cb - Ca) / (tb - ta)
        return RSPose(R0, tr0, v, w)

    def _diff_window(self, t: float, h: float = GS_DIFF_S) -> tuple[float, float]:
        ta = max(t - h, self.trajectory.t_min)
        tb = min(t + h, self.trajectory.t_max)
        if tb <= ta:
            raise ValueError("INS time range too short for a finite difference")
        return ta, tb

    def speed_gt_mps(self, frame_id: int) -> float:
        """``|dC/dt|`` of the camera centre at mid-readout, central difference of the INS (+-0.01 s)."""
        tm = self.t_first_row(frame_id) + 0.5 * self.camera.readout_time_s
        ta, tb = self._diff_window(tm)
        Ca, Cb = self.camera_centers(np.array([ta, tb]), clamp=True)
        return float(np.linalg.norm(Cb - Ca) / (tb - ta))

    def trajectory_length_m(self) -> float:
        """Length of the INS polyline (all rows), metres."""
        return self.trajectory.length_m()

    def duration_s(self) -> float:
        """From the first row of the first frame to the last row of the last frame."""
        t = self._raw.t_first_row
        return float(t.max() + self.camera.readout_time_s - t.min())

    # ------------------------------------------------------------------- hash
    def hash(self) -> str:
        """SHA-256 (hex) of dataset.yaml, frames.csv, ins.csv and every image's bytes in frame order."""
        if self._hash is None:
            h = hashlib.sha256()
            files = [self.root / "dataset.yaml", self.root / self._raw.frames_file, self.root / self._raw.ins_file]
            files += [self.image_path(f) for f in self.frame_ids]
            for p in files:
                rel = p.relative_to(self.root).as_posix().encode()
                h.update(len(rel).to_bytes(8, "little") + rel)
                data = p.read_bytes()
                h.update(len(data).to_bytes(8, "little"))
                h.update(data)
            self._hash = h.hexdigest()
        return self._hash

    @cached_property
    def speeds_mps(self) -> np.ndarray:
        """``speed_gt_mps`` of every frame, in frame order."""
        return np.array([self.speed_gt_mps(f) for f in self.frame_ids])


def load_dataset(path: Path | str, check_images: str = "header") -> Dataset:
    """Read and strictly validate a dataset folder (raises :class:`DatasetError`).

    ``check_images``: ``"header"`` (default: images exist, headers parse, sizes
    match the camera), ``"full"`` (also decode every image) or ``"none"``.
    """
    return Dataset(read_folder(path, check_images=check_images))
