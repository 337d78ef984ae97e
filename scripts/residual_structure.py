#!/usr/bin/env python3
"""Does the structure of the real keypoint errors, not their size, set the refined pose error?

For every query frame of a rendered trial (a dataset and its cached pipeline outputs, as a
validation round leaves them), the frame is localised again by the twin's code
(:func:`rspose.localize.localize_frame`, method ``rs_refined``, the run's own config) from
three versions of its matches, the same map points ``X`` (the real map) in each:

* ``real``: the real keypoints;
* ``shuffled``: every inlier (of any method) moved to the exact rolling-shutter projection of its
  map point through the GPS/INS, plus a real residual ``xy_real - xy_exact`` of *another* inlier
  of the same frame (a random permutation): the same residual distribution, their correlation
  with position broken;
* ``twin noise``: the exact projection plus the twin's keypoint noise (bivariate Student t,
  RMS ``--noise-px``, ``--noise-dof``), drawn independently.

It prints the median over the frames of the camera-centre error (Eq. 11, against the GPS/INS per
scanline) of each, and the median distance of the real inliers from their exact projection.

    python scripts/residual_structure.py build/valwork_av16:v16000-angular-velocity \\
        build/valwork_acc1:v8000-control
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))


def frame_errors(run, noise_px: float, noise_dof: float, seed: int) -> dict[str, list[float]]:
    """Per query frame, the ``rs_refined`` centre error (m) of each version of its matches."""
    from rspose.diagnosis.motion import project_exact
    from rspose.diagnosis.rundata import METHODS
    from rspose.diagnosis.twin import ins_motion, keypoint_noise, pose_errors, speed_of
    from rspose.localize import localize_frame

    ds = run.dataset
    cam = ds.camera
    s_eval = cam.scanline_times(64)
    rng = np.random.default_rng(seed)
    out: dict[str, list[float]] = {"real": [], "shuffled": [], "twin noise": [], "gt_residual_px": []}
    for f, q in sorted(run.queries.items()):
        motion = ins_motion(ds, f)
        R_gt, t_gt = motion.cam_from_world(s_eval)
        speed = speed_of(motion, 0.5 * cam.readout_time_s)
        X = run.xyz[q.point]
        inl = np.zeros(len(q.xy), bool)
        for m in METHODS:
            inl |= q.inliers[m]
        exact, _ = project_exact(cam, motion, X[inl])
        resid = q.xy[inl] - exact
        out["gt_residual_px"] += list(np.linalg.norm(resid, axis=1))
        shuffled, twin = q.xy.copy(), q.xy.copy()
        shuffled[inl] = exact + resid[rng.permutation(len(resid))]
        twin[inl] = exact + keypoint_noise(rng, int(inl.sum()), noise_px, noise_dof)
        for name, xy in (("real", q.xy), ("shuffled", shuffled), ("twin noise", twin)):
            r = localize_frame("rs_refined", cam.undistort(xy), X, cam.time_of_pixel(xy), cam, run.localize_cfg,
                               seed=f)
            out[name].append(pose_errors(r.pose, cam, R_gt, t_gt, s_eval, speed)["dt_m"])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trials", nargs="+", metavar="WORK:TRIAL",
                    help="a validation work folder and the trial (dataset folder name) in it")
    ap.add_argument("--noise-px", type=float, default=0.23, help="the twin's keypoint noise RMS per axis (px)")
    ap.add_argument("--noise-dof", type=float, default=3.0, help="its Student-t degrees of freedom")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    import validate_diagnosis as V

    print(f"{'trial':32s} {'median |r| px':>13s} {'real cm':>8s} {'shuffled cm':>12s} {'twin noise cm':>14s}")
    for spec in args.trials:
        work, _, trial = spec.partition(":")
        if not trial:
            ap.error(f"expected WORK:TRIAL, got {spec!r}")
        ds_dir = Path(work) / trial
        if not ds_dir.is_dir():
            ap.error(f"no dataset folder {ds_dir}")
        run, _ = V._trial_run(ds_dir, Path(work))
        e = frame_errors(run, args.noise_px, args.noise_dof, args.seed)
        med = {k: float(np.nanmedian(v)) for k, v in e.items()}
        print(f"{trial:32s} {med['gt_residual_px']:13.3f} {100 * med['real']:8.2f} {100 * med['shuffled']:12.2f} "
              f"{100 * med['twin noise']:14.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
