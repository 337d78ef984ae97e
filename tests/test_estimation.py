"""RANSAC, refinement, the GS baseline, error measures and localize_frame."""

import numpy as np
import pytest

from rspose.camera import RollingShutterCamera
from rspose.geometry import rotation_angle, so3_exp, so3_log
from rspose.gs import ransac_gs
from rspose.localize import localize_frame
from rspose.metrics import rspose_errors, scanline_errors, speed_error_kmh
from rspose.model import RSPose
from rspose.ransac import ransac_rs
from rspose.refine import jacobian, jacobian_numpy, refine_rs, residuals
from rspose.simulate import make_correspondences, paper_camera

FOCAL = 1000.0


def street_pose(rng, speed=6.9, w=0.0):
    """The paper's synthetic protocol: small random pose, given speed, random direction of w."""
    v = rng.normal(size=3)
    v *= speed / np.linalg.norm(v)
    wv = rng.normal(size=3)
    wv *= w / np.linalg.norm(wv)
    return RSPose(so3_exp(rng.uniform(-0.01, 0.01, 3)), rng.uniform(0, 1, 3), v, wv)


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    cam = paper_camera("left_to_right")
    gt = street_pose(rng, 10.0, 1.0)
    c = make_correspondences(rng, cam, gt, 50, depth=(5, 40))
    R0 = gt.R
    p = np.r_[0.01, -0.02, 0.015, gt.t + 0.1, gt.v - 0.3, gt.w + 0.2]
    J = jacobian(p, R0, c.x, c.X, c.s, FOCAL)
    np.testing.assert_allclose(J, jacobian_numpy(p, R0, c.x, c.X, c.s, FOCAL), atol=1e-9)
    h = 1e-6
    Jfd = np.empty_like(J)
    for k in range(12):
        dp = np.zeros(12)
        dp[k] = h
        Jfd[:, k] = (residuals(p + dp, R0, c.x, c.X, c.s, FOCAL) - residuals(p - dp, R0, c.x, c.X, c.s, FOCAL)) / (2 * h)
    np.testing.assert_allclose(J, Jfd, rtol=1e-5, atol=1e-4 * np.abs(J).max())


@pytest.mark.parametrize("direction", ["top_to_bottom", "left_to_right"])
def test_refinement_recovers_full_motion_noise_free(direction):
    rng = np.random.default_rng(1)
    cam = paper_camera(direction)
    for _ in range(5):
        gt = street_pose(rng, 12.0, 1.5)
        c = make_correspondences(rng, cam, gt, 300, depth=(5, 40))
        start = RSPose(so3_exp([0.003, -0.002, 0.001]) @ gt.R, gt.t + 0.05, gt.v * 0.8, np.zeros(3))
        r = refine_rs(start, c.x, c.X, c.s, focal_px=FOCAL)
        assert r.success
        np.testing.assert_allclose(r.pose.R, gt.R, atol=1e-9)
        np.testing.assert_allclose(r.pose.t, gt.t, atol=1e-8)
        np.testing.assert_allclose(r.pose.v, gt.v, atol=1e-6)
        np.testing.assert_allclose(r.pose.w, gt.w, atol=1e-6)


def test_refinement_modes_and_robust_loss():
    rng = np.random.default_rng(2)
    cam = paper_camera("top_to_bottom")
    gt = street_pose(rng, 8.0, 0.0)
    c = make_correspondences(rng, cam, gt, 200, depth=(5, 40), noise_px=0.5, outlier_ratio=0.1)
    start = RSPose(gt.R, gt.t + 0.02, gt.v)
    lin = refine_rs(start, c.x, c.X, c.s, focal_px=FOCAL, motion="linear")
    assert np.all(lin.pose.w == 0)
    rob = refine_rs(start, c.x, c.X, c.s, focal_px=FOCAL, loss="huber", loss_scale_px=1.0)
    plain = refine_rs(start, c.x, c.X, c.s, focal_px=FOCAL)
    st = cam.scanline_times()
    # With 10 % outliers in the set the robust loss is clearly closer to the truth.
    assert rspose_errors(rob.pose, gt, st)[1] < 0.5 * rspose_errors(plain.pose, gt, st)[1]
    gsr = refine_rs(start, c.x, c.X, c.s, focal_px=FOCAL, motion="none")
    assert np.all(gsr.pose.v == start.v) and np.all(gsr.pose.w == 0)
    with pytest.raises(ValueError, match="motion"):
        refine_rs(start, c.x, c.X, c.s, focal_px=FOCAL, motion="bogus")
    few = refine_rs(start, c.x[:3], c.X[:3], c.s[:3], focal_px=FOCAL)
    assert not few.success


def test_ransac_finds_inliers_with_half_outliers():
    """>= 99 % of seeded trials (50 % outliers, 0.5 px noise) recover the inlier set."""
    found = 0
    trials = 100
    for seed in range(trials):
        rng = np.random.default_rng(100 + seed)
        cam = paper_camera(["top_to_bottom", "left_to_right"][seed % 2])
        gt = street_pose(rng, rng.uniform(0, 15), 0.0)
        c = make_correspondences(rng, cam, gt, 400, depth=(5, 40), noise_px=0.5, outlier_ratio=0.5)
        r = ransac_rs(c.x, c.X, c.s, threshold_px=2.0, focal_px=FOCAL, seed=seed)
        if r.pose is None:
            continue
        recall = np.mean(r.inliers[c.is_inlier])
        precision = np.mean(c.is_inlier[r.inliers])
        found += recall >= 0.95 and precision >= 0.97
    assert found >= 0.99 * trials, f"{found}/{trials}"


def test_ransac_sprt_at_high_outlier_ratios():
    """1,000 matches, 0.5 px: >= 95 of 100 seeded trials recover the inlier set with the SPRT at 75 %
    outliers (the previous rule also recovers 100 of 100). At 90 % outliers the 5-point sampler
    cannot: an all-inlier sample has probability 1e-5, so 10,000 iterations find one in ~10 % of
    the trials with or without the SPRT (0 of 10 measured; the P3P test is in test_p3p.py)."""
    found = 0
    trials = 100
    for seed in range(trials):
        rng = np.random.default_rng(500 + seed)
        cam = paper_camera(["top_to_bottom", "left_to_right"][seed % 2])
        gt = street_pose(rng, rng.uniform(0, 15), 0.0)
        c = make_correspondences(rng, cam, gt, 1000, depth=(5, 40), noise_px=0.5, outlier_ratio=0.75)
        r = ransac_rs(c.x, c.X, c.s, threshold_px=2.0, focal_px=FOCAL, seed=seed)
        if r.pose is None:
            continue
        found += np.mean(r.inliers[c.is_inlier]) >= 0.95 and np.mean(c.is_inlier[r.inliers]) >= 0.97
    assert found >= 95, f"{found}/{trials}"


def test_ransac_sprt_keeps_noise_free_results_exact():
    """Noise-free, 50 % outliers: with and without the SPRT the truth is recovered to ~1e-8."""
    rng = np.random.default_rng(31)
    for k in range(4):
        cam = paper_camera(["top_to_bottom", "left_to_right"][k % 2])
        gt = street_pose(rng, 10.0, 0.0)
        c = make_correspondences(rng, cam, gt, 1000, depth=(5, 40), noise_px=0.0, outlier_ratio=0.5)
        for sprt in (True, False):
            r = ransac_rs(c.x, c.X, c.s, threshold_px=1.0, focal_px=FOCAL, seed=k, sprt=sprt)
            np.testing.assert_allclose(r.pose.R, gt.R, atol=1e-9)
            np.testing.assert_allclose(r.pose.t, gt.t, atol=1e-8 * max(1.0, np.abs(gt.t).max()))
            np.testing.assert_allclose(r.pose.v, gt.v, atol=1e-6 * max(1.0, np.abs(gt.v).max()))
            assert np.array_equal(r.inliers, c.is_inlier)


def test_sprt_rejection_rates():
    """The SPRT of the scoring (A = 100): the true model of data with inlier ratio eps is rejected
    in <= ~1/A of random point orders, a wrong model after a few tens of points."""
    from rspose.ransac import SPRT_A, _score_sprt, _sprt_design

    rng = np.random.default_rng(8)
    cam = paper_camera("top_to_bottom")
    gt = street_pose(rng, 6.9, 0.0)
    c = make_correspondences(rng, cam, gt, 1000, depth=(5, 40), noise_px=0.5, outlier_ratio=0.9)
    thr2 = (2.0 / FOCAL) ** 2
    n_in = int(c.is_inlier.sum())
    use, log_in, log_out = _sprt_design(n_in, 1000, 0.01)    # eps = the true inlier ratio, delta = 0.01
    assert use and log_in < 0 < log_out
    wrong = RSPose(so3_exp([0.0, 0.02, 0.0]) @ gt.R, gt.t, gt.v)
    rejected, scored = 0, []
    for _ in range(2000):
        p = rng.permutation(1000)
        x, X, s = c.x[p].copy(), c.X[p].copy(), c.s[p].copy()
        cnt, _, _, _ = _score_sprt(x, X, s, gt.R, gt.t, gt.v, thr2, 0, True, log_in, log_out, np.log(SPRT_A))
        rejected += cnt < 0
        cnt, _, n_sc, _ = _score_sprt(x, X, s, wrong.R, wrong.t, wrong.v, thr2, 0, True, log_in, log_out,
                                      np.log(SPRT_A))
        assert cnt < 0
        scored.append(n_sc)
    assert rejected / 2000 <= 1.5 / SPRT_A, rejected
    assert np.median(scored) < 60, np.median(scored)


def test_ransac_is_seeded_and_reports():
    rng = np.random.default_rng(3)
    cam = paper_camera("top_to_bottom")
    gt = street_pose(rng)
    c = make_correspondences(rng, cam, gt, 300, noise_px=0.5, outlier_ratio=0.3)
    a = ransac_rs(c.x, c.X, c.s, threshold_px=2.0, focal_px=FOCAL, seed=7)
    b = ransac_rs(c.x, c.X, c.s, threshold_px=2.0, focal_px=FOCAL, seed=7)
    assert np.array_equal(a.inliers, b.inliers) and np.allclose(a.pose.R, b.pose.R)
    assert 0 < a.n_iterations < 10000 and a.runtime_s > 0 and a.n_hypotheses >= a.n_iterations


def test_ransac_degenerate_input_is_not_success():
    rng = np.random.default_rng(4)
    n = 100
    x = rng.uniform(-0.3, 0.3, (n, 2))
    X_line = np.outer(rng.uniform(1, 10, n), [0.3, 0.1, 1.0])
    s = rng.uniform(0, 0.07, n)
    assert ransac_rs(x, X_line, s, threshold_px=2, focal_px=FOCAL).pose is None
    assert ransac_rs(x[:4], X_line[:4], s[:4], threshold_px=2, focal_px=FOCAL).pose is None
    X = rng.uniform(-5, 5, (n, 3)) + [0, 0, 20]
    assert ransac_rs(x, X, np.zeros(n), threshold_px=2, focal_px=FOCAL).pose is None
    # Pure noise: random 2D-3D pairs must not give a confident pose.
    r = ransac_rs(x, X, s, threshold_px=1.0, focal_px=FOCAL, min_inliers=15)
    assert r.pose is None or r.n_inliers < 15


def test_gs_baseline_exact_without_motion():
    rng = np.random.default_rng(5)
    cam = paper_camera("top_to_bottom")
    gt = street_pose(rng, 0.0)
    c = make_correspondences(rng, cam, gt, 200, noise_px=0.0, outlier_ratio=0.3)
    r = ransac_gs(c.x, c.X, threshold_px=1.0, focal_px=FOCAL, seed=1)
    np.testing.assert_allclose(r.pose.R, gt.R, atol=1e-8)
    assert np.array_equal(r.inliers, c.is_inlier)


def test_scanline_errors_definition():
    s = np.linspace(0, 0.072, 100)
    gt_static = RSPose(np.eye(3), [0, 0, 0])
    est = RSPose(so3_exp([0, 0, 0.001]), [0, 0, 0])
    R, t = gt_static.cam_from_world(s)
    dth, dt = scanline_errors(est, R, t, s)
    assert dth == pytest.approx(0.001, rel=1e-9)
    assert dt == pytest.approx(0.0, abs=1e-12)
    gt = RSPose(np.eye(3), [0, 0, 0], [10.0, 0, 0], [0, 0, 0])
    # A velocity error of 1 m/s moves the centre by s m: mean over s is 0.036 m.
    est2 = RSPose(np.eye(3), [0, 0, 0], [11.0, 0, 0])
    assert rspose_errors(est2, gt, s)[1] == pytest.approx(0.036, rel=1e-9)
    assert speed_error_kmh(est2, 10.0) == pytest.approx(3.6)


def test_scanline_errors_match_a_direct_evaluation_with_angular_velocity():
    """The numba error kernel equals Eq. 10/11 evaluated with matrix products and so3_log."""
    rng = np.random.default_rng(11)
    s = np.linspace(0, 0.072, 257)
    for _ in range(20):
        gt = RSPose(so3_exp(rng.normal(0, 1, 3)), rng.normal(0, 5, 3), rng.normal(0, 10, 3), rng.normal(0, 2, 3))
        est = RSPose(so3_exp(rng.normal(0, 0.01, 3)) @ gt.R, gt.t + rng.normal(0, 0.1, 3),
                     gt.v + rng.normal(0, 1, 3), gt.w + rng.normal(0, 0.5, 3))
        R, t = gt.cam_from_world(s)
        Re, te = est.cam_from_world(s)
        ang = np.linalg.norm(so3_log(R @ np.swapaxes(Re, 1, 2)), axis=1).mean()
        cen = np.linalg.norm(np.einsum("nji,nj->ni", R, t) - np.einsum("nji,nj->ni", Re, te), axis=1).mean()
        dth, dt = scanline_errors(est, R, t, s)
        assert dth == pytest.approx(ang, rel=1e-10, abs=1e-15)
        assert dt == pytest.approx(cen, rel=1e-10, abs=1e-15)


def test_numba_lm_refinement_matches_scipy():
    """The numba Levenberg-Marquardt (linear loss) reaches scipy's least-squares minimum."""
    rng = np.random.default_rng(21)
    cam = paper_camera("top_to_bottom")
    for motion in ("full", "linear", "none"):
        for _ in range(5):
            gt = street_pose(rng, 10.0, 0.8 if motion == "full" else 0.0)
            c = make_correspondences(rng, cam, gt, 400, noise_px=0.5, outlier_ratio=0.0)
            init = RSPose(so3_exp(rng.normal(0, 0.003, 3)) @ gt.R, gt.t + rng.normal(0, 0.05, 3),
                          gt.v + rng.normal(0, 0.5, 3), gt.w)
            a = refine_rs(init, c.x, c.X, c.s, focal_px=FOCAL, motion=motion, solver="scipy")
            b = refine_rs(init, c.x, c.X, c.s, focal_px=FOCAL, motion=motion, solver="numba")
            assert b.success and b.final_cost <= a.final_cost * (1 + 1e-9)
            np.testing.assert_allclose(b.pose.R, a.pose.R, atol=1e-9)
            np.testing.assert_allclose(b.pose.t, a.pose.t, atol=1e-7)
            np.testing.assert_allclose(b.pose.v, a.pose.v, atol=1e-5)
            if motion != "full":   # the fixed parameters stay fixed
                np.testing.assert_array_equal(b.pose.w, init.w)
    with pytest.raises(ValueError):
        refine_rs(init, c.x, c.X, c.s, focal_px=FOCAL, loss="huber", solver="numba")


def test_rotation_angle_is_accurate_near_zero_and_pi():
    for th in (1e-12, 1e-7, 0.3, 3.0, np.pi - 1e-6):
        axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
        assert rotation_angle(so3_exp(th * axis)) == pytest.approx(th, rel=1e-9)


def test_localize_frame_methods_and_statuses():
    rng = np.random.default_rng(6)
    cam = paper_camera("left_to_right")
    gt = street_pose(rng, 12.0, 0.3)
    c = make_correspondences(rng, cam, gt, 600, depth=(5, 40), noise_px=0.5, outlier_ratio=0.3)
    st = cam.scanline_times()
    errs = {}
    for m in ("rs", "rs_refined", "gs_refined"):
        r = localize_frame(m, c.x, c.X, c.s, cam, seed=1)
        assert r.ok and not r.gs_model and r.pose is not None
        errs[m] = rspose_errors(r.pose, gt, st)
    assert errs["rs_refined"][0] < errs["rs"][0] and errs["rs_refined"][1] < errs["rs"][1]
    assert errs["rs_refined"][1] < 0.02
    few = localize_frame("rs", c.x[:19], c.X[:19], c.s[:19], cam)
    assert few.status == "too_few_matches" and few.pose is None and few.n_inliers == 0
    with pytest.raises(ValueError, match="unknown method"):
        localize_frame("p4p", c.x, c.X, c.s, cam)
    # Global shutter: every method is P3P + R, t refinement.
    gs_cam = RollingShutterCamera.create("SIMPLE_PINHOLE", 1000, 1000, [1000, 500, 500], 0.0)
    gt0 = street_pose(rng, 0.0)
    c0 = make_correspondences(rng, gs_cam, gt0, 300, noise_px=0.3, outlier_ratio=0.2)
    r0 = localize_frame("rs_refined", c0.x, c0.X, c0.s, gs_cam)
    assert r0.ok and r0.gs_model and np.all(r0.pose.v == 0) and np.all(r0.pose.w == 0)
    assert rspose_errors(r0.pose, gt0, np.zeros(1))[0] < 1e-3


def test_localize_frame_reuses_a_ransac_result():
    rng = np.random.default_rng(8)
    cam = paper_camera("top_to_bottom")
    gt = street_pose(rng, 10.0, 0.2)
    c = make_correspondences(rng, cam, gt, 400, depth=(5, 40), noise_px=0.5, outlier_ratio=0.2)
    rs = localize_frame("rs", c.x, c.X, c.s, cam, seed=3)
    shared = localize_frame("rs_refined", c.x, c.X, c.s, cam, seed=99, ransac=rs.ransac)
    fresh = localize_frame("rs_refined", c.x, c.X, c.s, cam, seed=3)
    assert shared.ransac is rs.ransac
    np.testing.assert_allclose(shared.pose.R, fresh.pose.R, atol=1e-9)
    np.testing.assert_allclose(shared.pose.v, fresh.pose.v, atol=1e-6)
    assert shared.runtime_s >= rs.ransac.runtime_s


# (frame, method, sprt) -> (iterations, hypotheses, inliers, t[0]) recorded with the two separate RANSAC loops
# that the shared driver rspose.ransac.lo_ransac replaced (commit 60db079); the driver must reproduce them.
RECORDED_RUNS = {
    (1, "rs", True): (375, 1330, 27, 10.57555475106), (1, "rs", False): (371, 1318, 27, 10.57555475106),
    (1, "gs", True): (1000, 1431, 10, 10.177724949917), (1, "gs", False): (1000, 1431, 10, 10.177724949917),
    (2, "rs", True): (26, 94, 150, 3.667548122709), (2, "gs", True): (1000, 1479, 37, 3.511623781308),
    (5, "rs", True): (220, 786, 500, -2.577520855666), (5, "rs", False): (218, 782, 500, -2.577520855666),
    (5, "gs", True): (1000, 1410, 86, -1.625286668179),
}


@pytest.mark.parametrize("frame", [1, 2, 5])
def test_shared_driver_reproduces_the_recorded_runs(frame):
    from rspose.simulate import random_pose

    rng = np.random.default_rng(1000 + frame)
    cam = paper_camera(("top_to_bottom", "left_to_right")[frame % 2])
    gt = random_pose(rng, speed_mps=(0.0, 30.0))
    n = int(rng.choice([60, 200, 1000]))
    outl = float(rng.choice([0.0, 0.25, 0.5, 0.75, 0.9]))
    c = make_correspondences(rng, cam, gt, n, depth=(5.0, 60.0), noise_px=0.5, outlier_ratio=outl)
    for (f, method, sprt), (iters, hyps, inl, t0) in RECORDED_RUNS.items():
        if f != frame:
            continue
        if method == "rs":
            r = ransac_rs(c.x, c.X, c.s, threshold_px=2.0, focal_px=cam.focal_px, seed=f, sprt=sprt,
                          max_iterations=1000)
        else:
            r = ransac_gs(c.x, c.X, threshold_px=2.0, focal_px=cam.focal_px, seed=f, sprt=sprt, max_iterations=1000)
        assert (r.n_iterations, r.n_hypotheses, r.n_inliers) == (iters, hyps, inl), (f, method, sprt)
        assert r.pose.t[0] == pytest.approx(t0, abs=1e-9)
