"""Stage 5 — errors of every localised query frame against the GPS/INS ground truth.

Per query frame and method: ``dtheta_rad`` and ``dt_m``, the rotation angle
and camera-centre distance averaged over the scanlines (paper Eq. 10, 11,
:func:`rspose.metrics.scanline_errors`, ground truth
``Dataset.gt_scanline_poses``); the estimated speed ``|v|`` and the
ground-truth speed (``Dataset.speed_gt_mps``), km/h, and their absolute
difference. With a global-shutter camera the velocity is unobservable from
one image: ``speed_est_kmh`` and ``speed_err_kmh`` are NaN.

Also the motion-model check of the paper's Figure 2, per query frame: the
largest rotation and position error over the readout of a model with the
first scanline's orientation and a constant linear velocity (angular
velocity ignored), against the interpolated GPS/INS poses.

Output ``<out_dir>/``: ``errors.csv`` (``frame_id,method,status,n_matches,
n_inliers,dtheta_rad,dt_m,speed_est_kmh,speed_gt_kmh,speed_err_kmh,
runtime_s,gs_model``; every query frame and method, NaN where not
localised), ``motion.csv`` (``frame_id,readout_s,speed_gt_kmh,
angular_speed_gt_rad_s,rot_err_max_rad,pos_err_max_m``), ``summary.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from rspose.stages import context
from rspose.stages.cache import input_key
from rspose.stages.config import stage_config
from rspose.stages.executor import SerialExecutor
from rspose.stages.runtime import run_cached

from .localize import pose_from_row

STAGE = "evaluate"
SCHEMA = 1
ERROR_COLS = ["frame_id", "method", "status", "n_matches", "n_inliers", "dtheta_rad", "dt_m", "speed_est_kmh",
              "speed_gt_kmh", "speed_err_kmh", "runtime_s", "gs_model"]


def motion_check(ds, fid: int, n: int = 33) -> dict:
    """Figure 2: errors over the readout of a zero-angular-velocity, constant-velocity model."""
    from rspose.geometry import rotation_angle
    from rspose.metrics import camera_centers

    T = ds.camera.readout_time_s
    s = np.linspace(0.0, T, max(n, 2))
    R, t = ds.gt_scanline_poses(fid, s)
    C = camera_centers(R, t)
    C_lin = C[0] + (s / T)[:, None] * (C[-1] - C[0]) if T > 0 else C[:1].repeat(len(s), 0)
    rot = rotation_angle(R @ R[0].T)
    gt = ds.gt_rspose(fid)
    return {"frame_id": fid, "readout_s": T, "speed_gt_kmh": 3.6 * ds.speed_gt_mps(fid),
            "angular_speed_gt_rad_s": float(np.linalg.norm(gt.w)),
            "rot_err_max_rad": float(rot.max()), "pos_err_max_m": float(np.linalg.norm(C - C_lin, axis=1).max())}


def _evaluate_one(item) -> dict:
    from rspose.metrics import scanline_errors

    root, fid, rows, ecfg = item
    ds = context.dataset(root)
    cam = ds.camera
    n_s = int(ecfg.get("n_scanlines", 0))
    s = cam.scanline_times(n_s or None) if cam.readout_time_s > 0 else np.zeros(1)
    gt_R, gt_t = ds.gt_scanline_poses(fid, s)
    v_gt = 3.6 * ds.speed_gt_mps(fid)
    out = []
    for row in rows:
        r = {c: row[c] for c in ["frame_id", "method", "status", "n_matches", "n_inliers", "runtime_s", "gs_model"]}
        r.update(dtheta_rad=np.nan, dt_m=np.nan, speed_est_kmh=np.nan, speed_gt_kmh=v_gt, speed_err_kmh=np.nan)
        pose = pose_from_row(row)
        if pose is not None:
            r["dtheta_rad"], r["dt_m"] = scanline_errors(pose, gt_R, gt_t, s)
            if not bool(row["gs_model"]):
                r["speed_est_kmh"] = pose.speed_kmh
                r["speed_err_kmh"] = abs(pose.speed_kmh - v_gt)
        out.append(r)
    return {"errors": out, "motion": motion_check(ds, fid, int(ecfg.get("motion_check_samples", 33)))}


def main(cfg: dict, dataset: str | Path, localize_dir: str | Path, out_dir: str | Path,
         overwrite: bool = False, executor=None) -> Path:
    """Evaluate the localisation results in ``localize_dir`` against GPS/INS (cached); returns ``out_dir``."""
    ds = context.dataset(dataset)
    localize_dir = Path(localize_dir)
    scfg = stage_config(cfg, STAGE)
    ex = executor or SerialExecutor()
    inputs = {"dataset": ds.hash(), "localize": input_key(localize_dir, "localize")}

    def body(tmp: Path) -> dict:
        res = pd.read_csv(localize_dir / "results.csv")
        fids = sorted(int(f) for f in res.frame_id.unique())
        items = [(str(ds.root), f, res[res.frame_id == f][list(res.columns)].to_dict("records"), scfg[STAGE])
                 for f in fids]
        errors, motion = [], []
        for f, out in zip(fids, ex.map(_evaluate_one, items, desc="evaluate")):
            if out.ok:
                errors += out.value["errors"]
                motion.append(out.value["motion"])
            else:
                for row in res[res.frame_id == f].to_dict("records"):
                    errors.append({**{c: row.get(c, np.nan) for c in ERROR_COLS}, "status": f"error: {out.error}",
                                   "dtheta_rad": np.nan, "dt_m": np.nan, "speed_est_kmh": np.nan,
                                   "speed_gt_kmh": np.nan, "speed_err_kmh": np.nan})
        df = pd.DataFrame(errors)[ERROR_COLS]
        df.to_csv(tmp / "errors.csv", index=False, float_format="%.17g")
        pd.DataFrame(motion).to_csv(tmp / "motion.csv", index=False, float_format="%.17g")
        ok = df[df.status == "ok"]
        return {m: {"n_localized": int(len(g)), "median_dtheta_rad": float(g.dtheta_rad.median()),
                    "median_dt_m": float(g.dt_m.median()), "median_speed_err_kmh": float(g.speed_err_kmh.median())}
                for m, g in ok.groupby("method")}

    return run_cached(STAGE, SCHEMA, Path(out_dir), scfg, inputs, body, overwrite)


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli(STAGE, "Errors per scanline against GPS/INS (paper Eq. 10, 11), speed error, Figure-2 motion check.")
