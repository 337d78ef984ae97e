"""The P3P minimal solver and the numba global-shutter LO-RANSAC built on it."""

import numpy as np
import pytest

from rspose.geometry import random_rotation, rotation_angle
from rspose.gs import ransac_gs
from rspose.simulate import make_correspondences, paper_camera, random_pose
from rspose.solvers.p3p import MAX_SOLUTIONS, p3p

FOCAL = 1000.0


def p3p_instance(rng):
    """Random noise-free instance: Haar rotation, translation ~ N(0, 10^2), three points in
    front of the camera within a random field of view, depths spanning 0.2 to 200 m."""
    R = random_rotation(rng)
    t = rng.normal(scale=10.0, size=3)
    fov = rng.uniform(0.05, 1.5)
    depth = rng.uniform(1.0, 100.0) * rng.uniform(0.2, 2.0, 3)
    Xc = np.c_[rng.uniform(-fov, fov, (3, 2)), np.ones(3)] * depth[:, None]
    X = (Xc - t) @ R  # R^T (Xc - t)
    return Xc[:, :2] / Xc[:, 2:], X, R, t


def test_p3p_recovers_truth_and_every_solution_is_exact():
    """>= 99.9 % of 5,000 noise-free instances contain the truth to 1e-8; every solution
    reprojects its three points to ~1e-9 with positive depths and is a rotation."""
    rng = np.random.default_rng(0)
    n, hits, worst_reproj, worst_orth = 5000, 0, 0.0, 0.0
    counts = np.zeros(MAX_SOLUTIONS + 1, dtype=int)
    for _ in range(n):
        x, X, R, t = p3p_instance(rng)
        sols = p3p(x, X)
        counts[len(sols)] += 1
        best = np.inf
        tscale = max(1.0, np.abs(t).max())
        for Rq, tq in sols:
            Y = X @ Rq.T + tq
            assert np.all(Y[:, 2] > 0)
            worst_reproj = max(worst_reproj, np.abs(Y[:, :2] / Y[:, 2:] - x).max())
            worst_orth = max(worst_orth, np.abs(Rq.T @ Rq - np.eye(3)).max(), abs(np.linalg.det(Rq) - 1.0))
            best = min(best, max(np.abs(Rq - R).max(), np.abs(tq - t).max() / tscale))
        hits += best < 1e-8
    assert hits >= 0.999 * n, f"{hits}/{n}; solution counts {counts}"
    assert worst_reproj < 1e-9, worst_reproj
    assert worst_orth < 1e-9, worst_orth
    assert counts[0] == 0 and counts[MAX_SOLUTIONS] > 0  # the truth is always real; four solutions occur


def test_p3p_degenerate_and_malformed_input():
    rng = np.random.default_rng(1)
    x, X, _, _ = p3p_instance(rng)
    collinear = np.outer([1.0, 2.0, 3.5], [0.3, -0.2, 1.0]) + [0.0, 0.0, 5.0]
    assert p3p(x, collinear) == []
    assert p3p(x, np.array([X[0], X[0], X[2]])) == []             # coincident world points
    assert p3p(np.array([x[0], x[0], x[2]]), X) == []             # repeated rays
    assert p3p(x, np.zeros((3, 3))) == []
    with pytest.raises(ValueError, match="non-finite"):
        p3p(np.array([x[0], [np.nan, 0.0], x[2]]), X)


def _gs_instance(seed, n=400, outlier_ratio=0.5, noise_px=0.5):
    rng = np.random.default_rng(100 + seed)
    gt = random_pose(rng, speed_mps=(0.0, 0.0))
    return gt, make_correspondences(rng, paper_camera("top_to_bottom"), gt, n, depth=(5, 40),
                                    noise_px=noise_px, outlier_ratio=outlier_ratio)


def test_ransac_gs_recovers_inliers_and_agrees_with_pycolmap():
    """>= 95 of 100 seeded trials (50 % outliers, 0.5 px noise, general poses) recover the inlier
    set; the pose agrees with the pycolmap backend's within the noise (both near the truth)."""
    found, trials = 0, 100
    d_rot, d_centre = [], []
    for seed in range(trials):
        gt, c = _gs_instance(seed)
        r = ransac_gs(c.x, c.X, threshold_px=2.0, focal_px=FOCAL, seed=seed)
        if r.pose is None:
            continue
        recall = np.mean(r.inliers[c.is_inlier])
        precision = np.mean(c.is_inlier[r.inliers])
        found += recall >= 0.95 and precision >= 0.97
        assert r.n_iterations > 0 and r.n_hypotheses >= r.n_iterations
        if seed % 4 == 0:
            p = ransac_gs(c.x, c.X, threshold_px=2.0, focal_px=FOCAL, seed=seed, backend="pycolmap")
            assert p.pose is not None
            assert rotation_angle(r.pose.R @ gt.R.T) < 3e-3
            d_rot.append(rotation_angle(r.pose.R @ p.pose.R.T))
            d_centre.append(np.linalg.norm(r.pose.center(0.0) - p.pose.center(0.0)))
            assert np.mean(r.inliers != p.inliers) < 0.02
    assert found >= 95, f"{found}/{trials}"
    # 0.5 px noise, ~200 inliers at 5-40 m: both estimates scatter by ~1e-4 rad / ~5 mm.
    assert max(d_rot) < 3e-3 and np.median(d_rot) < 5e-4, d_rot
    assert max(d_centre) < 0.05 and np.median(d_centre) < 0.01, d_centre


def test_ransac_gs_exact_without_noise_and_seeded():
    gt, c = _gs_instance(7, n=300, outlier_ratio=0.3, noise_px=0.0)
    a = ransac_gs(c.x, c.X, threshold_px=1.0, focal_px=FOCAL, seed=3)
    b = ransac_gs(c.x, c.X, threshold_px=1.0, focal_px=FOCAL, seed=3)
    np.testing.assert_allclose(a.pose.R, gt.R, atol=1e-9)
    np.testing.assert_allclose(a.pose.t, gt.t, atol=1e-8 * max(1.0, np.abs(gt.t).max()))
    assert np.all(a.pose.v == 0) and np.all(a.pose.w == 0)
    assert np.array_equal(a.inliers, c.is_inlier)
    assert np.array_equal(a.inliers, b.inliers) and np.array_equal(a.pose.R, b.pose.R)
    assert a.n_iterations == b.n_iterations
    # All inliers: the adaptive stop ends the loop almost at once.
    gt1, c1 = _gs_instance(8, n=300, outlier_ratio=0.0, noise_px=0.5)
    r1 = ransac_gs(c1.x, c1.X, threshold_px=2.0, focal_px=FOCAL, seed=0)
    assert r1.n_iterations <= 20 and r1.n_inliers >= 295
    # The iteration cap is honoured.
    _, c2 = _gs_instance(9, n=300, outlier_ratio=0.9)
    assert ransac_gs(c2.x, c2.X, threshold_px=2.0, focal_px=FOCAL, max_iterations=50).n_iterations <= 50


def test_ransac_gs_degenerate_input_is_not_success():
    rng = np.random.default_rng(4)
    n = 100
    x = rng.uniform(-0.3, 0.3, (n, 2))
    X_line = np.outer(rng.uniform(1, 10, n), [0.3, 0.1, 1.0])
    X = rng.uniform(-5, 5, (n, 3)) + [0, 0, 20]
    for backend in ("numba", "pycolmap"):
        r = ransac_gs(x[:3], X[:3], threshold_px=2, focal_px=FOCAL, backend=backend)
        assert r.pose is None and r.inliers.shape == (3,) and not r.inliers.any()
    r = ransac_gs(x, X_line, threshold_px=2, focal_px=FOCAL)
    assert r.pose is None and not r.inliers.any()
    # Non-finite rows are ignored; fewer than 4 finite rows is a failure.
    xn = x.copy()
    xn[3:, 0] = np.nan
    r = ransac_gs(xn, X, threshold_px=2, focal_px=FOCAL)
    assert r.pose is None and not r.inliers.any()
    # Pure noise: random 2D-3D pairs must not give a confident pose.
    r = ransac_gs(x, X, threshold_px=1.0, focal_px=FOCAL, min_inliers=15)
    assert r.pose is None and not r.inliers.any()
    # min_inliers above the inlier count: no pose, all-False mask.
    _, c = _gs_instance(5, n=100, outlier_ratio=0.5)
    r = ransac_gs(c.x, c.X, threshold_px=2.0, focal_px=FOCAL, min_inliers=60)
    assert r.pose is None and not r.inliers.any()
    # NaN rows among good data: masked out, the rest found.
    xg = c.x.copy()
    xg[:5] = np.nan
    r = ransac_gs(xg, c.X, threshold_px=2.0, focal_px=FOCAL)
    assert r.pose is not None and not r.inliers[:5].any() and r.inliers[5:][c.is_inlier[5:]].mean() > 0.95
    with pytest.raises(ValueError, match="backend"):
        ransac_gs(c.x, c.X, threshold_px=2.0, focal_px=FOCAL, backend="opencv")


def test_ransac_gs_sprt_at_90_percent_outliers():
    """100 inliers of 1,000 (0.5 px): >= 95 of 100 seeded trials recover the inlier set with the
    SPRT (the previous rule, ``sprt=False``, recovers 100 of 100 on these data)."""
    found, trials = 0, 100
    for seed in range(trials):
        gt, c = _gs_instance(300 + seed, n=1000, outlier_ratio=0.9)
        r = ransac_gs(c.x, c.X, threshold_px=2.0, focal_px=FOCAL, seed=seed)
        if r.pose is None:
            continue
        found += np.mean(r.inliers[c.is_inlier]) >= 0.95 and np.mean(c.is_inlier[r.inliers]) >= 0.97
    assert found >= 95, f"{found}/{trials}"


@pytest.mark.parametrize("outlier_ratio", [0.5, 0.9])
def test_ransac_gs_sprt_keeps_noise_free_results_exact(outlier_ratio):
    """Noise-free: with and without the SPRT the truth is recovered to ~1e-8 and the inlier set exactly."""
    for k in range(5):
        gt, c = _gs_instance(400 + k, n=1000, outlier_ratio=outlier_ratio, noise_px=0.0)
        for sprt in (True, False):
            r = ransac_gs(c.x, c.X, threshold_px=1.0, focal_px=FOCAL, seed=k, sprt=sprt)
            np.testing.assert_allclose(r.pose.R, gt.R, atol=1e-9)
            np.testing.assert_allclose(r.pose.t, gt.t, atol=1e-8 * max(1.0, np.abs(gt.t).max()))
            assert np.array_equal(r.inliers, c.is_inlier)
