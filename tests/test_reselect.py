"""Refinement with inliers re-selected under the full model (rs_reselect, gs_reselect; issue 28)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rspose.geometry import so3_exp
from rspose.localize import localize_frame
from rspose.metrics import scanline_errors
from rspose.model import RSPose
from rspose.reselect import full_model_inliers, reselect_refine
from rspose.simulate import make_correspondences, paper_camera
from rspose.study.claims import check_claims
from rspose.study.config import Claims
from dataclasses import asdict


def _fast_turn(direction: str, seed: int):
    """Noise-free correspondences at 3.3 rad/s and 6.9 m/s, 40 % of them moved 3-6 px (near outliers:
    a w = 0 or global-shutter RANSAC at 2 px keeps some of them and drops most of the exact points)."""
    rng = np.random.default_rng(seed)
    cam = paper_camera(direction)
    u = rng.standard_normal(3)
    truth = RSPose(so3_exp(rng.uniform(-0.5, 0.5, 3)), rng.uniform(-1, 1, 3), np.array([6.9, 0.0, 0.0]),
                   3.3 * u / np.linalg.norm(u))
    c = make_correspondences(rng, cam, truth, 1000, depth=(10.0, 30.0), noise_px=0.0)
    xy = c.xy.copy()
    moved = rng.random(len(xy)) < 0.4
    ang = rng.uniform(0, 2 * np.pi, moved.sum())
    xy[moved] += np.c_[np.cos(ang), np.sin(ang)] * rng.uniform(3, 6, moved.sum())[:, None]
    return cam, truth, cam.undistort(xy), c.X, c.s, ~moved


@pytest.mark.parametrize("direction", ["top_to_bottom", "left_to_right"])
def test_reselect_recovers_the_truth_where_the_papers_refinement_does_not(direction):
    cam, truth, x, X, s, exact = _fast_turn(direction, 0)
    scan = cam.scanline_times()
    R_gt, t_gt = truth.cam_from_world(scan)
    paper = localize_frame("rs_refined", x, X, s, cam, cfg={"threshold_px": 2.0}, seed=0)
    ours = localize_frame("rs_reselect", x, X, s, cam, cfg={"threshold_px": 2.0}, seed=0)
    e_paper = scanline_errors(paper.pose, R_gt, t_gt, scan)
    e_ours = scanline_errors(ours.pose, R_gt, t_gt, scan)
    assert ours.status == "ok" and ours.info["reselect_converged"]
    assert e_ours[0] < 1e-8 and e_ours[1] < 1e-7, e_ours
    assert e_paper[0] > 1e-3, e_paper          # inherits the w = 0 RANSAC's selection
    # the stable set is the exact points (a moved point is >= 3 px off, the threshold is 2 px)
    assert np.array_equal(ours.inliers, exact)
    assert ours.info["reselect_rounds"] >= 2


def test_gs_reselect_starts_from_p3p_and_reaches_the_truth():
    cam, truth, x, X, s, exact = _fast_turn("left_to_right", 0)
    scan = cam.scanline_times()
    R_gt, t_gt = truth.cam_from_world(scan)
    ours = localize_frame("gs_reselect", x, X, s, cam, cfg={"threshold_px": 2.0}, seed=0)
    paper = localize_frame("gs_refined", x, X, s, cam, cfg={"threshold_px": 2.0}, seed=0)
    assert ours.info["ransac_inliers"] == paper.info["ransac_inliers"]   # the same P3P RANSAC
    e = scanline_errors(ours.pose, R_gt, t_gt, scan)
    assert ours.status == "ok" and e[0] < 1e-8 and e[1] < 1e-7, e


def test_a_set_still_changing_at_the_cap_is_reported_not_converged():
    cam, truth, x, X, s, _ = _fast_turn("top_to_bottom", 0)
    r = localize_frame("rs_reselect", x, X, s, cam, cfg={"threshold_px": 2.0, "reselect_max_rounds": 2}, seed=0)
    assert r.status == "not_converged" and r.pose is not None and r.bound is not None
    assert r.info["reselect_rounds"] == 2 and not r.info["reselect_converged"]


def test_converged_set_is_the_fixed_point_of_the_selection():
    cam, truth, x, X, s, _ = _fast_turn("top_to_bottom", 1)
    start = localize_frame("rs", x, X, s, cam, cfg={"threshold_px": 2.0}, seed=1)
    res = reselect_refine(start.pose, start.inliers, x, X, s, focal_px=cam.focal_px, threshold_px=2.0,
                          max_rounds=20, loss="huber")
    assert res.converged and res.success
    assert np.array_equal(full_model_inliers(res.pose, x, X, s, 2.0 / cam.focal_px), res.inliers)
    with pytest.raises(ValueError, match="max_rounds"):
        reselect_refine(start.pose, start.inliers, x, X, s, focal_px=cam.focal_px, threshold_px=2.0, max_rounds=0)


def _summary(ratio_rot: float, ratio_trans: float) -> pd.DataFrame:
    rows = []
    for value, noisy in ((0.0, False), (1.0, True)):
        for m in ("rs", "rs_refined", "gs_refined", "rs_reselect"):
            r = ratio_rot if m == "rs_reselect" and noisy else (50.0 if m == "rs_reselect" else 2.0)
            t = ratio_trans if m == "rs_reselect" and noisy else (50.0 if m == "rs_reselect" else 2.0)
            rows.append({"figure": "fig4", "setting": "rs_x", "sweep_param": "noise_px", "sweep_value": value,
                         "method": m, "median_rot_err_rad": r * 1e-4, "bound_rot_rad": 1e-4,
                         "median_trans_err_m": t * 1e-3, "bound_trans_m": 1e-3, "median_inliers": 100.0,
                         "threshold_px": 1.0})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("ratios, verdict", [((1.1, 1.15), "PASS"), ((1.1, 1.3), "FAIL"), ((1.25, 1.0), "FAIL")])
def test_claim_at_the_limit_ignores_the_noise_free_point(ratios, verdict):
    table = check_claims(_summary(*ratios), asdict(Claims()))
    ours = table[table.claim.str.startswith("ours:")]
    assert list(ours.status) == [verdict], ours.evidence.tolist()


def test_starting_from_the_papers_refinement_gives_the_same_estimate():
    """The pipeline hands rs_refined's RANSAC and refinement to rs_reselect: same result as running both."""
    cam, truth, x, X, s, _ = _fast_turn("left_to_right", 2)
    cfg = {"threshold_px": 2.0}
    paper = localize_frame("rs_refined", x, X, s, cam, cfg=cfg, seed=5)
    shared = localize_frame("rs_reselect", x, X, s, cam, cfg=cfg, seed=5, ransac=paper.ransac,
                            refinement=paper.refinement)
    fresh = localize_frame("rs_reselect", x, X, s, cam, cfg=cfg, seed=5)
    assert paper.refinement is not None and shared.refinement is paper.refinement
    np.testing.assert_array_equal(shared.pose.R, fresh.pose.R)
    np.testing.assert_array_equal(shared.pose.v, fresh.pose.v)
    assert shared.info["reselect_rounds"] == fresh.info["reselect_rounds"]
    with pytest.raises(ValueError, match="ransac"):
        localize_frame("rs_reselect", x, X, s, cam, cfg=cfg, refinement=paper.refinement)


def test_score_script_compares_each_pair_on_its_own_ok_frames():
    from conftest import load_script

    sc = load_script("score_reselect")
    rows = []
    for fid in (1, 3, 5):
        for m, rot, rt, st in (("rs_refined", 2e-4, 0.01, "ok"), ("rs_reselect", 1e-4, 0.015, "ok")):
            rows.append({"frame_id": fid, "method": m, "status": st if fid != 5 or m == "rs_refined" else "not_converged",
                         "dtheta_rad": rot * fid, "dt_m": 0.003, "speed_err_kmh": 0.2, "crb_dtheta_rad": 1e-4,
                         "crb_dt_m": 0.003, "crb_speed_kmh": 0.1, "runtime_s": rt})
    out = sc.score(pd.DataFrame(rows), "x")
    assert len(out) == 1 and out[0]["ok"] == 2 and out[0]["not_converged"] == 1
    assert out[0]["rot_ours"] == pytest.approx(2e-4) and out[0]["rot_paper"] == pytest.approx(6e-4)
    assert out[0]["rot_ratio"] == pytest.approx(1 / 3) and out[0]["rot_over_bound"] == pytest.approx(2.0)
    assert out[0]["runtime_ratio"] == pytest.approx(1.5)


def test_the_diagnosis_keeps_the_papers_three_methods():
    """Methods added to the pipeline do not enter the diagnosis's twin or its validation runs."""
    from rspose.diagnosis.pipeline_access import validation_pipeline_config
    from rspose.diagnosis.rundata import METHODS as DIAGNOSIS_METHODS
    from rspose.localize import PAPER_METHODS, RESELECT_METHODS
    from rspose.stages.config import load_config

    assert DIAGNOSIS_METHODS == PAPER_METHODS == ("rs", "rs_refined", "gs_refined")
    assert validation_pipeline_config().localize.methods == PAPER_METHODS
    assert load_config().localize.methods == PAPER_METHODS + RESELECT_METHODS


def test_a_cycle_of_inlier_sets_stops_early_as_not_converged(monkeypatch):
    """Two sets that select each other (seen on a real KITTI frame) end the loop at the repeat."""
    import rspose.reselect as rsel
    from rspose.refine import RefineResult

    a = np.r_[np.ones(20, bool), np.zeros(5, bool)]
    b = np.r_[np.zeros(5, bool), np.ones(20, bool)]
    calls = {"select": 0, "refine": 0}

    def select(pose, x, X, s, thr):
        calls["select"] += 1
        return b if calls["select"] % 2 else a

    def refine(pose, x, X, s, **kw):
        calls["refine"] += 1
        return RefineResult(pose, 1.0, 1.0, 1, True, 0.0)

    monkeypatch.setattr(rsel, "full_model_inliers", select)
    monkeypatch.setattr(rsel, "refine_rs", refine)
    pose = RSPose(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))
    res = rsel.reselect_refine(pose, a, np.zeros((25, 2)), np.ones((25, 3)), np.zeros(25), focal_px=500.0,
                               threshold_px=2.0, max_rounds=10)
    assert not res.converged and res.success and res.rounds == 2 == calls["refine"]
    assert "cycle" in res.message and np.array_equal(res.inliers, b)
