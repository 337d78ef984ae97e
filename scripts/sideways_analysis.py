#!/usr/bin/env python
"""Issue 29: why a sideways view of a facade determines the rolling-shutter pose poorly (docs/sideways.md).

Writes reports/sideways/: weakest_directions.png, depth_spread.png, tilt_speed.png, sideways.json.
Seeded; about 15 s on one core.

    python scripts/sideways_analysis.py [--out reports/sideways]
        [--rendered BUILD/<dataset> --truth TRUTH.npz --frames REPORTS/<dataset>/frames.csv]

With ``--rendered`` (a pipeline build folder of a dataset rendered with ``--truth-out``) it also writes
``rendered.json``: per query frame, the conditioning and the Cramer-Rao bound at the true pose on the frame's
rs_refined inliers (the map's points), beside the frame's errors from ``frames.csv``.

Setting: a 640 x 480 camera, f = 500 px, 72 ms readout, moving at 40 km/h along its x axis (a car's camera
turned 90 degrees), no rotation; 400 points uniform over the image on a facade 10 m away (the plane
``Y3 = 10`` of the camera frame at s = 0, turned by ``tilt`` about the camera's y axis), or on two planes
(10 and 10 + spread m), or at random depth in [10, 10 + spread]. Conditioning: ``rspose.study.conditioning``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rspose.camera import RollingShutterCamera  # noqa: E402
from rspose.geometry import so3_log  # noqa: E402
from rspose.model import RSPose  # noqa: E402
from rspose.ransac import ransac_rs  # noqa: E402
from rspose.refine import residuals  # noqa: E402
from rspose.simulate import make_correspondences  # noqa: E402
from rspose.solvers.rs import rs5p, rs5p_batch  # noqa: E402
from rspose.study.conditioning import MODELS, conditioning, describe  # noqa: E402

T = 0.072
F = 500.0
DEPTH = 10.0
N = 400
READOUTS = {"top_to_bottom": "rows (motion across the readout)", "left_to_right": "columns (motion along the readout)"}


def camera(direction: str) -> RollingShutterCamera:
    return RollingShutterCamera.create("SIMPLE_PINHOLE", 640, 480, [F, 320.0, 240.0], T, direction)


def pose_at(kmh: float) -> RSPose:
    return RSPose(np.eye(3), np.zeros(3), [kmh / 3.6, 0.0, 0.0], np.zeros(3))


def instance(direction, scene="plane", spread=4.0, tilt_deg=0.0, kmh=40.0, n=N, noise_px=0.0, seed=0):
    a = np.radians(tilt_deg)
    gt = pose_at(kmh)
    c = make_correspondences(np.random.default_rng(seed), camera(direction), gt, n, depth=(DEPTH, DEPTH + spread),
                             noise_px=noise_px, scene=scene, plane_normal=(np.sin(a), 0.0, np.cos(a)),
                             plane_depths=(DEPTH, DEPTH + spread))
    return gt, c


def cond(gt, c, model):
    return conditioning(gt, c.x, c.X, c.s, F, DEPTH, T, model)


def weakest_directions(out: Path, res: dict) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharey=True)
    for i, direction in enumerate(READOUTS):
        gt, c = instance(direction)
        for j, model in enumerate(("full", "w0")):
            r = cond(gt, c, model)
            ax = axes[i, j]
            ax.bar(range(len(r["names"])), r["weakest"], color="C0" if model == "full" else "C1")
            ax.set_xticks(range(len(r["names"])), r["names"])
            ax.axhline(0, color="k", lw=0.5)
            ax.set_title(f"{READOUTS[direction]}, {model} model: sigma_min/sigma_max = {r['relative']:.1e}",
                         fontsize=9)
            res.setdefault("weakest", {})[f"{direction}/{model}"] = {
                "relative_sigma_min": r["relative"], "direction": describe(r["weakest"], r["names"], 6),
                "vector": dict(zip(r["names"], np.round(r["weakest"], 4).tolist()))}
    axes[0, 0].set_ylabel("component (scaled units)")
    axes[1, 0].set_ylabel("component (scaled units)")
    fig.suptitle("Null direction of (R, t, v, w) for a fronto-parallel facade 10 m away, 40 km/h sideways "
                 "(d: rotation; t/Z, vT/Z, wT)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "weakest_directions.png", dpi=110)
    plt.close(fig)


def depth_spread(out: Path, res: dict) -> None:
    spreads = np.array([0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, direction in zip(axes, READOUTS):
        for scene, ls in (("two_planes", "-"), ("depth", "--")):
            for model, col in (("full", "C0"), ("w0", "C1"), ("vdir", "C2")):
                y = [cond(*instance(direction, scene, spread=float(d)), model)["relative"] for d in spreads]
                ax.loglog(spreads, y, ls, color=col, marker="o", ms=3, label=f"{scene}, {model}")
                res.setdefault("depth_spread", {})[f"{direction}/{scene}/{model}"] = dict(
                    zip(spreads.tolist(), np.array(y).tolist()))
        plane = {}
        for model, col in (("full", "C0"), ("w0", "C1"), ("vdir", "C2")):
            plane[model] = r = cond(*instance(direction, "plane"), model)["relative"]
            if r > 1e-4:
                ax.axhline(r, color=col, lw=0.8, ls=":")
            res["depth_spread"][f"{direction}/plane/{model}"] = r
        ax.set_title(f"{READOUTS[direction]}; one plane: full {plane['full']:.0e}, w0 {plane['w0']:.0e}, "
                     f"vdir {plane['vdir']:.1e} (dotted)", fontsize=8)
        ax.set_xlabel("depth spread (m): two planes at 10 and 10 + spread (solid), uniform in between (dashed)",
                      fontsize=8)
        ax.set_ylim(1e-4, 1)
    axes[0].set_ylabel("sigma_min / sigma_max")
    axes[1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "depth_spread.png", dpi=110)
    plt.close(fig)


def tilt_speed(out: Path, res: dict) -> None:
    tilts = np.array([0.0, 5.0, 10.0, 20.0, 30.0, 45.0])
    speeds = np.array([5.0, 10.0, 25.0, 40.0, 50.0, 80.0])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for direction, ls in zip(READOUTS, ("-", "--")):
        for model, col in zip(MODELS, ("C0", "C1", "C2", "C3")):
            y = [max(cond(*instance(direction, "plane", tilt_deg=float(a)), model)["relative"], 1e-17) for a in tilts]
            axes[0].semilogy(tilts, y, ls, color=col, marker="o", ms=3, label=f"{direction}, {model}")
            res.setdefault("tilt", {})[f"{direction}/{model}"] = dict(zip(tilts.tolist(), y))
            y = [max(cond(*instance(direction, "plane", tilt_deg=30.0, kmh=float(k)), model)["relative"], 1e-17)
                 for k in speeds]
            axes[1].semilogy(speeds, y, ls, color=col, marker="o", ms=3, label=f"{direction}, {model}")
            res.setdefault("speed_tilt30", {})[f"{direction}/{model}"] = dict(zip(speeds.tolist(), y))
    axes[0].set_xlabel("facade tilt (deg; camera turned 90 - tilt from the street)")
    axes[1].set_xlabel("speed (km/h), facade tilted 30 deg")
    axes[0].set_ylabel("sigma_min / sigma_max, one plane")
    axes[1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "tilt_speed.png", dpi=110)
    plt.close(fig)


def rms_px(pose: RSPose, c, direction: str) -> dict:
    """RMS pixel residual, in total and along / across the scan axis (y for rows, x for columns)."""
    p = np.concatenate([np.zeros(3), pose.t, pose.v, pose.w])
    r = residuals(p, pose.R, c.x, c.X, c.s, F).reshape(-1, 2)
    k = 1 if direction == "top_to_bottom" else 0
    return {"all": float(np.sqrt(np.mean(r**2))), "along_scan": float(np.sqrt(np.mean(r[:, k] ** 2))),
            "across_scan": float(np.sqrt(np.mean(r[:, 1 - k] ** 2)))}


def ransac_trace(res: dict) -> None:
    """Is the truth among the 5-point solutions, and where does the RANSAC's pose come from?"""
    rows = []
    for direction in READOUTS:
        for scene, tilt in (("plane", 0.0), ("plane", 30.0), ("two_planes", 0.0), ("depth", 0.0)):
            for seed in range(5):
                gt, c = instance(direction, scene, spread=20.0 if scene == "depth" else 4.0, tilt_deg=tilt, n=300,
                                 noise_px=0.5, seed=100 + seed)
                rng = np.random.default_rng(seed)
                idx = np.array([rng.choice(300, 5, replace=False) for _ in range(200)])
                Rb, tb, vb, cnt = rs5p_batch(c.x[idx], c.X[idx], c.s[idx])
                n_single = np.array([len(rs5p(c.x[i], c.X[i], c.s[i])) for i in idx[:50]])
                found = sum(any(np.linalg.norm(so3_log(Rb[k, q] @ gt.R.T)) < 0.02 for q in range(cnt[k]))
                            for k in range(len(idx)))
                row = {"readout": direction, "scene": scene, "tilt_deg": tilt, "seed": seed,
                       "mean_solutions": float(cnt.mean()), "batch_equals_rs5p": bool(np.all(n_single == cnt[:50])),
                       "true_among_solutions": int(found), "samples": len(idx), "rms_px_truth": rms_px(gt, c, direction)}
                # Times from the true pixels (no timing noise): the same noisy x, the noise-free instance's s.
                s_true = instance(direction, scene, spread=20.0 if scene == "depth" else 4.0, tilt_deg=tilt, n=300,
                                  noise_px=0.0, seed=100 + seed)[1].s
                for key, lo, s_obs in (("lo0", 0, c.s), ("lo3", 3, c.s), ("lo3_true_time", 3, s_true)):
                    r = ransac_rs(c.x, c.X, s_obs, threshold_px=2.0, focal_px=F, seed=seed, lo_rounds=lo)
                    if r.pose is None:
                        row[key] = None
                        continue
                    row[key] = {"rot_err_rad": float(np.linalg.norm(so3_log(r.pose.R @ gt.R.T))),
                                "speed_kmh": float(np.linalg.norm(r.pose.v) * 3.6), "inliers": r.n_inliers,
                                "hypotheses": r.n_hypotheses, "iterations": r.n_iterations,
                                "rms_px": rms_px(r.pose, c, direction),
                                "v": np.round(r.pose.v, 2).tolist(),
                                "centre": np.round(-r.pose.R.T @ r.pose.t, 2).tolist(),
                                "optical_axis": np.round(r.pose.R[2], 3).tolist()}
                rows.append(row)
    res["ransac"] = rows
    # The speed at which a point moves along the scan axis by one pixel per scanline at depth Z: N Z / (f T).
    res["synchronous_speed_kmh"] = {d: 3.6 * (480 if d == "top_to_bottom" else 640) * DEPTH / (F * T)
                                    for d in READOUTS}


def true_rs_pose(truth, k: int) -> RSPose:
    """The constant-velocity pose ``(R, t, v, w)`` of frame index ``k`` fitted to the truth's scanline poses:
    ``R(s) = expm([w] s) R0``, ``expm(-[w] s) t(s) = t0 - s v`` (least squares over the scanlines)."""
    from rspose.geometry import so3_exp

    Rs, ts, sl = truth["cam_from_world_R"][k], truth["cam_from_world_t"][k], truth["scanline_s"]
    w = so3_log(Rs[-1] @ Rs[0].T) / (sl[-1] - sl[0])
    R0 = so3_exp(-sl[0] * w) @ Rs[0]
    y = np.einsum("nji,nj->ni", so3_exp(sl[:, None] * w), ts)  # E(s)^T t(s)
    A = np.c_[np.ones_like(sl), sl]
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return RSPose(R0, coef[0], -coef[1], w)


def rendered_frames(build: Path, truth_path: Path, frames_csv: Path, out: Path) -> None:
    import pandas as pd

    from rspose.study.crb import crb_covariance

    truth = dict(np.load(truth_path))
    meta = json.loads(str(truth["meta_json"]))
    cam = meta["camera_true"]
    f = float(cam["camera"]["params"][0])
    T_ro = float(cam["rolling_shutter"]["readout_time_s"])
    ids = list(truth["frame_ids"])
    frames = pd.read_csv(frames_csv)
    rows = []
    for path in sorted((build / "match" / "frames").glob("*.npz"), key=lambda p: int(p.stem)):
        fid = int(path.stem)
        m = np.load(path)
        inl = np.load(build / "localize" / "inliers" / path.name)["rs_refined"]
        x, X, s_obs = m["x_norm"][inl], m["X"][inl], m["s"][inl]
        gt = true_rs_pose(truth, ids.index(fid))
        p = np.concatenate([np.zeros(3), gt.t, gt.v, gt.w])
        r = residuals(p, gt.R, x, X, s_obs, f).reshape(-1, 2)
        sigma = float(np.sqrt(np.mean(r**2)))
        Z = float(np.median((X @ gt.R.T + gt.t)[:, 2]))
        row = {"frame_id": fid, "n_inliers": int(inl.sum()), "median_depth_m": Z, "rms_px_at_truth": sigma}
        for model in MODELS:
            row[f"relative_{model}"] = conditioning(gt, x, X, s_obs, f, Z, T_ro, model)["relative"]
        C = crb_covariance(gt, x, X, s_obs, f, sigma)
        row["crb_rot_rad"] = float(np.sqrt(np.trace(C[:3, :3])))
        row["crb_centre_m"] = float(np.sqrt(np.trace(C[3:6, 3:6])))  # of t, ~ the centre for small rotations
        row["crb_speed_kmh"] = float(3.6 * np.sqrt(gt.v @ C[6:9, 6:9] @ gt.v) / np.linalg.norm(gt.v))
        for meth in ("rs", "rs_refined"):
            e = frames[(frames.frame_id == fid) & (frames.method == meth)].iloc[0]
            row[meth] = {"status": e.status, "dtheta_rad": float(e.dtheta_rad), "dt_m": float(e.dt_m),
                         "speed_est_kmh": float(e.speed_est_kmh), "speed_gt_kmh": float(e.speed_gt_kmh)}
        rows.append(row)
        print(f"frame {fid:3d}: {row['n_inliers']} inl, Z {Z:.1f} m, rms@truth {sigma:.2f} px, "
              + " ".join(f"{mo} {row[f'relative_{mo}']:.1e}" for mo in MODELS)
              + f" | CRB rot {row['crb_rot_rad']:.2e} rad, t {row['crb_centre_m']:.3f} m, "
              f"speed {row['crb_speed_kmh']:.2f} km/h | rs_refined {row['rs_refined']['dtheta_rad']:.2e} rad "
              f"{row['rs_refined']['speed_est_kmh']:.0f} km/h ({row['rs_refined']['status']})")
    (out / "rendered.json").write_text(json.dumps(rows, indent=1))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--out", default="reports/sideways")
    ap.add_argument("--rendered", help="a pipeline build folder of one dataset (BUILD/<dataset>)")
    ap.add_argument("--truth", help="the dataset's --truth-out file")
    ap.add_argument("--frames", help="the dataset's frames.csv")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    res: dict = {"setting": {"width": 640, "height": 480, "focal_px": F, "readout_s": T, "depth_m": DEPTH,
                             "points": N, "speed_kmh": 40.0}}
    weakest_directions(out, res)
    depth_spread(out, res)
    tilt_speed(out, res)
    ransac_trace(res)
    (out / "sideways.json").write_text(json.dumps(res, indent=1))
    for k, v in res["weakest"].items():
        print(f"{k:24s} {v['relative_sigma_min']:.2e}  {v['direction']}")
    for r in res["ransac"]:
        def fmt(x):
            return "no pose" if x is None else (f"{x['rot_err_rad']:.4f} rad {x['speed_kmh']:.0f} km/h "
                                                f"{x['inliers']} inl, {x['hypotheses']} hyp, rms {x['rms_px']['all']:.2f} px "
                                                f"(along scan {x['rms_px']['along_scan']:.2f})")
        print(f"{r['readout']:13s} {r['scene']:10s} tilt {r['tilt_deg']:4.0f} seed {r['seed']}: "
              f"{r['mean_solutions']:.2f} sols, true in {r['true_among_solutions']}/{r['samples']}, "
              f"truth rms {r['rms_px_truth']['all']:.2f} px (along scan {r['rms_px_truth']['along_scan']:.2f}) | LO off: {fmt(r['lo0'])} | LO on: {fmt(r['lo3'])} | true times: {fmt(r['lo3_true_time'])}")
    print("synchronous speed N Z / (f T) (km/h):", res["synchronous_speed_kmh"])
    if a.rendered:
        rendered_frames(Path(a.rendered), Path(a.truth), Path(a.frames), out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
