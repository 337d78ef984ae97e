"""``python -m rspose.dataset check <folder>``: validate a dataset and print a summary.

Exit code 0 and a summary if the folder is a valid ``rspose-dataset/1``;
exit code 1 and one ``file:row:field: message`` line per problem otherwise.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from . import DatasetError, load_dataset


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
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rspose.dataset", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="validate a dataset folder and print a summary")
    c.add_argument("folder")
    c.add_argument("--quick", action="store_true", help="check image headers only, do not decode every image")
    args = p.parse_args(argv)
    try:
        ds = load_dataset(args.folder, check_images="header" if args.quick else "full")
    except DatasetError as exc:
        for e in exc.errors:
            print(e)
        print(f"{len(exc.errors)} problem(s) in {args.folder}", file=sys.stderr)
        return 1
    print(summary(ds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
