"""Copy the first frames of a dataset into a new ``rspose-dataset/1`` folder (for tests and quick runs).

Contract: :func:`subset_dataset` reads ``src`` (never writes it) and writes
``dst`` with the same ``dataset.yaml`` (its ``format`` and ``platform`` kept,
``name`` replaced if given),
``ins.csv``, ``n_frames`` rows of ``frames.csv`` from row ``skip`` on (default: the first) and
copies of their images. ``corrupt`` lists frame ids whose image is replaced by
undecodable bytes (to exercise per-frame failure handling).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import yaml


def subset_dataset(src: str | Path, dst: str | Path, n_frames: int, name: str | None = None,
                   corrupt: tuple[int, ...] = (), skip: int = 0) -> Path:
    src, dst = Path(src), Path(dst)
    meta = yaml.safe_load((src / "dataset.yaml").read_text())
    if name:
        meta["name"] = name
    frames_file = meta["frames"]["file"]
    images_dir = meta.get("images_dir", "images")
    frames = pd.read_csv(src / frames_file, dtype={"image": str}).iloc[skip:skip + n_frames]
    (dst / images_dir).mkdir(parents=True, exist_ok=True)
    (dst / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    shutil.copyfile(src / meta["ins"]["file"], dst / meta["ins"]["file"])
    frames.to_csv(dst / frames_file, index=False, float_format="%.6f")
    for fid, img in zip(frames.frame_id, frames.image):
        if int(fid) in corrupt:
            data = (src / images_dir / img).read_bytes()
            (dst / images_dir / img).write_bytes(data[:64] + b"\0" * 256)  # header kept, pixels gone
        else:
            shutil.copyfile(src / images_dir / img, dst / images_dir / img)
    return dst
