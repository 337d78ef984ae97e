#!/usr/bin/env python
"""How much of the error above the per-frame bound do the map's own errors explain?

The per-frame Cramer-Rao bound (rspose.bound) treats the map points as exact. For every ``ok`` frame
of one method in a pipeline run this script also computes (1) each map point's covariance from its
map observations (``sigma^2 (sum_i J_i^T J_i)^-1``, ``J_i`` the projection Jacobian in pixels at the
observation's scanline pose, ``sigma`` the frame's noise estimate), (2) the bound with it added to
each observation's pixel covariance (``sigma^2 I + J_X C_X J_X^T``, the noise re-estimated under that
model) and (3) the sandwich covariance of the unweighted refinement under the same noise; and (4)
the share of inliers with another inlier within 0.5 px (SIFT's multi-orientation duplicates) with
their residual correlation. It prints, per frame and in all, the ratio of the error to each bound
(the larger of rotation and centre).

Usage: ``python scripts/bound_excess.py --build BUILD/NAME --dataset FOLDER --frames REPORTS/NAME/frames.csv
[--method rs_reselect]``. The vehicle-motion prior is not included in these bounds (they are the
free model's), so compare their ratios with each other, not with ``frames.csv``'s bound.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from rspose.bound import parameter_basis
from rspose.dataset import load_dataset
from rspose.geometry import so3_exp
from rspose.model import RSPose
from rspose.refine import jacobian, residuals
from rspose.stages import artifacts as art
from rspose.study.crb import bound_errors


def _proj_jacobian(Y: np.ndarray, f: float) -> np.ndarray:
    """(n, 2, 3): d(f pi(Y)) / dY."""
    z = Y[:, 2]
    A = np.zeros((len(Y), 2, 3))
    A[:, 0, 0] = A[:, 1, 1] = f / z
    A[:, 0, 2] = -f * Y[:, 0] / z**2
    A[:, 1, 2] = -f * Y[:, 1] / z**2
    return A


def map_point_information(build: Path, ds, f: float) -> np.ndarray:
    """(P, 3, 3) ``sum_i J_i^T J_i`` (pixels per metre, unit noise) over each point's map observations."""
    m = art.load_map(build / "map")
    op, of, okp = m["obs_point"], m["obs_frame"], m["obs_kp"]
    info = np.zeros((len(m["xyz"]), 3, 3))
    for fid in np.unique(of):
        sel = np.nonzero(of == fid)[0]
        k, _ = art.load_features(build / "features", int(fid))
        xy = k[okp[sel], :2].astype(float)
        R, t = ds.gt_scanline_poses(int(fid), ds.camera.time_of_pixel(xy))
        Y = np.einsum("nij,nj->ni", R, m["xyz"][op[sel]]) + t
        J = _proj_jacobian(Y, f) @ R
        np.add.at(info, op[sel], np.einsum("nki,nkj->nij", J, J))
    return info


def frame_terms(r, build: Path, method: str, f: float, covX1: np.ndarray, scan_s: np.ndarray) -> dict:
    fid = int(r.frame_id)
    mt = art.load_matches(build / "match", fid)
    inl = art.load_inliers(build / "localize", fid)[method]
    x, X, s, pts, xy = mt["x_norm"][inl], mt["X"][inl], mt["s"][inl], mt["point"][inl], mt["xy"][inl]
    R0 = np.array([[r[f"R{i}{j}"] for j in range(3)] for i in range(3)])
    pose = RSPose(R0, np.array([r.t0, r.t1, r.t2]), np.array([r.v0, r.v1, r.v2]), np.array([r.w0, r.w1, r.w2]))
    p = np.concatenate([np.zeros(3), pose.t, pose.v, pose.w])
    res = residuals(p, R0, x, X, s, f).reshape(-1, 2)
    E = np.stack([so3_exp(si * pose.w) for si in s])
    Y = np.einsum("nij,nj->ni", E, X @ R0.T + pose.t - s[:, None] * pose.v)
    JX = _proj_jacobian(Y, f) @ E @ R0
    M = np.einsum("nij,njk,nlk->nil", JX, covX1[pts], JX)          # per unit pixel variance
    B = parameter_basis(pose, "full", None)
    Jp = (jacobian(p, R0, x, X, s, f) @ B).reshape(len(x), 2, -1)
    dof = 2 * len(x) - B.shape[1]
    C = np.eye(2)[None] + M
    W = np.linalg.inv(C)
    s2 = float(np.sum(res * res) / dof)
    s2w = float(np.einsum("ni,nij,nj->", res, W, res) / dof)
    F0 = np.einsum("nik,nil->kl", Jp, Jp)
    covs = {"exact": B @ np.linalg.inv(F0) @ B.T * s2,
            "with_map": B @ np.linalg.inv(np.einsum("nik,nij,njl->kl", Jp, W, Jp)) @ B.T * s2w}
    H = np.linalg.inv(F0)
    covs["sandwich"] = B @ (H @ np.einsum("nik,nij,njl->kl", Jp, C, Jp) @ H) @ B.T * s2w
    out = {"frame_id": fid, "n": len(x), "sigma_px": np.sqrt(s2), "map_share": float(np.median(np.trace(M, axis1=1, axis2=2)) / 2),
           "err_rad": r.dtheta_rad, "err_m": r.dt_m}
    rng = np.random.default_rng(0)
    for k, cv in covs.items():
        e = bound_errors(rng, pose, 0.5 * (cv + cv.T), scan_s, n_draws=200)
        out[f"ratio_{k}"] = max(r.dtheta_rad / np.median(e[:, 0]), r.dt_m / np.median(e[:, 1]))
    tree = cKDTree(xy)
    pairs = np.array(sorted(tree.query_pairs(0.5)))
    out["duplicate_share"] = float(np.mean([len(g) > 1 for g in tree.query_ball_point(xy, 0.5)]))
    out["duplicate_corr"] = (float(np.mean(np.sum(res[pairs[:, 0]] * res[pairs[:, 1]], axis=1)) / np.mean(np.sum(res * res, axis=1)))
                             if len(pairs) else float("nan"))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True, help="the run's build folder (<build>/<name>)")
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--frames", required=True, help="the run's frames.csv (errors)")
    ap.add_argument("--method", default="rs_reselect")
    a = ap.parse_args(argv)
    build, ds = Path(a.build), load_dataset(a.dataset)
    f = ds.camera.focal_px
    covX1 = np.linalg.inv(map_point_information(build, ds, f))
    res = art.read_results(build / "localize")
    res = res[(res.method == a.method) & (res.status == "ok")]
    err = pd.read_csv(a.frames)
    err = err[err.method == a.method].set_index("frame_id")
    res = res.assign(dtheta_rad=res.frame_id.map(err.dtheta_rad), dt_m=res.frame_id.map(err.dt_m))
    rows = [frame_terms(r, build, a.method, f, covX1, ds.camera.scanline_times()) for _, r in res.iterrows()]
    d = pd.DataFrame(rows)
    pd.set_option("display.width", 200)
    print(d.round(4).to_string(index=False))
    for k in ("exact", "with_map", "sandwich"):
        print(f"{k:>9}: median ratio {d[f'ratio_{k}'].median():.2f}, frames above 5x {int((d[f'ratio_{k}'] > 5).sum())} of {len(d)}")
    print(f"map share of the pixel variance (median) {d.map_share.median():.2f}; inliers with a duplicate within 0.5 px "
          f"{d.duplicate_share.median():.2f}, their residual correlation {d.duplicate_corr.median():.2f}")


if __name__ == "__main__":
    main()
