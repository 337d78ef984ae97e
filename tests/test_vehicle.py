"""The vehicle-motion constraint: its kinematics, the known-direction minimal solver, its refit, the
constrained refinement and bound, and the localiser with it on planar facades (rspose.vehicle,
rspose.solvers.rs_vdir, rspose.solvers.refit_vdir)."""

import dataclasses

import numpy as np
import pytest

from rspose.bound import frame_bound
from rspose.camera import RollingShutterCamera
from rspose.geometry import so3_exp, so3_log
from rspose.localize import localize_frame
from rspose.model import RSPose
from rspose.ransac import ransac_rs
from rspose.refine import jacobian, refine_rs, residuals
from rspose.simulate import make_correspondences
from rspose.solvers.refit_vdir import gauss_newton_vdir
from rspose.solvers.rs_vdir import rs_vdir
from rspose.stages.config import LocalizeConfig
from rspose.vehicle import VehicleMotion

DIRECTIONS = ("top_to_bottom", "left_to_right", "bottom_to_top", "right_to_left")
MOUNTS = {"side90": np.array([1.0, 0.0, 0.0]),              # camera x along the street
          "side60": np.array([np.sin(1.047), 0.0, np.cos(1.047)]),
          "forward": np.array([0.0, 0.07, 1.0])}             # the optical axis, pitched 4 degrees


def _camera(direction="top_to_bottom"):
    return RollingShutterCamera.create("SIMPLE_PINHOLE", 640, 480, [500.0, 320.0, 240.0], 0.072, direction)


def _car_pose(rng, d, o, speed=11.1, rate=0.1):
    vm = VehicleMotion(d, o)
    w = rng.normal(scale=rate, size=3)
    return vm, RSPose(so3_exp(rng.normal(scale=0.3, size=3)), rng.normal(size=3), vm.velocity(speed, w), w)


def test_constraint_is_the_rigid_body_kinematics_of_a_car():
    """A car whose INS origin moves along its forward axis while it turns: the camera's (v, w) of the
    model, from finite differences of its poses, satisfy v = lam d + w x o with lam the car's speed."""
    rng = np.random.default_rng(0)
    R_ci, t_ci = so3_exp(rng.normal(size=3)), rng.normal(size=3)
    f, lam, om = np.array([1.0, 0.0, 0.0]), 12.0, np.array([0.02, -0.05, 0.3])   # body rates (INS frame)
    R_wi0, p0 = so3_exp(rng.normal(size=3)), rng.normal(size=3)

    def cam_from_world(tau):
        R_wi = R_wi0 @ so3_exp(om * tau)
        u = np.linspace(0.0, tau, 401)
        vel = np.array([R_wi0 @ so3_exp(om * ui) @ f * lam for ui in u])
        p = p0 + np.trapezoid(vel, u, axis=0)
        return R_ci @ R_wi.T, R_ci @ (-R_wi.T @ p) + t_ci

    h = 1e-5
    (R0, t0), (R1, t1) = cam_from_world(0.0), cam_from_world(h)
    v = R0 @ ((-R1.T @ t1) - (-R0.T @ t0)) / h
    w = so3_log(R1 @ R0.T) / h
    vm = VehicleMotion.from_cam_from_ins(R_ci, t_ci, f)
    np.testing.assert_allclose(vm.velocity(lam, w), v, atol=1e-3)      # O(h) of 12 m/s
    assert vm.speed(v, w) == pytest.approx(lam, abs=1e-3)


@pytest.mark.parametrize("scene", ["depth", "plane"])
@pytest.mark.parametrize("mount", sorted(MOUNTS))
@pytest.mark.parametrize("direction", ["top_to_bottom", "left_to_right"])
def test_minimal_solver_noise_free(scene, mount, direction):
    """Five exact correspondences of the w = 0 model with v along d: the truth is among the solutions."""
    cam = _camera(direction)
    d = MOUNTS[mount] / np.linalg.norm(MOUNTS[mount])
    worst = 0.0
    for k in range(30):
        rng = np.random.default_rng(100 + k)
        truth = RSPose(so3_exp(rng.normal(scale=0.5, size=3)), rng.normal(size=3), rng.uniform(-15, 25) * d)
        c = make_correspondences(rng, cam, truth, 5, scene=scene, depth=(8.0, 25.0), plane_depths=(10.0,),
                                 plane_normal=(0.2, 0.0, 1.0))
        sols = rs_vdir(c.x, c.X, c.s, d)
        assert 1 <= len(sols) <= 4
        err = min(np.linalg.norm(R - truth.R) + np.linalg.norm(t - truth.t) + np.linalg.norm(v - truth.v)
                  for R, t, v in sols)
        worst = max(worst, err)
        for R, _, v in sols:
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
            np.testing.assert_allclose(np.cross(v, d), 0.0, atol=1e-9)
    assert worst < 1e-7, worst


def test_minimal_solver_rejects_bad_input():
    with pytest.raises(ValueError):
        rs_vdir(np.zeros((4, 2)), np.zeros((4, 3)), np.zeros(4), np.array([1.0, 0, 0]))
    with pytest.raises(ValueError):
        rs_vdir(np.zeros((5, 2)), np.zeros((5, 3)), np.zeros(5), np.zeros(3))
    # all times equal: the speed is not determined, no solution
    rng = np.random.default_rng(1)
    X = rng.normal(size=(5, 3)) + [0, 0, 10]
    assert rs_vdir(X[:, :2] / X[:, 2:], X, np.full(5, 0.01), np.array([1.0, 0, 0])) == []


def test_refit_converges_to_the_truth():
    cam = _camera()
    rng = np.random.default_rng(5)
    d = MOUNTS["side90"]
    truth = RSPose(so3_exp(rng.normal(scale=0.3, size=3)), rng.normal(size=3), 11.0 * d)
    c = make_correspondences(rng, cam, truth, 200, scene="plane", plane_depths=(10.0,))
    R = so3_exp(np.array([0.01, -0.02, 0.015])) @ truth.R
    t, v = truth.t + [0.1, -0.05, 0.2], 9.0 * d
    gauss_newton_vdir(c.x, c.X, c.s, np.ones(200, bool), R, t, v, 10, d)
    assert np.linalg.norm(so3_log(R @ truth.R.T)) < 1e-9
    np.testing.assert_allclose(t, truth.t, atol=1e-8)
    np.testing.assert_allclose(v, truth.v, atol=1e-6)


@pytest.mark.parametrize("motion", ["full", "linear"])
def test_constrained_jacobian_matches_finite_differences(motion):
    rng = np.random.default_rng(7)
    cam = _camera("left_to_right")
    vm, pose = _car_pose(rng, MOUNTS["side60"], np.array([0.4, 1.1, -1.6]))
    c = make_correspondences(rng, cam, pose, 30, depth=(8.0, 20.0))
    full0 = np.concatenate([np.zeros(3), pose.t, pose.v, pose.w])
    B, base, q0 = vm.parameters(motion, full0)
    if motion == "full":
        np.testing.assert_allclose(base + B @ q0, full0, atol=1e-12)   # the truth satisfies the constraint
    q = q0 + rng.normal(scale=1e-2, size=q0.size)
    J = jacobian(base + B @ q, pose.R, c.x, c.X, c.s, cam.focal_px) @ B
    h = 1e-6
    Jn = np.empty_like(J)
    for k in range(q.size):
        e = np.zeros(q.size)
        e[k] = h
        Jn[:, k] = (residuals(base + B @ (q + e), pose.R, c.x, c.X, c.s, cam.focal_px)
                    - residuals(base + B @ (q - e), pose.R, c.x, c.X, c.s, cam.focal_px)) / (2 * h)
    np.testing.assert_allclose(J, Jn, rtol=1e-5, atol=1e-4 * np.abs(Jn).max())


def test_facade_free_model_flagged_vehicle_model_recovers_truth():
    """One planar facade seen sideways (noise-free, 20 % outliers), every readout direction: without
    the constraint a frame is flagged (not "ok") unless it is right (within 5x its bound), and most
    are flagged; with it the RANSAC and the refinement recover the truth to ~1e-8 and the bound is
    regular."""
    opts = dataclasses.replace(LocalizeConfig().options(), threshold_px=2.0)
    n_flagged = n_runs = 0
    for direction in DIRECTIONS:
        cam = _camera(direction)
        rng = np.random.default_rng(11)
        vm, truth = _car_pose(rng, MOUNTS["side90"], np.array([0.0, 1.2, -1.5]), rate=0.05)
        c = make_correspondences(rng, cam, truth, 300, scene="plane", plane_depths=(10.0,), outlier_ratio=0.2)
        for method in ("rs", "rs_refined", "gs_refined"):
            free = localize_frame(method, c.x, c.X, c.s, cam, cfg=opts, seed=3)
            n_runs += 1
            if free.status == "ok":
                err = np.linalg.norm(so3_log(free.pose.R @ truth.R.T))
                assert err <= 5 * free.bound.dtheta_rad + 1e-9, (direction, method, err, free.bound)
            else:
                n_flagged += 1
            r = localize_frame(method, c.x, c.X, c.s, cam, cfg=opts, seed=3, vehicle=vm)
            assert r.status == "ok" and r.info["vehicle_motion"], (direction, method, r.status)
            assert not r.bound.singular
            if method == "rs":       # w = 0 against a true ~0.1 rad/s over a 72 ms readout: close, not exact
                assert np.linalg.norm(so3_log(r.pose.R @ truth.R.T)) < 1e-2
                continue
            assert np.linalg.norm(so3_log(r.pose.R @ truth.R.T)) < 1e-8, (direction, method)
            np.testing.assert_allclose(r.pose.t, truth.t, atol=1e-7)
            np.testing.assert_allclose(r.pose.v, truth.v, atol=1e-5)
            np.testing.assert_allclose(r.pose.w, truth.w, atol=1e-5)
            np.testing.assert_array_equal(r.inliers, c.is_inlier)
    assert n_flagged >= n_runs - 2, (n_flagged, n_runs)


def test_vehicle_ransac_rejects_the_implausible_mirror():
    """On a facade with the columns read along the motion, the known-direction solver also fits a
    pose turned by pi that drives at ~1000 km/h; the speed check of the model removes it."""
    cam = _camera("left_to_right")
    d = MOUNTS["side90"]
    errs = {}
    for check in (np.inf, 250 / 3.6):
        e = []
        for k in range(6):
            rng = np.random.default_rng(k)
            truth = RSPose(so3_exp(rng.normal(scale=0.3, size=3)), rng.normal(size=3), 11.1 * d)
            c = make_correspondences(rng, cam, truth, 400, noise_px=0.5, outlier_ratio=0.2, scene="plane",
                                     plane_depths=(10.0,))
            rr = ransac_rs(c.x, c.X, c.s, threshold_px=2.0, focal_px=500.0, seed=k, velocity_direction=d,
                           max_speed_mps=check)
            assert rr.pose is not None
            assert np.linalg.norm(rr.pose.v) <= check
            e.append(np.linalg.norm(so3_log(rr.pose.R @ truth.R.T)))
        errs[check] = np.median(e)
    assert errs[250 / 3.6] < 5e-3
    assert errs[np.inf] > 1.0          # the reason the check is on in the vehicle model


def test_constrained_bound_is_below_the_free_bound():
    """The constraint adds information: on a scene where both are determined, the constrained
    covariance is below the free one (their difference is positive semi-definite) and lies in the
    constraint's subspace."""
    rng = np.random.default_rng(21)
    cam = _camera()
    vm, pose = _car_pose(rng, MOUNTS["side60"], np.array([0.2, 1.0, -1.4]))
    c = make_correspondences(rng, cam, pose, 200, depth=(8.0, 30.0))
    scan = cam.scanline_times(48)
    bf = frame_bound(pose, c.x, c.X, c.s, cam.focal_px, scan, motion="full", sigma_px=0.5)
    bv = frame_bound(pose, c.x, c.X, c.s, cam.focal_px, scan, motion="full", sigma_px=0.5, vehicle=vm)
    ev = np.linalg.eigvalsh(bf.cov - bv.cov)
    assert ev.min() > -1e-9 * ev.max() and ev.max() > 0
    assert bv.dt_m < bf.dt_m
    assert bv.dof == 2 * 200 - 10
    # directions orthogonal to d in v move only through w x o: the v block is B's image
    B = vm.parameters("full", np.concatenate([np.zeros(3), pose.t, pose.v, pose.w]))[0]
    P = B @ np.linalg.pinv(B)
    np.testing.assert_allclose(P @ bv.cov @ P.T, bv.cov, atol=1e-12 * np.abs(bv.cov).max())


def test_refine_with_vehicle_keeps_the_constraint():
    rng = np.random.default_rng(4)
    cam = _camera()
    vm, pose = _car_pose(rng, MOUNTS["forward"], np.array([0.0, 1.3, -1.8]))
    c = make_correspondences(rng, cam, pose, 150, depth=(8.0, 30.0), noise_px=0.5)
    start = RSPose(pose.R, pose.t + 0.05, pose.v + [0.3, -0.2, 0.5], np.zeros(3))
    ref = refine_rs(start, c.x, c.X, c.s, focal_px=cam.focal_px, vehicle=vm, loss="huber")
    assert ref.success
    lam = vm.speed(ref.pose.v, ref.pose.w)
    np.testing.assert_allclose(ref.pose.v, vm.velocity(lam, ref.pose.w), atol=1e-12)
    assert abs(lam - 11.1) < 0.3
    with pytest.raises(ValueError):
        refine_rs(start, c.x, c.X, c.s, focal_px=cam.focal_px, vehicle=vm, motion="none")


def test_soft_constraint_recovers_truth_on_a_facade_and_adds_information():
    """The side-slip prior (slip_sigma_mps > 0) on a noise-free facade: the truth (which satisfies the
    constraint) is recovered to ~1e-8, the bound is regular (the free model's says not determined), and a
    truth that slips by 0.05 m/s is recovered within the slip."""
    cam = _camera()
    opts = dataclasses.replace(LocalizeConfig().options(), threshold_px=2.0)
    for slip in (0.0, 0.05):
        rng = np.random.default_rng(12)
        vm, truth = _car_pose(rng, MOUNTS["side90"], np.array([0.0, 1.2, -1.5]), rate=0.05)
        soft = VehicleMotion(vm.direction, vm.ins_origin_in_cam, slip_sigma_mps=0.1)
        truth = RSPose(truth.R, truth.t, truth.v + slip * np.array([0.0, 0.0, 1.0]), truth.w)
        c = make_correspondences(rng, cam, truth, 300, scene="plane", plane_depths=(10.0,), outlier_ratio=0.2)
        r = localize_frame("rs_refined", c.x, c.X, c.s, cam, cfg=opts, seed=3, vehicle=soft)
        assert r.status == "ok" and not r.bound.singular
        err = np.linalg.norm(so3_log(r.pose.R @ truth.R.T))
        if slip == 0.0:
            assert err < 1e-8
            np.testing.assert_allclose(r.pose.v, truth.v, atol=1e-5)
        else:
            # a facade does not see the slip (its null direction): the prior sets it to 0, so the
            # velocity is off by at most the slip and the pose by a fraction of a mrad
            assert err < 2e-3 and np.linalg.norm(r.pose.v - truth.v) < slip + 1e-4
    scan = cam.scanline_times(48)
    free = frame_bound(truth, c.x[c.is_inlier], c.X[c.is_inlier], c.s[c.is_inlier], cam.focal_px, scan,
                       motion="full", sigma_px=0.5)
    assert free.singular or free.dtheta_rad > LocalizeConfig().localizer.max_crb_dtheta_rad   # not determined
    with pytest.raises(ValueError):
        VehicleMotion(vm.direction, vm.ins_origin_in_cam, slip_sigma_mps=-1.0)
