"""The attitude check (rspose.attitude): a car is never upside down, in the RANSACs and the status."""

import numpy as np
import pytest

from rspose.attitude import NO_ATTITUDE, Attitude, attitude_array
from rspose.camera import RollingShutterCamera
from rspose.dataset.platform import Platform, parse_platform
from rspose.geometry import so3_exp
from rspose.gs import ransac_gs
from rspose.localize import LocalizerOptions, frame_status, localize_frame
from rspose.model import RSPose
from rspose.ransac import ransac_rs
from rspose.simulate import make_correspondences

HALF_TURN = np.diag([-1.0, -1.0, 1.0])     # pi about the optical axis
UP = np.array([0.0, -1.0, 0.0])            # a camera with y down, upright: the world's up is its -y


def _camera():
    return RollingShutterCamera.create("SIMPLE_PINHOLE", 640, 480, [500.0, 320.0, 240.0], 0.072, "left_to_right")


def _symmetric_frame(seed=0, n_true=120, n_flipped=240, noise_px=0.3, speed_mps=11.0):
    """A frame of a scene that a half turn maps onto itself: ``n_true`` correspondences of the upright
    pose and ``n_flipped`` of the same camera turned by pi about its optical axis (the upside-down pose
    that a half-turn-symmetric texture makes consistent). Returns the camera, both poses, x, X, s."""
    rng = np.random.default_rng(seed)
    cam = _camera()
    truth = RSPose(so3_exp(np.array([0.0, 0.05, 0.0])), np.array([0.3, -1.5, 2.0]), np.array([-speed_mps, 0.0, 0.2]))
    flipped = RSPose(HALF_TURN @ truth.R, HALF_TURN @ truth.t, HALF_TURN @ truth.v)
    a = make_correspondences(rng, cam, truth, n_true, depth=(6.0, 9.0), noise_px=noise_px)
    b = make_correspondences(rng, cam, flipped, n_flipped, depth=(6.0, 9.0), noise_px=noise_px)
    cat = lambda f: np.concatenate([getattr(a, f), getattr(b, f)])
    return cam, truth, flipped, cat("x"), cat("X"), cat("s")


def _attitude(truth, max_tilt=0.35):
    # the world's up seen from the upright camera is UP: u_w = R^T UP
    return Attitude(truth.R.T @ UP, UP, max_tilt)


def _rot_err(A, B):
    return float(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1)))


def test_tilt_of_upright_and_half_turned_poses():
    truth = RSPose(so3_exp(np.array([0.1, -0.4, 0.05])), np.zeros(3))
    att = _attitude(truth)
    assert att.tilt_rad(truth.R) == pytest.approx(0.0, abs=1e-7)
    assert att.tilt_rad(HALF_TURN @ truth.R) == pytest.approx(np.pi, abs=1e-7)
    # a turn about the vertical (the car's yaw) never tilts it; a roll of 0.3 rad tilts it by 0.3
    yaw = so3_exp(UP * 1.2)    # about the camera's up axis
    assert att.tilt_rad(yaw @ truth.R) == pytest.approx(0.0, abs=1e-7)
    roll = so3_exp(np.array([0.0, 0.0, 0.3]))
    assert att.tilt_rad(roll @ truth.R) == pytest.approx(0.3, abs=1e-9)
    assert att.plausible(roll @ truth.R) and not att.plausible(so3_exp(np.array([0, 0, 0.4])) @ truth.R)
    np.testing.assert_allclose(att.as_array()[6], np.cos(0.35))
    np.testing.assert_array_equal(attitude_array(None), NO_ATTITUDE)
    with pytest.raises(ValueError, match="max_tilt_rad"):
        Attitude(UP, UP, 0.0)
    with pytest.raises(ValueError, match="up_in_cam"):
        Attitude(UP, np.zeros(3), 0.3)


@pytest.mark.parametrize("estimator", ["rs", "vdir", "gs"])
def test_upside_down_best_inlier_model_is_rejected_in_the_ransac(estimator):
    """Without the check each RANSAC returns the upside-down pose (twice the inliers); with it the
    upright one, within the noise."""
    # P3P ignores the readout: its frame moves at 1 m/s
    cam, truth, flipped, x, X, s = _symmetric_frame(speed_mps=1.0 if estimator == "gs" else 11.0)
    att = _attitude(truth)
    if estimator == "gs":
        run = lambda a: ransac_gs(x, X, threshold_px=3.0, focal_px=cam.focal_px, seed=1, attitude=a)
    else:
        d = None if estimator == "rs" else np.array([1.0, 0.0, 0.0])
        run = lambda a: ransac_rs(x, X, s, threshold_px=3.0, focal_px=cam.focal_px, seed=1, velocity_direction=d,
                                  attitude=a)
    free, checked = run(None), run(att)
    tol = 0.01 if estimator == "gs" else 5e-3
    assert _rot_err(free.pose.R, flipped.R) < tol and free.n_inliers > 200
    assert _rot_err(checked.pose.R, truth.R) < tol and checked.n_inliers < 130
    assert att.tilt_rad(checked.pose.R) < 0.05 and att.tilt_rad(free.pose.R) > 3.0


def test_refined_estimate_beyond_the_tilt_bound_is_implausible():
    """localize_frame: without the check the frame comes back "ok" upside down; with it, upright and
    "ok" (``info["tilt_rad"]``). An estimate beyond the bound gets status implausible."""
    cam, truth, flipped, x, X, s = _symmetric_frame(seed=2)
    opts = LocalizerOptions(threshold_px=2.0)
    free = localize_frame("rs_refined", x, X, s, cam, cfg=opts, seed=0)
    assert free.status == "ok" and _rot_err(free.pose.R, flipped.R) < 5e-3
    r = localize_frame("rs_refined", x, X, s, cam, cfg=opts, seed=0, attitude=_attitude(truth))
    assert r.status == "ok" and _rot_err(r.pose.R, truth.R) < 5e-3
    assert r.info["tilt_rad"] < 0.05
    assert frame_status(free.pose, free.bound, opts, attitude=_attitude(truth)) == "implausible"
    assert frame_status(free.pose, free.bound, opts) == "ok"


def test_platform_up_axis():
    import dataclasses
    import pickle

    p = Platform("car")
    assert p.up_in_ins is None
    np.testing.assert_array_equal(p.up_axis, [0.0, 0.0, 1.0])
    assert p.to_yaml() == {"type": "car", "forward_in_ins": [1.0, 0.0, 0.0]}     # written only when declared
    assert dataclasses.replace(p).to_yaml() == p.to_yaml() and pickle.loads(pickle.dumps(p)) == p
    # KITTI's INS frame is the camera: forward z; the default up (z) is then not used
    k = Platform("car", [0.0, 0.0, 1.0])
    assert k.up_axis is None and "undeclared" in k.describe()
    k = Platform("car", [0.0, 0.0, 1.0], [0.0, -2.0, 0.0])
    np.testing.assert_array_equal(k.up_in_ins, [0.0, -1.0, 0.0])
    assert k.to_yaml()["up_in_ins"] == [0.0, -1.0, 0.0]
    assert parse_platform(k.to_yaml()) == (k, [])
    # a slightly pitched forward axis keeps the default up, made orthogonal to it
    pitched = Platform("car", [1.0, 0.0, 0.05])
    assert abs(pitched.up_axis @ pitched.forward_in_ins) < 1e-15 and pitched.up_axis[2] > 0.99
    # a hand-typed up axis 0.3 deg off a right angle is accepted and made orthogonal; 5 deg is not
    near = Platform("car", [1.0, 0.0, 0.0], [0.005, 0.0, 1.0])
    assert abs(near.up_axis[0]) < 1e-15
    with pytest.raises(ValueError, match="up_in_ins: must be at right angles"):
        Platform("car", [1.0, 0.0, 0.0], [0.09, 0.0, 1.0])
    got, problems = parse_platform({"type": "car", "up_in_ins": [1.0, 0.0, 0.0]})
    assert got is None and problems[0][0] == "platform.up_in_ins" and "right angles" in problems[0][1]
    got, problems = parse_platform({"type": "car", "up_in_ins": "up"})
    assert got is None and problems == [("platform.up_in_ins", "must be a list of 3 finite numbers, got 'up'")]
    got, problems = parse_platform({"type": "car", "up_in_ins": None})
    assert got is None and problems[0][0] == "platform.up_in_ins"


def test_attitude_arrays_and_bounds():
    """Read-only axes, a fresh array for the compiled check, a bound of pi passes every rotation."""
    att = Attitude(UP, UP, 0.3)
    with pytest.raises(ValueError):
        att.up_in_cam[0] = 1.0
    a, b = attitude_array(None), attitude_array(None)
    assert a is not b and a.flags.writeable and a.flags.c_contiguous
    a[6] = 5.0
    assert attitude_array(None)[6] == -2.0
    half = Attitude(UP, UP, np.pi)
    assert half.as_array()[6] == -2.0 and half.plausible(HALF_TURN)


def test_summary_form_round_trips():
    """The localize summary's form of the attitude check and of the vehicle-motion constraint."""
    from rspose.vehicle import VehicleMotion

    att = Attitude(UP, [0.0, -0.6, 0.8], 0.5)
    back = Attitude.from_dict(att.to_dict())
    np.testing.assert_array_equal(back.up_in_cam, att.up_in_cam)
    assert back.max_tilt_rad == 0.5 and Attitude.from_dict(None) is None
    vm = VehicleMotion([0.0, 0.0, 1.0], [0.1, 1.2, -0.4], 0.1)
    vb = VehicleMotion.from_dict(vm.to_dict())
    np.testing.assert_array_equal(vb.ins_origin_in_cam, vm.ins_origin_in_cam)
    assert vb.slip_sigma_mps == 0.1 and VehicleMotion.from_dict({}) is None
