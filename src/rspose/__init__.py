"""rspose: pose and velocity of a moving rolling-shutter camera from one image.

Conventions: transforms are ``target_from_source`` (``cam_from_world``);
quaternions are scalar-first ``(qw, qx, qy, qz)``; the motion model is
``X_cam = expm([w]_x s) (R X + t - s v)`` (see :mod:`rspose.model`).
"""

from .model import RSPose

__version__ = "0.1.0"
__all__ = ["RSPose", "__version__"]
