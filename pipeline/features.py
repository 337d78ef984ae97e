"""Stage 1 — SIFT keypoints and descriptors of every frame (map and query frames).

Input: the dataset folder. Output (formats in :mod:`rspose.stages.artifacts`):
``frames/<frame_id>.npz`` (keypoints in raw pixels, COLMAP convention, see :mod:`rspose.sfm.sift`;
uint8 descriptors), ``features.csv`` (every frame; a frame whose extraction failed has status
``error: ...`` and no npz), ``summary.json``, ``manifest.json``.
"""

from __future__ import annotations

from pathlib import Path

from rspose.sfm.sift import SiftOptions, extract_sift
from rspose.stages import artifacts as art
from rspose.stages import context
from rspose.stages.config import PipelineConfig, stage_config
from rspose.stages.executor import SerialExecutor
from rspose.stages.runtime import run_cached

STAGE = "features"


def _extract_one(item: tuple[str, int, SiftOptions]):
    root, fid, fcfg = item
    ds = context.dataset(root)
    return extract_sift(ds.read_image(fid), fcfg)


def main(cfg: PipelineConfig, dataset: str | Path, out_dir: str | Path, overwrite: bool = False,
         executor=None) -> Path:
    """Extract SIFT for every frame of ``dataset`` into ``out_dir`` (cached); returns ``out_dir``."""
    ds = context.dataset(dataset)
    ex = executor or SerialExecutor()

    def body(tmp: Path) -> dict:
        (tmp / "frames").mkdir()
        fids = [int(f) for f in ds.frame_ids]
        items = [(str(ds.root), f, cfg.features) for f in fids]
        rows = []
        for fid, res in zip(fids, ex.map(_extract_one, items, desc="features")):
            if res.ok:
                kp, desc = res.value
                art.write_features(tmp, fid, kp, desc)
                rows.append((fid, "ok", len(kp)))
            else:
                rows.append((fid, f"error: {res.error}", 0))
        df = art.write_features_table(tmp, rows)
        ok = df[df.status == "ok"]
        return {"n_frames": len(df), "n_failed": int((df.status != "ok").sum()),
                "median_keypoints": float(ok.n_keypoints.median()) if len(ok) else 0.0}

    return run_cached(STAGE, art.SCHEMA[STAGE], Path(out_dir), stage_config(cfg, STAGE), {"dataset": ds.hash()},
                      body, overwrite)


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli(STAGE, "SIFT keypoints and descriptors for every frame (pycolmap).", main)
