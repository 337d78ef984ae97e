"""Loader for ``rspose-dataset/1`` and ``/1.1`` folders (``docs/dataset_format.md``).

    ds = load_dataset(path)        # strict; raises DatasetError("file:row:field: message")
    R, t = ds.cam_from_world(times)  # ground truth per scanline
    ds.platform, ds.car_forward_in_cam()  # the declared vehicle (Platform) or None (format 1.1)

Quaternions are scalar-first ``(qw, qx, qy, qz)`` throughout.
"""

from .dataset import Dataset, load_dataset
from .errors import DatasetError
from .platform import Platform

__all__ = ["Dataset", "DatasetError", "Platform", "load_dataset"]
