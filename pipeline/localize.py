"""Stage 4 — pose and velocity of every query frame with every method.

Methods (``localize.methods``): ``rs`` (5-point rolling-shutter RANSAC),
``rs_refined`` (plus refinement of R, t, v, w), ``gs_refined`` (P3P RANSAC
plus the same refinement), all from :func:`rspose.localize.localize_frame`.
A frame with fewer than ``localize.min_matches`` (20, paper) 2D-3D matches
gets status ``too_few_matches``; a frame whose matching failed keeps that
status; every query frame appears once per method. With a global-shutter
camera (``readout_time_s: 0``) the rolling-shutter methods reduce to the
global-shutter model (``gs_model`` true; the report says so).

Output ``<out_dir>/``: ``results.csv`` — ``frame_id,method,status,n_matches,
n_inliers,runtime_s,gs_model,R00..R22,t0..t2,v0..v2,w0..w2`` (pose
``cam_from_world`` of the first scanline, ``v``, ``w`` in the first
scanline's camera frame, see :mod:`rspose.model`; NaN when not localised);
``inliers/<frame_id>.npz`` (one bool array per method); ``summary.json``.

Rotation matrices are stored.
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

from .match import load_matches

STAGE = "localize"
SCHEMA = 2
POSE_COLS = [f"R{i}{j}" for i in range(3) for j in range(3)] + [f"{k}{i}" for k in "tvw" for i in range(3)]


def _localize_one(item) -> list[dict]:
    from rspose.localize import localize_frame

    root, match_dir, fid, lcfg, seed = item
    ds = context.dataset(root)
    m = load_matches(Path(match_dir), fid)
    n = len(m["kp"])
    min_matches = int(lcfg.get("min_matches", 20))
    loc_cfg = {**(lcfg.get("localizer") or {}), "min_matches": min_matches}
    out = []
    shared = {}  # rs and rs_refined share one 5-point RANSAC (the same seed)
    for k, method in enumerate(lcfg.get("methods", ["rs", "rs_refined", "gs_refined"])):
        row = {"frame_id": fid, "method": method, "n_matches": n, "gs_model": ds.camera.is_global_shutter}
        if n < min_matches:
            row.update(status="too_few_matches", n_inliers=0, runtime_s=np.nan, inliers=np.zeros(n, bool))
            out.append(row)
            continue
        family = "gs" if method == "gs_refined" else "rs"
        res = localize_frame(method, m["x_norm"], m["X"], m["s"], ds.camera, cfg=loc_cfg,
                             seed=int(seed) * 1_000_003 + int(fid) * 101 + (2 if family == "gs" else 0),
                             ransac=shared.get(family))
        if res.ransac is not None:
            shared.setdefault(family, res.ransac)
        row.update(status=res.status, n_inliers=int(res.n_inliers), runtime_s=float(res.runtime_s),
                   gs_model=bool(res.gs_model), inliers=np.asarray(res.inliers, bool))
        if res.pose is not None and res.status == "ok":
            row.update(dict(zip(POSE_COLS, np.concatenate([res.pose.R.ravel(), res.pose.t, res.pose.v, res.pose.w]))))
        out.append(row)
    return out


def pose_from_row(row) -> "object | None":
    """The :class:`rspose.model.RSPose` of one ``results.csv`` row, or None if not localised."""
    from rspose.model import RSPose

    vals = np.array([row[c] for c in POSE_COLS], float)
    if row["status"] != "ok" or not np.isfinite(vals).all():
        return None
    return RSPose(vals[:9].reshape(3, 3), vals[9:12], vals[12:15], vals[15:18])


def main(cfg: dict, dataset: str | Path, match_dir: str | Path, out_dir: str | Path,
         overwrite: bool = False, executor=None) -> Path:
    """Localise every query frame with every method (cached); returns ``out_dir``."""
    ds = context.dataset(dataset)
    match_dir = Path(match_dir)
    scfg = stage_config(cfg, STAGE)
    lcfg = scfg[STAGE]
    methods = list(lcfg.get("methods", ["rs", "rs_refined", "gs_refined"]))
    ex = executor or SerialExecutor()
    inputs = {"dataset": ds.hash(), "match": input_key(match_dir, "match")}

    def body(tmp: Path) -> dict:
        (tmp / "inliers").mkdir()
        mt = pd.read_csv(match_dir / "matches.csv")
        todo = [int(f) for f, st in zip(mt.frame_id, mt.status) if st == "ok"]
        items = [(str(ds.root), str(match_dir), f, lcfg, scfg["seed"]) for f in todo]
        results = dict(zip(todo, ex.map(_localize_one, items, desc="localize")))
        rows = []
        for f, st, nm in zip(mt.frame_id.astype(int), mt.status, mt.n_matches):
            res = results.get(f)
            if res is not None and res.ok:
                np.savez(tmp / "inliers" / f"{f}.npz", **{r["method"]: r.pop("inliers") for r in res.value})
                rows += res.value
                continue
            status = st if res is None else f"error: {res.error}"
            rows += [{"frame_id": f, "method": mth, "status": status, "n_matches": int(nm), "n_inliers": 0,
                      "runtime_s": np.nan, "gs_model": ds.camera.is_global_shutter} for mth in methods]
        df = pd.DataFrame(rows)
        for c in POSE_COLS:
            if c not in df:
                df[c] = np.nan
        df = df[["frame_id", "method", "status", "n_matches", "n_inliers", "runtime_s", "gs_model"] + POSE_COLS]
        df.to_csv(tmp / "results.csv", index=False, float_format="%.17g")
        ok = df[df.status == "ok"]
        return {"n_queries": int(mt.shape[0]), "methods": methods,
                "n_localized": {m: int((ok.method == m).sum()) for m in methods},
                "median_runtime_s": {m: float(ok[ok.method == m].runtime_s.median()) for m in methods},
                "gs_model": bool(ds.camera.is_global_shutter)}

    return run_cached(STAGE, SCHEMA, Path(out_dir), scfg, inputs, body, overwrite)


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli(STAGE, "Pose and velocity of every query frame with rs, rs_refined and gs_refined.")
