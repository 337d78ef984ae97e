"""Turn the layouts users have into ``rspose-dataset/1`` folders (``python -m rspose.dataset import``),
``/1.1`` when a ``platform`` is declared.

* :func:`import_kitti_odometry`: a KITTI odometry sequence folder: ``image_0/`` (or ``--camera
  image_2`` ...) with ``NNNNNN.png``, ``calib.txt`` (``P0: ...`` 3x4 rectified projection
  matrices, one per camera), ``times.txt`` (seconds, one line per frame) and a poses file (12
  numbers per line: the row-major 3x4 ``world_from_cam`` of the left grey camera, world = its first
  frame). The camera is ``PINHOLE`` with ``fx, fy, cx, cy`` from ``P<k>``; the images are
  rectified and global shutter (readout 0). The poses are those of camera 0, so ``ins.csv`` holds
  them with ``cam_from_ins`` the identity for camera 0; for another camera ``k`` its offset along
  the rectified baseline, ``t_k = P<k>[:, 3] / fx``, is declared in ``cam_from_ins``. The INS frame
  is thus camera 0 itself (x right, y down, z forward): a car's ``forward_in_ins`` is ``[0, 0, 1]``.
* :func:`import_image_folder`: a folder of images, a CSV of GPS/INS poses (``t_s,tx,ty,tz,qw,qx,
  qy,qz``: ``world_from_ins``, scalar-first) and a camera YAML (``model``, ``width``, ``height``,
  ``params`` in COLMAP's order, ``readout_time_s``, ``direction``, ``cam_from_ins`` with ``qw, qx,
  qy, qz, tx, ty, tz``), with a CSV ``image,t_first_row_s`` naming each image and its first-row
  time.

Both number the frames 0, 1, 2, ... in time order (even frames build the map, odd are queries),
copy (or, with ``link=True``, symlink) the images into ``<out>/images/`` and write the metadata with
:mod:`.writer` (with ``platform``, a :class:`~.platform.Platform`, if given; none by default); the
result is then checked with the loader. An input problem is a one-line
:class:`~.errors.DatasetError` naming the file and row.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import yaml

from ..camera import RollingShutterCamera
from ..geometry import quat_to_rotmat, rotmat_to_quat
from .dataset import Dataset, load_dataset
from .errors import DatasetError, issue
from .platform import Platform
from .writer import write_metadata


def _numbers(path: Path, per_line: int | None = None) -> list[list[float]]:
    """The numeric rows of a whitespace-separated text file (blank lines skipped)."""
    if not path.is_file():
        raise DatasetError(issue(str(path), 0, "-", "file not found"))
    rows = []
    for k, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            vals = [float(v) for v in line.split()]
        except ValueError:
            raise DatasetError(issue(str(path), k, "-", "not a row of numbers")) from None
        if per_line is not None and len(vals) != per_line:
            raise DatasetError(issue(str(path), k, "-", f"expected {per_line} numbers, found {len(vals)}"))
        if not np.all(np.isfinite(vals)):
            raise DatasetError(issue(str(path), k, "-", "non-finite number"))
        rows.append(vals)
    return rows


def _kitti_projection(calib: Path, camera: int) -> np.ndarray:
    if not calib.is_file():
        raise DatasetError(issue(str(calib), 0, "-", "file not found"))
    for k, line in enumerate(calib.read_text().splitlines(), start=1):
        key, _, rest = line.partition(":")
        if key.strip() == f"P{camera}":
            vals = [float(v) for v in rest.split()]
            if len(vals) != 12:
                raise DatasetError(issue(str(calib), k, f"P{camera}", f"expected 12 numbers, found {len(vals)}"))
            return np.asarray(vals).reshape(3, 4)
    raise DatasetError(issue(str(calib), 0, f"P{camera}", "no such projection matrix"))


def _place(src: Path, dst: Path, link: bool) -> None:
    if link:
        os.symlink(src.resolve(), dst)
    else:
        shutil.copy2(src, dst)


def _image_size(path: Path) -> tuple[int, int]:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DatasetError(issue(str(path), 0, "-", "cannot be decoded"))
    return int(img.shape[1]), int(img.shape[0])


def import_kitti_odometry(sequence: str | Path, out: str | Path, name: str, poses: str | Path | None = None,
                          camera: int = 0, link: bool = False, platform: Platform | None = None) -> Dataset:
    """A KITTI odometry sequence folder as an ``rspose-dataset/1`` folder ``out`` (see module docstring)."""
    seq, out = Path(sequence), Path(out)
    if out.exists():
        raise DatasetError(issue(str(out), 0, "-", "output folder exists already"))
    P = _kitti_projection(seq / "calib.txt", camera)
    fx, fy, cx, cy = P[0, 0], P[1, 1], P[0, 2], P[1, 2]
    times = np.array([r[0] for r in _numbers(seq / "times.txt", 1)])
    pose_file = Path(poses) if poses is not None else seq / "poses.txt"
    rows = np.array(_numbers(pose_file, 12))
    img_dir = seq / f"image_{camera}"
    images = sorted(img_dir.glob("*.png")) if img_dir.is_dir() else []
    if not images:
        raise DatasetError(issue(str(img_dir), 0, "-", "no PNG images"))
    n = len(images)
    if len(times) < n or len(rows) < n:
        short = "times.txt" if len(times) < n else str(pose_file)
        raise DatasetError(issue(short, 0, "-", f"{n} images but only {min(len(times), len(rows))} rows"))
    times, rows = times[:n], rows[:n]
    if np.any(np.diff(times) <= 0):
        raise DatasetError(issue("times.txt", int(np.argmax(np.diff(times) <= 0)) + 2, "-", "times not increasing"))
    M = rows.reshape(n, 3, 4)
    quats = np.array([rotmat_to_quat(m[:, :3]) for m in M])   # world_from_cam0 = world_from_ins
    positions = M[:, :, 3]
    width, height = _image_size(images[0])
    cam = RollingShutterCamera.create("PINHOLE", width, height, [fx, fy, cx, cy], 0.0, "top_to_bottom")
    # cam_k = cam0 shifted along the baseline: X_k = X_0 + P_k[:, 3] / fx (the rectified offset).
    t_k = P[:, 3] / fx if camera else np.zeros(3)
    (out / "images").mkdir(parents=True)
    names = []
    for src in images:
        _place(src, out / "images" / src.name, link)
        names.append(src.name)
    write_metadata(out, name, cam, (np.eye(3), t_k), range(n), names, times, times, positions, quats,
                   license=f"imported from the KITTI odometry sequence {seq.name} (image_{camera})",
                   platform=platform)
    return load_dataset(out, check_images="header")


def _camera_from_yaml(path: Path) -> tuple[RollingShutterCamera, tuple[np.ndarray, np.ndarray]]:
    try:
        c = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise DatasetError(issue(str(path), 0, "-", "file not found")) from None
    except yaml.YAMLError:
        raise DatasetError(issue(str(path), 0, "-", "not valid YAML")) from None
    need = ("model", "width", "height", "params", "cam_from_ins")
    allowed = set(need) | {"readout_time_s", "direction"}
    if not isinstance(c, dict):
        raise DatasetError(issue(str(path), 0, "-", "the top level must be a mapping"))
    for k in need:
        if k not in c:
            raise DatasetError(issue(str(path), 0, k, "missing"))
    for k in c:
        if k not in allowed:
            raise DatasetError(issue(str(path), 0, str(k), f"unknown key (allowed: {sorted(allowed)})"))
    try:
        cam = RollingShutterCamera.create(str(c["model"]), int(c["width"]), int(c["height"]),
                                          [float(p) for p in c["params"]], float(c.get("readout_time_s", 0.0)),
                                          str(c.get("direction", "top_to_bottom")))
        p = c["cam_from_ins"]
        q = np.array([p["qw"], p["qx"], p["qy"], p["qz"]], float)
        t = np.array([p["tx"], p["ty"], p["tz"]], float)
    except (KeyError, TypeError, ValueError) as e:
        raise DatasetError(issue(str(path), 0, "-", f"invalid camera: {e}")) from None
    return cam, (quat_to_rotmat(q / np.linalg.norm(q)), t)


def import_image_folder(images: str | Path, frames: str | Path, poses: str | Path, camera: str | Path,
                        out: str | Path, name: str, link: bool = False, platform: Platform | None = None) -> Dataset:
    """Images + a frames CSV + a GPS/INS CSV + a camera YAML as an ``rspose-dataset/1`` folder."""
    import pandas as pd

    images, out = Path(images), Path(out)
    if out.exists():
        raise DatasetError(issue(str(out), 0, "-", "output folder exists already"))
    cam, cam_from_ins = _camera_from_yaml(Path(camera))
    try:
        fr = pd.read_csv(frames)
        ins = pd.read_csv(poses)
    except FileNotFoundError as e:
        raise DatasetError(issue(str(e.filename), 0, "-", "file not found")) from None
    for col in ("image", "t_first_row_s"):
        if col not in fr.columns:
            raise DatasetError(issue(str(frames), 1, col, "missing column"))
    for col in ("t_s", "tx", "ty", "tz", "qw", "qx", "qy", "qz"):
        if col not in ins.columns:
            raise DatasetError(issue(str(poses), 1, col, "missing column"))
    fr = fr.sort_values("t_first_row_s", kind="stable").reset_index(drop=True)
    (out / "images").mkdir(parents=True)
    for k, im in enumerate(fr.image):
        src = images / str(im)
        if not src.is_file():
            raise DatasetError(issue(str(frames), k + 2, "image", f"{src} not found"))
        _place(src, out / "images" / src.name, link)
    q = ins[["qw", "qx", "qy", "qz"]].to_numpy(float)
    write_metadata(out, name, cam, cam_from_ins, range(len(fr)), [Path(i).name for i in fr.image],
                   fr.t_first_row_s.to_numpy(float), ins.t_s.to_numpy(float),
                   ins[["tx", "ty", "tz"]].to_numpy(float), q, license=None, platform=platform)
    return load_dataset(out, check_images="header")
