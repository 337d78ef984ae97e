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
* ``report.pdf``: Table I; rotation and translation error histograms per
  method (paper Figure 6, last bin open to infinity); the speed study (paper
  Figure 7); the Figure-2 motion-model check; an example frame with its
  inliers reprojected. With ``readout_time_s: 0`` it states that the
  rolling-shutter methods reduced to the global-shutter model.
* ``notes.txt``: the same remarks as text.

Files that other tools put in ``reports/<name>/`` survive a rerun of this stage.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from rspose.stages import artifacts as art
from rspose.stages import context
from rspose.stages.cache import input_key
from rspose.stages.config import PipelineConfig, ReportConfig, stage_config
from rspose.stages.runtime import read_summary, run_cached

STAGE = "report"


def table_rows(ds_name: str, errors: pd.DataFrame, map_summary: dict, length_m: float) -> pd.DataFrame:
    rows = []
    n_q = int(errors.frame_id.nunique())
    for method, g in errors.groupby("method", sort=False):
        ok = g[g.status == "ok"]
        n_ill = int((g.status == "ill_conditioned").sum())
        n_imp = int((g.status == "implausible").sum())

        def ratio(err, crb):
            r = (ok[err] / ok[crb]).replace([np.inf, -np.inf], np.nan) if crb in ok else pd.Series(dtype=float)
            return float(r.median()) if r.notna().any() else np.nan

        rows.append({"dataset": ds_name, "method": method, "n_cameras": int(map_summary.get("n_cameras", 0)),
                     "n_points3D": int(map_summary.get("n_points3D", 0)), "length_m": float(length_m),
                     "n_queries": n_q, "n_localized": int(len(ok)),
                     "median_dtheta_rad": float(ok.dtheta_rad.median()) if len(ok) else np.nan,
                     "median_dt_m": float(ok.dt_m.median()) if len(ok) else np.nan,
                     "median_speed_err_kmh": float(ok.speed_err_kmh.median()) if ok.speed_err_kmh.notna().any() else np.nan,
                     "n_ill_conditioned": n_ill, "n_implausible": n_imp, "n_failed": int(len(g) - len(ok) - n_ill - n_imp),
                     "median_ratio_dtheta": ratio("dtheta_rad", "crb_dtheta_rad"),
                     "median_ratio_dt": ratio("dt_m", "crb_dt_m"),
                     "median_ratio_speed": ratio("speed_err_kmh", "crb_speed_kmh"),
                     "vehicle_motion": bool(g.vehicle_motion.astype(bool).any())})
    return pd.DataFrame(rows, columns=art.TABLE_COLS)


def _open_hist(ax, values, vmax, bins, label, color=None):
    """Histogram on [0, vmax] whose last bin also counts everything above vmax."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    edges = np.linspace(0, vmax, bins + 1)
    ax.hist(np.minimum(v, vmax * (1 - 1e-9)), bins=edges, histtype="step", lw=1.5, label=label, color=color)
    ticks = edges[:: max(1, bins // 4)]
    ax.set_xticks(ticks)
    ax.set_xticklabels([f"{x:g}" for x in ticks[:-1]] + [f"≥{ticks[-1]:g}" if ticks[-1] == vmax else f"{ticks[-1]:g}"])


def _table_page(pdf, table: pd.DataFrame, title: str, notes: list[str]):
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11.7, 8.3))
    fig.suptitle(title, fontsize=14)
    ax = fig.add_axes([0.03, 0.35, 0.94, 0.5])
    ax.axis("off")
    shown = table.copy()
    for c in ("median_dtheta_rad", "median_dt_m", "median_speed_err_kmh", "length_m", "median_ratio_dtheta",
              "median_ratio_dt", "median_ratio_speed"):
        shown[c] = shown[c].map(lambda x: "nan" if not np.isfinite(x) else f"{x:.5g}")
    t = ax.table(cellText=shown.values, colLabels=[c.replace("_", " ") for c in shown.columns], loc="upper center")
    t.auto_set_font_size(False)
    t.set_fontsize(7)
    t.scale(1, 1.4)
    fig.text(0.04, 0.3, "\n".join(notes), fontsize=9, va="top", family="monospace")
    pdf.savefig(fig)
    plt.close(fig)


def _example_page(pdf, ds, errors, match_dir, loc, localize_dir, method):
    import matplotlib.pyplot as plt

    ok = errors[(errors.status == "ok") & (errors.method == method)]
    if not len(ok):
        return
    fid = int(ok.sort_values("dtheta_rad").frame_id.iloc[len(ok) // 2])
    row = loc[(loc.frame_id == fid) & (loc.method == method)].iloc[0]
    pose = art.pose_from_row(row)
    m = art.load_matches(match_dir, fid)
    inl = art.load_inliers(localize_dir, fid)[method]
    proj, _ = ds.camera.project(pose, m["X"][inl])
    fig, ax = plt.subplots(figsize=(11.7, 8.3))
    ax.imshow(ds.read_image(fid), cmap="gray", extent=(0, ds.camera.width, ds.camera.height, 0))
    ax.plot(m["xy"][~inl, 0], m["xy"][~inl, 1], ".", ms=2, color="tab:orange", label=f"outliers ({(~inl).sum()})")
    ax.plot(m["xy"][inl, 0], m["xy"][inl, 1], "o", ms=3, mfc="none", color="lime", label=f"inliers ({inl.sum()})")
    ax.plot(proj[:, 0], proj[:, 1], "+", ms=4, color="red", label="inlier 3D points reprojected (rolling shutter)")
    e = errors[(errors.frame_id == fid) & (errors.method == method)].iloc[0]
    ax.set_title(f"frame {fid}, {method}: dtheta {e.dtheta_rad:.2e} rad, dt {e.dt_m:.3g} m")
    ax.legend(loc="lower right", fontsize=8)
    pdf.savefig(fig)
    plt.close(fig)


def write_pdf(path, ds, table, errors, motion, rcfg: ReportConfig, notes, match_dir, loc, localize_dir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    bins = rcfg.hist_bins
    methods = list(table.method)
    ok = errors[errors.status == "ok"]
    with PdfPages(path) as pdf:
        _table_page(pdf, table, f"rspose — {ds.name}: Table I (paper Section IV-B)", notes)
        # Figure 6: error histograms.
        fig, axs = plt.subplots(1, 2, figsize=(11.7, 5))
        for mth in methods:
            g = ok[ok.method == mth]
            _open_hist(axs[0], g.dtheta_rad, rcfg.rot_hist_max_rad, bins, mth)
            _open_hist(axs[1], g.dt_m, rcfg.trans_hist_max_m, bins, mth)
        axs[0].set_xlabel("rotation error δθ (rad), Eq. 10")
        axs[1].set_xlabel("translation error δt (m), Eq. 11")
        for a in axs:
            a.set_ylabel("query frames")
            a.legend()
        fig.suptitle("Error distributions (paper Figure 6; last bin open to infinity)")
        pdf.savefig(fig)
        plt.close(fig)
        # Figure 7: speed.
        fig, axs = plt.subplots(1, 2, figsize=(11.7, 5))
        t = ds.frames.t_first_row_s.to_numpy()
        axs[0].plot(t, 3.6 * ds.speeds_mps, "-", color="k", label="GPS/INS (all frames)")
        t_of = dict(zip(ds.frames.frame_id.astype(int), t))
        for mth in methods:
            g = ok[(ok.method == mth) & ok.speed_est_kmh.notna()]
            if len(g):
                axs[0].plot([t_of[f] for f in g.frame_id], g.speed_est_kmh, ".", label=f"estimated, {mth}")
                _open_hist(axs[1], g.speed_err_kmh, rcfg.speed_hist_max_kmh, bins, mth)
        axs[0].set_xlabel("time (s)")
        axs[0].set_ylabel("speed (km/h)")
        axs[0].legend(fontsize=8)
        axs[1].set_xlabel("|speed error| (km/h)")
        axs[1].set_ylabel("query frames")
        if ds.camera.is_global_shutter:
            axs[1].text(0.5, 0.5, "global shutter: speed unobservable\nfrom one image", ha="center",
                        transform=axs[1].transAxes)
        else:
            axs[1].legend()
        fig.suptitle("Speed from a single image (paper Figure 7; last bin open to infinity)")
        pdf.savefig(fig)
        plt.close(fig)
        # Figure 2: motion-model check.
        fig, axs = plt.subplots(1, 2, figsize=(11.7, 5))
        axs[0].plot(motion.frame_id, motion.rot_err_max_rad, ".-")
        axs[0].set_ylabel("max rotation error over readout (rad)")
        axs[1].plot(motion.frame_id, motion.pos_err_max_m, ".-")
        axs[1].set_ylabel("max position error over readout (m)")
        for a in axs:
            a.set_xlabel("query frame id")
        fig.suptitle("Motion-model check (paper Figure 2): GPS/INS poses vs. constant linear velocity, "
                     "angular velocity ignored" + (" — readout 0 s, trivially zero" if ds.camera.is_global_shutter else ""))
        pdf.savefig(fig)
        plt.close(fig)
        _example_page(pdf, ds, errors, match_dir, loc, localize_dir, rcfg.example_method)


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
                 "speed or angular rate above the configured bound (estimates kept in frames.csv)"]
        vm = read_summary(localize_dir).get("vehicle_motion")
        if vm is not None:
            notes.append("vehicle-motion constraint on (dataset platform: car): v = lam d + w x o with d = "
                         f"{np.round(vm['direction_in_cam'], 4).tolist()} (camera frame), INS origin o = "
                         f"{np.round(vm['ins_origin_in_cam'], 3).tolist()} m; SET=localize.vehicle_motion=false to compare")
        if ds.camera.is_global_shutter:
            notes.append("readout_time_s is 0 (global shutter): rs and rs_refined reduce to the global-shutter "
                         "model (P3P + refinement of R, t); velocity and speed are not observable (NaN).")
        (tmp / art.NOTES_TXT).write_text("\n".join(notes) + "\n")
        write_pdf(tmp / art.REPORT_PDF, ds, table, errors, motion, cfg.report, notes, match_dir, loc, localize_dir)
        return {"table_I": table.to_dict("records"), "notes": notes}

    # Other tools (e.g. the diagnosis) also write into reports/<name>/: keep their files.
    return run_cached(STAGE, art.SCHEMA[STAGE], Path(out_dir), stage_config(cfg, STAGE), inputs, body, overwrite,
                      keep_unlisted=True)


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli(STAGE, "Reports: frames.csv, table_I.csv, report.pdf, trajectory_<method>.txt.", main)
