"""Stage 5 — errors of every localised query frame against the GPS/INS ground truth.

Per query frame and method: ``dtheta_rad`` and ``dt_m``, the rotation angle
and camera-centre distance averaged over the scanlines (paper Eq. 10, 11,
:func:`rspose.metrics.scanline_errors`, ground truth
``Dataset.gt_scanline_poses``); the estimated speed ``|v|`` and the
ground-truth speed (``Dataset.speed_gt_mps``), km/h, and their absolute
difference; the estimated velocity ``vx, vy, vz`` (m/s) and ``wx, wy, wz`` (rad/s) in the first
scanline's camera frame, NaN where the method does not estimate it (:func:`estimated_velocity`).
Errors are computed for every frame with an estimate (status
``ok``, ``ill_conditioned``, ``implausible``, ``not_converged``); the per-frame bound ``crb_*`` is
passed through from the localisation. With a global-shutter camera the velocity is unobservable from
one image: ``speed_est_kmh`` and ``speed_err_kmh`` are NaN.

Also the motion-model check of the paper's Figure 2, per query frame: the
largest rotation and position error over the readout of a model with the
first scanline's orientation and a constant linear velocity (angular
velocity ignored), against the interpolated GPS/INS poses.

Output ``<out_dir>/`` (formats in :mod:`rspose.stages.artifacts`): ``errors.csv`` (every query
frame and method, NaN where not localised), ``motion.csv`` (one row per query frame),
``summary.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rspose.geometry import rotation_angle
from rspose.metrics import camera_centers, scanline_errors
from rspose.stages import artifacts as art
from rspose.stages import context
from rspose.stages.cache import input_key
from rspose.stages.config import EvaluateConfig, PipelineConfig, stage_config
from rspose.stages.executor import SerialExecutor
from rspose.stages.runtime import run_cached

STAGE = "evaluate"


def motion_check(ds, fid: int, n: int) -> dict:
    """Figure 2: errors over the readout (``n`` scanlines) of a zero-angular-velocity, constant-velocity model."""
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


def estimated_velocity(pose, method: str, gs_model: bool) -> dict[str, float]:
    """:data:`~rspose.stages.artifacts.VELOCITY_COLS` of an estimate (``pose`` None: all NaN).

    ``v`` is estimated unless the model is global-shutter; ``w`` also unless the method is ``rs``,
    whose model fixes ``w = 0`` (:mod:`rspose.localize`): a fixed 0 is no estimate, so it is NaN.
    """
    nan3 = np.full(3, np.nan)
    v = nan3 if pose is None or gs_model else pose.v
    w = nan3 if pose is None or gs_model or method == "rs" else pose.w
    return dict(zip(art.VELOCITY_COLS, np.r_[v, w].astype(float).tolist()))


def _evaluate_one(item) -> dict:
    root, fid, rows, ecfg = item
    ecfg: EvaluateConfig
    ds = context.dataset(root)
    cam = ds.camera
    n_s = ecfg.n_scanlines
    s = cam.scanline_times(n_s or None) if cam.readout_time_s > 0 else np.zeros(1)
    gt_R, gt_t = ds.gt_scanline_poses(fid, s)
    v_gt = 3.6 * ds.speed_gt_mps(fid)
    out = []
    for row in rows:
        r = {c: row[c] for c in ["frame_id", "method", "status", "n_matches", "n_inliers", "runtime_s", "gs_model",
                                 "vehicle_motion"]}
        r.update(dtheta_rad=np.nan, dt_m=np.nan, speed_est_kmh=np.nan, speed_gt_kmh=v_gt, speed_err_kmh=np.nan)
        r.update({c: row.get(c, np.nan) for c in art.CRB_COLS})
        pose = art.pose_from_row(row)
        r.update(estimated_velocity(pose, row["method"], bool(row["gs_model"])))
        if pose is not None:
            r["dtheta_rad"], r["dt_m"] = scanline_errors(pose, gt_R, gt_t, s)
            if not bool(row["gs_model"]):
                r["speed_est_kmh"] = pose.speed_kmh
                r["speed_err_kmh"] = abs(pose.speed_kmh - v_gt)
        out.append(r)
    return {"errors": out, "motion": motion_check(ds, fid, ecfg.motion_check_samples)}


def main(cfg: PipelineConfig, dataset: str | Path, localize_dir: str | Path, out_dir: str | Path,
         overwrite: bool = False, executor=None) -> Path:
    """Evaluate the localisation results in ``localize_dir`` against GPS/INS (cached); returns ``out_dir``."""
    ds = context.dataset(dataset)
    localize_dir = Path(localize_dir)
    ex = executor or SerialExecutor()
    inputs = {"dataset": ds.hash(), "localize": input_key(localize_dir, "localize")}

    def body(tmp: Path) -> dict:
        res = art.read_results(localize_dir)
        fids = sorted(int(f) for f in res.frame_id.unique())
        items = [(str(ds.root), f, res[res.frame_id == f][list(res.columns)].to_dict("records"), cfg.evaluate)
                 for f in fids]
        errors, motion = [], []
        for f, out in zip(fids, ex.map(_evaluate_one, items, desc="evaluate")):
            if out.ok:
                errors += out.value["errors"]
                motion.append(out.value["motion"])
            else:
                for row in res[res.frame_id == f].to_dict("records"):
                    errors.append({**{c: row.get(c, np.nan) for c in art.ERROR_COLS}, "status": f"error: {out.error}",
                                   "dtheta_rad": np.nan, "dt_m": np.nan, "speed_est_kmh": np.nan,
                                   "speed_gt_kmh": np.nan, "speed_err_kmh": np.nan,
                                   **{c: np.nan for c in art.CRB_COLS + art.VELOCITY_COLS}})
        df = art.write_errors(tmp, errors)
        art.write_motion(tmp, motion)
        ok = df[df.status == "ok"]
        return {m: {"n_localized": int(len(g)), "median_dtheta_rad": float(g.dtheta_rad.median()),
                    "median_dt_m": float(g.dt_m.median()), "median_speed_err_kmh": float(g.speed_err_kmh.median())}
                for m, g in ok.groupby("method")}

    return run_cached(STAGE, art.SCHEMA[STAGE], Path(out_dir), stage_config(cfg, STAGE), inputs, body, overwrite)


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli(STAGE, "Errors per scanline against GPS/INS (paper Eq. 10, 11), speed error, Figure-2 motion check.", main)
