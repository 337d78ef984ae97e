#!/usr/bin/env python
"""Benchmark the renderer at full resolution: time per frame (one core) and SIFT features per frame.

Targets (issue 4): <= 4 s per 1944x2592 frame on one core, >= 8000 pycolmap SIFT
features per full-resolution frame. ``--figure PNG`` also writes a frame rendered
with the rolling shutter next to the same frame with a global shutter (taken in
the sharpest turn of the drive, where the slant of poles and edges shows).
``--compare GITREF`` times GITREF's renderer on the same frames first (same
session) and prints both CPU figures and their ratio.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from rspose.geometry import so3_log  # noqa: E402
from rspose.render.sift_check import sift  # noqa: E402
from rspose.render.generate import Rendering, load_preset, render_image  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="a")
    p.add_argument("--frames", type=int, default=3, help="frames to time")
    p.add_argument("--figure", default=None, help="write the rolling- vs global-shutter comparison PNG here")
    p.add_argument("--figure-scale", type=float, default=0.5, help="resolution of the comparison, relative")
    p.add_argument("--compare", default=None, metavar="GITREF",
                   help="also time the renderer of GITREF (src/rspose/render/ from git, in a subprocess) "
                        "on the same frames and print the CPU ratio")
    a = p.parse_args(argv)
    if a.compare:
        return compare(a)
    P = load_preset(a.preset)
    t = time.perf_counter()
    world = Rendering(P, P.seed, {})
    print(f"preset {P.name}: {P.camera.width}x{P.camera.height}, {len(world.scene.prims)} primitives, "
          f"setup {time.perf_counter() - t:.1f} s")
    ks = np.linspace(0, len(world.frame_ids) - 1, a.frames).round().astype(int)
    walls, cpus, counts = [], [], []
    for i, k in enumerate(ks):
        t, c = time.perf_counter(), time.process_time()
        img = render_image(world, int(k))
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        n = len(sift(img)[0])
        note = " (includes JIT/texture warm-up)" if i == 0 else ""
        print(f"frame {k:4d}: {wall:.2f} s wall, {cpu:.2f} s CPU{note}; SIFT features {n}", flush=True)
        if i > 0 or len(ks) == 1:
            walls.append(wall)
            cpus.append(cpu)
        counts.append(n)
    print(f"mean per frame (one core): {np.mean(walls):.2f} s wall, {np.mean(cpus):.2f} s CPU  (target <= 4 s)")
    print(f"SIFT features per full-res frame: min {min(counts)}, mean {np.mean(counts):.0f}  (target >= 8000)")
    print(f"RESULT cpu={np.mean(cpus):.4f} sift={np.mean(counts):.1f}")
    if a.figure:
        figure(P, a.figure, a.figure_scale)
    return 0


def compare(a) -> int:
    """Time GITREF's renderer and this tree's on the same frames, one after the other."""
    import re
    import subprocess
    import tempfile

    root = Path(__file__).resolve().parents[1]
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        ref_src = Path(tmp) / "src"
        shutil.copytree(root / "src", ref_src, ignore=shutil.ignore_patterns("__pycache__"))
        files = subprocess.run(["git", "ls-tree", "-r", "--name-only", a.compare, "src/rspose/render"], cwd=root,
                               check=True, capture_output=True, text=True).stdout.split()
        shutil.rmtree(ref_src / "rspose" / "render")
        for f in files:
            out = Path(tmp) / f
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(subprocess.run(["git", "show", f"{a.compare}:{f}"], cwd=root, check=True,
                                           capture_output=True).stdout)
        for label, src in ((a.compare, ref_src), ("working tree", root / "src")):
            print(f"--- {label}", flush=True)
            cmd = [sys.executable, __file__, "--preset", str(root / "configs" / "presets" / f"{a.preset}.yaml")
                   if not a.preset.endswith(".yaml") else a.preset, "--frames", str(a.frames)]
            env = {**os.environ, "PYTHONPATH": str(src)}  # the subprocess imports rspose from this tree
            out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env).stdout
            print(out, end="", flush=True)
            m = re.search(r"RESULT cpu=([0-9.]+) sift=([0-9.]+)", out)
            res[label] = (float(m.group(1)), float(m.group(2)))
    (c0, s0), (c1, s1) = res[a.compare], res["working tree"]
    print(f"CPU per frame: {a.compare} {c0:.2f} s -> working tree {c1:.2f} s (ratio {c1 / c0:.3f}); "
          f"SIFT features {s0:.0f} -> {s1:.0f}")
    return 0


def figure(P, path: str, scale: float) -> None:
    P.camera.width = int(round(P.camera.width * scale / 2) * 2)
    P.camera.height = int(round(P.camera.height * scale / 2) * 2)
    rs = Rendering(P, P.seed, {})
    t = rs.t_first_row
    R, _ = rs.world_from_ins_true(t)
    R2, _ = rs.world_from_ins_true(t + 0.01)
    k = int(np.argmax(np.linalg.norm(so3_log(R2 @ np.swapaxes(R, 1, 2)), axis=1)))
    P.camera.readout_time_s = 0.0
    gs = Rendering(P, P.seed, {})
    a, b = render_image(rs, k), render_image(gs, k)
    bar = np.full((a.shape[0], 8), 255, np.uint8)
    out = np.hstack([a, bar, b])
    for x, text in ((10, "rolling shutter (72 ms)"), (a.shape[1] + 18, "global shutter")):
        cv2.putText(out, text, (x, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, 255, 3)
        cv2.putText(out, text, (x, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, 0, 1)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(path, out)
    print(f"wrote {path} (frame {k}, yaw rate {np.linalg.norm(so3_log(R2[k] @ R[k].T)) / 0.01:.2f} rad/s)")


if __name__ == "__main__":
    sys.exit(main())
