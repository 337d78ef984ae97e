"""rspose: pose and velocity of a moving rolling-shutter camera from one image.

Conventions: transforms are ``target_from_source`` (``cam_from_world``);
quaternions are scalar-first ``(qw, qx, qy, qz)``; the motion model is
``X_cam = expm([w]_x s) (R X + t - s v)`` (see :mod:`rspose.model`).
"""

import os as _os

# One BLAS thread per process unless the user chose otherwise (effective when rspose is
# imported before numpy; the Makefile sets the same variables for every target).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

from .model import RSPose  # noqa: E402

__version__ = "0.1.0"
__all__ = ["RSPose", "__version__"]
