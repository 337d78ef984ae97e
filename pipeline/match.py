"""Stage 3 — 2D-3D matches of every query (odd) frame against the map.

Each query frame's SIFT descriptors are matched to the descriptors of the
map observations (exact nearest neighbours, Lowe's ratio test against the
second-best *other* 3D point, optional mutual check); each 3D point is kept
at most once. For a large map (more than ``retrieval_min_descriptors``
observations) only the observations of the ``retrieval_top_k`` map frames
most similar in appearance (VLAD) are searched; a small map
is searched whole. Nothing about the query frame's ground truth, and nothing
about its temporal neighbours, is used.

The query keypoints are undistorted (``camera.undistort``) and their
observation times ``s`` (seconds after the first scanline) are computed from
the *raw* pixel positions (``camera.time_of_pixel``).

Output ``<out_dir>/``: ``frames/<frame_id>.npz`` (``retrieved`` map frame
ids searched, empty = whole map, ``kp`` keypoint indices,
``point`` map point indices, ``xy`` raw px (n,2), ``x_norm`` (n,2), ``s``
(n,), ``X`` point3D_in_world (n,3)), ``matches.csv``
(``frame_id,status,n_matches``, every query frame), ``summary.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from rspose.stages import context
from rspose.stages.cache import input_key, read_manifest
from rspose.stages.config import stage_config
from rspose.stages.executor import SerialExecutor
from rspose.sfm.matching import match_descriptors, normalise
from rspose.sfm.retrieval import top_k, vlad_vectors
from rspose.stages.runtime import run_cached

from .features import load_features
from .map import load_map

STAGE = "match"
SCHEMA = 2

_MAPS: dict[tuple[str, str], dict] = {}


def _map_cached(map_dir: str) -> dict:
    key = (map_dir, read_manifest(Path(map_dir))["key"])
    if key not in _MAPS:
        _MAPS.clear()
        m = load_map(Path(map_dir))
        m["obs_desc_f"] = normalise(m["obs_desc"])
        with np.load(Path(map_dir) / "retrieval.npz") as z:
            m["retrieval"] = {k: z[k] for k in z.files}
        _MAPS[key] = m
    return _MAPS[key]


def _match_one(item) -> dict:
    root, features_dir, map_dir, fid, mcfg = item
    ds = context.dataset(root)
    cam = ds.camera
    m = _map_cached(map_dir)
    kq, dq = load_features(Path(features_dir), fid)
    db_idx = np.arange(len(m["obs_point"]))
    k = int(mcfg.get("retrieval_top_k", 10))
    retrieved = []
    if k > 0 and len(db_idx) > int(mcfg.get("retrieval_min_descriptors", 50_000)):
        r = m["retrieval"]
        qv = vlad_vectors(r["words"], [dq])[0]
        retrieved = r["frame_ids"][top_k(r["map_vectors"], qv, k)]
        db_idx = np.nonzero(np.isin(m["obs_frame"], retrieved))[0]
    iq, idb, _ = match_descriptors(dq, m["obs_desc_f"][db_idx], ratio=float(mcfg.get("ratio", 0.8)),
                                   mutual=bool(mcfg.get("mutual", False)), labels=m["obs_point"][db_idx])
    point = m["obs_point"][db_idx[idb]]
    xy = kq[iq, :2].astype(float)
    return {"retrieved": np.asarray(retrieved, np.int64), "kp": iq.astype(np.int64), "point": point.astype(np.int64), "xy": xy,
            "x_norm": cam.undistort(xy), "s": cam.time_of_pixel(xy), "X": m["xyz"][point]}


def load_matches(match_dir: Path, frame_id: int) -> dict:
    with np.load(Path(match_dir) / "frames" / f"{int(frame_id)}.npz") as z:
        return {k: z[k] for k in z.files}


def main(cfg: dict, dataset: str | Path, features_dir: str | Path, map_dir: str | Path, out_dir: str | Path,
         overwrite: bool = False, executor=None) -> Path:
    """Match every query frame of ``dataset`` to the map in ``map_dir`` (cached); returns ``out_dir``."""
    ds = context.dataset(dataset)
    features_dir, map_dir = Path(features_dir), Path(map_dir)
    scfg = stage_config(cfg, STAGE)
    ex = executor or SerialExecutor()
    inputs = {"dataset": ds.hash(), "features": input_key(features_dir, "features"), "map": input_key(map_dir, "map")}

    def body(tmp: Path) -> dict:
        (tmp / "frames").mkdir()
        feats = pd.read_csv(features_dir / "features.csv")
        ok_ids = set(feats.frame_id[feats.status == "ok"].astype(int))
        fids = [int(f) for f in ds.query_frame_ids]
        todo = [f for f in fids if f in ok_ids]
        items = [(str(ds.root), str(features_dir), str(map_dir), f, scfg[STAGE]) for f in todo]
        results = dict(zip(todo, ex.map(_match_one, items, desc="match")))
        rows = []
        for f in fids:
            res = results.get(f)
            if res is None:
                rows.append((f, "features_failed", 0))
            elif not res.ok:
                rows.append((f, f"error: {res.error}", 0))
            else:
                np.savez(tmp / "frames" / f"{f}.npz", **res.value)
                rows.append((f, "ok", len(res.value["kp"])))
        df = pd.DataFrame(rows, columns=["frame_id", "status", "n_matches"])
        df.to_csv(tmp / "matches.csv", index=False)
        return {"n_queries": len(df), "n_failed": int((df.status != "ok").sum()),
                "median_matches": float(df.n_matches.median()) if len(df) else 0.0}

    return run_cached(STAGE, SCHEMA, Path(out_dir), scfg, inputs, body, overwrite)


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli(STAGE, "2D-3D matches of the query (odd) frames against the map (ratio test).")
