"""Stage 1 — SIFT keypoints and descriptors of every frame (map and query frames).

Input: the dataset folder. Output ``<out_dir>/``:

* ``frames/<frame_id>.npz`` with ``keypoints`` (n,4) float32 ``[x, y, scale,
  orientation]`` in raw pixels (COLMAP convention, see
  :mod:`rspose.sfm.sift`) and ``descriptors`` (n,128) uint8;
* ``features.csv``: ``frame_id,status,n_keypoints`` for every frame (a frame
  whose extraction failed has status ``error: ...`` and no npz);
* ``summary.json``, ``manifest.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from rspose.stages import context
from rspose.stages.config import stage_config
from rspose.stages.executor import SerialExecutor
from rspose.stages.runtime import run_cached
from rspose.sfm.sift import extract_sift

STAGE = "features"
SCHEMA = 2


def _extract_one(item: tuple[str, int, dict]):
    root, fid, fcfg = item
    ds = context.dataset(root)
    return extract_sift(ds.read_image(fid), fcfg)


def load_features(features_dir: Path, frame_id: int) -> tuple[np.ndarray, np.ndarray]:
    """(keypoints (n,4) float32, descriptors (n,128) uint8) of one frame; FileNotFoundError if it failed."""
    with np.load(Path(features_dir) / "frames" / f"{int(frame_id)}.npz") as z:
        return z["keypoints"], z["descriptors"]


def main(cfg: dict, dataset: str | Path, out_dir: str | Path, overwrite: bool = False, executor=None) -> Path:
    """Extract SIFT for every frame of ``dataset`` into ``out_dir`` (cached); returns ``out_dir``."""
    ds = context.dataset(dataset)
    scfg = stage_config(cfg, STAGE)
    ex = executor or SerialExecutor()

    def body(tmp: Path) -> dict:
        (tmp / "frames").mkdir()
        fids = [int(f) for f in ds.frame_ids]
        items = [(str(ds.root), f, scfg[STAGE]) for f in fids]
        rows = []
        for fid, res in zip(fids, ex.map(_extract_one, items, desc="features")):
            if res.ok:
                kp, desc = res.value
                np.savez(tmp / "frames" / f"{fid}.npz", keypoints=kp, descriptors=desc)
                rows.append((fid, "ok", len(kp)))
            else:
                rows.append((fid, f"error: {res.error}", 0))
        df = pd.DataFrame(rows, columns=["frame_id", "status", "n_keypoints"])
        df.to_csv(tmp / "features.csv", index=False)
        ok = df[df.status == "ok"]
        return {"n_frames": len(df), "n_failed": int((df.status != "ok").sum()),
                "median_keypoints": float(ok.n_keypoints.median()) if len(ok) else 0.0}

    return run_cached(STAGE, SCHEMA, Path(out_dir), scfg, {"dataset": ds.hash()}, body, overwrite)


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli(STAGE, "SIFT keypoints and descriptors for every frame (pycolmap).")
