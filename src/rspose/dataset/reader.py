"""Strict reader of an ``rspose-dataset/1`` or ``/1.1`` folder (see ``docs/dataset_format.md``).

``read_folder(root, check_images)`` parses and validates ``dataset.yaml``,
``frames.csv``, ``ins.csv`` and the images, collecting every problem as a
one-line ``file:row:field: message`` (:mod:`.errors`), and raises one
:class:`DatasetError` listing them all. Quaternions are scalar-first
``(qw, qx, qy, qz)`` and must have unit norm within ``QUAT_NORM_TOL``.

``check_images``: ``"none"`` (existence only is not even checked), ``"header"``
(file exists, PNG/JPEG header parses, size equals the camera's) or ``"full"``
(additionally decodes every image with OpenCV).

Versions (:data:`FORMATS`, oldest first): ``rspose-dataset/1.1`` is ``/1`` plus the optional
keys of :data:`KEYS_SINCE` (dotted paths: ``platform``, ``ins.time_offset_s``); a key used under an
older ``format`` is an error. :func:`required_format` is the oldest version that allows a set of
such keys (the writer's choice).

``ins.time_offset_s`` (``o`` seconds, default 0): the INS clock reads ``t_ins = t_camera + o``,
``t_camera`` being the clock of ``frames.csv``. The reader keeps ``ins.csv``'s own times and
returns ``o`` (:attr:`RawDataset.ins_time_offset_s`); a frame's exposure ``[t, t + T]`` must lie in
the INS time range after the shift, ``[t + o, t + T + o]``.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..camera import DIRECTIONS, SUPPORTED_MODELS, RollingShutterCamera
from .errors import DatasetError, issue
from .imageinfo import image_size
from .platform import PLATFORM_KEY, Platform, parse_platform

FORMAT = "rspose-dataset/1"
FORMAT_1_1 = "rspose-dataset/1.1"
FORMATS = (FORMAT, FORMAT_1_1)
TIME_OFFSET_KEY = "ins.time_offset_s"
KEYS_SINCE = {PLATFORM_KEY: FORMAT_1_1, TIME_OFFSET_KEY: FORMAT_1_1}  # optional key -> the first version allowing it
YAML_NAME = "dataset.yaml"
NAME_PATTERN = re.compile(r"^[a-z0-9_-]+$")
QUAT_NORM_TOL = 1e-6
TIME_TOL_S = 1e-9
FRAMES_COLUMNS = ["frame_id", "image", "t_first_row_s"]
INS_COLUMNS = ["t_s", "tx", "ty", "tz", "qw", "qx", "qy", "qz"]
POSE_KEYS = ["qw", "qx", "qy", "qz", "tx", "ty", "tz"]
TOP_KEYS = {"format", "name", "camera", "rolling_shutter", "ins", "frames", "images_dir"}
OPTIONAL_TOP_KEYS = {"license", "description"} | {k for k in KEYS_SINCE if "." not in k}
INS_KEYS = {"file", "cam_from_ins"}
OPTIONAL_INS_KEYS = {TIME_OFFSET_KEY.partition(".")[2]}
CHECK_IMAGES = ("none", "header", "full")


@dataclass
class RawDataset:
    """Validated contents of a dataset folder (no derived quantities)."""

    root: Path
    meta: dict[str, Any]
    camera: RollingShutterCamera
    cam_from_ins_quat: np.ndarray  # (4,), scalar-first
    cam_from_ins_t: np.ndarray  # (3,)
    frames_file: str
    ins_file: str
    images_dir: str
    frame_ids: np.ndarray
    images: list[str]
    t_first_row: np.ndarray
    ins: np.ndarray  # (n, 8): t_s, tx, ty, tz, qw, qx, qy, qz
    platform: Platform | None = None  # the declared vehicle (format 1.1); None: none declared
    ins_time_offset_s: float = 0.0    # t_ins = t_camera + this (format 1.1 ins.time_offset_s; 0 when absent)
    errors: list[str] = field(default_factory=list)


def required_format(keys) -> str:
    """The oldest of :data:`FORMATS` that allows every key in ``keys`` (top-level or dotted)."""
    need = [FORMATS.index(KEYS_SINCE[k]) for k in keys if k in KEYS_SINCE]
    return FORMATS[max(need, default=0)]


def has_key(meta: dict[str, Any], dotted: str) -> bool:
    """Whether the dotted key path is present in ``meta`` (every level a mapping)."""
    node: Any = meta
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


# ------------------------------------------------------------------ YAML lines
def _yaml_lines(text: str) -> dict[str, int]:
    """Map dotted key paths (``camera.params``) to their 1-based line numbers."""
    lines: dict[str, int] = {}

    def walk(node: Any, prefix: str) -> None:
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                key = f"{prefix}.{k.value}" if prefix else str(k.value)
                lines[key] = k.start_mark.line + 1
                walk(v, key)

    try:
        walk(yaml.compose(text), "")
    except yaml.YAMLError:
        pass
    return lines


class _Issues:
    def __init__(self) -> None:
        self.items: list[str] = []

    def add(self, file: str, row: int, fld: str, msg: str) -> None:
        self.items.append(issue(file, row, fld, msg))

    def __bool__(self) -> bool:
        return bool(self.items)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(float(x))


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _safe_relpath(name: Any) -> bool:
    if not isinstance(name, str) or not name.strip():
        return False
    p = Path(name)
    return not p.is_absolute() and ".." not in p.parts


# --------------------------------------------------------------- dataset.yaml
def _read_yaml(root: Path, iss: _Issues) -> tuple[dict[str, Any] | None, dict[str, int]]:
    path = root / YAML_NAME
    if not path.is_file():
        iss.add(YAML_NAME, 0, "-", f"file not found in {root}")
        return None, {}
    text = path.read_text(encoding="utf-8", errors="replace")
    try:
        meta = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        iss.add(YAML_NAME, (mark.line + 1) if mark else 0, "-", f"not valid YAML: {getattr(exc, 'problem', exc)}")
        return None, {}
    if not isinstance(meta, dict):
        iss.add(YAML_NAME, 1, "-", "top level must be a mapping")
        return None, {}
    return meta, _yaml_lines(text)


def _check_yaml(meta: dict[str, Any], lines: dict[str, int], iss: _Issues) -> dict[str, Any]:
    """Validate the keys of ``dataset.yaml``; returns the parsed pieces (None where invalid)."""
    out: dict[str, Any] = {"camera": None, "quat": None, "t": None, "platform": None, "time_offset": 0.0}

    def line(key: str) -> int:
        while key and key not in lines:
            key = key.rpartition(".")[0]
        return lines.get(key, 1)

    def bad(key: str, msg: str) -> None:
        iss.add(YAML_NAME, line(key), key, msg)

    for k in sorted(TOP_KEYS - set(meta)):
        iss.add(YAML_NAME, 1, k, "required key missing")
    for k in sorted(set(meta) - TOP_KEYS - OPTIONAL_TOP_KEYS):
        bad(str(k), f"unknown key (allowed: {sorted(TOP_KEYS | OPTIONAL_TOP_KEYS)})")

    fmt = meta.get("format")
    if "format" in meta and fmt not in FORMATS:
        bad("format", f"expected one of {', '.join(FORMATS)}, got {fmt!r}")
    elif "format" in meta:
        for k in sorted(k for k in KEYS_SINCE if has_key(meta, k)):
            if FORMATS.index(KEYS_SINCE[k]) > FORMATS.index(fmt):
                bad(k, f"needs format: {KEYS_SINCE[k]} (this file declares {fmt})")
    if PLATFORM_KEY in meta:
        out["platform"], problems = parse_platform(meta[PLATFORM_KEY])
        for key, msg in problems:
            bad(key, msg)
    if "name" in meta and not (isinstance(meta["name"], str) and NAME_PATTERN.match(meta["name"])):
        bad("name", f"must match [a-z0-9_-]+, got {meta['name']!r}")

    cam_ok = True
    cam = meta.get("camera")
    if "camera" in meta:
        if not isinstance(cam, dict):
            bad("camera", "must be a mapping with model, width, height, params")
            cam_ok = False
        else:
            for k in ("model", "width", "height", "params"):
                if k not in cam:
                    bad(f"camera.{k}", "required key missing")
                    cam_ok = False
            for k in sorted(set(cam) - {"model", "width", "height", "params"}):
                bad(f"camera.{k}", "unknown key")
                cam_ok = False
            model = cam.get("model")
            if "model" in cam and model not in SUPPORTED_MODELS:
                bad("camera.model", f"unknown camera model {model!r}; supported: {', '.join(SUPPORTED_MODELS)}")
                cam_ok = False
            for k in ("width", "height"):
                if k in cam and not (_is_int(cam[k]) and cam[k] > 0):
                    bad(f"camera.{k}", f"must be a positive integer, got {cam[k]!r}")
                    cam_ok = False
            params = cam.get("params")
            if "params" in cam:
                if not isinstance(params, list) or not all(_is_number(p) for p in params):
                    bad("camera.params", "must be a list of finite numbers")
                    cam_ok = False
                elif model in SUPPORTED_MODELS and len(params) != SUPPORTED_MODELS[model]:
                    bad("camera.params", f"camera model {model} takes {SUPPORTED_MODELS[model]} parameters, got {len(params)}")
                    cam_ok = False
    else:
        cam_ok = False

    rs = meta.get("rolling_shutter")
    if "rolling_shutter" in meta:
        if not isinstance(rs, dict):
            bad("rolling_shutter", "must be a mapping with readout_time_s and direction")
            cam_ok = False
        else:
            for k in ("readout_time_s", "direction"):
                if k not in rs:
                    bad(f"rolling_shutter.{k}", "required key missing")
                    cam_ok = False
            for k in sorted(set(rs) - {"readout_time_s", "direction"}):
                bad(f"rolling_shutter.{k}", "unknown key")
                cam_ok = False
            if "readout_time_s" in rs and not (_is_number(rs["readout_time_s"]) and rs["readout_time_s"] >= 0):
                bad("rolling_shutter.readout_time_s", f"must be a finite number >= 0, got {rs['readout_time_s']!r}")
                cam_ok = False
            if "direction" in rs and rs["direction"] not in DIRECTIONS:
                bad("rolling_shutter.direction", f"unknown direction {rs['direction']!r}; expected one of {', '.join(DIRECTIONS)}")
                cam_ok = False
    else:
        cam_ok = False

    if cam_ok:
        try:
            out["camera"] = RollingShutterCamera.from_dict(cam, rs)
        except Exception as exc:  # pycolmap may still refuse
            bad("camera", str(exc))

    ins = meta.get("ins")
    if "ins" in meta:
        if not isinstance(ins, dict):
            bad("ins", "must be a mapping with file and cam_from_ins")
        else:
            for k in ("file", "cam_from_ins"):
                if k not in ins:
                    bad(f"ins.{k}", "required key missing")
            for k in sorted(set(ins) - INS_KEYS - OPTIONAL_INS_KEYS):
                bad(f"ins.{k}", "unknown key")
            if "time_offset_s" in ins:
                if _is_number(ins["time_offset_s"]):
                    out["time_offset"] = float(ins["time_offset_s"])
                else:
                    bad(TIME_OFFSET_KEY, f"must be a finite number (seconds), got {ins['time_offset_s']!r}")
            if "file" in ins and not _safe_relpath(ins["file"]):
                bad("ins.file", f"must be a relative file name inside the folder, got {ins['file']!r}")
            pose = ins.get("cam_from_ins")
            if "cam_from_ins" in ins:
                if not isinstance(pose, dict):
                    bad("ins.cam_from_ins", f"must be a mapping with {', '.join(POSE_KEYS)}")
                else:
                    ok = True
                    for k in POSE_KEYS:
                        if k not in pose:
                            bad(f"ins.cam_from_ins.{k}", "required key missing")
                            ok = False
                        elif not _is_number(pose[k]):
                            bad(f"ins.cam_from_ins.{k}", f"must be a finite number, got {pose[k]!r}")
                            ok = False
                    for k in sorted(set(pose) - set(POSE_KEYS)):
                        bad(f"ins.cam_from_ins.{k}", "unknown key")
                        ok = False
                    if ok:
                        q = np.array([pose[k] for k in ("qw", "qx", "qy", "qz")], dtype=float)
                        n = float(np.linalg.norm(q))
                        if abs(n - 1.0) > QUAT_NORM_TOL:
                            bad("ins.cam_from_ins.qw", f"quaternion (qw,qx,qy,qz) norm is {n:.9f}, must be 1 within {QUAT_NORM_TOL:g}")
                        else:
                            out["quat"] = q / n
                            out["t"] = np.array([pose[k] for k in ("tx", "ty", "tz")], dtype=float)

    fr = meta.get("frames")
    if "frames" in meta:
        if not isinstance(fr, dict) or "file" not in fr:
            bad("frames", "must be a mapping with file")
        else:
            for k in sorted(set(fr) - {"file"}):
                bad(f"frames.{k}", "unknown key")
            if not _safe_relpath(fr["file"]):
                bad("frames.file", f"must be a relative file name inside the folder, got {fr['file']!r}")
    if "images_dir" in meta and not _safe_relpath(meta["images_dir"]):
        bad("images_dir", f"must be a relative folder name inside the folder, got {meta['images_dir']!r}")
    return out


# ------------------------------------------------------------------------ CSV
def _read_csv(root: Path, name: str, columns: list[str], iss: _Issues) -> list[tuple[int, list[str]]] | None:
    """Rows as ``(line_number, cells)`` after checking the header; None if unusable."""
    path = root / name
    if not path.is_file():
        iss.add(name, 0, "-", f"file not found in {root}")
        return None
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        iss.add(name, 0, "-", f"cannot read CSV: {exc}")
        return None
    if not rows:
        iss.add(name, 1, "-", f"empty file; expected header {','.join(columns)}")
        return None
    header = [c.strip() for c in rows[0]]
    if header != columns:
        missing = [c for c in columns if c not in header]
        extra = [c for c in header if c not in columns]
        what = []
        if missing:
            what.append(f"missing {','.join(missing)}")
        if extra:
            what.append(f"unexpected {','.join(extra)}")
        if not what:
            what.append("wrong order")
        fld = (missing or extra or header)[0]
        iss.add(name, 1, fld, f"wrong columns ({'; '.join(what)}): expected header {','.join(columns)}, got {','.join(header)}")
        return None
    out = []
    for i, cells in enumerate(rows[1:], start=2):
        if not cells or all(not c.strip() for c in cells):
            continue
        if len(cells) != len(columns):
            iss.add(name, i, "-", f"expected {len(columns)} values, got {len(cells)}")
            continue
        out.append((i, [c.strip() for c in cells]))
    return out


def _parse_float(s: str) -> float | None:
    try:
        x = float(s)
    except ValueError:
        return None
    return x if math.isfinite(x) else None


def _parse_int(s: str) -> int | None:
    try:
        return int(s)
    except ValueError:
        return None


def _check_frames(rows: list[tuple[int, list[str]]], name: str, iss: _Issues):
    ids, images, times, lines = [], [], [], []
    seen: dict[int, int] = {}
    for ln, (fid_s, img, t_s) in rows:
        fid = _parse_int(fid_s)
        t = _parse_float(t_s)
        ok = True
        if fid is None:
            iss.add(name, ln, "frame_id", f"must be an integer, got {fid_s!r}")
            ok = False
        elif fid in seen:
            iss.add(name, ln, "frame_id", f"duplicate frame id {fid} (first on line {seen[fid]})")
            ok = False
        else:
            seen[fid] = ln
        if not _safe_relpath(img):
            iss.add(name, ln, "image", f"must be a relative file name, got {img!r}")
            ok = False
        if t is None:
            iss.add(name, ln, "t_first_row_s", f"must be a finite number, got {t_s!r}")
            ok = False
        if ok:
            ids.append(fid)
            images.append(img)
            times.append(t)
            lines.append(ln)
    if not rows:
        iss.add(name, 2, "-", "no frames")
    return np.array(ids, dtype=np.int64), images, np.array(times, dtype=float), lines


def _check_ins(rows: list[tuple[int, list[str]]], name: str, iss: _Issues) -> np.ndarray | None:
    data = np.full((len(rows), 8), np.nan)
    ok = np.ones(len(rows), dtype=bool)
    for k, (ln, cells) in enumerate(rows):
        for j, c in enumerate(cells):
            x = _parse_float(c)
            if x is None:
                iss.add(name, ln, INS_COLUMNS[j], f"must be a finite number, got {c!r}")
                ok[k] = False
                break
            data[k, j] = x
    if len(rows) < 2:
        iss.add(name, 2, "-", f"need at least 2 INS rows, got {len(rows)}")
        return None
    if not ok.all():
        return None
    lns = [ln for ln, _ in rows]
    dt = np.diff(data[:, 0])
    for k in np.flatnonzero(dt <= 0)[:5]:
        iss.add(name, lns[k + 1], "t_s", f"INS times must be strictly increasing: {data[k + 1, 0]:.9g} s after {data[k, 0]:.9g} s (line {lns[k]})")
    norms = np.linalg.norm(data[:, 4:8], axis=1)
    for k in np.flatnonzero(np.abs(norms - 1.0) > QUAT_NORM_TOL)[:5]:
        iss.add(name, lns[k], "qw", f"quaternion (qw,qx,qy,qz) norm is {norms[k]:.9f}, must be 1 within {QUAT_NORM_TOL:g}")
    return data


# ---------------------------------------------------------------------- main
def read_folder(root: Path | str, check_images: str = "header") -> RawDataset:
    """Parse and validate a dataset folder; raise :class:`DatasetError` listing every problem."""
    if check_images not in CHECK_IMAGES:
        raise ValueError(f"check_images must be one of {CHECK_IMAGES}, got {check_images!r}")
    root = Path(root)
    iss = _Issues()
    if not root.is_dir():
        raise DatasetError(issue(str(root), 0, "-", "dataset folder not found"))
    meta, lines = _read_yaml(root, iss)
    if meta is None:
        raise DatasetError(iss.items)
    parsed = _check_yaml(meta, lines, iss)

    frames_file = (meta.get("frames") or {}).get("file") if isinstance(meta.get("frames"), dict) else None
    ins_file = (meta.get("ins") or {}).get("file") if isinstance(meta.get("ins"), dict) else None
    images_dir = meta.get("images_dir")

    ids, images, times, flines = np.zeros(0, dtype=np.int64), [], np.zeros(0), []
    if _safe_relpath(frames_file):
        rows = _read_csv(root, frames_file, FRAMES_COLUMNS, iss)
        if rows is not None:
            ids, images, times, flines = _check_frames(rows, frames_file, iss)
    ins = None
    if _safe_relpath(ins_file):
        rows = _read_csv(root, ins_file, INS_COLUMNS, iss)
        if rows is not None:
            ins = _check_ins(rows, ins_file, iss)

    cam: RollingShutterCamera | None = parsed["camera"]
    off = parsed["time_offset"]
    if ins is not None and cam is not None and len(times):
        t0, t1 = ins[0, 0] - off, ins[-1, 0] - off   # the INS time range on the camera clock
        T = cam.readout_time_s
        shifted = f" (ins.time_offset_s {off:.9g} s)" if off else ""
        for fid, t, ln in zip(ids, times, flines):
            if t < t0 - TIME_TOL_S or t + T > t1 + TIME_TOL_S:
                iss.add(frames_file, ln, "t_first_row_s",
                        f"frame {fid} exposed over [{t:.6f}, {t + T:.6f}] s, outside the INS time range [{t0:.6f}, {t1:.6f}] s of {ins_file}{shifted}")

    if _safe_relpath(images_dir) and _safe_relpath(frames_file):
        idir = root / images_dir
        if not idir.is_dir():
            iss.add(YAML_NAME, lines.get("images_dir", 1), "images_dir", f"images folder {images_dir!r} not found")
        elif check_images != "none":
            for img, ln in zip(images, flines):
                _check_image(idir / img, f"{images_dir}/{img}", frames_file, ln, cam, check_images, iss)

    if iss:
        raise DatasetError(iss.items)
    assert cam is not None and ins is not None
    order = np.argsort(ids, kind="stable")
    return RawDataset(
        root=root, meta=meta, camera=cam,
        cam_from_ins_quat=parsed["quat"], cam_from_ins_t=parsed["t"],
        frames_file=frames_file, ins_file=ins_file, images_dir=images_dir,
        frame_ids=ids[order], images=[images[i] for i in order], t_first_row=times[order], ins=ins,
        platform=parsed["platform"], ins_time_offset_s=off,
    )


def _check_image(path: Path, label: str, frames_file: str, ln: int, cam: RollingShutterCamera | None,
                 mode: str, iss: _Issues) -> None:
    if not path.is_file():
        iss.add(frames_file, ln, "image", f"image file {label} not found")
        return
    try:
        w, h = image_size(path)
    except (OSError, ValueError) as exc:
        iss.add(frames_file, ln, "image", f"image file {label} is unreadable: {exc}")
        return
    if cam is not None and (w, h) != (cam.width, cam.height):
        iss.add(frames_file, ln, "image", f"image file {label} is {w}x{h}, camera says {cam.width}x{cam.height}")
        return
    if mode == "full":
        import cv2

        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None:
            iss.add(frames_file, ln, "image", f"image file {label} cannot be decoded")
