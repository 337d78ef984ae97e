"""The pipeline's outputs as other tools read them: the velocity columns of ``errors.csv`` and
``frames.csv`` (units, NaN where a method does not estimate them), the schema ids of every file
(one source, :mod:`rspose.stages.artifacts`) and their documentation in ``docs/outputs.md``."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline import evaluate
from rspose.dataset import load_dataset
from rspose.model import MPS_TO_KMH
from rspose.stages import artifacts as art
from rspose.stages.cache import read_manifest
from rspose.stages.config import load_config
from rspose.stages.runtime import run_cached
from test_dataset import write_synthetic

ROOT = Path(__file__).resolve().parents[1]
FRAMES_COLS_V1 = ["frame_id", "method", "status", "n_matches", "n_inliers", "dtheta_rad", "dt_m", "speed_est_kmh",
                  "speed_gt_kmh", "runtime_s", "crb_dtheta_rad", "crb_dt_m", "crb_speed_kmh"]
V_ERR = np.array([0.3, -0.2, 0.1])  # m/s added to the true velocity of the estimates
W_ERR = np.array([0.01, 0.02, -0.03])  # rad/s added to the true angular velocity


def _estimate(ds, fid: int, method: str):
    """A pose near the truth with a known velocity error; ``rs`` has the model's w = 0."""
    gt = ds.gt_rspose(fid)
    gt.v = gt.v + V_ERR
    gt.w = np.zeros(3) if method == "rs" else gt.w + W_ERR
    return gt


def _fake_localize(ds, out: Path) -> Path:
    """A ``localize`` stage folder: frame 1 localised by every method, frame 3 with too few matches."""
    rows = []
    for method in ("rs", "rs_refined", "gs_refined"):
        rows.append({"frame_id": 1, "method": method, "status": "ok", "n_matches": 50, "n_inliers": 40,
                     "runtime_s": 0.01, "gs_model": ds.camera.is_global_shutter, "vehicle_motion": False,
                     **art.pose_to_row(_estimate(ds, 1, method)), "crb_dtheta_rad": 1e-4, "crb_dt_m": 1e-3,
                     "crb_speed_kmh": 0.1, "crb_sigma_px": 0.5})
        rows.append({"frame_id": 3, "method": method, "status": "too_few_matches", "n_matches": 5, "n_inliers": 0,
                     "runtime_s": np.nan, "gs_model": ds.camera.is_global_shutter})
    return run_cached("localize", art.SCHEMA["localize"], out, {"test": 1}, {"dataset": ds.hash()},
                      lambda tmp: (art.write_results(tmp, rows), {"n": len(rows)})[1])


@pytest.fixture(scope="module", params=[0.05, 0.0], ids=["rolling", "global"])
def evaluated(request, tmp_path_factory):
    root = tmp_path_factory.mktemp("outputs")
    ds = load_dataset(write_synthetic(root / "ds", readout=request.param))
    loc = _fake_localize(ds, root / "localize")
    out = evaluate.main(load_config(), ds.root, loc, root / "evaluate")
    errors = art.read_errors(out)
    art.write_frames(root, errors)
    return {"ds": ds, "dir": out, "errors": errors, "frames": pd.read_csv(root / art.FRAMES_CSV)}


def _row(df, fid, method):
    r = df[(df.frame_id == fid) & (df.method == method)]
    assert len(r) == 1
    return r.iloc[0]


def test_velocity_columns_units_and_nan(evaluated):
    ds, errors = evaluated["ds"], evaluated["errors"]
    assert list(errors.columns) == art.ERROR_COLS and errors.columns[-6:].tolist() == art.VELOCITY_COLS
    gs = ds.camera.is_global_shutter
    for method in ("rs", "rs_refined", "gs_refined"):
        r = _row(errors, 1, method)
        est = _estimate(ds, 1, method)
        v = r[["vx", "vy", "vz"]].to_numpy(float)
        w = r[["wx", "wy", "wz"]].to_numpy(float)
        if gs:  # velocity unobservable from one global-shutter image: nothing estimated
            assert np.isnan(v).all() and np.isnan(w).all() and np.isnan(r.speed_est_kmh)
            continue
        np.testing.assert_allclose(v, est.v, rtol=1e-12)  # m/s, the estimate's own frame
        assert r.speed_est_kmh == pytest.approx(MPS_TO_KMH * np.linalg.norm(v), rel=1e-12)  # km/h from m/s
        assert r.speed_err_kmh == pytest.approx(abs(r.speed_est_kmh - MPS_TO_KMH * ds.speed_gt_mps(1)), rel=1e-9)
        if method == "rs":  # w = 0 by the model: not an estimate
            assert np.isnan(w).all()
        else:
            np.testing.assert_allclose(w, ds.gt_rspose(1).w + W_ERR, rtol=1e-12)  # rad/s
    for method in ("rs", "rs_refined", "gs_refined"):  # no estimate: NaN
        assert _row(errors, 3, method)[art.VELOCITY_COLS].isna().all()


def test_frames_csv_appends_and_keeps_the_old_columns(evaluated):
    frames, errors = evaluated["frames"], evaluated["errors"]
    assert list(frames.columns) == art.FRAMES_COLS
    assert list(frames.columns[:len(FRAMES_COLS_V1)]) == FRAMES_COLS_V1
    assert {"speed_err_kmh", "vehicle_motion", *art.VELOCITY_COLS} <= set(frames.columns)
    assert frames.vehicle_motion.dtype == bool
    a = frames[art.VELOCITY_COLS + ["speed_err_kmh"]].to_numpy(float)
    b = errors[art.VELOCITY_COLS + ["speed_err_kmh"]].to_numpy(float)
    np.testing.assert_allclose(a, b, rtol=1e-9)
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))


def test_manifest_and_summary_state_their_schema(evaluated):
    d = evaluated["dir"]
    m = read_manifest(d)
    assert m["schema"] == f"rspose.manifest/{art.GENERAL_SCHEMA['manifest.json']}"
    assert m["stage_schema"] == art.SCHEMA["evaluate"]
    for rel, meta in m["files"].items():
        assert meta["schema"] == art.schema_id("evaluate", rel), rel
    assert m["files"]["errors.csv"]["schema"] == f"rspose.evaluate.errors/{art.FILE_SCHEMA['evaluate']['errors.csv']}"
    summary = json.loads((d / art.SUMMARY_JSON).read_text())
    assert summary["schema"] == f"rspose.evaluate.summary/{art.FILE_SCHEMA['evaluate'][art.SUMMARY_JSON]}"


def test_every_stage_file_has_a_schema():
    assert set(art.FILE_SCHEMA) == set(art.STAGES)
    names = {getattr(art, k) for k in dir(art) if re.fullmatch(r"[A-Z_]+_(CSV|NPZ|TXT|PDF)", k)}
    for name in names:
        assert any(art.schema_id(s, name) for s in art.STAGES), name
    for s in art.STAGES:
        assert re.fullmatch(rf"rspose\.{s}\.summary/\d+", art.schema_id(s, art.SUMMARY_JSON))
    assert art.schema_id("report", "trajectory_rs.txt") == art.schema_id("report", "trajectory_gt.txt")
    assert art.schema_id("match", "frames/7.npz") != art.schema_id("features", "frames/7.npz")
    assert art.schema_id("report", "diagnosis.json") is None  # not the report stage's file


def test_tum_header_states_the_schema_and_stays_readable(tmp_path):
    p = art.trajectory_path(tmp_path, "rs")
    R = np.repeat(np.eye(3)[None], 2, 0)
    t = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    assert art.write_tum(p, np.array([0.5, 1.0]), R, t) == 2
    lines = p.read_text().splitlines()
    assert lines[0] == f"# {art.schema_id('report', p.name)}"
    assert all(ln.startswith("#") for ln in lines[:2]) and not any(ln.startswith("#") for ln in lines[2:])
    np.testing.assert_allclose(art.read_tum(p)[:, 1:4], -t)
    # The reader of evo and TUM's own tools: whitespace-separated numbers, "#" comment lines skipped.
    np.testing.assert_allclose(np.loadtxt(p, comments="#")[:, 1:4], -t)


def test_dataset_source_states_its_schema(tmp_path):
    from rspose.stages.entry import SOURCE_FILE, claim_build_folder

    (tmp_path / "ds").mkdir()
    claim_build_folder(tmp_path / "b", tmp_path / "ds")
    rec = json.loads((tmp_path / "b" / SOURCE_FILE).read_text())
    assert rec["schema"] == art.schema_id(None, SOURCE_FILE) and rec["dataset"] == str((tmp_path / "ds").resolve())


def test_docs_outputs_lists_every_column_and_current_schema():
    text = (ROOT / "docs" / "outputs.md").read_text()
    pose_inner = set(art.POSE_COLS) - {"R00", "R22", "t0", "t2", "v0", "v2", "w0", "w2"}  # documented as ranges
    cols = (art.FEATURES_COLS + art.PAIRS_COLS + art.MATCHES_COLS + art.RESULT_COLS + art.ERROR_COLS + art.MOTION_COLS
            + art.FRAMES_COLS + art.TABLE_COLS + list(art.MAP_KEYS) + list(art.MATCH_KEYS) + list(art.RETRIEVAL_KEYS))
    missing = sorted({c for c in cols if c not in pose_inner and f"`{c}`" not in text})
    assert not missing, f"docs/outputs.md lacks {missing}"
    for stage, rel in [("report", art.FRAMES_CSV), ("report", art.TABLE_CSV), ("report", "trajectory_gt.txt"),
                       ("evaluate", art.ERRORS_CSV), ("evaluate", art.MOTION_CSV), ("map", "colmap/images.bin"),
                       ("report", art.SUMMARY_JSON)] + [(None, g) for g in art.GENERAL_SCHEMA]:
        assert art.schema_id(stage, rel) in text, (stage, rel)


def test_table_manifest(tmp_path):
    t = pd.DataFrame([{c: 0 for c in art.TABLE_COLS}])
    art.write_table(tmp_path / art.TABLE_CSV, t)
    (tmp_path / "table_I.pdf").write_bytes(b"%PDF")
    m = json.loads(art.write_table_manifest(tmp_path, ["data/a", "data/b"]).read_text())
    assert m["schema"] == art.schema_id(None, art.TABLE_MANIFEST) and m["datasets"] == ["data/a", "data/b"]
    assert m["files"][art.TABLE_CSV]["schema"] == art.schema_id("report", art.TABLE_CSV)
    assert m["files"]["table_I.pdf"]["size"] == 4 and "schema" not in m["files"]["table_I.pdf"]
