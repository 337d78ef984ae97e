"""The 5-point rolling-shutter solver and its m-point variant, PoseLib-style.

Noise-free instances must be recovered to ~1e-10, every solution must satisfy
the equations it was built from and be a proper rotation, degenerate input
must give an error or an empty result.
"""

import numpy as np
import pycolmap
import pytest

from rspose.simulate import make_correspondences, paper_camera, random_pose
from rspose.solvers import RSSolverInputError, rs5p, rs5p_batch, rs_mpoint
from rspose.solvers import _rs_kernel as K

DIRECTIONS = ["top_to_bottom", "left_to_right", "bottom_to_top", "right_to_left"]


def pose_error(est, gt):
    """Relative max-abs error over (R, t, v), scaled by the magnitudes of t and v."""
    return max(
        np.abs(est.R - gt.R).max(),
        np.abs(est.t - gt.t).max() / max(1.0, np.abs(gt.t).max()),
        np.abs(est.v - gt.v).max() / max(1.0, np.abs(gt.v).max()),
    )


def instances(n, seed, m=5):
    rng = np.random.default_rng(seed)
    for i in range(n):
        cam = paper_camera(DIRECTIONS[i % 4])
        gt = random_pose(rng, speed_mps=(0.0, 30.0))
        c = make_correspondences(rng, cam, gt, m, depth=(5.0, 60.0))
        yield c, gt


def test_noise_free_truth_among_solutions():
    errs, nsols = [], []
    for c, gt in instances(1200, seed=1):
        sols = rs5p(c.x, c.X, c.s)
        nsols.append(len(sols))
        errs.append(min((pose_error(p, gt) for p in sols), default=np.inf))
    errs = np.array(errs)
    assert np.mean(errs < 1e-6) >= 0.995, f"found in {np.mean(errs < 1e-6):.4f}"
    assert np.median(errs) <= 1e-10
    assert max(nsols) <= 8 and min(nsols) >= 1


def test_every_solution_satisfies_its_equations():
    A = np.empty((10, 15))
    n_checked = 0
    for c, gt in instances(300, seed=2):
        K.build_rows(c.x, c.X, c.s, A)
        A9 = A[:9]
        for p in rs5p(c.x, c.X, c.s):
            y = np.concatenate([p.R.ravel(), p.t, p.v])
            scale = np.abs(A9).max() * np.abs(y).max()
            assert np.abs(A9 @ y).max() <= 1e-8 * scale
            assert np.linalg.det(p.R) == pytest.approx(1.0, abs=1e-9)
            np.testing.assert_allclose(p.R @ p.R.T, np.eye(3), atol=1e-9)
            assert np.all(p.w == 0)
            n_checked += 1
    assert n_checked > 300


def test_the_left_out_equation_singles_out_the_truth():
    """The tenth equation is not used; on noise-free data only the true solution satisfies it."""
    A = np.empty((10, 15))
    for c, gt in instances(50, seed=3):
        K.build_rows(c.x, c.X, c.s, A)
        sols = rs5p(c.x, c.X, c.s)
        res = [abs(A[9] @ np.concatenate([p.R.ravel(), p.t, p.v])) for p in sols]
        best = sols[int(np.argmin(res))]
        assert pose_error(best, gt) < 1e-6


@pytest.mark.parametrize("m", [5, 6, 10, 50])
def test_mpoint_recovers_truth(m):
    errs = []
    for c, gt in instances(100, seed=10 + m, m=m):
        sols = rs_mpoint(c.x, c.X, c.s)
        errs.append(min((pose_error(p, gt) for p in sols), default=np.inf))
    assert np.mean(np.array(errs) < 1e-6) >= 0.99
    assert np.median(errs) < 1e-9


def test_batch_equals_single_calls():
    items = list(instances(64, seed=4))
    x = np.stack([c.x for c, _ in items])
    X = np.stack([c.X for c, _ in items])
    s = np.stack([c.s for c, _ in items])
    Rs, ts, vs, counts = rs5p_batch(x, X, s)
    for i, (c, _) in enumerate(items):
        sols = rs5p(c.x, c.X, c.s)
        assert counts[i] == len(sols)
        for j, p in enumerate(sols):
            np.testing.assert_allclose(Rs[i, j], p.R, atol=1e-12)
            np.testing.assert_allclose(ts[i, j], p.t, atol=1e-10)


def test_zero_velocity_agrees_with_global_shutter_pnp():
    rng = np.random.default_rng(5)
    cam = paper_camera("top_to_bottom")
    for _ in range(20):
        gt = random_pose(rng, speed_mps=(0.0, 0.0))
        c = make_correspondences(rng, cam, gt, 5, depth=(5.0, 60.0))
        c_gs = make_correspondences(rng, cam, gt, 50, depth=(5.0, 60.0))
        # Global-shutter PnP (pycolmap P3P + refinement) on noise-free data of the same pose.
        pc = pycolmap.Camera(model="SIMPLE_PINHOLE", width=1000, height=1000, params=[1000.0, 0.0, 0.0])
        res = pycolmap.estimate_and_refine_absolute_pose(1000.0 * c_gs.x, c_gs.X, pc)
        R_gs = res["cam_from_world"].rotation.matrix()
        t_gs = np.asarray(res["cam_from_world"].translation)
        sols = rs5p(c.x, c.X, c.s)
        best = min(sols, key=lambda p: np.abs(p.R - R_gs).max())
        np.testing.assert_allclose(best.R, R_gs, atol=1e-7)
        np.testing.assert_allclose(best.t, t_gs, atol=1e-6 * max(1, np.abs(t_gs).max()))
        assert np.linalg.norm(best.v) < 1e-6


def test_malformed_input_raises_clear_errors():
    c, _ = next(instances(1, seed=6))
    with pytest.raises(RSSolverInputError, match="exactly 5"):
        rs5p(np.r_[c.x, c.x[:1]], np.r_[c.X, c.X[:1]], np.r_[c.s, c.s[:1]])
    with pytest.raises(RSSolverInputError, match="at least 5"):
        rs5p(c.x[:4], c.X[:4], c.s[:4])
    with pytest.raises(RSSolverInputError, match="at least 5"):
        rs_mpoint(c.x[:4], c.X[:4], c.s[:4])
    x = c.x.copy()
    x[2, 0] = np.nan
    with pytest.raises(RSSolverInputError, match="non-finite"):
        rs5p(x, c.X, c.s)
    with pytest.raises(RSSolverInputError, match="readout time 0"):
        rs5p(c.x, c.X, np.zeros(5))
    with pytest.raises(RSSolverInputError, match="shape"):
        rs5p(c.X, c.X, c.s)


def test_degenerate_geometry_gives_empty_result():
    c, _ = next(instances(1, seed=7))
    # Collinear world points.
    X = np.outer(np.linspace(1, 5, 5), [1.0, 2.0, 10.0]) + [0.0, 0.0, 5.0]
    assert rs5p(c.x, X, c.s) == []
    assert rs_mpoint(c.x, X, c.s) == []
    # A duplicated correspondence.
    x, Xd, s = c.x.copy(), c.X.copy(), c.s.copy()
    x[4], Xd[4], s[4] = x[3], Xd[3], s[3]
    assert rs5p(x, Xd, s) == []
    # All points at the same time: velocity unobservable (rank-deficient t/v block).
    assert rs5p(c.x, c.X, np.full(5, 0.01)) == []
