"""Write an ``rspose-dataset/1`` folder, or ``/1.1`` with a ``platform`` or an INS time offset (the
inverse of :mod:`.reader`).

Quaternions are scalar-first ``(qw, qx, qy, qz)``. Numbers are written with
fixed formats so that the same inputs always give the same bytes. ``format`` is
the oldest version that holds what is written (:func:`.reader.required_format`):
without a platform and a time offset the text is exactly that of format ``/1``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from ..camera import RollingShutterCamera
from ..geometry import rotmat_to_quat
from .platform import PLATFORM_KEY, Platform
from .reader import FRAMES_COLUMNS, INS_COLUMNS, TIME_OFFSET_KEY, YAML_NAME, required_format


def camera_blocks(camera: RollingShutterCamera) -> tuple[dict, dict]:
    """The ``camera`` and ``rolling_shutter`` blocks of ``dataset.yaml`` (12 significant digits)."""
    d = camera.to_dict()
    return ({"model": d["camera"]["model"], "width": d["camera"]["width"], "height": d["camera"]["height"],
             "params": [float(f"{p:.12g}") for p in d["camera"]["params"]]},
            {"readout_time_s": float(f"{camera.readout_time_s:.12g}"), "direction": camera.direction})


def cam_from_ins_block(cam_from_ins: tuple[np.ndarray, np.ndarray]) -> dict:
    """The ``ins.cam_from_ins`` mapping of ``(R (3,3), t (3,))``: scalar-first quaternion to 15
    decimals, translation in metres to 9."""
    R, t = cam_from_ins
    q = rotmat_to_quat(np.asarray(R, dtype=float))
    return {"qw": float(f"{q[0]:.15f}"), "qx": float(f"{q[1]:.15f}"),
            "qy": float(f"{q[2]:.15f}"), "qz": float(f"{q[3]:.15f}"),
            "tx": float(f"{t[0]:.9f}"), "ty": float(f"{t[1]:.9f}"), "tz": float(f"{t[2]:.9f}")}


def time_offset_value(ins_time_offset_s: float) -> float:
    """The ``ins.time_offset_s`` value as written (12 significant digits)."""
    return float(f"{float(ins_time_offset_s):.12g}")


def dump_yaml(meta: dict) -> str:
    """The text of a ``dataset.yaml`` mapping, keys in their order."""
    return yaml.safe_dump(meta, sort_keys=False, default_flow_style=None, width=100)


def dataset_yaml(name: str, camera: RollingShutterCamera, cam_from_ins: tuple[np.ndarray, np.ndarray],
                 license: str | None = None, frames_file: str = "frames.csv", ins_file: str = "ins.csv",
                 images_dir: str = "images", platform: Platform | None = None,
                 ins_time_offset_s: float | None = None) -> str:
    """Text of ``dataset.yaml``; ``cam_from_ins`` is ``(R (3,3), t (3,))``; ``platform`` (optional)
    is written after the ``ins`` block; ``ins_time_offset_s`` (optional, seconds: the INS clock
    reads ``t_ins = t_camera + ins_time_offset_s``) as the last key of the ``ins`` block."""
    cam_block, rs_block = camera_blocks(camera)
    used = ([PLATFORM_KEY] if platform is not None else []) + ([TIME_OFFSET_KEY] if ins_time_offset_s is not None else [])
    meta = {
        "format": required_format(used),
        "name": name,
        "camera": cam_block,
        "rolling_shutter": rs_block,
        "ins": {"file": ins_file, "cam_from_ins": cam_from_ins_block(cam_from_ins)},
    }
    if ins_time_offset_s is not None:
        meta["ins"]["time_offset_s"] = time_offset_value(ins_time_offset_s)
    if platform is not None:
        meta[PLATFORM_KEY] = platform.to_yaml()
    meta.update({"frames": {"file": frames_file}, "images_dir": images_dir})
    if license:
        meta["license"] = license
    return dump_yaml(meta)


def frames_csv(frame_ids: Sequence[int], images: Sequence[str], t_first_row_s: Sequence[float]) -> str:
    lines = [",".join(FRAMES_COLUMNS)]
    for f, im, t in zip(frame_ids, images, t_first_row_s):
        lines.append(f"{int(f)},{im},{float(t):.9f}")
    return "\n".join(lines) + "\n"


def ins_csv(times: np.ndarray, positions: np.ndarray, quats: np.ndarray) -> str:
    """Rows ``t_s,tx,ty,tz,qw,qx,qy,qz``; quaternions are renormalised and written scalar-first."""
    q = np.asarray(quats, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    lines = [",".join(INS_COLUMNS)]
    for t, p, qq in zip(times, positions, q):
        lines.append(f"{t:.6f},{p[0]:.9f},{p[1]:.9f},{p[2]:.9f},{qq[0]:.12f},{qq[1]:.12f},{qq[2]:.12f},{qq[3]:.12f}")
    return "\n".join(lines) + "\n"


def write_metadata(folder: Path | str, name: str, camera: RollingShutterCamera,
                   cam_from_ins: tuple[np.ndarray, np.ndarray], frame_ids: Sequence[int],
                   images: Sequence[str], t_first_row_s: Sequence[float], ins_times: np.ndarray,
                   ins_positions: np.ndarray, ins_quats: np.ndarray, license: str | None = None,
                   platform: Platform | None = None, ins_time_offset_s: float | None = None) -> Path:
    """Write ``dataset.yaml``, ``frames.csv`` and ``ins.csv`` (images are written by the caller);
    ``platform`` or ``ins_time_offset_s`` makes it format 1.1 (:func:`dataset_yaml`)."""
    folder = Path(folder)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    (folder / YAML_NAME).write_text(dataset_yaml(name, camera, cam_from_ins, license, platform=platform,
                                                 ins_time_offset_s=ins_time_offset_s))
    (folder / "frames.csv").write_text(frames_csv(frame_ids, images, t_first_row_s))
    (folder / "ins.csv").write_text(ins_csv(ins_times, ins_positions, ins_quats))
    return folder
