"""Loader for ``rspose-dataset/1`` folders (``DATASET_FORMAT.md``).

    ds = load_dataset(path)        # strict; raises DatasetError("file:row:field: message")
    R, t = ds.cam_from_world(times)  # ground truth per scanline

Quaternions are scalar-first ``(qw, qx, qy, qz)`` throughout.
"""

from .dataset import Dataset, load_dataset
from .errors import DatasetError

__all__ = ["Dataset", "DatasetError", "load_dataset"]
