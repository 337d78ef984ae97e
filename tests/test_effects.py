"""Every effect of the catalogue changes the data as defined, and nothing leaks into the dataset folder.

Each test renders a micro version of the ``tiny`` preset (3 frames, 96x128)
with and without one effect, same seed, and compares. Quaternions scalar-first.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
import yaml

from rspose.dataset import load_dataset
from rspose.geometry import quat_to_rotmat, rotation_angle, so3_exp, so3_log
from rspose.render.effects import CATALOGUE, EffectError, parse_effects
from rspose.render.generate import generate, load_preset, load_truth
from rspose.validation import protocol as P

pytestmark = pytest.mark.xdist_group("render-effects")
FORMAT_FILES = {"dataset.yaml", "frames.csv", "ins.csv", "images"}


def micro_preset():
    p = load_preset("tiny")
    p.frames = 3
    p.camera.width, p.camera.height = 96, 128
    p.render.workers = 1
    return p


_CACHE: dict[str, tuple[Path, dict]] = {}


def render(tmp_root: Path, effects: dict) -> tuple[Path, dict]:
    key = json.dumps(effects, sort_keys=True)
    if key not in _CACHE:
        tag = "base" if not effects else "-".join(f"{k}" for k in effects)
        out = tmp_root / tag
        truth = tmp_root / f"{tag}.truth.npz"
        generate(micro_preset(), out, effects=effects, truth_out=truth, workers=1, progress=False, log=lambda *a: None)
        _CACHE[key] = (out, load_truth(truth))
    return _CACHE[key]


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    _CACHE.clear()
    return tmp_path_factory.mktemp("effects")


def images(d: Path) -> np.ndarray:
    return np.stack([cv2.imread(str(p), cv2.IMREAD_GRAYSCALE).astype(float) for p in sorted((d / "images").glob("*.png"))])


def read(d: Path, name: str) -> bytes:
    return (d / name).read_bytes()


def assert_no_leak(d: Path, base: Path, effect: str, ins_may_change: bool = False) -> None:
    """The folder holds only format files, declares the nominal values, never names the effect."""
    assert {p.name for p in d.iterdir()} == FORMAT_FILES
    assert read(d, "dataset.yaml") == read(base, "dataset.yaml"), "declared calibration must stay nominal"
    assert read(d, "frames.csv") == read(base, "frames.csv")
    if not ins_may_change:
        assert read(d, "ins.csv") == read(base, "ins.csv")
    for name in ("dataset.yaml", "frames.csv", "ins.csv"):
        assert effect not in read(d, name).decode()
    load_dataset(d, check_images="full")


def speeds_and_rates(truth: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per frame: camera-centre speed and angular rate (rad/s) over the readout, from the true scanline poses."""
    R = truth["cam_from_world_R"]
    t = truth["cam_from_world_t"]
    s = truth["scanline_s"]
    C = -np.einsum("fnji,fnj->fni", R, t)
    ds = s[-1] - s[0]
    rate = np.array([np.linalg.norm(so3_log(R[f, -1] @ R[f, 0].T)) / ds for f in range(len(R))])
    v0 = np.linalg.norm(C[:, 1] - C[:, 0], axis=1) / (s[1] - s[0])
    v1 = np.linalg.norm(C[:, -1] - C[:, -2], axis=1) / (s[-1] - s[-2])
    return np.c_[v0, v1], rate


def test_catalogue_names_and_parsing():
    assert set(CATALOGUE) == {"angular_velocity", "readout_time_error", "lens_distortion", "ins_noise",
                              "ins_time_offset", "lever_arm", "boresight", "focal_error", "acceleration",
                              "image_noise", "motion_blur", "rs_direction"}
    assert parse_effects(["ins_noise=0.1", "rs_direction=left_to_right"]) == {"ins_noise": 0.1, "rs_direction": "left_to_right"}
    for bad in (["nope=1"], ["ins_noise"], ["ins_noise=abc"], ["ins_noise=-1"], ["ins_noise=1", "ins_noise=2"]):
        with pytest.raises(EffectError):
            parse_effects(bad)


def test_same_seed_same_bytes(root, tmp_path):
    base, _ = render(root, {})
    again = tmp_path / "again"
    generate(micro_preset(), again, workers=2, progress=False, log=lambda *a: None)
    for name in ("dataset.yaml", "frames.csv", "ins.csv"):
        assert read(again, name) == read(base, name)
    for p in sorted((base / "images").glob("*.png")):
        assert (again / "images" / p.name).read_bytes() == p.read_bytes()
    other = tmp_path / "other-seed"
    generate(micro_preset(), other, seed=12345, workers=1, progress=False, log=lambda *a: None)
    assert read(other, "ins.csv") != read(base, "ins.csv")


def test_truth_must_be_outside_the_folder(root, tmp_path):
    with pytest.raises(ValueError, match="outside the dataset folder"):
        generate(micro_preset(), tmp_path / "ds", truth_out=tmp_path / "ds" / "truth.npz", progress=False, log=lambda *a: None)


def test_angular_velocity(root):
    base, tb = render(root, {})
    d, te = render(root, {"angular_velocity": 0.5})
    _, rate_b = speeds_and_rates(tb)
    _, rate_e = speeds_and_rates(te)
    # the extra rotation rate is 0.5 rad/s about a random axis: |w_e - w_b| = 0.5
    Rb, Re = tb["cam_from_world_R"], te["cam_from_world_R"]
    ds = tb["scanline_s"][-1] - tb["scanline_s"][0]
    for f in range(len(Rb)):
        wb = so3_log(Rb[f, -1] @ Rb[f, 0].T) / ds
        we = so3_log(Re[f, -1] @ Re[f, 0].T) / ds
        assert np.linalg.norm(we - wb) == pytest.approx(0.5, rel=0.03)
    # recorded by the INS: the ground truth of the dataset shows it too
    gb, ge = load_dataset(base), load_dataset(d)
    for f in gb.frame_ids:
        assert np.linalg.norm(ge.gt_rspose(f).w - gb.gt_rspose(f).w) == pytest.approx(0.5, rel=0.05)
    assert np.abs(images(d) - images(base)).mean() > 1.0
    assert_no_leak(d, base, "angular_velocity", ins_may_change=True)


def test_acceleration(root):
    base, tb = render(root, {})
    d, te = render(root, {"acceleration": 3.0})
    vb, _ = speeds_and_rates(tb)
    ve, _ = speeds_and_rates(te)
    ds = tb["scanline_s"][-1] - tb["scanline_s"][0]
    extra = ((ve[:, 1] - ve[:, 0]) - (vb[:, 1] - vb[:, 0])) / ds  # change of speed over the readout
    np.testing.assert_allclose(extra, 3.0, rtol=0.03)
    # 0.5 * 3 m/s^2 * (36 ms)^2 = 2 mm: a small, but real, change of the pixels
    assert (images(d) != images(base)).any()
    assert_no_leak(d, base, "acceleration", ins_may_change=True)


def test_readout_time_error(root):
    base, tb = render(root, {})
    d, te = render(root, {"readout_time_error": 0.2})
    assert te["meta"]["camera_true"]["rolling_shutter"]["readout_time_s"] == pytest.approx(0.072 * 1.2)
    assert load_dataset(d).camera.readout_time_s == pytest.approx(0.072)
    assert te["scanline_s"][-1] == pytest.approx(1.2 * tb["scanline_s"][-1])
    assert np.abs(images(d) - images(base)).mean() > 0.05
    assert_no_leak(d, base, "readout_time_error")


def test_lens_distortion(root):
    base, tb = render(root, {})
    d, te = render(root, {"lens_distortion": 0.08})
    assert te["meta"]["camera_true"]["camera"]["params"][3] == pytest.approx(-0.02 + 0.08)
    assert load_dataset(d).camera.camera.params[3] == pytest.approx(-0.02)
    diff = np.abs(images(d) - images(base)).mean(axis=0)
    H, W = diff.shape
    centre = diff[H // 2 - 8:H // 2 + 8, W // 2 - 8:W // 2 + 8].mean()
    border = np.r_[diff[:10].ravel(), diff[-10:].ravel()].mean()
    assert border > 3 * centre and border > 2.0  # radial: grows away from the centre
    assert_no_leak(d, base, "lens_distortion")


def test_focal_error(root):
    base, tb = render(root, {})
    d, te = render(root, {"focal_error": 0.05})
    f_true = te["meta"]["camera_true"]["camera"]["params"][0]
    f_decl = load_dataset(d).camera.camera.params[0]
    assert f_decl == pytest.approx(f_true * 1.05)
    assert f_decl == pytest.approx(tb["meta"]["camera_true"]["camera"]["params"][0])
    assert np.abs(images(d) - images(base)).mean() > 0.5
    assert_no_leak(d, base, "focal_error")


def test_lever_arm_and_boresight(root):
    base, tb = render(root, {})
    d1, t1 = render(root, {"lever_arm": 0.25})
    d2, t2 = render(root, {"boresight": 0.02})
    decl = t1["meta"]["cam_from_ins_declared"]
    true = t1["meta"]["cam_from_ins_true"]
    assert np.linalg.norm(np.subtract(decl["t"], true["t"])) == pytest.approx(0.25, rel=1e-9)
    np.testing.assert_allclose(decl["q_wxyz"], true["q_wxyz"], atol=1e-12)
    decl, true = t2["meta"]["cam_from_ins_declared"], t2["meta"]["cam_from_ins_true"]
    ang = rotation_angle(quat_to_rotmat(np.array(decl["q_wxyz"])) @ quat_to_rotmat(np.array(true["q_wxyz"])).T)
    assert ang == pytest.approx(0.02, rel=1e-6)
    np.testing.assert_allclose(decl["t"], true["t"], atol=1e-12)
    # the dataset's ground truth (INS * declared rig) is now off by exactly the error
    C_true = -np.einsum("nji,nj->ni", t1["cam_from_world_R"][0], t1["cam_from_world_t"][0])
    ds = load_dataset(d1)
    R, t = ds.gt_scanline_poses(0, t1["scanline_s"])
    C_gt = -np.einsum("nji,nj->ni", R, t)
    assert np.linalg.norm(C_gt - C_true, axis=1).mean() == pytest.approx(0.25, rel=0.02)
    for d, name in ((d1, "lever_arm"), (d2, "boresight")):
        assert np.abs(images(d) - images(base)).mean() > 0.2
        assert_no_leak(d, base, name)
    # The validation rebuilds the true effect vectors from the seed alone (its where oracle needs
    # them): the diagnosis's parametrisation, declared t = true t + theta and declared R = expm(theta) true R.
    seed = micro_preset().seed
    d_lever = P.true_theta("lever_arm", 0.25, seed)
    np.testing.assert_allclose(np.subtract(t1["meta"]["cam_from_ins_declared"]["t"],
                                           t1["meta"]["cam_from_ins_true"]["t"]), d_lever, atol=1e-12)
    a = P.true_theta("boresight", 0.02, seed)
    R_decl = quat_to_rotmat(np.array(decl["q_wxyz"]))
    R_true = quat_to_rotmat(np.array(true["q_wxyz"]))
    np.testing.assert_allclose(so3_exp(a) @ R_true, R_decl, atol=1e-12)
    # A drawn vector value reaches the renderer as its norm only: its direction must not matter.
    np.testing.assert_allclose(P.true_theta("boresight", [0.0, 0.0, -0.02], seed), a, atol=1e-15)
    np.testing.assert_allclose(P.true_theta("lever_arm", [0.15, 0.2, 0.0], seed), d_lever, atol=1e-15)
    assert P.true_theta("focal_error", -0.02, seed).tolist() == [-0.02]


def test_rs_direction(root):
    base, tb = render(root, {})
    d, te = render(root, {"rs_direction": 1})
    assert te["meta"]["camera_true"]["rolling_shutter"]["direction"] == "bottom_to_top"
    assert load_dataset(d).camera.direction == "top_to_bottom"
    assert np.abs(images(d) - images(base)).mean() > 0.05
    assert_no_leak(d, base, "rs_direction")


def test_ins_noise(root):
    base, _ = render(root, {})
    d, te = render(root, {"ins_noise": 0.1})
    a, b = pd.read_csv(base / "ins.csv"), pd.read_csv(d / "ins.csv")
    np.testing.assert_array_equal(a.t_s, b.t_s)
    dp = (b[["tx", "ty", "tz"]] - a[["tx", "ty", "tz"]]).to_numpy()
    rms = np.sqrt((dp**2).mean())
    assert 0.02 < rms < 0.3  # Gauss-Markov, sigma 0.1 m, tau 2 s over a ~5 s window
    qa, qb = a[["qw", "qx", "qy", "qz"]].to_numpy(), b[["qw", "qx", "qy", "qz"]].to_numpy()
    ang = rotation_angle(quat_to_rotmat(qb) @ np.swapaxes(quat_to_rotmat(qa), 1, 2))
    assert 2e-4 < np.sqrt((ang**2).mean()) < 3e-3  # sigma 1 mrad per axis
    assert te["meta"]["ins_noise"]["orientation_sigma_rad"] == pytest.approx(1e-3)
    # smooth (correlated) noise, not white jitter
    assert np.abs(np.diff(dp, axis=0)).mean() < 0.1 * np.abs(dp).mean()
    np.testing.assert_array_equal(images(d), images(base))
    assert_no_leak(d, base, "ins_noise", ins_may_change=True)


def test_ins_time_offset(root):
    base, _ = render(root, {})
    d, _ = render(root, {"ins_time_offset": 0.05})
    a, b = pd.read_csv(base / "ins.csv"), pd.read_csv(d / "ins.csv")
    np.testing.assert_allclose(b.t_s - a.t_s, 0.05, atol=2e-6)
    np.testing.assert_array_equal(b[["tx", "ty", "tz"]].to_numpy(), a[["tx", "ty", "tz"]].to_numpy())
    np.testing.assert_array_equal(images(d), images(base))
    assert_no_leak(d, base, "ins_time_offset", ins_may_change=True)


def test_image_noise(root):
    base, _ = render(root, {})
    d, _ = render(root, {"image_noise": 6.0})
    diff = images(d) - images(base)
    inner = diff[:, 5:-5, 5:-5]
    assert abs(inner.mean()) < 0.3
    assert inner.std() == pytest.approx(6.0, rel=0.1)
    assert_no_leak(d, base, "image_noise")


def test_motion_blur(root):
    base, _ = render(root, {})
    d, _ = render(root, {"motion_blur": 0.04})

    def sharpness(st):  # the lower third sees the nearby ground, which moves fastest in the image
        return np.mean([np.abs(cv2.Laplacian(cv2.GaussianBlur(im, (0, 0), 1.0), cv2.CV_64F))[-40:].mean() for im in st])

    assert sharpness(images(d)) < 0.9 * sharpness(images(base))
    assert_no_leak(d, base, "motion_blur")
