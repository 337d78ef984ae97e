"""Stage 4 — pose and velocity of every query frame with every method.

Methods (``localize.methods``): the paper's ``rs`` (5-point rolling-shutter RANSAC),
``rs_refined`` (plus refinement of R, t, v, w), ``gs_refined`` (P3P RANSAC
plus the same refinement), and ours, ``rs_reselect`` and ``gs_reselect`` (the same
RANSACs, then refinement with the inliers re-selected under the full model until the set is
stable, :mod:`rspose.reselect`; ``reselect_rounds`` in ``results.csv``), all from
:func:`rspose.localize.localize_frame`.
A frame with fewer than ``localize.min_matches`` (20, paper) 2D-3D matches
gets status ``too_few_matches``; a frame whose matching failed keeps that
status; every query frame appears once per method. A frame with an estimate is
``ok``, ``ill_conditioned``, ``implausible`` or ``not_converged`` (:mod:`rspose.localize`; the
estimate and the per-frame bound ``crb_*`` are kept for all of them). With a global-shutter
camera (``readout_time_s: 0``) the rolling-shutter methods reduce to the
global-shutter model (``gs_model`` true; the report says so). A dataset that declares
``platform: car`` gets the vehicle-motion constraint in every method (``localize.vehicle_motion``,
:mod:`rspose.vehicle`; column ``vehicle_motion``, ``summary.json`` gives its direction), and, with
an up axis, the attitude check (``localize.vehicle_max_tilt_rad``, :mod:`rspose.attitude`; column
``tilt_rad``, ``summary.json`` gives the axes).

Output ``<out_dir>/`` (formats in :mod:`rspose.stages.artifacts`): ``results.csv`` (every query
frame and method; the pose ``cam_from_world`` of the first scanline and ``v``, ``w``, see
:mod:`rspose.model`; NaN when not localised), ``inliers/<frame_id>.npz`` (one bool array per
method), ``summary.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rspose.attitude import Attitude
from rspose.localize import P3P_METHODS, localize_frame
from rspose.vehicle import VehicleMotion
from rspose.stages import artifacts as art
from rspose.stages import context
from rspose.stages.cache import input_key
from rspose.stages.config import LocalizeConfig, PipelineConfig, stage_config
from rspose.stages.executor import SerialExecutor
from rspose.stages.runtime import run_cached

STAGE = "localize"


def vehicle_motion(ds, lcfg: LocalizeConfig) -> VehicleMotion | None:
    """The vehicle-motion constraint of a dataset that declares ``platform: car`` (None otherwise, with
    ``localize.vehicle_motion: false``, or with a global shutter)."""
    if not lcfg.vehicle_motion or ds.platform is None or ds.platform.type != "car" or ds.camera.is_global_shutter:
        return None
    R_ci, t_ci = ds.cam_from_ins
    return VehicleMotion.from_cam_from_ins(R_ci, t_ci, ds.platform.forward_in_ins, lcfg.vehicle_slip_sigma_mps)


def vehicle_attitude(ds, lcfg: LocalizeConfig) -> Attitude | None:
    """The attitude check of a dataset that declares ``platform: car`` with an up axis: the car's up
    axis in the camera frame (declared ``cam_from_ins``) against the mean of its up axis in the world
    over the map frames' GPS/INS poses (never a query's). None without such a platform or with
    ``localize.vehicle_max_tilt_rad: inf``."""
    if not np.isfinite(lcfg.vehicle_max_tilt_rad):
        return None
    up_cam = ds.car_up_in_cam()
    if up_cam is None or len(ds.map_frame_ids) == 0:
        return None
    return Attitude(ds.car_up_in_world(ds.map_frame_ids), up_cam, min(lcfg.vehicle_max_tilt_rad, np.pi))


def _localize_one(item) -> list[dict]:
    root, match_dir, fid, lcfg, seed, vehicle, attitude = item
    lcfg: LocalizeConfig
    ds = context.dataset(root)
    m = art.load_matches(Path(match_dir), fid)
    n = len(m["kp"])
    min_matches = lcfg.min_matches
    loc_cfg = lcfg.options()
    out = []
    shared = {}  # one 5-point RANSAC for rs, rs_refined, rs_reselect; one P3P for gs_refined, gs_reselect
    refined = {}  # and one first refinement of each (the paper's; the re-selecting method goes on from it)
    for method in lcfg.methods:
        row = {"frame_id": fid, "method": method, "n_matches": n, "gs_model": ds.camera.is_global_shutter}
        if n < min_matches:
            row.update(status="too_few_matches", n_inliers=0, runtime_s=np.nan, inliers=np.zeros(n, bool),
                       vehicle_motion=vehicle is not None)
            out.append(row)
            continue
        family = "gs" if method in P3P_METHODS else "rs"
        res = localize_frame(method, m["x_norm"], m["X"], m["s"], ds.camera, cfg=loc_cfg,
                             seed=int(seed) * 1_000_003 + int(fid) * 101 + (2 if family == "gs" else 0),
                             ransac=shared.get(family), vehicle=vehicle, refinement=refined.get(family),
                             attitude=attitude)
        if res.ransac is not None:
            shared.setdefault(family, res.ransac)
        if res.refinement is not None:
            refined.setdefault(family, res.refinement)
        row.update(status=res.status, n_inliers=int(res.n_inliers), runtime_s=float(res.runtime_s),
                   gs_model=bool(res.gs_model), inliers=np.asarray(res.inliers, bool),
                   vehicle_motion=bool(res.info.get("vehicle_motion", False)),
                   reselect_rounds=res.info.get("reselect_rounds", np.nan),
                   tilt_rad=res.info.get("tilt_rad", np.nan))
        if res.pose is not None and res.status in art.ESTIMATED:
            row.update(art.pose_to_row(res.pose))
            b = res.bound
            row.update(crb_dtheta_rad=b.dtheta_rad, crb_dt_m=b.dt_m, crb_speed_kmh=b.speed_kmh, crb_sigma_px=b.sigma_px)
        out.append(row)
    return out


def main(cfg: PipelineConfig, dataset: str | Path, match_dir: str | Path, out_dir: str | Path,
         overwrite: bool = False, executor=None) -> Path:
    """Localise every query frame with every method (cached); returns ``out_dir``."""
    ds = context.dataset(dataset)
    match_dir = Path(match_dir)
    lcfg = cfg.localize
    methods = list(lcfg.methods)
    ex = executor or SerialExecutor()
    inputs = {"dataset": ds.hash(), "match": input_key(match_dir, "match")}

    def body(tmp: Path) -> dict:
        (tmp / art.INLIERS_DIR).mkdir()
        mt = art.read_matches_table(match_dir)
        todo = [int(f) for f, st in zip(mt.frame_id, mt.status) if st == "ok"]
        vm, att = vehicle_motion(ds, lcfg), vehicle_attitude(ds, lcfg)
        items = [(str(ds.root), str(match_dir), f, lcfg, cfg.seed, vm, att) for f in todo]
        results = dict(zip(todo, ex.map(_localize_one, items, desc="localize")))
        rows = []
        for f, st, nm in zip(mt.frame_id.astype(int), mt.status, mt.n_matches):
            res = results.get(f)
            if res is not None and res.ok:
                art.write_inliers(tmp, f, {r["method"]: r.pop("inliers") for r in res.value})
                rows += res.value
                continue
            status = st if res is None else f"error: {res.error}"
            rows += [{"frame_id": f, "method": mth, "status": status, "n_matches": int(nm), "n_inliers": 0,
                      "runtime_s": np.nan, "gs_model": ds.camera.is_global_shutter} for mth in methods]
        df = art.write_results(tmp, rows)
        ok = df[df.status == "ok"]
        return {"n_queries": int(mt.shape[0]), "methods": methods,
                "vehicle_motion": None if vm is None else vm.to_dict(),
                "attitude": None if att is None else att.to_dict(),
                "n_localized": {m: int((ok.method == m).sum()) for m in methods},
                "n_ill_conditioned": {m: int(((df.method == m) & (df.status == "ill_conditioned")).sum()) for m in methods},
                "n_implausible": {m: int(((df.method == m) & (df.status == "implausible")).sum()) for m in methods},
                "n_not_converged": {m: int(((df.method == m) & (df.status == "not_converged")).sum()) for m in methods},
                "median_runtime_s": {m: float(ok[ok.method == m].runtime_s.median()) for m in methods},
                "gs_model": bool(ds.camera.is_global_shutter)}

    return run_cached(STAGE, art.SCHEMA[STAGE], Path(out_dir), stage_config(cfg, STAGE), inputs, body, overwrite)


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli(STAGE, "Pose and velocity of every query frame with every method of localize.methods.", main)
