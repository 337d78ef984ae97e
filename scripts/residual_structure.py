#!/usr/bin/env python3
"""Which structure of the real keypoint errors, beyond their size, sets the refined pose error?

For every query frame of a rendered trial (a dataset and its cached pipeline outputs, as a
validation round leaves them), let ``r_i = xy_i - exact_i`` be each inlier's residual from the exact
rolling-shutter projection of its map point through the GPS/INS (any method's inlier). The frame is
localised again by the twin's code (:func:`rspose.localize.localize_frame`, ``rs_refined``, the
run's own config) from versions of its matches, the same map points in each, ``exact_i + r'_i``:

* ``real``: ``r' = r`` (the real keypoints);
* ``shuffled``: the residuals permuted among the frame's inliers (distribution kept, any link
  between a residual and its point broken);
* ``shuffled in cells``: permuted only among inliers in the same ``--cell`` px square (the image
  position kept to within a cell, the link to the individual point broken);
* ``sign-flipped``: each residual times a random sign (its point, size and axis kept);
* ``rotated``: each residual turned by a random angle (its point and size kept);
* ``twin noise``: independent draws of the twin's keypoint noise (bivariate Student t);
* ``real, tail dropped`` and ``twin noise, tail dropped``: those two without the matches whose real
  residual exceeds ``--tail-px`` (the tail of the real distribution).

Each randomised version is drawn ``--draws`` times. The script prints, per trial, the median over
the frames of the camera-centre error (Eq. 11) and the rotation error (Eq. 10) of each version, and,
over all trials' frames, the geometric mean of each version's error over the real one, for those two
and for the errors of the angular and linear velocity against the GPS/INS in the RS model
(:meth:`rspose.dataset.Dataset.gt_rspose`).

With ``--twin-models`` it also runs whole twins of each trial (:func:`rspose.diagnosis.twin.
synthesize_run`: map re-triangulated, every query localised, true = reported = the GPS/INS) under
four keypoint-noise models -- independent t noise; a share of the tracks that are unstable features
(every view of them off by a wide Gaussian); the RMS growing with the keypoint's SIFT scale; a share
of the noise repeated by every view of a track -- and prints their median errors beside the real
run's, and the median inlier residual per keypoint-scale quintile of each.

    python scripts/residual_structure.py build/valwork_R15:v102000-control \\
        build/valwork_R15:v102008-angular-velocity --twin-models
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

VERSIONS = ("real", "shuffled", "shuffled in cells", "sign-flipped", "rotated", "twin noise", "real, tail dropped",
            "twin noise, tail dropped")
RANDOMISED = VERSIONS[1:6]


def cell_permutation(rng: np.random.Generator, xy: np.ndarray, cell_px: float) -> np.ndarray:
    """A permutation of ``range(len(xy))`` that moves every index only within its ``cell_px`` square."""
    cell = np.floor(xy / cell_px).astype(np.int64)
    key = cell[:, 0] * 1_000_003 + cell[:, 1]
    perm = np.arange(len(xy))
    for k in np.unique(key):
        idx = np.flatnonzero(key == k)
        perm[idx] = idx[rng.permutation(len(idx))]
    return perm


def residual_versions(rng: np.random.Generator, r: np.ndarray, exact: np.ndarray, cell_px: float,
                      noise_px: float, noise_dof: float) -> dict[str, np.ndarray]:
    """The randomised residuals ``r'`` of every version but ``real`` (see the module docstring)."""
    from rspose.diagnosis.twin import keypoint_noise

    n = len(r)
    a = rng.uniform(0.0, 2 * np.pi, n)
    c, s = np.cos(a), np.sin(a)
    return {"shuffled": r[rng.permutation(n)],
            "shuffled in cells": r[cell_permutation(rng, exact, cell_px)],
            "sign-flipped": rng.choice([-1.0, 1.0], size=(n, 1)) * r,
            "rotated": np.c_[c * r[:, 0] - s * r[:, 1], s * r[:, 0] + c * r[:, 1]],
            "twin noise": keypoint_noise(rng, n, noise_px, noise_dof)}


def frame_errors(run, noise_px: float, noise_dof: float, cell_px: float, draws: int,
                 seed: int, tail_px: float = 1.0) -> dict[str, np.ndarray]:
    """Per version, (n_frames, 4) ``rs_refined`` errors: centre (m), rotation (rad), angular velocity
    ``|w - w_gt|`` (rad/s) and linear velocity ``|v - v_gt|`` (m/s); randomised versions are the mean
    over ``draws`` draws."""
    from rspose.diagnosis.motion import project_exact
    from rspose.diagnosis.twin import ins_motion, pose_errors, speed_of
    from rspose.localize import localize_frame

    ds = run.dataset
    cam = ds.camera
    s_eval = cam.scanline_times(64)
    rng = np.random.default_rng(seed)
    out: dict[str, list] = {v: [] for v in VERSIONS}
    for f, q in sorted(run.queries.items()):
        motion = ins_motion(ds, f)
        R_gt, t_gt = motion.cam_from_world(s_eval)
        speed = speed_of(motion, 0.5 * cam.readout_time_s)
        gt = ds.gt_rspose(f)
        X = run.xyz[q.point]
        inl = q.inlier_union()

        def errors(xy, keep=None):
            k = np.ones(len(xy), bool) if keep is None else keep
            est = localize_frame("rs_refined", cam.undistort(xy[k]), X[k], cam.time_of_pixel(xy[k]), cam,
                                 run.localize_cfg, seed=f)
            e = pose_errors(est.pose, cam, R_gt, t_gt, s_eval, speed)
            if est.pose is None:
                return e["dt_m"], e["dtheta_rad"], np.nan, np.nan
            return (e["dt_m"], e["dtheta_rad"], float(np.linalg.norm(est.pose.w - gt.w)),
                    float(np.linalg.norm(est.pose.v - gt.v)))

        exact, _ = project_exact(cam, motion, X[inl])
        r = q.xy[inl] - exact
        keep = np.ones(len(q.xy), bool)
        keep[np.flatnonzero(inl)[np.linalg.norm(r, axis=1) > tail_px]] = False
        out["real"].append(errors(q.xy))
        out["real, tail dropped"].append(errors(q.xy, keep))
        acc: dict[str, list] = {v: [] for v in RANDOMISED + ("twin noise, tail dropped",)}
        for _ in range(draws):
            for name, rv in residual_versions(rng, r, exact, cell_px, noise_px, noise_dof).items():
                xy = q.xy.copy()
                xy[inl] = exact + rv
                acc[name].append(errors(xy))
                if name == "twin noise":
                    acc["twin noise, tail dropped"].append(errors(xy, keep))
        for name, v in acc.items():
            out[name].append(np.nanmean(np.asarray(v, float), axis=0))
    return {k: np.asarray(v, float) for k, v in out.items()}


def scale_profile(run, edges: np.ndarray) -> np.ndarray:
    """Median inlier residual (px, from the GPS/INS projection of the map point) per keypoint-scale bin."""
    from rspose.diagnosis.motion import project_exact
    from rspose.diagnosis.twin import ins_motion

    n, s = [], []
    for f, q in sorted(run.queries.items()):
        if q.scale is None:
            continue
        inl = q.inlier_union()
        exact, _ = project_exact(run.dataset.camera, ins_motion(run.dataset, f), run.xyz[q.point[inl]])
        n.append(np.linalg.norm(q.xy[inl] - exact, axis=1))
        s.append(q.scale[inl])
    if not n:
        return np.full(len(edges) + 1, np.nan)
    n, b = np.concatenate(n), np.digitize(np.concatenate(s), edges)
    return np.array([np.median(n[b == i]) if np.any(b == i) else np.nan for i in range(len(edges) + 1)])


def twin_models(run, map_cfg: dict, args) -> None:
    """Whole twins of one trial under the four keypoint-noise models, against the real run."""
    from rspose.diagnosis.twin import ins_world, synthesize_run

    scales = np.concatenate([q.scale for q in run.queries.values() if q.scale is not None])
    edges = np.quantile(scales, [0.2, 0.4, 0.6, 0.8])
    base = ins_world(run.dataset, args.noise_px, args.noise_dof)
    unstable = base.with_changes(noise_px=args.unstable_core_px, noise_contamination=args.unstable_share,
                                 noise_contamination_px=args.unstable_px)
    models = {"independent t": base,
              f"unstable features ({args.unstable_share:g} of the tracks at {args.unstable_px:g} px, "
              f"core {args.unstable_core_px:g} px)": unstable,
              f"scale law (ref {args.scale_ref:g} px, exp {args.scale_exponent:g}, "
              f"{args.scale_noise_px:g} px)": base.with_changes(noise_px=args.scale_noise_px,
                                                                 noise_scale_ref_px=args.scale_ref,
                                                                 noise_scale_exponent=args.scale_exponent),
              f"track share {args.track_share:g}": base.with_changes(noise_track_share=args.track_share)}

    def errs(r):
        e = r.errors[r.errors.method == "rs_refined"]
        return 100 * np.nanmedian(e.dt_m), 1e3 * np.nanmedian(e.dtheta_rad)

    prof = " ".join(f"{x:.3f}" for x in scale_profile(run, edges))
    dt, dth = errs(run)
    print(f"  {'real run':44s} {dt:6.2f} cm {dth:6.3f} mrad  by scale quintile: {prof}")
    for name, world in models.items():
        e, p = [], []
        for k in range(args.twin_seeds):
            syn = synthesize_run(run, world, args.seed + k, map_cfg)
            e.append(errs(syn))
            p.append(scale_profile(syn, edges))
        e, p = np.mean(e, axis=0), np.nanmean(p, axis=0)
        print(f"  {name:44s} {e[0]:6.2f} cm {e[1]:6.3f} mrad  by scale quintile: "
              + " ".join(f"{x:.3f}" for x in p))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trials", nargs="+", metavar="WORK:TRIAL",
                    help="a validation work folder and the trial (dataset folder name) in it")
    ap.add_argument("--noise-px", type=float, default=0.23, help="the twin's keypoint noise RMS per axis (px)")
    ap.add_argument("--noise-dof", type=float, default=3.0, help="its Student-t degrees of freedom")
    ap.add_argument("--cell", type=float, default=20.0, help="cell size of 'shuffled in cells' (px)")
    ap.add_argument("--draws", type=int, default=3, help="draws of each randomised version per frame")
    ap.add_argument("--twin-models", action="store_true", help="also compare whole twins of four noise models")
    ap.add_argument("--twin-seeds", type=int, default=2, help="twin runs per noise model")
    ap.add_argument("--scale-ref", type=float, default=1.2, help="scale law: SIFT scale (px) below which it is flat")
    ap.add_argument("--scale-exponent", type=float, default=0.7, help="scale law: exponent")
    ap.add_argument("--scale-noise-px", type=float, default=0.17, help="scale law: RMS at or below the reference")
    ap.add_argument("--track-share", type=float, default=0.5, help="variance share a track repeats in every view")
    ap.add_argument("--unstable-share", type=float, default=0.06, help="share of tracks that are unstable features")
    ap.add_argument("--unstable-px", type=float, default=0.7, help="their error, RMS per axis in every view (px)")
    ap.add_argument("--unstable-core-px", type=float, default=0.19, help="the other keypoints' t noise RMS (px)")
    ap.add_argument("--tail-px", type=float, default=1.0, help="the tail dropped in the '... tail dropped' versions")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.draws < 1 or args.cell <= 0:
        ap.error("--draws must be >= 1 and --cell > 0")
    import validate_diagnosis as V

    ratios: dict[str, list] = {v: [] for v in VERSIONS[1:]}
    print(f"{'trial':28s} " + " ".join(f"{v:>18s}" for v in VERSIONS) + "   (median cm / mrad)")
    for spec in args.trials:
        work, _, trial = spec.partition(":")
        if not trial:
            ap.error(f"expected WORK:TRIAL, got {spec!r}")
        ds_dir = Path(work) / trial
        if not ds_dir.is_dir():
            ap.error(f"no dataset folder {ds_dir}")
        run, map_cfg = V._trial_run(ds_dir, Path(work))
        e = frame_errors(run, args.noise_px, args.noise_dof, args.cell, args.draws, args.seed, args.tail_px)
        cells = [f"{100 * np.nanmedian(e[v][:, 0]):8.2f}/{1e3 * np.nanmedian(e[v][:, 1]):.3f}" for v in VERSIONS]
        print(f"{trial[:28]:28s} " + " ".join(f"{c:>18s}" for c in cells), flush=True)
        for v in VERSIONS[1:]:
            ratios[v].append(np.log(e[v] / e["real"]))
        if args.twin_models:
            twin_models(run, map_cfg, args)
    print("geometric mean over all frames of each version's error / the real keypoints' error:")
    for v, lr in ratios.items():
        lr = np.concatenate(lr)
        g = np.exp(np.nanmean(lr, axis=0))
        print(f"  {v:18s} centre {g[0]:.2f}  rotation {g[1]:.2f}  angular velocity {g[2]:.2f}  "
              f"velocity {g[3]:.2f}   ({np.isfinite(lr).all(axis=1).sum()} frames)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
