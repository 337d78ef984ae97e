"""``python -m rspose.dataset check <folder>``: validate a dataset and print a summary;
``python -m rspose.dataset import kitti|folder ...``: make one from another layout (:mod:`.importers`).

``check``: exit code 0 and a summary if the folder is a valid ``rspose-dataset/1`` or ``/1.1`` (a
declared platform is one line of it); exit code 1 and one ``file:row:field: message`` line per problem
otherwise. ``import``: exit code 0 and the new folder's summary, or exit code 2 and one line naming
the input file and row (or the option). ``--platform car [--forward-in-ins X,Y,Z]`` declares the
vehicle (format 1.1); without it no platform is written.
``corrected <dataset> <yaml> <out>``: a new dataset folder ``out`` whose ``dataset.yaml`` is ``yaml``
(a diagnosis's ``corrected_dataset.yaml``, under its own name) and whose frames, INS and images are
links to those of ``dataset`` (``--copy``: copies; :mod:`.derived`); exit code 0 and its summary, or
2 and one line.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from . import DatasetError, load_dataset
from .platform import DEFAULT_FORWARD_IN_INS, PLATFORM_TYPES, Platform


def summary(ds) -> str:
    cam = ds.camera
    fov_h = np.degrees(2 * np.arctan(cam.width / (2 * float(cam.camera.focal_length_x))))
    fov_v = np.degrees(2 * np.arctan(cam.height / (2 * float(cam.camera.focal_length_y))))
    sp = ds.speeds_mps
    ins_dt = np.diff(ds.ins_times)
    rate = 1.0 / np.median(ins_dt) if len(ins_dt) else float("nan")
    lines = [
        f"dataset      {ds.name}  ({ds.root})",
        f"frames       {len(ds.frames)}  (map: {len(ds.map_frame_ids)} even ids, queries: {len(ds.query_frame_ids)} odd ids)",
        f"duration     {ds.duration_s():.3f} s  (frame times {ds.frames.t_first_row_s.min():.3f} .. {ds.frames.t_first_row_s.max():.3f} s)",
        f"trajectory   {ds.trajectory_length_m():.2f} m  (INS: {len(ds.ins_times)} rows, {rate:.2f} Hz)",
        f"speed        {sp.min():.2f} .. {sp.max():.2f} m/s  ({3.6 * sp.min():.1f} .. {3.6 * sp.max():.1f} km/h)",
        f"camera       {cam.model} {cam.width}x{cam.height} params {[round(float(p), 6) for p in cam.camera.params]}",
        f"             field of view {fov_h:.1f} x {fov_v:.1f} deg",
        f"shutter      " + ("global" if cam.is_global_shutter else f"rolling, readout {cam.readout_time_s * 1e3:.3f} ms, {cam.direction}"),
        f"hash         {ds.hash()[:16]}",
    ]
    if ds.ins_time_offset_s:
        lines.insert(-1, f"ins clock    t_ins = t_camera + {ds.ins_time_offset_s * 1e3:.3f} ms (ins.time_offset_s)")
    if ds.platform is not None:
        fc = ds.car_forward_in_cam()
        in_cam = "" if fc is None else f"; forward in the camera frame [{', '.join(f'{x:.4f}' for x in fc)}]"
        lines.insert(-1, f"platform     {ds.platform.describe()}{in_cam}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rspose.dataset", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="validate a dataset folder and print a summary")
    c.add_argument("folder")
    c.add_argument("--quick", action="store_true", help="check image headers only, do not decode every image")
    imp = sub.add_parser("import", help="make an rspose-dataset/1 (or /1.1) folder from another layout")
    isub = imp.add_subparsers(dest="layout", required=True)
    k = isub.add_parser("kitti", help="a KITTI odometry sequence folder (image_N/, calib.txt, times.txt, poses)")
    k.add_argument("sequence", help="the sequence folder, e.g. dataset/sequences/00")
    k.add_argument("out", help="the new dataset folder (must not exist)")
    k.add_argument("--name", required=True, help="the dataset's name (names build/ and reports/ folders)")
    k.add_argument("--poses", default=None, help="the poses file (default: <sequence>/poses.txt; KITTI ships "
                                                  "it as dataset/poses/NN.txt)")
    k.add_argument("--camera", type=int, default=0, help="camera index: image_<k>/ and P<k> of calib.txt")
    k.add_argument("--link", action="store_true", help="symlink the images instead of copying them")
    _platform_options(k, "for KITTI the INS frame is the camera itself: a car's forward axis is 0,0,1 "
                         "and its up axis 0,-1,0 (--up-in-ins=0,-1,0)")
    f = isub.add_parser("folder", help="images + frames CSV (image,t_first_row_s) + GPS/INS CSV + camera YAML")
    f.add_argument("images", help="the folder of images")
    f.add_argument("out", help="the new dataset folder (must not exist)")
    f.add_argument("--frames", required=True, help="CSV with columns image,t_first_row_s")
    f.add_argument("--poses", required=True, help="CSV with columns t_s,tx,ty,tz,qw,qx,qy,qz (world_from_ins)")
    f.add_argument("--camera", required=True, help="camera YAML: model, width, height, params, readout_time_s, "
                                                    "direction, cam_from_ins {qw,qx,qy,qz,tx,ty,tz}")
    f.add_argument("--name", required=True, help="the dataset's name")
    f.add_argument("--link", action="store_true", help="symlink the images instead of copying them")
    _platform_options(f, "x forward, y left, z up: 1,0,0")
    c = sub.add_parser("corrected", help="a new dataset folder: another dataset's data with a corrected dataset.yaml")
    c.add_argument("dataset", help="the dataset folder whose frames, INS and images are used (not written)")
    c.add_argument("yaml", help="the new dataset.yaml, e.g. reports/<name>/corrected_dataset.yaml")
    c.add_argument("out", help="the new dataset folder (must not exist)")
    c.add_argument("--copy", action="store_true", help="copy the files instead of linking them")
    args = p.parse_args(argv)
    if args.cmd == "import":
        return _import(args)
    if args.cmd == "corrected":
        return _corrected(args)
    try:
        ds = load_dataset(args.folder, check_images="header" if args.quick else "full")
    except DatasetError as exc:
        for e in exc.errors:
            print(e)
        print(f"{len(exc.errors)} problem(s) in {args.folder}", file=sys.stderr)
        return 1
    print(summary(ds))
    return 0


def _platform_options(p: argparse.ArgumentParser, axis_hint: str) -> None:
    p.add_argument("--platform", choices=PLATFORM_TYPES, default=None,
                   help="declare the vehicle (format rspose-dataset/1.1; default: none, no vehicle-motion prior)")
    p.add_argument("--forward-in-ins", default=None, metavar="X,Y,Z",
                   help=f"the vehicle's forward axis in the INS body frame (default 1,0,0; {axis_hint}; "
                        "a leading minus needs the = form: --forward-in-ins=-1,0,0)")
    p.add_argument("--up-in-ins", default=None, metavar="X,Y,Z",
                   help="the vehicle's up axis in the INS body frame, at right angles to the forward one "
                        "(default 0,0,1 when that is within 5.7 degrees of a right angle to it, else none; "
                        "a leading minus needs the = form)")


def _axis_option(name: str, text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise DatasetError(f"--{name}: must be three numbers X,Y,Z, got {text!r}") from None


def platform_from_args(kind: str | None, forward: str | None, up: str | None = None) -> Platform | None:
    """The ``--platform`` / ``--forward-in-ins`` / ``--up-in-ins`` options as a :class:`Platform`
    (None: not given); a bad value is a one-line :class:`DatasetError` naming the option."""
    if kind is None:
        for name, val in (("forward-in-ins", forward), ("up-in-ins", up)):
            if val is not None:
                raise DatasetError(f"--{name}: needs --platform")
        return None
    f = _axis_option("forward-in-ins", forward) if forward is not None else None
    u = _axis_option("up-in-ins", up) if up is not None else None
    try:
        Platform(kind, f if f is not None else DEFAULT_FORWARD_IN_INS)
    except ValueError as e:
        raise DatasetError(f"--forward-in-ins: {e}") from None
    try:
        return Platform(kind, f if f is not None else DEFAULT_FORWARD_IN_INS, u)
    except ValueError as e:
        raise DatasetError(f"--{str(e).replace('up_in_ins: ', 'up-in-ins: ', 1)}") from None


def _import(args) -> int:
    from .importers import import_image_folder, import_kitti_odometry

    try:
        platform = platform_from_args(args.platform, args.forward_in_ins, args.up_in_ins)
        if args.layout == "kitti":
            ds = import_kitti_odometry(args.sequence, args.out, args.name, args.poses, args.camera, args.link,
                                       platform=platform)
        else:
            ds = import_image_folder(args.images, args.frames, args.poses, args.camera, args.out, args.name,
                                     args.link, platform=platform)
    except DatasetError as exc:
        return _one_line_error(exc)
    print(summary(ds))
    return 0


def _one_line_error(exc: DatasetError) -> int:
    """Print the first problem of ``exc`` as one line on stderr (with the count of the others); exit status 2."""
    more = f" (and {len(exc.errors) - 1} more)" if len(exc.errors) > 1 else ""
    print(f"error: {exc.errors[0]}{more}", file=sys.stderr)
    return 2


def _corrected(args) -> int:
    from pathlib import Path

    from .derived import derived_dataset

    try:
        text = Path(args.yaml).read_text()
    except OSError as exc:
        print(f"error: {args.yaml}: {exc.strerror}", file=sys.stderr)
        return 2
    try:
        ds = derived_dataset(args.dataset, text, args.out, copy=args.copy)
    except DatasetError as exc:
        return _one_line_error(exc)
    print(summary(ds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
