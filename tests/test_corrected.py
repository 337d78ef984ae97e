"""The corrected calibration (``rspose.diagnosis.corrected``) and the folder made from it
(``rspose.dataset.derived``, ``python -m rspose.dataset corrected``).

Per effect: a true dataset D0 is written, and a copy D1 whose *declared* values are off by a known
theta as the diagnosis's forward models define it (:mod:`rspose.diagnosis.effects`, written out here
independently: focal declared = true (1 + e), true k1 = declared k1 + k, true readout = declared
(1 + e), declared cam_from_ins translation = true + d, declared rotation = exp([a]) true, INS rows
stamped t + m for the pose of time t, declared direction the opposite / other axis of the true
one). Two checks: the forward model applied to D1's GPS/INS world at theta reproduces D0's camera
and motion (the perturbation follows the diagnosis's convention), and the corrected yaml, made from
D1 and theta, gives a dataset with D0's camera, cam_from_ins and ground truth per scanline.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from rspose.camera import RollingShutterCamera
from rspose.dataset import DatasetError, load_dataset
from rspose.dataset.derived import derived_dataset
from rspose.dataset.platform import Platform
from rspose.dataset.writer import write_metadata
from rspose.diagnosis.corrected import (CORRECTED_NAME, corrected_calibration, corrected_yaml, named_effects,
                                        write_corrected)
from rspose.diagnosis.registry import CATALOGUE
from rspose.diagnosis.twin import ins_world
from rspose.geometry import rotmat_to_quat, so3_exp
from rspose.render.effects import OPPOSITE, OTHER_AXIS

W, H = 40, 30
READOUT = 0.05
FRAME_TIMES = [0.2 + 0.25 * i for i in range(6)]
CAM_FROM_INS = (so3_exp(np.array([-np.pi / 2, 0.0, 0.0])) @ so3_exp(np.array([0.0, 0.0, 0.05])),
                np.array([0.1, -1.2, 0.4]))
S = np.linspace(0.0, READOUT, 5)


def world_from_ins(t):
    t = np.asarray(t, float)
    p = np.stack([3.0 * t + 0.2 * t**2, 0.5 * t, 0.1 * np.sin(t)], axis=-1)
    R = so3_exp(np.stack([0.05 * np.sin(2 * t), 0.02 * t, 0.3 * t], axis=-1))
    return R, p


def camera(model="PINHOLE", params=(35.0, 36.0, 20.0, 15.0), readout=READOUT, direction="top_to_bottom"):
    return RollingShutterCamera.create(model, W, H, list(params), readout, direction)


def write(folder: Path, cam=None, cam_from_ins=CAM_FROM_INS, ins_stamp_shift=0.0, name="truth",
          platform=None) -> Path:
    """A dataset whose INS rows carry the pose of time t stamped t + ins_stamp_shift."""
    t = np.round(np.arange(0.0, 2.0 + 1e-9, 0.01), 6)
    R, p = world_from_ins(t)
    ids = list(range(len(FRAME_TIMES)))
    names = [f"{i:06d}.png" for i in ids]
    write_metadata(folder, name, cam or camera(), cam_from_ins, ids, names, FRAME_TIMES, t + ins_stamp_shift,
                   p, rotmat_to_quat(R), platform=platform)
    rng = np.random.default_rng(0)
    for n in names:
        cv2.imwrite(str(folder / "images" / n), rng.integers(0, 255, (H, W), dtype=np.uint8))
    return folder


def perturbed(name: str, theta: np.ndarray, base_cam: RollingShutterCamera):
    """D1's write() arguments: D0's declared values off by theta (the module docstring's definitions)."""
    th = np.asarray(theta, float)
    p = [float(x) for x in base_cam.camera.params]
    kw = {}
    if name == "focal_error":
        q = list(p)
        q[0], q[1] = p[0] * (1 + th[0]), p[1] * (1 + th[0])
        kw["cam"] = camera(base_cam.model, q)
    elif name == "lens_distortion":
        q = list(p)
        q[4] = p[4] - th[0]
        kw["cam"] = camera(base_cam.model, q)
    elif name == "readout_time_error":
        kw["cam"] = camera(base_cam.model, p, readout=base_cam.readout_time_s / (1 + th[0]))
    elif name == "rs_direction":
        decl = OPPOSITE[base_cam.direction] if th[0] == 1 else OTHER_AXIS[base_cam.direction]
        kw["cam"] = camera(base_cam.model, p, direction=decl)
    elif name == "lever_arm":
        kw["cam_from_ins"] = (CAM_FROM_INS[0], CAM_FROM_INS[1] + th)
    elif name == "boresight":
        kw["cam_from_ins"] = (so3_exp(th) @ CAM_FROM_INS[0], CAM_FROM_INS[1])
    elif name == "ins_time_offset":
        kw["ins_stamp_shift"] = th[0]
    else:
        raise AssertionError(name)
    kw.setdefault("cam", base_cam)
    return kw


def assert_same_camera(a: RollingShutterCamera, b: RollingShutterCamera):
    """Same projection of points over the image, same readout and direction."""
    rng = np.random.default_rng(1)
    X = np.c_[rng.uniform(-0.5, 0.5, (50, 2)), rng.uniform(1.0, 3.0, 50)]
    np.testing.assert_allclose(a.img_from_cam(X), b.img_from_cam(X), atol=1e-6)
    assert a.readout_time_s == pytest.approx(b.readout_time_s, abs=1e-12) and a.direction == b.direction


def assert_same_truth(a, b, atol_m=1e-7, atol_rad=1e-9):
    for f in a.frame_ids:
        (Ra, ta), (Rb, tb) = a.gt_scanline_poses(f, S), b.gt_scanline_poses(f, S)
        np.testing.assert_allclose(Ra, Rb, atol=atol_rad)
        np.testing.assert_allclose(ta, tb, atol=atol_m)


def report_for(name, theta):
    return {"verdict": name, "ambiguous": [],
            "effects": [{"name": name, "theta": list(np.atleast_1d(theta)), "residual_attenuation": 1.0}]}


CASES = {
    "focal_error": [0.03],
    "lens_distortion": [0.05],
    "readout_time_error": [0.2],
    "rs_direction_opposite": [1.0],
    "rs_direction_other_axis": [2.0],
    "lever_arm": [0.05, -0.1, 0.08],
    "boresight": [0.004, -0.006, 0.01],
    "ins_time_offset": [0.021],
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_correction_undoes_a_known_perturbation(case, tmp_path):
    name = case.rpartition("_opposite")[0] or case.rpartition("_other_axis")[0] or case
    theta = np.array(CASES[case])
    base_cam = camera("OPENCV", (35.0, 36.0, 20.0, 15.0, 0.02, 0.0, 0.0, 0.0)) if name == "lens_distortion" else camera()
    d0 = load_dataset(write(tmp_path / "d0", cam=base_cam))
    d1 = load_dataset(write(tmp_path / "d1", name="perturbed", **perturbed(name, theta, base_cam)))
    # the perturbation follows the forward model: theta applied to D1's GPS/INS world gives D0
    w1 = CATALOGUE[name].apply(ins_world(d1, 0.0), theta, d1, np.random.default_rng(0))
    w0 = ins_world(d0, 0.0)
    assert_same_camera(w1.true_camera, d0.camera)
    for f in d0.frame_ids:
        for a, b in zip(w1.true_motion[f].cam_from_world(S), w0.true_motion[f].cam_from_world(S)):
            np.testing.assert_allclose(a, b, atol=1e-9)
    # without the correction D1 is off (the check below can fail)
    if name in ("lever_arm", "boresight", "ins_time_offset"):
        with pytest.raises(AssertionError):
            assert_same_truth(d1, d0)
    else:
        with pytest.raises(AssertionError):
            assert_same_camera(d1.camera, d0.camera)
    text = corrected_yaml(report_for(name, theta), d1)
    fixed = derived_dataset(d1.root, text, tmp_path / "fixed")
    assert fixed.name == "perturbed-corrected"
    assert_same_camera(fixed.camera, d0.camera)
    np.testing.assert_allclose(fixed.cam_from_ins[0], d0.cam_from_ins[0], atol=1e-12)
    np.testing.assert_allclose(fixed.cam_from_ins[1], d0.cam_from_ins[1], atol=1e-9)
    assert_same_truth(fixed, d0)
    meta = yaml.safe_load(text)
    assert meta["format"] == ("rspose-dataset/1.1" if name == "ins_time_offset" else "rspose-dataset/1")
    if name == "focal_error":
        assert meta["camera"]["model"] == "PINHOLE"   # not widened to an OPENCV without distortion
        np.testing.assert_allclose(meta["camera"]["params"], [35.0, 36.0, 20.0, 15.0], rtol=1e-11)
    if name == "ins_time_offset":
        assert meta["ins"]["time_offset_s"] == pytest.approx(0.021, abs=1e-12)


def test_several_effects_at_once_and_what_is_not_applied(tmp_path):
    """focal, readout, boresight, lever arm and time offset together; the lever arm and boresight
    compose to second order (the boresight's forward model turns about the declared translation),
    so the centre is within |a| |d| of the truth."""
    a, d, e, r, m = np.array([0.004, -0.006, 0.01]), np.array([0.05, -0.1, 0.08]), 0.03, 0.2, 0.015
    d0 = load_dataset(write(tmp_path / "d0", platform=Platform("car")))
    p = [35.0 * (1 + e), 36.0 * (1 + e), 20.0, 15.0]
    d1 = load_dataset(write(tmp_path / "d1", cam=camera(params=p, readout=READOUT / (1 + r)), name="perturbed",
                            cam_from_ins=(so3_exp(a) @ CAM_FROM_INS[0], CAM_FROM_INS[1] + d), ins_stamp_shift=m,
                            platform=Platform("car")))
    named = [{"name": "boresight", "value": list(a), "magnitude": float(np.linalg.norm(a))},
             {"name": "image_noise", "magnitude": 7.0},
             {"name": "focal_error", "magnitude": e},
             {"name": "angular_velocity", "magnitude": 0.2},
             {"name": "lever_arm", "value": list(d), "magnitude": float(np.linalg.norm(d))},
             {"name": "ins_time_offset", "magnitude": m},
             {"name": "readout_time_error", "magnitude": r},
             {"name": "rolling_shutter_wobble", "magnitude": 1.0}]
    report = {"verdict": "boresight", "named": named, "effects": [
        {"name": "boresight", "theta": [1.0, 0.0, 0.0], "residual_attenuation": 1.0}]}   # named wins
    assert [n for n, _ in named_effects(report)] == [x["name"] for x in named]
    corr = corrected_calibration(d1, named_effects(report))
    assert [n for n, _, _ in corr.applied] == ["readout_time_error", "ins_time_offset", "lever_arm", "boresight",
                                               "focal_error"]   # catalogue order
    assert dict(corr.not_applied) == {"image_noise": "a noise effect, not a declared field",
                                      "angular_velocity": "a per-frame effect, not a declared field",
                                      "rolling_shutter_wobble": "not an effect of this diagnosis's catalogue"}
    out = tmp_path / "report"
    out.mkdir()
    path = write_corrected(report, d1, out)
    assert path == out / CORRECTED_NAME
    text = path.read_text()
    head = [ln for ln in text.splitlines() if ln.startswith("#")]
    assert any("image_noise = [7]: a noise effect" in ln for ln in head)
    assert any(ln.startswith("#   lever_arm = [0.05, -0.1, 0.08] m: ins.cam_from_ins") for ln in head)
    fixed = derived_dataset(d1.root, text, tmp_path / "fixed")
    assert fixed.platform == Platform("car") and fixed.meta["format"] == "rspose-dataset/1.1"
    assert_same_camera(fixed.camera, d0.camera)
    np.testing.assert_allclose(fixed.cam_from_ins[0], d0.cam_from_ins[0], atol=1e-12)
    second = np.linalg.norm(a) * np.linalg.norm(d)
    assert np.linalg.norm(fixed.cam_from_ins[1] - d0.cam_from_ins[1]) <= second
    assert_same_truth(fixed, d0, atol_m=2 * second)


def test_verdict_alone_uses_the_reported_value_and_none_applies_nothing(tmp_path):
    d1 = load_dataset(write(tmp_path / "d1", cam=camera(params=[35.0 * 1.04, 36.0 * 1.04, 20.0, 15.0])))
    report = {"verdict": "focal_error", "ambiguous": ["focal_error", "lever_arm"], "effects": [
        {"name": "lever_arm", "theta": [0.1, 0.0, 0.0], "residual_attenuation": 1.0},
        {"name": "focal_error", "theta": [0.04 * 0.9], "residual_attenuation": 0.9}]}
    (n, th), = named_effects(report)
    assert n == "focal_error" and th == pytest.approx([0.04])
    meta = yaml.safe_load(corrected_yaml(report, d1))
    np.testing.assert_allclose(meta["camera"]["params"], [35.0, 36.0, 20.0, 15.0], rtol=1e-11)
    assert meta["ins"]["cam_from_ins"] == d1.meta["ins"]["cam_from_ins"]   # the ambiguous lever arm: not applied
    for verdict in ("none", "unexplained"):
        text = corrected_yaml({**report, "verdict": verdict}, d1)
        meta = yaml.safe_load(text)
        assert "# Applied: nothing" in text
        assert {k: v for k, v in meta.items() if k != "name"} == {k: v for k, v in d1.meta.items() if k != "name"}


def test_a_vector_effect_without_its_vector_is_not_applied(tmp_path):
    d1 = load_dataset(write(tmp_path / "d1"))
    corr = corrected_calibration(d1, named_effects({"named": [{"name": "boresight", "magnitude": 0.01}]}))
    assert corr.applied == [] and corr.not_applied == [
        ("boresight", "the report gives 1 value(s), the effect has 3 finite parameter(s)")]
    np.testing.assert_array_equal(corr.corrected.cam_from_ins[0], d1.cam_from_ins[0])


def test_derived_folder_refuses_the_same_name_an_existing_folder_and_a_bad_yaml(tmp_path):
    d0 = write(tmp_path / "d0")
    text = (d0 / "dataset.yaml").read_text()
    with pytest.raises(DatasetError, match="needs its own name, not 'truth'"):
        derived_dataset(d0, text, tmp_path / "x")
    (tmp_path / "exists").mkdir()
    with pytest.raises(DatasetError, match="already exists"):
        derived_dataset(d0, text.replace("name: truth", "name: other"), tmp_path / "exists")
    bad = text.replace("name: truth", "name: other").replace("readout_time_s: 0.05", "readout_time_s: -1")
    with pytest.raises(DatasetError, match="readout_time_s"):
        derived_dataset(d0, bad, tmp_path / "bad")
    assert not (tmp_path / "bad").exists() and not (tmp_path / "x").exists()
    ds = derived_dataset(d0, text.replace("name: truth", "name: other"), tmp_path / "copied", copy=True)
    assert not (tmp_path / "copied" / "images").is_symlink() and ds.hash() != load_dataset(d0).hash()


def test_cli_corrected_makes_a_loadable_folder_of_links(tmp_path):
    d1 = load_dataset(write(tmp_path / "d1", cam=camera(params=[35.0 * 1.04, 36.0 * 1.04, 20.0, 15.0])))
    yml = tmp_path / CORRECTED_NAME
    yml.write_text(corrected_yaml(report_for("focal_error", [0.04]), d1))
    run = lambda *a: subprocess.run([sys.executable, "-m", "rspose.dataset", "corrected", *map(str, a)],
                                    capture_output=True, text=True)
    r = run(d1.root, yml, tmp_path / "new")
    assert r.returncode == 0, r.stderr
    assert "dataset      truth-corrected" in r.stdout
    assert (tmp_path / "new" / "images").is_symlink() and (tmp_path / "new" / "ins.csv").is_symlink()
    assert (tmp_path / "new" / "dataset.yaml").read_text() == yml.read_text()
    r = run(d1.root, yml, tmp_path / "new")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "already exists" in r.stderr
    r = run(d1.root, tmp_path / "missing.yaml", tmp_path / "new2")
    assert r.returncode == 2 and r.stderr.count("\n") == 1


KITTI = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "kitti-seq1"
KITTI_FRAMES = 21          # 11 map frames, 10 queries
FOCAL_ERROR = 0.03         # declared focal = true (1 + e)


@pytest.mark.heavy
@pytest.mark.xdist_group("pipeline_corrected")
@pytest.mark.skipif(not KITTI.exists(), reason=f"{KITTI} not found")
def test_corrected_yaml_gives_back_the_errors_of_the_unperturbed_dataset(tmp_path):
    """A KITTI excerpt (real images and GPS/INS), a copy declaring a focal length 3 % too long,
    and the copy made from the corrected yaml of a report that names focal_error = 0.03 (what the
    diagnosis reports for it): the whole pipeline on each, under its own name. The perturbed copy
    is worse; the corrected one gives the excerpt's errors."""
    from rspose.dataset.subset import subset_dataset
    from pipeline.run import run_pipeline
    from rspose.stages.config import load_config
    from rspose.stages.executor import make_executor
    import pandas as pd

    d0 = load_dataset(subset_dataset(KITTI, tmp_path / "k0", KITTI_FRAMES, name="kitti-excerpt"))
    meta = yaml.safe_load((d0.root / "dataset.yaml").read_text())
    meta["name"] = "kitti-excerpt-focal"
    meta["camera"]["params"][:2] = [p * (1 + FOCAL_ERROR) for p in meta["camera"]["params"][:2]]
    d1 = derived_dataset(d0.root, yaml.safe_dump(meta, sort_keys=False), tmp_path / "k1")
    d2 = derived_dataset(d1.root, corrected_yaml(report_for("focal_error", [FOCAL_ERROR]), d1), tmp_path / "k2")
    assert d2.name == "kitti-excerpt-focal-corrected"
    ex = make_executor(2, quiet=True)
    try:
        tables = {}
        for ds in (d0, d1, d2):
            # The effect sizes below were measured on maps without the phantom filter; with it the
            # 10-query excerpt's own centre median moves 6.31 -> 6.98 mm and the 3 % focal error's
            # cost falls to 2.5 %, inside a 10-frame median's spread (docs/sideways.md section 5).
            dirs = run_pipeline(load_config(None, ("map.phantoms.enabled=false",)), ds.root, tmp_path / "build",
                                tmp_path / "reports", executor=ex)
            assert dirs["report"].name == ds.name
            tables[ds.name] = pd.read_csv(dirs["report"] / "table_I.csv").set_index("method")
    finally:
        ex.close()
    t0, t1, t2 = (tables[n] for n in (d0.name, d1.name, d2.name))
    # the 3 % focal error costs this excerpt about 10 % of its centre error (measured: 6.96 mm against 6.31)
    assert t1.loc["rs_refined", "median_dt_m"] >= 1.05 * t0.loc["rs_refined", "median_dt_m"], (t0, t1)
    for m in ("rs_refined", "gs_refined"):
        for q in ("median_dtheta_rad", "median_dt_m"):
            assert t2.loc[m, q] == pytest.approx(t0.loc[m, q], rel=0.02), (m, q, t0.loc[m, q], t2.loc[m, q])
        assert t2.loc[m, "n_localized"] == t0.loc[m, "n_localized"]
    print({n: t.loc["rs_refined", ["median_dtheta_rad", "median_dt_m"]].to_dict() for n, t in tables.items()})


def test_the_pdf_page_lists_declared_and_corrected_fields(tmp_path):
    """The corrected calibration as the PDF shows it (``report.corrected_lines``): the applied effect
    with its unit, the changed field declared beside corrected, and what was not applied; a page
    of the PDF when the dataset is given."""
    from matplotlib.backends.backend_pdf import PdfPages

    from rspose.diagnosis.report import _page_corrected, corrected_lines

    d1 = load_dataset(write(tmp_path / "d1", name="perturbed", **perturbed("focal_error", np.array([0.03]), camera())))
    report = {"verdict": "focal_error", "ambiguous": [], "effects": [],
              "named": [{"name": "focal_error", "magnitude": 0.03}, {"name": "image_noise", "magnitude": 7.0}]}
    lines = corrected_lines(report, d1)
    text = "\n".join(lines)
    assert "focal_error = [0.03] (rel.): changes camera" in text
    i = next(k for k, line in enumerate(lines) if line.strip() == "camera:")
    assert "declared" in lines[i + 1] and "corrected" in lines[i + 2]
    assert "36.05" in lines[i + 1] and "35" in lines[i + 2]      # fx declared 35 x 1.03, corrected 35
    assert "not applied: image_noise (a noise effect, not a declared field)" in text
    none = corrected_lines({"verdict": "none", "effects": [], "named": []}, d1)
    assert "nothing applied" in none[1]
    with PdfPages(tmp_path / "p.pdf") as pdf:
        _page_corrected(pdf, report, d1)
    assert (tmp_path / "p.pdf").stat().st_size > 1000
