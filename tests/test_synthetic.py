"""Synthetic study (issue 3): the accuracy limit against Monte Carlo, and `make synthetic-quick` end to end."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rspose.geometry import so3_log
from rspose.metrics import rspose_errors
from rspose.model import RSPose
from rspose.geometry import so3_exp
from rspose.refine import refine_rs
from rspose.simulate import make_correspondences, paper_camera
from rspose.study import METHODS
from rspose.study.config import load_config
from rspose.study.crb import bound_errors, crb_covariance, fisher_information, perturb
from rspose.study.protocol import sweep_points

ROOT = Path(__file__).resolve().parents[1]
FOCAL = 1000.0


def _noise_only_problem(seed=3, n=300, speed=6.9, w=0.8):
    """Exact RS correspondences (times of the true pixels) of a paper-like pose."""
    rng = np.random.default_rng(seed)
    cam = paper_camera("top_to_bottom")
    u = rng.standard_normal(3)
    gt = RSPose(so3_exp(rng.uniform(-0.01, 0.01, 3)), rng.uniform(0, 1, 3), [speed, 0, 0], w * u / np.linalg.norm(u))
    c = make_correspondences(rng, cam, gt, n, depth=(10, 30))
    return rng, cam, gt, c


def test_crb_matches_refinement_covariance_and_medians():
    """200 noise-only trials: the refinement's parameter errors are N(0, CRB) within sampling error."""
    sigma = 0.5
    rng, cam, gt, c = _noise_only_problem()
    cov = crb_covariance(gt, c.x, c.X, c.s, FOCAL, sigma)
    L = np.linalg.cholesky(cov)
    scan_s = cam.scanline_times()
    n_trials = 200
    z, errs = np.empty((n_trials, 12)), np.empty((n_trials, 2))
    for k in range(n_trials):
        x = cam.undistort(c.xy + rng.normal(scale=sigma, size=c.xy.shape))  # noise on the pixels only
        ref = refine_rs(gt, x, c.X, c.s, focal_px=FOCAL)
        assert ref.success
        p = ref.pose
        dp = np.r_[so3_log(p.R @ gt.R.T), p.t - gt.t, p.v - gt.v, p.w - gt.w]
        z[k] = np.linalg.solve(L, dp)
        errs[k] = rspose_errors(p, gt, scan_s)
    # Whitened errors: E|z|^2 = 12, sd of the mean sqrt(24 / 200) = 0.35.
    m2 = float(np.mean(np.sum(z**2, axis=1)))
    assert abs(m2 - 12.0) < 4 * np.sqrt(24 / n_trials), m2
    # Whitened covariance ~ I: eigenvalues inside the Marchenko-Pastur edges (0.57, 1.55) with margin.
    ev = np.linalg.eigvalsh(z.T @ z / n_trials)
    assert ev.min() > 0.4 and ev.max() < 1.8, ev
    # Error medians (Eq. 10/11) of the refinement vs the bound's expected medians.
    b = bound_errors(np.random.default_rng(1), gt, cov, scan_s, n_draws=2000)
    ratio = np.median(errs, axis=0) / np.median(b, axis=0)
    assert np.all((ratio > 0.75) & (ratio < 1.33)), ratio
    # Sane magnitudes for 0.5 px, 300 points at 20 m: ~1e-4 rad and a few mm.
    assert 1e-5 < np.median(b[:, 0]) < 1e-3 and 1e-4 < np.median(b[:, 1]) < 5e-2, np.median(b, axis=0)


def test_crb_scaling_and_zero_noise():
    _, cam, gt, c = _noise_only_problem(n=100)
    c1 = crb_covariance(gt, c.x, c.X, c.s, FOCAL, 1.0)
    c2 = crb_covariance(gt, c.x, c.X, c.s, FOCAL, 2.0)
    np.testing.assert_allclose(c2, 4 * c1, rtol=1e-9)  # CRB ~ sigma^2
    assert not np.any(crb_covariance(gt, c.x, c.X, c.s, FOCAL, 0.0))
    assert np.all(bound_errors(np.random.default_rng(0), gt, np.zeros((12, 12)), cam.scanline_times()) == 0)
    with pytest.raises(ValueError):
        fisher_information(gt, c.x, c.X, c.s, FOCAL, 0.0)
    p = perturb(gt, np.r_[1e-3, 0, 0, np.zeros(9)])
    np.testing.assert_allclose(so3_log(p.R @ gt.R.T), [1e-3, 0, 0], atol=1e-12)


def test_synthetic_quick_outputs(tmp_path):
    """`make synthetic-quick` (the script with --quick): outputs exist, are well formed, 0 px noise is exact."""
    out = tmp_path / "synthetic"
    env = {**os.environ, "NUMBA_CACHE_DIR": os.environ.get("NUMBA_CACHE_DIR", str(ROOT / "build" / "numba_cache"))}
    proc = subprocess.run([sys.executable, "scripts/synthetic_study.py", "--quick", "--workers", "2", "--no-progress",
                           "--out", str(out)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "total time" in proc.stdout and "Time per trial per method" in proc.stdout
    for fig in ("fig3", "fig4", "fig5"):
        assert (out / f"{fig}.pdf").read_bytes()[:4] == b"%PDF"
        assert (out / f"{fig}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cfg = load_config(ROOT / "configs" / "synthetic.yaml", quick=True)
    n_points = len(sweep_points(cfg))

    trials = pd.read_csv(out / "trials.csv")
    for col in ("figure", "setting", "sweep_value", "method", "seed", "rot_err_rad", "trans_err_m", "n_inliers",
                "runtime_s"):
        assert col in trials.columns
    per_method = trials[trials["method"].isin(METHODS)].groupby("method").size()
    assert set(per_method.index) == set(METHODS) and (per_method == n_points * cfg["trials"]).all()
    assert (trials["runtime_s"] >= 0).all() and trials["seed"].nunique() == n_points * cfg["trials"]

    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == n_points * len(METHODS)
    assert {"median_rot_err_rad", "median_trans_err_m", "median_inliers", "bound_rot_rad", "bound_trans_m"} <= set(
        summary.columns)
    noisy = summary["sweep_param"].ne("noise_px") | (summary["sweep_value"] > 0)
    assert (summary.loc[noisy, ["bound_rot_rad", "bound_trans_m"]] > 0).all().all()
    assert (summary.loc[~noisy, ["bound_rot_rad", "bound_trans_m"]] == 0).all().all()
    # The noise-free limit (Fig. 4 at 0 px, w = 0): the RS methods are exact.
    exact = summary[~noisy & summary["method"].isin(["rs", "rs_refined"])]
    assert len(exact) == 2 * len(cfg["protocol"]["settings"])
    assert (exact[["median_rot_err_rad", "median_trans_err_m"]] < 1e-8).all().all(), exact
    # ... and with noise they are not (the test could not pass on constant zeros).
    half_px = summary[(summary["figure"] == "fig4") & (summary["sweep_value"] == 0.5) & (summary["method"] == "rs")]
    assert (half_px["median_rot_err_rad"] > 1e-6).all()

    claims = pd.read_csv(out / "claims.csv")
    assert list(claims.columns) == ["claim", "status", "evidence"]
    paper = claims[~claims["claim"].str.startswith("ours:")]
    assert len(paper) == 4 * len(cfg["protocol"]["settings"])             # the paper's four claims per setting
    assert len(claims) - len(paper) == 3 * len(cfg["protocol"]["settings"])  # ours: one per figure and setting
    assert set(claims["status"]) <= {"PASS", "FAIL", "N/A"} and claims["evidence"].str.len().min() > 10


def test_diagnostics_known_w_bound_and_reselection():
    """w known lowers the limit; re-selecting inliers under the full model removes the Fig. 5 refinement bias."""
    from rspose.study.diagnostics import known_w_bound, reselect_refinement

    cfg = load_config(ROOT / "configs" / "synthetic.yaml")
    kb = known_w_bound(cfg, "fig3", [6.0], 3, draws=20)
    assert len(kb) == 4 and (kb["bound9_rot_rad"] < kb["bound12_rot_rad"]).all()
    rs = reselect_refinement(cfg, [1.1], 2, settings=["horizontal_sideways"])
    assert len(rs) == 1
    r = rs.iloc[0]
    assert r["reselect_rot_rad"] < 0.3 * r["paper_rot_rad"] and r["reselect_inliers"] > r["ransac_inliers"]
    with pytest.raises(ValueError):
        reselect_refinement(cfg, [1.1], 1, method="p4p")


@pytest.mark.parametrize("text, message", [
    ("methods: {confidnce: 0.9}\n", "unknown key 'methods.confidnce'"),
    ("protocol: {n_points: many}\n", "protocol.n_points: expected int, got 'many'"),
    # a partial sweep keeps the default's other values (here fixed: noise_px, angular_rad_s), so
    # sweeping noise_px with noise_px also fixed is inconsistent
    ("sweeps: {fig3: {param: noise_px, values: [1.0]}}\n", "sweeps.fig3: param + fixed must give exactly"),
    ("protocol: {settings: [[horizontal, sideways], [diagonal, forward]]}\n", "protocol.settings"),
])
def test_study_config_errors_name_the_key_and_the_file(tmp_path, text, message):
    from rspose.study.config import ConfigError

    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_config(path)
    assert str(e.value).startswith(f"{path}: ") and message in str(e.value)


def test_study_config_quick_overrides_are_checked(tmp_path):
    from rspose.study.config import ConfigError

    path = tmp_path / "q.yaml"
    path.write_text("quick: {trails: 2}\n")
    load_config(path)                      # the quick section applies only with quick=True
    with pytest.raises(ConfigError, match=r"\(quick\): unknown key 'trails'"):
        load_config(path, quick=True)


def test_study_defaults_are_the_published_study():
    """configs/synthetic.yaml only overrides: its effective configuration is the dataclass defaults."""
    from rspose.config import to_dict
    from rspose.study.config import StudyConfig, run_key

    cfg = load_config(ROOT / "configs" / "synthetic.yaml")
    defaults = to_dict(StudyConfig())
    defaults.pop("quick")
    assert cfg == defaults and cfg["trials"] == 1000 and cfg["sweeps"]["fig4"]["values"] == [0.0, 0.5, 1.0, 1.5, 2.0]
    quick = load_config(ROOT / "configs" / "synthetic.yaml", quick=True)
    assert (quick["trials"], quick["block_size"], quick["bound"]["draws_per_trial"]) == (2, 2, 10)
    # the chunk cache keys (reports/synthetic and build/synthetic_quick) since the study runs rs_reselect and
    # gs_reselect (methods.reselect_max_rounds); a change here reruns the whole study
    assert (run_key(cfg), run_key(quick)) == ("9359959590c9", "7442d8a046fb")


def _planar_instance(scene, direction="top_to_bottom", tilt_deg=0.0, seed=0):
    """A camera moving at 40 km/h along its x axis past a facade 10 m away (640 x 480, f = 500 px)."""
    from rspose.camera import RollingShutterCamera

    cam = RollingShutterCamera.create("SIMPLE_PINHOLE", 640, 480, [500.0, 320.0, 240.0], 0.072, direction)
    gt = RSPose(np.eye(3), np.zeros(3), [11.1, 0.0, 0.0], np.zeros(3))
    a = np.radians(tilt_deg)
    c = make_correspondences(np.random.default_rng(seed), cam, gt, 400, scene=scene,
                             plane_normal=(np.sin(a), 0.0, np.cos(a)), plane_depths=(10.0, 14.0))
    return cam, gt, c


@pytest.mark.parametrize("direction", ["top_to_bottom", "left_to_right"])
def test_planar_scenes_where_the_method_is_and_is_not_determined(direction):
    """Issue 29: one fronto-parallel plane leaves an exact null direction of (R, t, v, w) (and of the paper's
    w = 0 model); two planes, random depth or a known velocity direction determine the pose."""
    from rspose.study.conditioning import conditioning

    rel = {}
    for scene in ("plane", "two_planes", "depth"):
        cam, gt, c = _planar_instance(scene, direction)
        assert c.is_inlier.all() and np.isfinite(c.X).all()
        for model in ("full", "w0", "vdir", "vdir_w0"):
            rel[scene, model] = conditioning(gt, c.x, c.X, c.s, 500.0, 10.0, 0.072, model)["relative"]
    # The points really lie on the plane(s): Y = R X + t has z = 10 (or 14) m.
    cam, gt, c = _planar_instance("plane", direction)
    np.testing.assert_allclose(c.X[:, 2], 10.0, atol=1e-9)
    cam, gt, c2 = _planar_instance("two_planes", direction)
    assert set(np.round(c2.X[:, 2], 9)) == {10.0, 14.0}
    # Singular to machine precision on one plane, in both models.
    assert rel["plane", "full"] < 1e-13 and rel["plane", "w0"] < 1e-13, rel
    # Determined (relative smallest singular value >= 1 %) on two planes and with random depth.
    for scene in ("two_planes", "depth"):
        for model in ("full", "w0"):
            assert rel[scene, model] > 1e-2, (scene, model, rel[scene, model])
    # A known velocity direction (a camera on a car) makes the single plane regular.
    assert rel["plane", "vdir"] > 5e-3 and rel["plane", "vdir_w0"] > 2e-2, rel


def test_tilted_facade_is_weak_but_not_singular():
    """A facade turned 30 degrees (the camera turned 60 degrees from the street): no exact null direction, but
    the full model is ~100 x weaker than on two planes; the w = 0 model and a known velocity direction help."""
    from rspose.study.conditioning import conditioning

    cam, gt, c = _planar_instance("plane", tilt_deg=30.0)
    full = conditioning(gt, c.x, c.X, c.s, 500.0, 10.0, 0.072, "full")["relative"]
    w0 = conditioning(gt, c.x, c.X, c.s, 500.0, 10.0, 0.072, "w0")["relative"]
    vdir = conditioning(gt, c.x, c.X, c.s, 500.0, 10.0, 0.072, "vdir")["relative"]
    assert 1e-5 < full < 2e-3 and w0 > 10 * full and vdir > 10 * full, (full, w0, vdir)


def test_default_scene_draws_are_unchanged():
    """``scene="depth"`` (the default) draws exactly what the published study drew."""
    cam = paper_camera("top_to_bottom")
    gt = RSPose(np.eye(3), np.ones(3), [5.0, 0, 0], [0, 0.1, 0])
    a = make_correspondences(np.random.default_rng(5), cam, gt, 50, depth=(10, 30), noise_px=0.5,
                             outlier_ratio=0.2)
    rng = np.random.default_rng(5)
    xy = np.c_[rng.uniform(1, 999, 50), rng.uniform(1, 999, 50)]
    d = rng.uniform(10, 30, 50)
    from rspose.simulate import points_from_pixels

    np.testing.assert_array_equal(a.X, points_from_pixels(cam, gt, xy, d))
    with pytest.raises(ValueError, match="unknown scene"):
        make_correspondences(np.random.default_rng(5), cam, gt, 5, scene="planes")
