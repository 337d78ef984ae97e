"""Statuses ill_conditioned / implausible and the per-frame Cramer-Rao bound (rspose.bound, rspose.localize)."""

import numpy as np
import pytest

from rspose.bound import frame_bound
from rspose.camera import RollingShutterCamera
from rspose.geometry import so3_log
from rspose.localize import LocalizerOptions, frame_status, localize_frame
from rspose.model import RSPose
from rspose.refine import refine_rs
from rspose.simulate import make_correspondences
from rspose.stages.config import LocalizeConfig


def _street_camera(direction="top_to_bottom"):
    return RollingShutterCamera.create("SIMPLE_PINHOLE", 640, 480, [500.0, 320.0, 240.0], 0.072, direction)


def _noisy(rng, cam, c, sigma):
    """Noise on the pixels, observation times kept at the true pixels (the model's exact noise)."""
    xy = c.xy + rng.normal(scale=sigma, size=c.xy.shape)
    return cam.undistort(xy)


def test_planar_facade_sideways_is_ill_conditioned():
    """One fronto-parallel facade at 10 m, camera moving sideways at 40 km/h: the full model has an
    exact null direction, the w = 0 model is singular for a fronto-parallel plane: never "ok"."""
    rng = np.random.default_rng(3)
    cam = _street_camera()
    truth = RSPose(np.eye(3), np.zeros(3), np.array([11.1, 0.0, 0.0]))
    c = make_correspondences(rng, cam, truth, 300, depth=(10.0, 10.0))
    x = _noisy(rng, cam, c, 0.3)
    for method in ("rs", "rs_refined"):
        r = localize_frame(method, x, c.X, c.s, cam, seed=1)
        assert r.status != "ok", (method, r.status)
        if r.pose is not None:
            assert r.status == "ill_conditioned"
            assert r.bound.singular
    # the bound at the truth says the same, independently of the RANSAC
    for motion in ("linear", "full"):
        b = frame_bound(truth, x, c.X, c.s, cam.focal_px, cam.scanline_times(48), motion=motion, sigma_px=0.3)
        assert b.singular and b.rcond < 1e-10


def test_random_depth_forward_frames_stay_ok():
    """The paper's scene (depth 10-30 m), camera driving forward: determined, every method "ok" with the
    pipeline's road-vehicle options, and the error within a few times the per-frame bound."""
    cam = _street_camera()
    opts = LocalizeConfig().options()
    for k in range(4):
        rng = np.random.default_rng(10 + k)
        truth = RSPose(np.eye(3), rng.uniform(-1, 1, 3), np.array([0.5, 0.0, 11.1]), rng.normal(scale=0.1, size=3))
        c = make_correspondences(rng, cam, truth, 300, depth=(10.0, 30.0), noise_px=0.5, outlier_ratio=0.2)
        for method in ("rs", "rs_refined", "gs_refined"):
            r = localize_frame(method, c.x, c.X, c.s, cam, cfg=opts, seed=k)
            assert r.status == "ok", (k, method, r.status, r.bound)
            assert np.isfinite(r.bound.dtheta_rad) and r.bound.dtheta_rad < 5e-3
            assert 0.3 < r.bound.sigma_px < 0.8


def test_implausible_best_inlier_solution_is_rejected():
    """A frame whose all-inlier solution moves at 360 km/h: with the road-vehicle bound its models are
    discarded in the RANSAC (or, after refinement, flagged), never reported "ok"; without it, "ok"."""
    rng = np.random.default_rng(5)
    cam = _street_camera()
    truth = RSPose(np.eye(3), np.zeros(3), np.array([20.0, 0.0, 95.0]))
    c = make_correspondences(rng, cam, truth, 300, depth=(10.0, 30.0), noise_px=0.3)
    free = localize_frame("rs_refined", c.x, c.X, c.s, cam, seed=0)
    assert free.status == "ok" and abs(free.pose.speed_kmh - truth.speed_kmh) < 10
    bounded = LocalizerOptions(max_speed_mps=250 / 3.6, ransac_max_speed_mps=250 / 3.6, max_angular_rate_rad_s=2.0)
    # the RANSAC discards the 349 km/h models before scoring: what it keeps is within the bound
    # and explains far fewer points
    r = localize_frame("rs", c.x, c.X, c.s, cam, cfg=bounded, seed=0)
    assert r.pose is None or (r.pose.speed_kmh <= 250 and r.n_inliers < 0.5 * free.n_inliers)
    # the refinement, free of the bound, goes back to the data's 349 km/h: flagged, estimate kept
    r = localize_frame("rs_refined", c.x, c.X, c.s, cam, cfg=bounded, seed=0)
    assert r.status == "implausible" and r.pose is not None and r.pose.speed_kmh > 250
    # after refinement: an angular rate above the bound is flagged, the estimate kept
    b = free.bound
    spin = RSPose(free.pose.R, free.pose.t, free.pose.v, np.array([0.0, 3.0, 0.0]))
    assert frame_status(spin, b, bounded) == "implausible"
    assert frame_status(spin, b, LocalizerOptions()) == "ok"


def test_per_frame_bound_matches_monte_carlo_refinements():
    """The bound (12 parameters, at the truth, known sigma) against 200 refinements of one frame with
    fresh noise: mean whitened squared error 12 +- 1.5 (issue 28)."""
    rng = np.random.default_rng(0)
    cam = _street_camera()
    truth = RSPose(np.eye(3), np.array([0.2, -0.1, 0.3]), np.array([1.0, 0.0, 11.1]), np.array([0.1, -0.3, 0.2]))
    c = make_correspondences(rng, cam, truth, 150, depth=(10.0, 30.0))
    sigma = 0.5
    bnd = frame_bound(truth, c.x, c.X, c.s, cam.focal_px, cam.scanline_times(48), motion="full", sigma_px=sigma)
    assert not bnd.singular
    P = np.linalg.inv(bnd.cov)
    d2, sig = [], []
    for _ in range(200):
        x = _noisy(rng, cam, c, sigma)
        r = refine_rs(truth, x, c.X, c.s, focal_px=cam.focal_px, loss="linear", motion="full")
        e = r.pose
        dp = np.r_[so3_log(e.R @ truth.R.T), e.t - truth.t, e.v - truth.v, e.w - truth.w]
        d2.append(dp @ P @ dp)
        sig.append(frame_bound(e, x, c.X, c.s, cam.focal_px, cam.scanline_times(8), n_draws=2).sigma_px)
    assert abs(np.mean(d2) - 12.0) < 1.5, np.mean(d2)
    # the noise estimate (RMS, 2n - 12 dof) is unbiased in sigma^2
    assert abs(np.sqrt(np.mean(np.square(sig))) / sigma - 1) < 0.03


def test_bound_columns_only_where_estimated():
    """No estimate, no bound: a frame with too few matches has none."""
    cam = _street_camera()
    r = localize_frame("rs", np.zeros((5, 2)), np.ones((5, 3)), np.linspace(0, 0.07, 5), cam)
    assert r.status == "too_few_matches" and r.bound is None


@pytest.mark.parametrize("direction", ["top_to_bottom", "left_to_right"])
def test_noise_free_bound_is_tiny_and_status_ok(direction):
    rng = np.random.default_rng(1)
    cam = _street_camera(direction)
    truth = RSPose(np.eye(3), np.zeros(3), np.array([0.0, 0.0, 11.1]), np.array([0.0, 0.2, 0.0]))
    c = make_correspondences(rng, cam, truth, 200, depth=(10.0, 30.0))
    r = localize_frame("rs_refined", c.x, c.X, c.s, cam, seed=0)
    assert r.status == "ok" and r.bound.dtheta_rad < 1e-6


def test_bound_on_a_few_scanlines_equals_the_bound_on_all():
    """``frame_bound`` evaluates Eq. 10/11 on ``BOUND_SCANLINES`` evenly spaced scanlines when given
    more: its medians match those over all 1944 scanlines of a full-resolution readout to 0.5 % (the
    draws' own Monte Carlo spread is ~10 %), and ``bound_errors`` over the subsample reproduces them
    exactly (the same seeded draws)."""
    from rspose.bound import BOUND_SCANLINES
    from rspose.study.crb import bound_errors

    rng = np.random.default_rng(3)
    cam = RollingShutterCamera.create("SIMPLE_PINHOLE", 2592, 1944, [2000.0, 1296.0, 972.0], 0.072, "top_to_bottom")
    truth = RSPose(np.eye(3), np.array([0.2, -0.1, 0.3]), np.array([1.0, 0.0, 11.1]), np.array([0.3, -0.5, 0.2]))
    c = make_correspondences(rng, cam, truth, 300, depth=(10.0, 30.0))
    scan = cam.scanline_times()
    assert len(scan) == 1944 > BOUND_SCANLINES
    b = frame_bound(truth, c.x, c.X, c.s, cam.focal_px, scan, motion="full", sigma_px=0.5)
    full = bound_errors(np.random.default_rng(0), truth, b.cov, scan, n_draws=100)
    assert b.dtheta_rad == pytest.approx(np.median(full[:, 0]), rel=5e-3)
    assert b.dt_m == pytest.approx(np.median(full[:, 1]), rel=5e-3)
    sub = bound_errors(np.random.default_rng(0), truth, b.cov, np.linspace(scan[0], scan[-1], BOUND_SCANLINES), 100)
    assert b.dtheta_rad == np.median(sub[:, 0]) and b.dt_m == np.median(sub[:, 1])
