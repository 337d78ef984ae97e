"""The sideways view of a street, end to end on the small preset ``side_tiny`` (640 x 480, camera turned 90
degrees towards the facades, rows read top to bottom, 25 km/h), with and without the vehicle-motion
constraint, and the full-resolution presets' declared geometry (they are not rendered here)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rspose.render.generate import Rendering, load_preset

REPO = Path(__file__).resolve().parents[1]
METHODS = ["rs", "rs_refined", "gs_refined"]
SIDE_PRESETS = ["side60_rows", "side60_cols", "side90_rows", "side90_cols"]


@pytest.mark.parametrize("name", SIDE_PRESETS)
def test_sideways_presets_look_at_the_facades(name):
    """The camera's optical axis is turned 60 / 90 degrees from the car's forward axis, towards the right-hand
    facades; readout axis, resolution and speed range are those the issue asks for."""
    p = load_preset(name)
    yaw = float(name[4:6])
    assert (p.camera.width, p.camera.height) == (1944, 2592) and p.camera.readout_time_s == 0.072
    assert p.camera.direction == ("top_to_bottom" if name.endswith("rows") else "left_to_right")
    assert (p.drive.v_min_kmh, p.drive.v_max_kmh) == (25.0, 50.0)
    w = Rendering(p, p.seed, {})
    R_ci, _ = w.cam_from_ins_declared
    z_in_ins = R_ci.T @ np.array([0.0, 0.0, 1.0])  # optical axis in INS (x forward, y left, z up)
    assert np.isclose(np.degrees(np.arctan2(-z_in_ins[1], z_in_ins[0])), yaw, atol=1e-6)
    t = w.t_first_row
    _, c = w.world_from_ins_true(t)
    kmh = 3.6 * np.linalg.norm(np.diff(c, axis=0), axis=1) / np.diff(t)
    assert kmh.min() > 24.0 and kmh.max() < 51.0, (kmh.min(), kmh.max())


@pytest.mark.heavy
@pytest.mark.xdist_group("pipeline_side_tiny")
def test_side_tiny_end_to_end(tmp_path):
    """Render ``side_tiny`` (it declares ``platform: car``) and run the whole pipeline twice: with the
    vehicle-motion constraint (the default for a car) every query frame is localised, rs_refined within
    2 mrad, 1.5 cm and 0.5 km/h; with ``localize.vehicle_motion=false`` (the paper's free velocity) no
    "ok" frame is off by more than 2 mrad / 2 cm or above the speed bound, an rs_refined frame is either
    within 5x its per-frame bound or not "ok", and some frames are flagged. Both runs list every query frame once per method, with a status.
    The map without its phantom filter has exactly the points the filter dropped more, and every point
    of the filtered map."""
    from pipeline.run import run_pipeline
    from rspose.dataset import load_dataset
    from rspose.stages.config import load_config
    from rspose.stages.executor import make_executor

    data = tmp_path / "side_tiny"
    r = subprocess.run([sys.executable, "scripts/make_dataset.py", "--preset", "side_tiny", "--out", str(data),
                        "--no-progress"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    ds = load_dataset(data)
    assert ds.camera.readout_time_s > 0 and ds.camera.direction == "top_to_bottom"
    assert ds.platform is not None and ds.platform.type == "car"
    ex = make_executor(2, quiet=True)
    runs = {}
    try:
        for label, overrides in (("vehicle", ()), ("free", ("localize.vehicle_motion=false",))):
            dirs = run_pipeline(load_config(None, overrides), data, tmp_path / "build", tmp_path / label, executor=ex)
            runs[label] = (pd.read_csv(dirs["report"] / "frames.csv"),
                           pd.read_csv(dirs["report"] / "table_I.csv").set_index("method"))
    finally:
        ex.close()
    q = sorted(int(f) for f in ds.query_frame_ids)
    for label, (frames, table) in runs.items():
        # The map: every even (map) frame registered, thousands of facade points.
        assert (table.n_cameras == len(ds.map_frame_ids)).all() and table.n_points3D.iloc[0] > 1000
        for m in METHODS:
            assert sorted(frames[frames.method == m].frame_id) == q, (label, m)
        assert frames.status.notna().all() and (frames.status != "").all()
        assert np.allclose(frames.speed_gt_kmh, 25.0, atol=1.0)      # the preset's 25 km/h
        assert table.vehicle_motion.all() == (label == "vehicle") and table.vehicle_motion.any() == (label == "vehicle")
    frames, table = runs["vehicle"]
    rr = frames[frames.method == "rs_refined"]
    assert (rr.status == "ok").all(), rr
    assert (rr.dtheta_rad < 2e-3).all() and (rr.dt_m < 0.015).all() and ((rr.speed_est_kmh - rr.speed_gt_kmh).abs() < 0.5).all(), rr
    frames, table = runs["free"]
    ok = frames[frames.status == "ok"]
    assert (ok.speed_est_kmh <= 250.0).all()
    assert (ok.dtheta_rad < 2e-3).all() and (ok.dt_m < 0.02).all(), ok    # nothing wrong reported as right
    # rs_refined (the full model) within 5x its bound; rs's bound leaves out its w = 0 model error and
    # gs_refined's its once-only refinement on global-shutter inliers (docs/vehicle_motion.md, measured).
    okr = ok[ok.method == "rs_refined"]
    within = (okr.dtheta_rad <= 5 * okr.crb_dtheta_rad) & (okr.dt_m <= 5 * okr.crb_dt_m)
    assert within.all(), okr[~within]
    assert (frames.status != "ok").any()          # the free velocity is not determined on some facade frames
    # The map's phantom filter (on by default): the same map without it has exactly the dropped points
    # more, and the points it keeps are the ones the filter's own count spares.
    import json

    from pipeline import map as map_stage
    from rspose.stages import artifacts as art

    on_dir = dirs["map"]
    off_dir = map_stage.main(load_config(None, ("map.phantoms.enabled=false",)), data, dirs["features"],
                             tmp_path / "map_off")
    on, off = (json.loads((d / "summary.json").read_text()) for d in (on_dir, off_dir))
    assert on["phantoms_dropped"] and not off["phantoms_dropped"] and on["n_phantoms"] == off["n_phantoms"]
    assert off["n_points3D"] - on["n_points3D"] == on["n_phantoms"] > 0     # 245 of 3200 on this drive
    xyz_on, xyz_off = art.load_map(on_dir)["xyz"], art.load_map(off_dir)["xyz"]
    assert len(xyz_on) == on["n_points3D"]
    # Every point kept is a point of the unfiltered map (the filter only removes).
    kept = {tuple(np.round(x, 9)) for x in xyz_on}
    assert kept <= {tuple(np.round(x, 9)) for x in xyz_off}
    # The true matches (rspose.match_truth): every frame localised right has at least its inliers'
    # worth of matches the truth explains (the inliers of a right pose are true matches, up to the
    # threshold's edge), never more than its matches.
    from rspose.match_truth import true_match_counts

    opts = load_config(None).localize.options()
    tm = true_match_counts(ds, dirs["match"], opts.threshold_px, opts.min_inliers).set_index("frame_id")
    assert sorted(tm.index) == q and (tm.n_true <= tm.n_matches).all()
    good = rr[(rr.status == "ok") & (rr.dtheta_rad < 2e-3) & (rr.dt_m < 0.015)].set_index("frame_id")
    assert len(good) > 0 and tm.loc[good.index, "localisable"].all()
    assert (tm.loc[good.index, "n_true"] >= 0.9 * good.n_inliers).all(), (tm.loc[good.index], good.n_inliers)
    # The attitude check ran (the renderer's car has ISO axes): its axes in the localize summary (of
    # the last run, the free one), a tilt for every estimate, never above the bound for an "ok"
    # frame, and the true poses' few mrad for the right ones.
    import json as _json

    loc = _json.loads((dirs["localize"] / "summary.json").read_text())
    att = loc["attitude"]
    assert att is not None and att["max_tilt_rad"] == load_config(None).localize.vehicle_max_tilt_rad
    np.testing.assert_allclose(att["up_in_world"], ds.car_up_in_world(ds.map_frame_ids), atol=1e-12)
    res = art.read_results(dirs["localize"])
    est = res.status.isin(art.ESTIMATED)
    assert res.tilt_rad[est].notna().all() and res.tilt_rad[~est].isna().all()
    assert (res.tilt_rad[res.status == "ok"] <= att["max_tilt_rad"]).all()
    right = res[(res.method == "rs_refined") & (res.status == "ok")]     # the free run's: within 2 mrad
    assert len(right) > 0 and (right.tilt_rad < 0.03).all(), right.tilt_rad
