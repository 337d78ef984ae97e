"""Camera rig on the car: intrinsics and ``cam_from_ins`` (quaternions scalar-first).

``cam_from_ins`` maps INS body coordinates (x forward, y left, z up) to COLMAP
camera coordinates (x right, y down, z forward). The camera sits at
``position_in_ins`` and looks forward, turned right by ``yaw_deg`` and down by
``pitch_deg``:

    ins_from_cam = Rz(-yaw) Ry(pitch) R0,   R0 = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]
    cam_from_ins = (ins_from_cam^T, -ins_from_cam^T position_in_ins)

Every rendered dataset declares :data:`PLATFORM`: a car whose forward axis is the INS body x.
"""

from __future__ import annotations

import numpy as np

from ..camera import RollingShutterCamera
from ..dataset.platform import Platform
from ..geometry import so3_exp

R0_INS_FROM_CAM = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
PLATFORM = Platform("car", np.array([1.0, 0.0, 0.0]))  # the drive moves the INS origin along body x


def cam_from_ins(yaw_deg: float = 0.0, pitch_deg: float = 4.0, roll_deg: float = 0.0,
                 position_in_ins=(0.35, 0.0, 0.45)) -> tuple[np.ndarray, np.ndarray]:
    R_ic = (so3_exp(np.array([0.0, 0.0, -np.radians(yaw_deg)])) @ so3_exp(np.array([0.0, np.radians(pitch_deg), 0.0]))
            @ R0_INS_FROM_CAM @ so3_exp(np.array([0.0, 0.0, np.radians(roll_deg)])))
    p = np.asarray(position_in_ins, dtype=float)
    return R_ic.T, -R_ic.T @ p


def make_camera(width: int, height: int, hfov_deg: float, k1: float, readout_time_s: float,
                direction: str = "top_to_bottom") -> RollingShutterCamera:
    """SIMPLE_RADIAL camera with the horizontal field of view ``hfov_deg`` and principal point at the centre."""
    f = 0.5 * width / np.tan(np.radians(hfov_deg) / 2)
    return RollingShutterCamera.create("SIMPLE_RADIAL", width, height, [f, width / 2, height / 2, k1],
                                       readout_time_s, direction)
