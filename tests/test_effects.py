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
from rspose.render.effects import CATALOGUE, OUT_OF_CATALOGUE, EffectError, parse_effects
from rspose.render.generate import Rendering, calibration_axes, generate, load_preset, load_truth, render_image, timestamp_jitter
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


NEW_EFFECTS = ("principal_point", "k2", "tangential", "aspect", "timestamp_jitter", "ins_clock_drift",
               "mount_vibration", "nonlinear_line_timing", "moving_cars")


def test_catalogue_names_and_parsing():
    assert set(CATALOGUE) == {"angular_velocity", "readout_time_error", "lens_distortion", "ins_noise",
                              "ins_time_offset", "lever_arm", "boresight", "focal_error", "acceleration",
                              "image_noise", "motion_blur", "rs_direction", *NEW_EFFECTS}
    assert parse_effects(["ins_noise=0.1", "rs_direction=left_to_right"]) == {"ins_noise": 0.1, "rs_direction": "left_to_right"}
    assert parse_effects(["principal_point=-2.5", "moving_cars=3", "nonlinear_line_timing=-0.4"]) == {
        "principal_point": -2.5, "moving_cars": 3.0, "nonlinear_line_timing": -0.4}
    for bad in (["nope=1"], ["ins_noise"], ["ins_noise=abc"], ["ins_noise=-1"], ["ins_noise=1", "ins_noise=2"],
                ["timestamp_jitter=-0.001"], ["mount_vibration=-1"], ["aspect=-1"], ["nonlinear_line_timing=1"],
                ["moving_cars=1.5"], ["moving_cars=-1"]):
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


# ------------------------------------------- camera-grade, timing and out-of-catalogue effects
def world(effects: dict, seed: int | None = None) -> Rendering:
    p = micro_preset()
    return Rendering(p, p.seed if seed is None else seed, effects)


def truth_arrays(w: Rendering) -> dict:
    return {k: v for k, v in w.truth().items() if k != "meta_json"}


def test_out_of_catalogue_effects_are_rendered_but_never_diagnosed():
    """The out-of-catalogue effects exist in the renderer only: a diagnosis that models one of them
    could no longer be tested on effects it does not know."""
    from rspose.diagnosis.registry import CATALOGUE as DIAGNOSED

    assert set(OUT_OF_CATALOGUE) == {"nonlinear_line_timing", "moving_cars"}
    assert set(OUT_OF_CATALOGUE) <= set(CATALOGUE)
    assert not set(OUT_OF_CATALOGUE) & set(DIAGNOSED)
    for name in OUT_OF_CATALOGUE:
        assert CATALOGUE[name].summary.startswith("OUT OF CATALOGUE")


@pytest.mark.parametrize("name", NEW_EFFECTS)
def test_zero_magnitude_is_the_nominal_rendering(name):
    """``NAME=0`` gives the nominal camera, truth arrays, INS rows and image bytes."""
    w0, w = world({}), world({name: 0.0})
    assert type(w.camera_true) is type(w0.camera_true)
    assert w.camera_true.to_dict() == w0.camera_true.to_dict()
    a, b = truth_arrays(w0), truth_arrays(w)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    for x, y in zip(w0.ins_rows(), w.ins_rows()):
        np.testing.assert_array_equal(x, y)
    assert render_image(w, 1).tobytes() == render_image(w0, 1).tobytes()


def test_principal_point_k2_tangential_aspect_change_the_true_camera_only():
    """The true camera carries the error by the stated amount, the declared one stays nominal."""
    p = micro_preset()
    W, H = p.camera.width, p.camera.height
    w0 = world({})
    f = float(w0.camera_declared.camera.params[0])
    u, v = calibration_axes(p.seed)
    assert np.linalg.norm(u) == pytest.approx(1.0) and np.linalg.norm(v) == pytest.approx(1.0)
    # principal point: declared = true + M u, still SIMPLE_RADIAL
    w = world({"principal_point": -2.5})
    assert w.camera_true.model == "SIMPLE_RADIAL"
    np.testing.assert_allclose(np.subtract([W / 2, H / 2], w.camera_true.camera.params[1:3]), -2.5 * u, atol=1e-12)
    # k2, tangential, aspect: OPENCV [fx, fy, cx, cy, k1, k2, p1, p2]
    expect = {"k2": (0.05, [f, f, W / 2, H / 2, -0.02, 0.05, 0.0, 0.0]),
              "tangential": (0.003, [f, f, W / 2, H / 2, -0.02, 0.0, *(0.003 * v)]),
              "aspect": (0.02, [f, 1.02 * f, W / 2, H / 2, -0.02, 0.0, 0.0, 0.0])}
    xn = np.array([[0.3, -0.2], [-0.25, 0.35]])
    for name, (m, params) in expect.items():
        w = world({name: m})
        assert w.camera_true.model == "OPENCV", name
        np.testing.assert_allclose(w.camera_true.camera.params, params, rtol=1e-12, atol=1e-15, err_msg=name)
        assert w.camera_declared.to_dict() == w0.camera_declared.to_dict()
        # the forward model is OpenCV's: radial 1 + k1 r^2 + k2 r^4, decentring p1, p2, fy = (1 + aspect) fx
        k1, k2, p1, p2 = params[4:]
        x, y = xn[:, 0], xn[:, 1]
        r2 = x**2 + y**2
        rad = 1 + k1 * r2 + k2 * r2**2
        xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x**2)
        yd = y * rad + p1 * (r2 + 2 * y**2) + 2 * p2 * x * y
        np.testing.assert_allclose(w.camera_true.distort(xn), np.c_[params[0] * xd + W / 2, params[1] * yd + H / 2],
                                   atol=1e-9, err_msg=name)
    # the truth records the seeded directions
    tr = json.loads(str(world({"principal_point": 1.0, "tangential": 1e-3}).truth()["meta_json"]))
    np.testing.assert_allclose(tr["principal_point_direction"], u, atol=1e-15)
    np.testing.assert_allclose(tr["tangential_direction"], v, atol=1e-15)
    assert "principal_point_direction" not in json.loads(str(w0.truth()["meta_json"]))
    # seeded: another seed, another direction
    assert not np.allclose(calibration_axes(p.seed + 1)[0], u)


def test_timestamp_jitter():
    """Declared t_first_row_s = true + e_k, e_k ~ N(0, M^2) per frame, seeded; images at the true times."""
    e = timestamp_jitter(7, 4000, 0.004)
    assert e.std() == pytest.approx(0.004, rel=0.05)  # std of 4000 normals: 1.1 % standard error
    assert abs(e.mean()) < 4 * 0.004 / np.sqrt(4000)
    np.testing.assert_array_equal(e, timestamp_jitter(7, 4000, 0.004))
    assert not np.array_equal(e, timestamp_jitter(8, 4000, 0.004))
    w0, w = world({}), world({"timestamp_jitter": 0.004})
    np.testing.assert_array_equal(w.t_first_row, w0.t_first_row)  # declared: nominal
    np.testing.assert_allclose(w.t_first_row - w.t_first_row_true, timestamp_jitter(micro_preset().seed, 3, 0.004),
                               atol=1e-15)
    tr = w.truth()
    np.testing.assert_array_equal(tr["t_first_row_declared_s"], w0.t_first_row)
    np.testing.assert_allclose(tr["t_first_row_s"], w.t_first_row_true, atol=0)
    for k in range(3):  # the true poses are the nominal trajectory at the true times
        R, t = w0.cam_from_world_true(w.t_first_row_true[k] + tr["scanline_s"])
        np.testing.assert_allclose(tr["cam_from_world_R"][k], R, atol=1e-12)
        np.testing.assert_allclose(tr["cam_from_world_t"][k], t, atol=1e-12)
    for x, y in zip(w0.ins_rows(), w.ins_rows()):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(EffectError, match="timestamp_jitter"):
        world({"timestamp_jitter": 20.0})  # frames seconds before the drive starts or after it ends


def test_ins_clock_drift():
    """INS timestamps t + drift (t - t_ref), t_ref halfway between the first and last frame; poses unchanged."""
    w0, w = world({}), world({"ins_clock_drift": 2e-3})
    assert w.t_ref == pytest.approx(0.5 * (w.t_first_row[0] + w.t_first_row[-1]))
    (t0, p0, q0), (t1, p1, q1) = w0.ins_rows(), w.ins_rows()
    np.testing.assert_allclose(t1 - t0, 2e-3 * (t0 - w.t_ref), atol=1e-12)
    np.testing.assert_array_equal(p1, p0)
    np.testing.assert_array_equal(q1, q0)
    # with an offset: written = t + offset + drift (t - t_ref)
    t2, _, _ = world({"ins_clock_drift": 2e-3, "ins_time_offset": 0.01}).ins_rows()
    np.testing.assert_allclose(t2 - t0, 0.01 + 2e-3 * (t0 - w.t_ref), atol=1e-12)
    meta = json.loads(str(w.truth()["meta_json"]))
    assert meta["ins_clock"]["drift"] == 2e-3 and meta["ins_clock"]["t_ref_s"] == pytest.approx(w.t_ref)


def test_mount_vibration():
    """The camera turns by exp([phi(t)]) on the INS body, phi's rms rate is M; the INS sees none of it."""
    M = 0.2
    w0, w = world({}), world({"mount_vibration": M})
    vib = w.vibration
    t = np.linspace(0.0, 400.0, 400_001)
    rate = vib.rate(t)
    assert np.sqrt((rate**2).sum(axis=1).mean()) == pytest.approx(M, rel=0.02)
    h = 1e-6  # rate is the derivative of the rotation vector
    np.testing.assert_allclose((vib.rotvec(t[:50] + h) - vib.rotvec(t[:50] - h)) / (2 * h), rate[:50], rtol=1e-6, atol=1e-9)
    assert np.all((vib.freqs_hz >= 6.0) & (vib.freqs_hz <= 30.0))
    a, b = w0.truth(), w.truth()
    for k in range(3):
        tk = w.t_first_row_true[k] + a["scanline_s"]
        # cam_from_world = exp(-[phi]) cam_from_world_nominal: about the optical centre, centres unchanged
        rel = b["cam_from_world_R"][k] @ np.swapaxes(a["cam_from_world_R"][k], 1, 2)
        np.testing.assert_allclose(rel, so3_exp(-vib.rotvec(tk)), atol=1e-12)
        C_a = -np.einsum("nji,nj->ni", a["cam_from_world_R"][k], a["cam_from_world_t"][k])
        C_b = -np.einsum("nji,nj->ni", b["cam_from_world_R"][k], b["cam_from_world_t"][k])
        np.testing.assert_allclose(C_b, C_a, atol=1e-9)
    for x, y in zip(w0.ins_rows(), w.ins_rows()):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(b["ins_true_quat"], a["ins_true_quat"])  # the INS body does not vibrate
    # seeded: same seed same modes, another seed other modes
    np.testing.assert_array_equal(world({"mount_vibration": M}).vibration.freqs_hz, vib.freqs_hz)
    assert not np.array_equal(world({"mount_vibration": M}, seed=micro_preset().seed + 1).vibration.freqs_hz, vib.freqs_hz)


def test_nonlinear_line_timing():
    """Scanline r in [0, 1] is exposed at T (r + M r (1 - r)): ends kept, middle late by M T / 4."""
    M = 0.3
    w0, w = world({}), world({"nonlinear_line_timing": M})
    cam, T = w.camera_true, w.camera_true.readout_time_s
    assert T == w0.camera_true.readout_time_s and w.camera_declared.to_dict() == w0.camera_declared.to_dict()
    H = cam.height
    s = cam.time_of_pixel(np.array([[10.0, 0.0], [10.0, H / 2], [10.0, H]]))
    np.testing.assert_allclose(s, [0.0, T * (0.5 + M / 4), T], atol=1e-15)
    s_all = w.truth()["scanline_s"]
    r = (np.arange(H) + 0.5) / H
    np.testing.assert_allclose(s_all, T * (r + M * r * (1 - r)), atol=1e-15)
    assert np.all(np.diff(s_all) > 0)
    assert json.loads(str(w.truth()["meta_json"]))["line_timing"]["bend"] == M


def test_moving_cars_occlude_the_scene_and_move(monkeypatch):
    """Cars in the oncoming lane: seeded, drawn where the box is nearer than the scene, moving at their speed."""
    from rspose.render import traffic as TR
    from rspose.render.raster import render_frame
    from rspose.render.traffic import ID_BASE

    w = world({"moving_cars": 3})
    tr = w.traffic
    assert tr.n_cars == 3
    np.testing.assert_array_equal(world({"moving_cars": 3}).traffic.t_meet, tr.t_meet)
    assert np.all((tr.speed >= 6.0) & (tr.speed <= 12.0))
    # the car moves along the path at its speed, against the ego car's direction
    x, y, th, ok = tr.poses(np.array([1.0, 1.1]))
    np.testing.assert_allclose(np.hypot(x[1] - x[0], y[1] - y[0])[ok.all(axis=0)], 0.1 * tr.speed[ok.all(axis=0)], rtol=0.02)
    # render frame 0 with its id buffer: some car pixels, and the static scene elsewhere
    t0 = float(w.t_first_row_true[0])
    pose = lambda s: w.world_from_cam_true(t0 + s)  # noqa: E731
    fb = render_frame(w.scene, w.camera_true, pose, movers=(tr, t0))
    fb0 = render_frame(w.scene, w.camera_true, pose)
    car = fb.ids <= ID_BASE
    assert 0.002 < car.mean() < 0.5
    np.testing.assert_array_equal(fb.ids[~car], fb0.ids[~car])
    monkeypatch.setattr(TR, "CHUNK", 1000)  # the chunked overlay is the same drawing
    fb_c = render_frame(w.scene, w.camera_true, pose, movers=(tr, t0))
    np.testing.assert_array_equal(fb_c.value, fb.value)
    np.testing.assert_array_equal(fb_c.ids, fb.ids)
    assert np.all(fb.dist[car] < np.where(fb0.ids[car] == -2, np.inf, fb0.dist[car]) + 1e-4)
    # nothing of it in the INS or the declared values
    w0 = world({})
    for x0, x1 in zip(w0.ins_rows(), w.ins_rows()):
        np.testing.assert_array_equal(x0, x1)
    meta = json.loads(str(w.truth()["meta_json"]))
    np.testing.assert_allclose(meta["moving_cars"]["t_meet_s"], tr.t_meet)


@pytest.mark.parametrize("effect", [{"principal_point": 2.0}, {"k2": 0.05}, {"tangential": 0.003}, {"aspect": 0.02},
                                    {"timestamp_jitter": 0.003}, {"mount_vibration": 0.3},
                                    {"nonlinear_line_timing": 0.3}, {"moving_cars": 3}], ids=lambda e: next(iter(e)))
def test_new_effects_change_the_images_not_the_declared_values(root, effect):
    base, _ = render(root, {})
    d, te = render(root, effect)
    name = next(iter(effect))
    assert te["meta"]["effects"] == effect
    assert np.abs(images(d) - images(base)).mean() > 0.1
    assert_no_leak(d, base, name)


def test_ins_clock_drift_changes_the_ins_times_only(root):
    base, _ = render(root, {})
    d, _ = render(root, {"ins_clock_drift": 1e-3})
    a, b = pd.read_csv(base / "ins.csv"), pd.read_csv(d / "ins.csv")
    assert np.abs(b.t_s - a.t_s).max() > 1e-3  # 1e-3 x (>= 1.25 s from t_ref at the ends)
    np.testing.assert_array_equal(b[["tx", "ty", "tz"]].to_numpy(), a[["tx", "ty", "tz"]].to_numpy())
    np.testing.assert_array_equal(images(d), images(base))
    assert_no_leak(d, base, "ins_clock_drift", ins_may_change=True)


def test_a_rendering_without_the_new_effects_keeps_its_truth_layout():
    """The truth entries of the camera-grade, timing and out-of-catalogue effects appear only when
    they are given: an older effects list keeps the truth file it always had."""
    tr = world({"boresight": 0.01, "ins_time_offset": 0.02}).truth()
    assert set(tr) == {"meta_json", "frame_ids", "t_first_row_s", "scanline_s", "cam_from_world_R",
                       "cam_from_world_t", "ins_true_t_s", "ins_true_position", "ins_true_quat"}
    assert set(json.loads(str(tr["meta_json"]))) == {
        "format", "preset", "seed", "effects", "camera_true", "camera_declared", "cam_from_ins_true",
        "cam_from_ins_declared", "exposure_s", "ins_noise", "ins_time_offset_s", "lever_arm_direction",
        "boresight_axis", "scanline_times", "quaternions"}
    assert world({"boresight": 0.01}).camera_true.model == "SIMPLE_RADIAL"


def test_route_seed_changes_the_street_not_the_rig():
    """Two route seeds with one seed: another city and drive, the same effect axes and true calibration
    (two recordings of one rig); without a route seed the route is the seed's, as before."""
    p = micro_preset()
    eff = {"boresight": 0.01, "lever_arm": 0.1, "principal_point": 2.0}
    plain = Rendering(p, 7, eff)
    same = Rendering(p, 7, eff, route_seed=7)
    other = Rendering(p, 7, eff, route_seed=8)
    t = np.linspace(0.0, plain.t_end - 0.01, 20)
    assert np.allclose(plain.drive.world_from_ins(t)[1], same.drive.world_from_ins(t)[1])
    assert not np.allclose(plain.drive.world_from_ins(t)[1], other.drive.world_from_ins(t)[1], atol=0.5)
    for a, b in zip(plain.cam_from_ins_true, other.cam_from_ins_true):
        assert np.allclose(a, b)
    assert np.allclose(plain.bore_axis, other.bore_axis) and np.allclose(plain.lever_dir, other.lever_dir)
    assert plain.camera_true.to_dict() == other.camera_true.to_dict()
    # independent noise for the other recording, the seed's own noise without a route seed
    assert plain.noise_rng(4, 0).normal() != other.noise_rng(4, 0).normal()
    assert plain.noise_rng(4, 0).normal() == Rendering(p, 7, eff).noise_rng(4, 0).normal()
    assert Rendering(p, 7, eff, route_seed=0).noise_rng(4, 0).normal() != plain.noise_rng(4, 0).normal()
    assert not np.array_equal(timestamp_jitter(7, 5, 0.004), timestamp_jitter(7, 5, 0.004, route_seed=8))
