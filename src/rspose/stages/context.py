"""Shared per-process state of pipeline workers: the dataset, loaded once per process.

Contract: :func:`dataset` returns the :class:`rspose.dataset.Dataset` of a
folder, cached per process (workers of a pool or of a Dask cluster load it
once). The folder is only read.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=8)
def _load(root: str):
    from rspose.dataset import load_dataset

    return load_dataset(root, check_images="none")


def dataset(root: str | Path):
    return _load(str(Path(root).resolve()))
