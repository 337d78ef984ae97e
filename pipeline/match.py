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

Output ``<out_dir>/`` (formats in :mod:`rspose.stages.artifacts`): ``frames/<frame_id>.npz``
(the matches of one query frame), ``matches.csv`` (every query frame), ``summary.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rspose.sfm.matching import match_descriptors, normalise
from rspose.sfm.retrieval import top_k, vlad_vectors
from rspose.stages import artifacts as art
from rspose.stages import context
from rspose.stages.cache import input_key, read_manifest
from rspose.stages.config import MatchConfig, PipelineConfig, stage_config
from rspose.stages.executor import SerialExecutor
from rspose.stages.runtime import run_cached

STAGE = "match"

_MAPS: dict[tuple[str, str], dict] = {}


def _map_cached(map_dir: str) -> dict:
    key = (map_dir, read_manifest(Path(map_dir))["key"])
    if key not in _MAPS:
        _MAPS.clear()
        m = art.load_map(Path(map_dir))
        m["obs_desc_f"] = normalise(m["obs_desc"])
        m["retrieval"] = art.load_retrieval(Path(map_dir))
        _MAPS[key] = m
    return _MAPS[key]


def _match_one(item) -> dict:
    root, features_dir, map_dir, fid, mcfg = item
    mcfg: MatchConfig
    ds = context.dataset(root)
    cam = ds.camera
    m = _map_cached(map_dir)
    kq, dq = art.load_features(Path(features_dir), fid)
    db_idx = np.arange(len(m["obs_point"]))
    k = mcfg.retrieval_top_k
    retrieved = []
    if k > 0 and len(db_idx) > mcfg.retrieval_min_descriptors:
        r = m["retrieval"]
        qv = vlad_vectors(r["words"], [dq])[0]
        retrieved = r["frame_ids"][top_k(r["map_vectors"], qv, k)]
        db_idx = np.nonzero(np.isin(m["obs_frame"], retrieved))[0]
    iq, idb, _ = match_descriptors(dq, m["obs_desc_f"][db_idx], ratio=mcfg.ratio,
                                   mutual=mcfg.mutual, labels=m["obs_point"][db_idx])
    point = m["obs_point"][db_idx[idb]]
    xy = kq[iq, :2].astype(float)
    return {"retrieved": np.asarray(retrieved, np.int64), "kp": iq.astype(np.int64), "point": point.astype(np.int64), "xy": xy,
            "x_norm": cam.undistort(xy), "s": cam.time_of_pixel(xy), "X": m["xyz"][point]}


def main(cfg: PipelineConfig, dataset: str | Path, features_dir: str | Path, map_dir: str | Path, out_dir: str | Path,
         overwrite: bool = False, executor=None) -> Path:
    """Match every query frame of ``dataset`` to the map in ``map_dir`` (cached); returns ``out_dir``."""
    ds = context.dataset(dataset)
    features_dir, map_dir = Path(features_dir), Path(map_dir)
    ex = executor or SerialExecutor()
    inputs = {"dataset": ds.hash(), "features": input_key(features_dir, "features"), "map": input_key(map_dir, "map")}

    def body(tmp: Path) -> dict:
        (tmp / "frames").mkdir()
        ok_ids = art.feature_frame_ids(features_dir)
        fids = [int(f) for f in ds.query_frame_ids]
        todo = [f for f in fids if f in ok_ids]
        items = [(str(ds.root), str(features_dir), str(map_dir), f, cfg.match) for f in todo]
        results = dict(zip(todo, ex.map(_match_one, items, desc="match")))
        rows = []
        for f in fids:
            res = results.get(f)
            if res is None:
                rows.append((f, "features_failed", 0))
            elif not res.ok:
                rows.append((f, f"error: {res.error}", 0))
            else:
                art.write_matches(tmp, f, **res.value)
                rows.append((f, "ok", len(res.value["kp"])))
        df = art.write_matches_table(tmp, rows)
        return {"n_queries": len(df), "n_failed": int((df.status != "ok").sum()),
                "median_matches": float(df.n_matches.median()) if len(df) else 0.0}

    return run_cached(STAGE, art.SCHEMA[STAGE], Path(out_dir), stage_config(cfg, STAGE), inputs, body, overwrite)


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli(STAGE, "2D-3D matches of the query (odd) frames against the map (ratio test).", main)
