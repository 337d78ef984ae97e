"""Camera model: scanline times in all four directions, exact RS projection, distortion round trip."""

import numpy as np
import pytest

from rspose.camera import CameraError, RollingShutterCamera
from rspose.geometry import quat_slerp, quat_to_rotmat, random_rotation, rotmat_to_quat, so3_exp, so3_log
from rspose.model import RSPose


def _cam(direction, model="OPENCV", readout=0.072):
    params = {"OPENCV": [500, 510, 320, 240, -0.12, 0.02, 0.001, -0.0005], "PINHOLE": [500, 510, 320, 240]}[model]
    return RollingShutterCamera.create(model, 640, 480, params, readout, direction)


@pytest.mark.parametrize("direction,xy,expected", [
    ("top_to_bottom", (100.0, 120.0), 0.072 * 120 / 480),
    ("bottom_to_top", (100.0, 120.0), 0.072 * (480 - 120) / 480),
    ("left_to_right", (100.0, 120.0), 0.072 * 100 / 640),
    ("right_to_left", (100.0, 120.0), 0.072 * (640 - 100) / 640),
])
def test_time_of_pixel(direction, xy, expected):
    assert _cam(direction).time_of_pixel(np.array([xy]))[0] == pytest.approx(expected, abs=1e-15)


@pytest.mark.parametrize("direction", ["top_to_bottom", "bottom_to_top", "left_to_right", "right_to_left"])
@pytest.mark.parametrize("model", ["PINHOLE", "OPENCV"])
def test_projection_is_self_consistent(direction, model):
    rng = np.random.default_rng(3)
    cam = _cam(direction, model)
    pose = RSPose(so3_exp([0.05, -0.02, 0.01]), [0.2, -0.1, 0.3], [8.0, -1.0, 3.0], [0.3, -0.5, 0.8])
    X = np.c_[rng.uniform(-8, 8, 200), rng.uniform(-6, 6, 200), rng.uniform(8, 40, 200)]
    xy, s = cam.project(pose, X)
    ok = np.isfinite(s)
    assert ok.mean() > 0.9
    # The observation time is the time of the projected raw pixel ...
    np.testing.assert_allclose(cam.time_of_pixel(xy[ok]), s[ok], atol=1e-12)
    # ... and the pixel is the projection at that time.
    np.testing.assert_allclose(cam.img_from_cam(pose.transform(X[ok], s[ok])), xy[ok], atol=1e-8)


def test_undistort_distort_round_trip():
    cam = _cam("top_to_bottom", "OPENCV")
    rng = np.random.default_rng(0)
    xy = np.c_[rng.uniform(0, 640, 100), rng.uniform(0, 480, 100)]
    np.testing.assert_allclose(cam.distort(cam.undistort(xy)), xy, atol=1e-6)


def test_camera_errors():
    with pytest.raises(CameraError, match="unknown camera model"):
        RollingShutterCamera.create("FISHEYE_X", 10, 10, [1, 2, 3])
    with pytest.raises(CameraError, match="takes 4 parameters"):
        RollingShutterCamera.create("PINHOLE", 10, 10, [1, 2, 3])
    with pytest.raises(CameraError, match="direction"):
        RollingShutterCamera.create("PINHOLE", 10, 10, [1, 1, 5, 5], 0.07, "diagonal")
    with pytest.raises(CameraError, match="readout"):
        RollingShutterCamera.create("PINHOLE", 10, 10, [1, 1, 5, 5], -0.07)


def test_rotation_helpers_round_trip():
    rng = np.random.default_rng(1)
    R = random_rotation(rng, 50)
    np.testing.assert_allclose(quat_to_rotmat(rotmat_to_quat(R)), R, atol=1e-12)
    np.testing.assert_allclose(so3_exp(so3_log(R)), R, atol=1e-10)
    q0, q1 = rotmat_to_quat(R[0]), rotmat_to_quat(R[1])
    np.testing.assert_allclose(quat_slerp(q0, q1, 0.0), q0, atol=1e-12)
    # Slerp halfway = half the relative rotation.
    half = quat_to_rotmat(quat_slerp(q0, q1, 0.5))
    rel = so3_log(R[1] @ R[0].T)
    np.testing.assert_allclose(half, so3_exp(0.5 * rel) @ R[0], atol=1e-10)


def test_scanline_pose_and_centre():
    pose = RSPose(so3_exp([0.1, 0.2, 0.3]), [1.0, 2.0, 3.0], [5.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    s = np.array([0.0, 0.036, 0.072])
    R_s, t_s = pose.cam_from_world(s)
    C = pose.center(s)
    np.testing.assert_allclose(-np.einsum("nji,nj->ni", R_s, t_s), C, atol=1e-12)
    # The centre moves by s * |v| whatever w is.
    np.testing.assert_allclose(np.linalg.norm(C - C[0], axis=1), 5.0 * s, atol=1e-12)
    assert pose.speed_kmh == pytest.approx(18.0)
