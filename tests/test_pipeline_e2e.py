"""End-to-end runs of the whole pipeline, checking numbers, not just files:
kitti-seq1 (real, global shutter) and the rendered ``tiny`` preset (rolling shutter).
"""

from __future__ import annotations

import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pycolmap  # noqa: E402
import pytest  # noqa: E402

from rspose.stages.artifacts import ESTIMATED, FRAMES_COLS, TABLE_COLS, read_tum  # noqa: E402
from pipeline.run import run_pipeline  # noqa: E402
from rspose.dataset import load_dataset  # noqa: E402
from rspose.stages.config import load_config  # noqa: E402
from rspose.stages.executor import make_executor  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
KITTI = REPO.parent / "shared" / "datasets" / "kitti-seq1"
METHODS = list(load_config().localize.methods)   # the paper's three and ours


def _run(dataset, root: Path) -> dict:
    ex = make_executor(2, quiet=True)
    try:
        return run_pipeline(load_config(), dataset, root / "build", root / "reports", executor=ex)
    finally:
        ex.close()


def _check_common(dirs: dict, ds) -> tuple[pd.DataFrame, pd.DataFrame]:
    rep = dirs["report"]
    frames = pd.read_csv(rep / "frames.csv")
    table = pd.read_csv(rep / "table_I.csv")
    assert list(frames.columns) == FRAMES_COLS and list(table.columns) == TABLE_COLS
    # Every query frame, every method, exactly once.
    q = sorted(int(f) for f in ds.query_frame_ids)
    assert len(frames) == len(q) * len(METHODS)
    for m in METHODS:
        assert sorted(frames[frames.method == m].frame_id) == q
    # NaN exactly where there is no estimate (ill_conditioned / implausible keep theirs), bound included.
    bad = ~frames.status.isin(ESTIMATED)
    for c in ("dtheta_rad", "crb_dtheta_rad", "crb_dt_m"):
        assert frames.loc[bad, c].isna().all() and frames.loc[~bad, c].notna().all(), c
    # Table I is consistent with frames.csv.
    for m in METHODS:
        t = table[table.method == m].iloc[0]
        ok = frames[(frames.method == m) & (frames.status == "ok")]
        assert t.n_localized == len(ok) and t.n_queries == len(q)
        g = frames[frames.method == m]
        assert t.n_ill_conditioned == (g.status == "ill_conditioned").sum()
        assert t.n_not_converged == (g.status == "not_converged").sum()
        assert t.n_localized + t.n_ill_conditioned + t.n_implausible + t.n_not_converged + t.n_failed == len(q)
        assert np.isclose(t.median_dtheta_rad, ok.dtheta_rad.median(), rtol=1e-6)
        assert np.isclose(t.median_dt_m, ok.dt_m.median(), rtol=1e-6)
        assert np.isclose(t.length_m, ds.trajectory_length_m())
        tum = read_tum(rep / f"trajectory_{m}.txt")
        assert len(tum) == len(ok)
        np.testing.assert_allclose(np.linalg.norm(tum[:, 4:8], axis=1), 1.0, atol=1e-9)
        # trajectory_gt.txt: every query at the same timestamps; its centres are the ground truth the
        # centre errors of frames.csv are measured against (Eq. 11 at the first scanline is not dt_m,
        # so only a loose physical check: within the worst centre error of the frame plus 1 cm)
        gt = read_tum(rep / "trajectory_gt.txt")
        assert len(gt) == len(q)
        gt_at = {round(s, 6): row for s, row in zip(gt[:, 0], gt)}
        fid_at = {round(float(t), 6): int(f) for f, t in zip(ds.frames.frame_id, ds.frames.t_first_row_s)}
        dt_of = dict(zip(ok.frame_id.astype(int), ok.dt_m))
        for row in tum:
            d = np.linalg.norm(row[1:4] - gt_at[round(row[0], 6)][1:4])
            dt = dt_of[fid_at[round(row[0], 6)]]
            assert d <= 3 * dt + 0.01, (m, row[0], d, dt)
    # The map: COLMAP model readable by pycolmap with the same counts as Table I.
    rec = pycolmap.Reconstruction(str(dirs["map"] / "colmap"))
    assert rec.num_points3D() == table.n_points3D.iloc[0]
    assert rec.num_reg_images() == len(ds.map_frame_ids)
    assert rec.compute_mean_reprojection_error() < 1.0 + 1e-6 or ds.camera.readout_time_s > 0
    pdf = (rep / "report.pdf").read_bytes()
    assert pdf.startswith(b"%PDF") and len(pdf) > 20_000
    # Only even frames contribute map observations.
    m = np.load(dirs["map"] / "map.npz")
    assert (m["obs_frame"] % 2 == 0).all() and m["error_px"].max() <= 1.0
    return frames, table


@pytest.mark.heavy
@pytest.mark.xdist_group("pipeline_kitti")
@pytest.mark.skipif(not KITTI.exists(), reason=f"{KITTI} not found")
def test_kitti_seq1_end_to_end(tmp_path):
    ds = load_dataset(KITTI)
    dirs = _run(KITTI, tmp_path)
    frames, table = _check_common(dirs, ds)
    t = table.set_index("method")
    # Issue 5: rotation <= 0.0004 rad, camera centre <= 0.006 m (medians), every query localised.
    for m in ("rs_refined", "gs_refined"):
        assert t.loc[m, "n_localized"] == 25
        assert t.loc[m, "median_dtheta_rad"] <= 0.0004, t.loc[m]
        assert t.loc[m, "median_dt_m"] <= 0.006, t.loc[m]
    assert t.loc["rs", "n_localized"] >= 24
    assert table.n_cameras.iloc[0] == 26 and table.n_points3D.iloc[0] > 5000
    # Global shutter: velocity not observable, said so.
    assert frames.speed_est_kmh.isna().all()
    assert "global shutter" in (dirs["report"] / "notes.txt").read_text()
    assert pd.read_csv(dirs["localize"] / "results.csv").gs_model.all()


@pytest.mark.heavy
@pytest.mark.xdist_group("pipeline_tiny")
def test_tiny_preset_end_to_end(tmp_path):
    data = tmp_path / "tiny"
    r = subprocess.run([sys.executable, "scripts/make_dataset.py", "--preset", "tiny", "--out", str(data),
                        "--no-progress"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    ds = load_dataset(data)
    assert ds.camera.readout_time_s > 0
    dirs = _run(data, tmp_path)
    frames, table = _check_common(dirs, ds)
    t = table.set_index("method")
    n_q = len(ds.query_frame_ids)
    assert t.loc["rs_refined", "n_localized"] == n_q and t.loc["gs_refined", "n_localized"] >= n_q - 1
    # Reduced-resolution frames (480x640): looser than the full-resolution presets' targets.
    assert t.loc["rs_refined", "median_dtheta_rad"] <= 0.0015
    assert t.loc["rs_refined", "median_dt_m"] <= 0.03
    assert t.loc["rs_refined", "median_speed_err_kmh"] <= 3.0
    # Rolling shutter: speeds are estimated and close to the GPS/INS ones.
    ok = frames[(frames.method == "rs_refined") & (frames.status == "ok")]
    assert ok.speed_est_kmh.notna().all()
    assert np.median(np.abs(ok.speed_est_kmh - ok.speed_gt_kmh)) <= 3.0
    assert "global shutter" not in (dirs["report"] / "notes.txt").read_text()
    # The single-pose-per-image variant (diagnosis option): a map triangulated with one pose per image
    # ignores the motion during the readout (~0.6 m here); the map shifts and the localisation with it.
    from rspose.config import replace
    from rspose.stages.runtime import read_summary

    cfg = replace(load_config(), **{"map.triangulation.pose": "image"})
    ex = make_executor(2, quiet=True)
    try:
        d1 = run_pipeline(cfg, data, tmp_path / "build1", tmp_path / "reports1", until="evaluate", executor=ex)
    finally:
        ex.close()
    s0, s1 = read_summary(dirs["map"]), read_summary(d1["map"])
    assert s1["triangulation_pose"] == "image" and s0["triangulation_pose"] == "scanline"
    e0, e1 = read_summary(dirs["evaluate"])["rs_refined"], read_summary(d1["evaluate"])["rs_refined"]
    assert e1["median_dt_m"] > 3 * e0["median_dt_m"] and e1["median_dt_m"] > 0.05, (e0, e1)
    # make diagnose on the same run: reads only the dataset folder and the pipeline outputs. The
    # dataset was rendered without --truth-out, so no renderer truth exists anywhere to be read,
    # and the diagnosis writes nothing into the dataset folder.
    import json

    from pipeline import diagnose as diagnose_stage

    assert not list(tmp_path.rglob("*truth*"))
    before = sorted((p.relative_to(data), p.stat().st_mtime_ns) for p in data.rglob("*"))
    js = diagnose_stage.cli(["--dataset", str(data), "--build", str(tmp_path / "build"),
                             "--reports", str(tmp_path / "reports"), "--workers", "1", "--quiet"])
    rep = json.loads(js.read_text())
    assert {"dataset", "verdict", "where", "ambiguous", "effects", "stages"} <= set(rep)
    assert rep["dataset"] == ds.name and len(rep["effects"]) >= 12
    assert [s["stage"] for s in rep["stages"]] == ["map", "match", "localize", "refinement", "ground_truth"]
    # A clean render: no unmodelled effect to find.
    assert rep["verdict"] == "none", (rep["verdict"], rep["gap"])
    assert (js.parent / "diagnosis.pdf").stat().st_size > 10_000
    corrected = (js.parent / "corrected_dataset.yaml").read_text()   # nothing named: the declared calibration
    assert "# Applied: nothing" in corrected and f"name: {ds.name}-corrected\n" in corrected
    assert sorted((p.relative_to(data), p.stat().st_mtime_ns) for p in data.rglob("*")) == before
