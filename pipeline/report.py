"""Stage 6 — the reports of one dataset, in ``reports/<name>/`` (pinned names).

Column lists, file formats and schema versions are in :mod:`rspose.stages.artifacts`; every column
and unit is documented in docs/outputs.md.

* ``frames.csv``: one row per query frame and method, every query present, NaN where not localised:
  statuses, errors, speeds, the per-frame bound, the estimated ``v`` and ``w``, the speed error.
* ``table_I.csv``: paper Table I (cameras and points of the map; medians over localised (``ok``)
  queries; counts of ``ok``, ``ill_conditioned``, ``implausible`` and failed frames; median ratio of
  error to the per-frame bound).
* ``trajectory_<method>.txt``: estimated ``world_from_cam`` of each localised query's first
  scanline at ``t_first_row_s``, TUM format; ``trajectory_gt.txt``: the GPS/INS ``world_from_cam``
  of every query's first scanline at the same timestamps (``evo_ape tum trajectory_gt.txt
  trajectory_rs_refined.txt`` compares them).
* ``report.pdf``: Table I with the paper's own rows beside ours (:mod:`rspose.stages.paper`);
  rotation and translation error histograms per method (paper Figure 6, last bin open to
  infinity); the speed study (paper Figure 7); the Figure-2 motion-model check; the map's 3D
  points with the GPS/INS and the estimated (``rs_refined``, ``ok``) camera centres of the queries
  (paper Figure 6, second row); an example frame with its inliers reprojected. With
  ``readout_time_s: 0`` it states that the rolling-shutter methods reduced to the global-shutter
  model. Each page but the example frame also as a PNG (``table_I.png``, ``fig6_errors.png``,
  ``fig7_speed.png``, ``fig2_motion.png``, ``map_3d.png``); the figures name the methods as the
  paper does (:mod:`rspose.stages.report_figures`), the CSV files by their ids.
* ``notes.txt``: the same remarks as text.

Files that other tools put in ``reports/<name>/`` survive a rerun of this stage.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from rspose.stages import artifacts as art
from rspose.stages import context
from rspose.stages import report_figures as figs
from rspose.stages.cache import input_key
from rspose.stages.config import PipelineConfig, ReportConfig, stage_config
from rspose.stages.paper import PAPER_METHOD, read_paper_table
from rspose.stages.runtime import read_summary, run_cached

STAGE = "report"


def table_rows(ds_name: str, errors: pd.DataFrame, map_summary: dict, length_m: float) -> pd.DataFrame:
    rows = []
    n_q = int(errors.frame_id.nunique())
    for method, g in errors.groupby("method", sort=False):
        ok = g[g.status == "ok"]
        n_ill = int((g.status == "ill_conditioned").sum())
        n_imp = int((g.status == "implausible").sum())
        n_nc = int((g.status == "not_converged").sum())

        def ratio(err, crb):
            r = (ok[err] / ok[crb]).replace([np.inf, -np.inf], np.nan) if crb in ok else pd.Series(dtype=float)
            return float(r.median()) if r.notna().any() else np.nan

        rows.append({"dataset": ds_name, "method": method, "n_cameras": int(map_summary.get("n_cameras", 0)),
                     "n_points3D": int(map_summary.get("n_points3D", 0)), "length_m": float(length_m),
                     "n_queries": n_q, "n_localized": int(len(ok)),
                     "median_dtheta_rad": float(ok.dtheta_rad.median()) if len(ok) else np.nan,
                     "median_dt_m": float(ok.dt_m.median()) if len(ok) else np.nan,
                     "median_speed_err_kmh": float(ok.speed_err_kmh.median()) if ok.speed_err_kmh.notna().any() else np.nan,
                     "n_ill_conditioned": n_ill, "n_implausible": n_imp, "n_failed": int(len(g) - len(ok) - n_ill - n_imp - n_nc),
                     "median_ratio_dtheta": ratio("dtheta_rad", "crb_dtheta_rad"),
                     "median_ratio_dt": ratio("dt_m", "crb_dt_m"),
                     "median_ratio_speed": ratio("speed_err_kmh", "crb_speed_kmh"),
                     "vehicle_motion": bool(g.vehicle_motion.astype(bool).any()), "n_not_converged": n_nc})
    return pd.DataFrame(rows, columns=art.TABLE_COLS)


def _example(ds, errors, match_dir, loc, localize_dir, method):
    """The example-frame figure: the median-rotation-error ``ok`` frame of ``method`` (None if none)."""
    ok = errors[(errors.status == "ok") & (errors.method == method)]
    if not len(ok):
        return None
    fid = int(ok.sort_values("dtheta_rad").frame_id.iloc[len(ok) // 2])
    row = loc[(loc.frame_id == fid) & (loc.method == method)].iloc[0]
    pose = art.pose_from_row(row)
    m = art.load_matches(match_dir, fid)
    inl = art.load_inliers(localize_dir, fid)[method]
    proj, _ = ds.camera.project(pose, m["X"][inl])
    e = errors[(errors.frame_id == fid) & (errors.method == method)].iloc[0]
    return figs.example_figure(ds.read_image(fid), ds.camera.width, ds.camera.height, m["xy"], inl, proj,
                               f"frame {fid}, {figs.method_label(method)}: δθ {e.dtheta_rad:.2e} rad, "
                               f"δt {e.dt_m:.3g} m")


def estimated_centres(loc: pd.DataFrame, method: str) -> np.ndarray:
    """(n, 3) camera centres ``-R^T t`` of the first scanline of ``method``'s ``ok`` frames, m."""
    rows = loc[(loc.method == method) & (loc.status == "ok")]
    poses = [art.pose_from_row(r) for _, r in rows.iterrows()]
    return np.array([-p.R.T @ p.t for p in poses if p is not None]).reshape(-1, 3)


def write_pdf(out_dir, ds, table, errors, motion, rcfg: ReportConfig, notes, match_dir, loc, localize_dir,
              map_xyz: np.ndarray) -> list[Path]:
    """``report.pdf`` (Table I, Figures 6, 7, 2, the 3D map, an example frame) and the PNGs
    :data:`~rspose.stages.artifacts.REPORT_PNGS` in ``out_dir``; returns the PNG paths."""
    out_dir = Path(out_dir)
    methods = list(table.method)
    ok = errors[errors.status == "ok"]
    gs = ds.camera.is_global_shutter
    t_all = ds.frames.t_first_row_s.to_numpy()
    t_of = dict(zip(ds.frames.frame_id.astype(int), t_all))
    stamps = np.array([t_of[int(f)] for f in ds.query_frame_ids])
    R_wc, gt_centres = ds.world_from_cam(stamps)
    up = -R_wc[:, :, 1].mean(0)  # the cameras' "up" (-y, image rows run down) in the world
    pages = [(figs.table_figure(ds.name, table, read_paper_table(), PAPER_METHOD, notes, gs), art.TABLE_PNG),
             (figs.error_figure(ok, methods, rcfg.hist_bins, rcfg.rot_hist_max_rad, rcfg.trans_hist_max_m),
              art.FIG6_PNG),
             (figs.speed_figure(t_all, 3.6 * ds.speeds_mps, ok, t_of, methods, rcfg.hist_bins,
                                rcfg.speed_hist_max_kmh, gs), art.FIG7_PNG),
             (figs.motion_figure(motion, t_of, gs), art.FIG2_PNG),
             (figs.map_figure(map_xyz, gt_centres, estimated_centres(loc, PAPER_METHOD), PAPER_METHOD, up,
                              seed=0), art.MAP3D_PNG)]
    ex = _example(ds, errors, match_dir, loc, localize_dir, rcfg.example_method)
    if ex is not None:
        pages.append((ex, None))
    return figs.save(pages, out_dir / art.REPORT_PDF, out_dir)


def main(cfg: PipelineConfig, dataset: str | Path, map_dir: str | Path, match_dir: str | Path,
         localize_dir: str | Path, evaluate_dir: str | Path, out_dir: str | Path, overwrite: bool = False,
         executor=None) -> Path:
    """Write ``reports/<name>/`` from the map, match, localize and evaluate outputs (cached); returns ``out_dir``."""
    ds = context.dataset(dataset)
    map_dir, match_dir, localize_dir, evaluate_dir = map(Path, (map_dir, match_dir, localize_dir, evaluate_dir))
    inputs = {"dataset": ds.hash(), "map": input_key(map_dir, "map"), "match": input_key(match_dir, "match"),
              "localize": input_key(localize_dir, "localize"), "evaluate": input_key(evaluate_dir, "evaluate")}

    def body(tmp: Path) -> dict:
        errors = art.read_errors(evaluate_dir)
        motion = art.read_motion(evaluate_dir)
        loc = art.read_results(localize_dir)
        ms = read_summary(map_dir)
        art.write_frames(tmp, errors)
        table = table_rows(ds.name, errors, ms, ds.trajectory_length_m())
        art.write_table(tmp / art.TABLE_CSV, table)
        t_of = dict(zip(ds.frames.frame_id.astype(int), ds.frames.t_first_row_s))
        stamps = np.array([t_of[int(f)] for f in ds.query_frame_ids])
        art.write_tum(art.trajectory_path(tmp, art.GT_TRAJECTORY), stamps, *ds.cam_from_world(stamps))
        for mth in table.method:
            rows = loc[(loc.method == mth) & (loc.status == "ok")]
            poses = [art.pose_from_row(r) for _, r in rows.iterrows()]
            art.write_tum(art.trajectory_path(tmp, mth), np.array([t_of[int(f)] for f in rows.frame_id]),
                      np.array([p.R for p in poses]).reshape(-1, 3, 3), np.array([p.t for p in poses]).reshape(-1, 3))
        notes = [f"dataset {ds.name}: {len(ds.frame_ids)} frames, camera {ds.camera.model} "
                 f"{ds.camera.width}x{ds.camera.height}, readout {ds.camera.readout_time_s} s ({ds.camera.direction})",
                 f"map: {ms.get('n_cameras')} cameras, {ms.get('n_points3D')} points, triangulated with "
                 f"pose per {ms.get('triangulation_pose')}, mean reprojection {ms.get('mean_reproj_px', float('nan')):.3f} px",
                 "errors: medians over localised queries (status ok); queries with < 20 matches are too_few_matches",
                 "ill_conditioned: the per-frame Cramer-Rao bound says the pose is not determined; implausible: "
                 "speed or angular rate above the configured bound; not_converged: the inlier set of a "
                 "re-selecting method (ours) still changed at its cap (estimates kept in frames.csv)"]
        vm = read_summary(localize_dir).get("vehicle_motion")
        if vm is not None:
            notes.append("vehicle-motion constraint on (dataset platform: car): v = lam d + w x o with d = "
                         f"{np.round(vm['direction_in_cam'], 4).tolist()} (camera frame), INS origin o = "
                         f"{np.round(vm['ins_origin_in_cam'], 3).tolist()} m; SET=localize.vehicle_motion=false to compare")
        if ds.camera.is_global_shutter:
            notes.append("readout_time_s is 0 (global shutter): the rolling-shutter methods reduce to the "
                         "global-shutter model (P3P + refinement of R, t); velocity and speed are not observable (NaN).")
        (tmp / art.NOTES_TXT).write_text("\n".join(notes) + "\n")
        write_pdf(tmp, ds, table, errors, motion, cfg.report, notes, match_dir, loc, localize_dir,
                  art.load_map(map_dir)["xyz"])
        return {"table_I": table.to_dict("records"), "notes": notes}

    # Other tools (e.g. the diagnosis) also write into reports/<name>/: keep their files.
    return run_cached(STAGE, art.SCHEMA[STAGE], Path(out_dir), stage_config(cfg, STAGE), inputs, body, overwrite,
                      keep_unlisted=True)


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli(STAGE, "Reports: frames.csv, table_I.csv, report.pdf with its figures as PNG, "
                   "trajectory_<method>.txt.", main)
