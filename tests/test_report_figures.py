"""The report stage's figures on a small synthetic input (no pipeline run): one PNG per figure beside
``report.pdf``, the extra 3D-map page, the paper's method names in legends and tables, and the
paper's Table I rows (``configs/paper_table_I.csv``) as the README quotes them."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from pipeline import evaluate
from pipeline.report import estimated_centres, table_rows, write_pdf
from rspose.dataset import load_dataset
from rspose.stages import artifacts as art
from rspose.stages import report_figures as figs
from rspose.stages.config import load_config
from rspose.stages.paper import PAPER_COLS, read_paper_table
from rspose.stages.runtime import run_cached
from test_dataset import write_synthetic
from test_outputs import _estimate

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("rs", "rs_refined", "gs_refined")
PAPER_NAMES = ["RS", "RS + refinement", "GS + refinement"]


def _points_seen_by(ds, fid: int, n: int, rng) -> np.ndarray:
    """n world points 4-20 m in front of frame ``fid``'s first-scanline camera."""
    pose = ds.gt_rspose(fid)
    z = rng.uniform(4, 20, n)
    Xc = np.column_stack([rng.uniform(-0.3, 0.3, n) * z, rng.uniform(-0.2, 0.2, n) * z, z])
    return (Xc - pose.t) @ pose.R  # R^T (Xc - t), row-wise


@pytest.fixture(scope="module")
def report_input(tmp_path_factory):
    """A dataset, fake localize/match outputs (frame 1 localised by every method, frame 3 not), the
    real evaluate stage on them, and a map of random points."""
    root = tmp_path_factory.mktemp("figs")
    ds = load_dataset(write_synthetic(root / "ds"))
    rng = np.random.default_rng(0)
    X = _points_seen_by(ds, 1, 60, rng)
    match_dir = root / "match"
    (match_dir).mkdir()
    proj, _ = ds.camera.project(ds.gt_rspose(1), X)
    art.write_matches(match_dir, 1, retrieved=np.zeros(0, int), kp=np.arange(60), point=np.arange(60), xy=proj,
                      x_norm=proj, s=np.zeros(60), X=X)
    inl = np.arange(60) % 6 != 0
    rows = []
    for method in METHODS:
        rows.append({"frame_id": 1, "method": method, "status": "ok", "n_matches": 60, "n_inliers": int(inl.sum()),
                     "runtime_s": 0.01, "gs_model": False, "vehicle_motion": False,
                     **art.pose_to_row(_estimate(ds, 1, method)), "crb_dtheta_rad": 1e-4, "crb_dt_m": 1e-3,
                     "crb_speed_kmh": 0.1, "crb_sigma_px": 0.5})
        rows.append({"frame_id": 3, "method": method, "status": "too_few_matches", "n_matches": 5, "n_inliers": 0,
                     "runtime_s": np.nan, "gs_model": False})

    def body(tmp):
        art.write_results(tmp, rows)
        art.write_inliers(tmp, 1, {m: inl for m in METHODS})
        return {"n": len(rows)}

    loc_dir = run_cached("localize", art.SCHEMA["localize"], root / "localize", {"test": 1}, {"dataset": ds.hash()}, body)
    cfg = load_config()
    ev = evaluate.main(cfg, ds.root, loc_dir, root / "evaluate")
    errors, motion, loc = art.read_errors(ev), art.read_motion(ev), art.read_results(loc_dir)
    table = table_rows(ds.name, errors, {"n_cameras": 3, "n_points3D": 500}, ds.trajectory_length_m())
    xyz = np.vstack([X, rng.normal(0, 10, (500, 3))])
    return {"ds": ds, "errors": errors, "motion": motion, "loc": loc, "table": table, "cfg": cfg,
            "match_dir": match_dir, "loc_dir": loc_dir, "xyz": xyz, "root": root}


def _legend_texts(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def test_pngs_and_the_map_page_are_written(report_input, tmp_path):
    r = report_input
    pngs = write_pdf(tmp_path, r["ds"], r["table"], r["errors"], r["motion"], r["cfg"].report, ["a note"],
                     r["match_dir"], r["loc"], r["loc_dir"], r["xyz"])
    assert [p.name for p in pngs] == list(art.REPORT_PNGS)
    for p in pngs:
        with Image.open(p) as im:
            assert im.format == "PNG"
            assert im.info["dpi"][0] == pytest.approx(figs.PNG_DPI, abs=0.5)
            assert min(im.size) >= 4 * figs.PNG_DPI  # a legible size, not a thumbnail
    pdf = (tmp_path / art.REPORT_PDF).read_bytes()
    # Table I, Figures 6, 7, 2, the 3D map, the example frame.
    assert len(re.findall(rb"/Type\s*/Page\b(?!s)", pdf)) == 6
    with Image.open(tmp_path / art.TABLE_PNG) as im:  # landscape A4
        assert im.size[0] / im.size[1] == pytest.approx(297 / 210, rel=0.01)


def test_legends_and_tables_use_the_paper_method_names(report_input):
    r = report_input
    ok = r["errors"][r["errors"].status == "ok"]
    rc = r["cfg"].report
    fig6 = figs.error_figure(ok, list(METHODS), rc.hist_bins, rc.rot_hist_max_rad, rc.trans_hist_max_m)
    assert _legend_texts(fig6) == PAPER_NAMES * 2
    t_of = dict(zip(r["ds"].frames.frame_id.astype(int), r["ds"].frames.t_first_row_s))
    fig7 = figs.speed_figure(np.zeros(2), np.zeros(2), ok, t_of, list(METHODS), rc.hist_bins,
                             rc.speed_hist_max_kmh, False)
    assert [f"estimated, {n}" for n in PAPER_NAMES] == _legend_texts(fig7)[1:4]
    up = -r["ds"].world_from_cam(np.array([0.35]))[0][:, :, 1].mean(0)
    fig3d = figs.map_figure(r["xyz"], np.zeros((2, 3)), estimated_centres(r["loc"], "rs_refined"), "rs_refined", up)
    assert any("RS + refinement" in t for t in _legend_texts(fig3d))
    for fig in (fig6, fig7, fig3d):
        assert not any(m in t for t in _legend_texts(fig) for m in METHODS), "a method id in a legend"
    ft = figs.table_figure("x", r["table"], read_paper_table(), "rs_refined", [], False)
    cells = [c.get_text().get_text() for ax in ft.axes for tab in ax.tables for c in tab.get_celld().values()]
    assert set(PAPER_NAMES) <= set(cells) and "paper (a)" in cells and "ours: x" in cells
    assert min(t.get_fontsize() for ax in ft.axes for tab in ax.tables for c in tab.get_celld().values()
               for t in [c.get_text()]) >= 9
    assert list(r["table"].method) == list(METHODS)  # the CSV rows keep the ids


def test_estimated_centres_are_minus_rt_t(report_input):
    r = report_input
    c = estimated_centres(r["loc"], "rs")
    p = art.pose_from_row(r["loc"][(r["loc"].method == "rs") & (r["loc"].frame_id == 1)].iloc[0])
    assert c.shape == (1, 3)
    np.testing.assert_allclose(p.R @ c[0] + p.t, 0, atol=1e-9)


@pytest.mark.parametrize("up", [(0, 0, 1), (0, 0, -1), (0, -1, 0.1), (0.9, 0.2, 0), (-1, 0, 0)])
def test_top_view_looks_down_the_up_axis(up):
    a, b, k, s = figs.view_axes(np.array(up, float))
    e = np.eye(3)
    assert k == int(np.argmax(np.abs(up))) and s == np.sign(up[k])
    np.testing.assert_array_equal(np.cross(e[a], e[b]), s * e[k])


def _readme_paper_rows() -> dict[str, tuple[float, float, float]]:
    """{"(a)": (rotation, centre, speed or NaN)} of the README's Table I "paper" columns."""
    out = {}
    for line in (ROOT / "README.md").read_text().splitlines():
        m = re.match(r"\| preset [a-e] / paper (\([a-e]\)) \|(.*)\|\s*$", line)
        if m:
            cells = [c.strip() for c in m.group(2).split("|")]
            out[m.group(1)] = tuple(float(cells[i]) if cells[i] else np.nan for i in (1, 3, 5))
    return out


def test_paper_rows_parse_and_match_the_readme():
    paper = read_paper_table()
    assert list(paper.columns) == PAPER_COLS and list(paper.dataset) == ["(a)", "(b)", "(c)", "(d)", "(e)"]
    readme = _readme_paper_rows()
    assert sorted(readme) == list(paper.dataset)
    for p in paper.itertuples():
        np.testing.assert_array_equal(readme[p.dataset], (p.median_dtheta_rad, p.median_dt_m, p.median_speed_err_kmh))


def test_paper_table_with_a_wrong_column_is_refused(tmp_path):
    bad = tmp_path / "p.csv"
    bad.write_text("# c\n" + ",".join(PAPER_COLS[:-1] + ["speed"]) + "\n(a),1,2,3,4,5,\n")
    with pytest.raises(ValueError, match="columns"):
        read_paper_table(bad)
    bad.write_text(",".join(PAPER_COLS) + "\n(a),1,2,3,,5,\n")
    with pytest.raises(ValueError, match="missing"):
        read_paper_table(bad)


def test_pngs_have_their_own_schema_ids_documented():
    ids = [art.schema_id("report", p) for p in art.REPORT_PNGS]
    assert len(set(ids)) == len(ids) and art.schema_id("report", art.TABLE_CSV) not in ids
    text = (ROOT / "docs" / "outputs.md").read_text()
    assert all(f"`{p}`" in text and i in text for p, i in zip(art.REPORT_PNGS, ids))
    assert art.schema_id("report", art.REPORT_PDF) in text


def test_table_page_shows_the_paper_numbers_as_printed():
    paper = read_paper_table()
    t = pd.DataFrame([{c: 0 for c in art.TABLE_COLS} | {"method": "rs_refined", "median_dtheta_rad": 1e-4,
                                                           "median_dt_m": 2e-3, "median_speed_err_kmh": 0.3}])
    fig = figs.table_figure("x", t, paper, "rs_refined", [], False)
    cells = {c.get_text().get_text() for ax in fig.axes for tab in ax.tables for c in tab.get_celld().values()}
    assert {"0.1698", "0.2975", "0.0539", "0.0109", "2.01", "3.4", "215936"} <= cells
