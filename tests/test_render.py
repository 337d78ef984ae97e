"""Renderer tests: exact rolling-shutter geometry, SIFT richness of the tiny preset, presets, resume.

Quaternions scalar-first. Keypoints / projections in COLMAP's pixel convention
(first pixel centre at 0.5); OpenCV's corner functions use centre 0, hence the
0.5 shifts.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from rspose.camera import DIRECTIONS, RollingShutterCamera
from rspose.dataset import load_dataset
from rspose.geometry import invert_rigid, rotation_angle, so3_log
from rspose.model import RSPose
from rspose.render.sift_check import mutual_ratio_matches, sift
from rspose.render.generate import Rendering, generate, load_preset, load_truth
from rspose.render.raster import cast_points, project_rs, render_frame
from rspose.render.sensor import SensorParams, expose
from rspose.render.targets import checkerboard_scene
from rspose.render.drive import Drive, DriveParams

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.xdist_group("render")


# ------------------------------------------------------------ exact geometry
@pytest.mark.parametrize("distorted", [False, True], ids=["pinhole", "radial"])
@pytest.mark.parametrize("direction", DIRECTIONS)
def test_checkerboard_corners_at_exact_rs_projection(direction, distorted):
    """Rendered corners, found by sub-pixel corner detection, lie within 0.1 px of the exact RS projection."""
    W, H = 360, 480
    model, params = ("SIMPLE_RADIAL", [380.0, W / 2, H / 2, -0.08]) if distorted else ("PINHOLE", [380.0, 380.0, W / 2, H / 2])
    cam = RollingShutterCamera.create(model, W, H, params, 0.072, direction)
    pose = RSPose(np.eye(3), np.zeros(3), v=np.array([2.0, -1.0, 3.0]), w=np.array([0.4, -0.6, 0.3]))
    scene, X = checkerboard_scene(nu=9, nv=12, square_m=0.25, z_board=6.0)
    fb = render_frame(scene, cam, lambda s: invert_rigid(*pose.cam_from_world(s)), supersample=3)
    img = expose(fb.value, SensorParams(read_noise=0.0, shot_gain=0.0, psf_sigma_px=0.7), np.random.default_rng(0))
    xy, _ = cam.project(pose, X)
    ok = cam.in_image(xy, margin=12)
    assert ok.sum() >= 60
    xy = xy[ok]
    # the rolling shutter matters here: a global-shutter projection is pixels away
    xy_gs, _ = cam.with_readout(0.0).project(pose, X[ok])
    assert np.nanmax(np.linalg.norm(xy_gs - xy, axis=1)) > 4.0
    start = (xy + 0.4 - 0.5).astype(np.float32).reshape(-1, 1, 2)
    cv2.cornerSubPix(img, start, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4))
    err = np.linalg.norm(start.reshape(-1, 2) + 0.5 - xy, axis=1)
    assert err.max() < 0.1, f"max corner error {err.max():.3f} px (mean {err.mean():.3f})"


@pytest.mark.parametrize("direction", ["top_to_bottom", "right_to_left"])
def test_bent_line_timing_renders_at_its_own_projection(direction):
    """The out-of-catalogue readout s(r) = T (r + a r (1 - r)) is what the renderer exposes: corners
    land within 0.1 px of the bent camera's projection and pixels away from the linear one's."""
    from rspose.render.readout import BentReadoutCamera

    W, H = 360, 480
    lin = RollingShutterCamera.create("PINHOLE", W, H, [380.0, 380.0, W / 2, H / 2], 0.072, direction)
    cam = BentReadoutCamera(lin.camera, 0.072, direction, 0.6)
    pose = RSPose(np.eye(3), np.zeros(3), v=np.array([2.0, -1.0, 3.0]), w=np.array([0.4, -0.6, 0.3]))
    scene, X = checkerboard_scene(nu=9, nv=12, square_m=0.25, z_board=6.0)
    fb = render_frame(scene, cam, lambda s: invert_rigid(*pose.cam_from_world(s)), supersample=3)
    img = expose(fb.value, SensorParams(read_noise=0.0, shot_gain=0.0, psf_sigma_px=0.7), np.random.default_rng(0))
    xy, _ = cam.project(pose, X)
    ok = cam.in_image(xy, margin=12)
    assert ok.sum() >= 60
    xy = xy[ok]
    xy_lin, _ = lin.project(pose, X[ok])
    assert np.nanmax(np.linalg.norm(xy_lin - xy, axis=1)) > 1.0
    start = (xy + 0.4 - 0.5).astype(np.float32).reshape(-1, 1, 2)
    cv2.cornerSubPix(img, start, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4))
    err = np.linalg.norm(start.reshape(-1, 2) + 0.5 - xy, axis=1)
    assert err.max() < 0.1, f"max corner error {err.max():.3f} px (mean {err.mean():.3f})"
    # the default (non-supersampled) path takes the bent centre times too
    fb1 = render_frame(scene, cam, lambda s: invert_rigid(*pose.cam_from_world(s)), edge_aa=1)
    fb_lin = render_frame(scene, lin, lambda s: invert_rigid(*pose.cam_from_world(s)), edge_aa=1)
    assert np.abs(fb1.value - fb_lin.value).mean() > 0.005


def test_cast_points_land_on_the_projection():
    """Round trip: the 3-D point seen at a pixel projects back onto that pixel (RS, distortion)."""
    cam = RollingShutterCamera.create("SIMPLE_RADIAL", 120, 160, [130.0, 60.0, 80.0, -0.05], 0.072, "left_to_right")
    pose = RSPose(np.eye(3), np.zeros(3), v=np.array([1.0, 0.0, 4.0]), w=np.array([0.0, 0.8, 0.0]))
    scene, _ = checkerboard_scene(nu=12, nv=16, square_m=0.3, z_board=5.0)
    rng = np.random.default_rng(1)
    xy = np.c_[rng.uniform(30, 90, 50), rng.uniform(40, 120, 50)]
    X, ids = cast_points(scene, cam, lambda s: invert_rigid(*pose.cam_from_world(s)), xy)
    assert np.all(ids >= 0)
    np.testing.assert_allclose(X[:, 2], 5.0, atol=1e-6)
    back, _ = cam.project(pose, X)
    np.testing.assert_allclose(back, xy, atol=1e-4)
    back2 = project_rs(cam, lambda s: pose.cam_from_world(s), X)
    np.testing.assert_allclose(back2, xy, atol=1e-4)


# --------------------------------------------------------------- tiny preset
@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny")
    out, truth = root / "tiny", root / "tiny.truth.npz"
    generate(load_preset("tiny"), out, truth_out=truth, progress=False, log=lambda *a: None)
    return out, truth


def test_tiny_is_a_valid_dataset_whose_gt_is_the_truth(tiny):
    out, truth_file = tiny
    ds = load_dataset(out, check_images="full")
    truth = load_truth(truth_file)
    assert len(ds.frames) == 12 and ds.camera.width == 480 and ds.camera.height == 640
    assert ds.camera.readout_time_s == pytest.approx(0.072)
    assert np.median(np.diff(ds.ins_times)) == pytest.approx(0.01)
    assert np.all(np.diff(ds.frames.t_first_row_s) == pytest.approx(0.25))
    s = truth["scanline_s"]
    for f in (0, 5, 11):
        R, t = ds.gt_scanline_poses(f, s)
        Rt, tt = truth["cam_from_world_R"][f], truth["cam_from_world_t"][f]
        assert rotation_angle(R @ np.swapaxes(Rt, 1, 2)).max() < 1e-5
        assert np.abs(t - tt).max() < 2e-3  # 100 Hz INS, linear interpolation
    kmh = 3.6 * ds.speeds_mps
    assert np.all((kmh >= 9.5) & (kmh <= 40.5))


def test_tiny_declares_a_car_whose_ins_moves_forward(tiny):
    """dataset.yaml declares ``platform: car`` along INS x (format 1.1), and the drive obeys it
    (:mod:`rspose.render.drive`): the heading is the path's tangent, so the INS origin's velocity in
    the INS frame has no sideways part (up to the splines, < 1 mrad); upwards it leans by the body
    pitch (<= 0.004 rad/(m/s^2) * 2.2 m/s^2 + 0.0037 rad = 12.5 mrad) plus the bounce of the INS
    height (0.008 m at 1.7 Hz: <= 0.0855 m/s over the speed)."""
    out, _ = tiny
    meta = yaml.safe_load((out / "dataset.yaml").read_text())
    assert meta["format"] == "rspose-dataset/1.1"
    assert meta["platform"] == {"type": "car", "forward_in_ins": [1.0, 0.0, 0.0]}
    ds = load_dataset(out)
    np.testing.assert_array_equal(ds.platform.forward_in_ins, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(ds.car_forward_in_cam(), ds.cam_from_ins[0][:, 0], atol=1e-12)
    h = 0.01
    for tm in ds.frames.t_first_row_s.to_numpy() + 0.5 * ds.camera.readout_time_s:
        _, (pa, pb) = ds.world_from_ins(np.array([tm - h, tm + h]))
        v = ds.world_from_ins(np.array([tm]))[0][0].T @ (pb - pa) / (2 * h)
        speed = np.linalg.norm(v)
        assert abs(np.arctan2(v[1], v[0])) < 1e-3, v
        assert abs(np.arctan2(v[2], v[0])) < 0.0125 + 2 * np.pi * 1.7 * 0.008 / speed, (v, speed)


@pytest.mark.heavy
def test_tiny_sift_features_and_gt_consistent_matches(tiny):
    """>= 1500 SIFT features per frame; consecutive even frames share >= 1500 matches within 2 px of the truth."""
    out, _ = tiny
    ds = load_dataset(out)
    P = load_preset("tiny")
    world = Rendering(P, P.seed, {})
    cam = world.camera_true
    feats = {}
    for f in ds.frame_ids:
        feats[f] = sift(ds.read_image(f))
        assert len(feats[f][0]) >= 1500, f"frame {f}: {len(feats[f][0])} SIFT features"
    evens = ds.map_frame_ids
    counts = []
    for a, b in zip(evens[:-1], evens[1:]):
        (ka, da), (kb, db) = feats[a], feats[b]
        m = mutual_ratio_matches(da, db)
        ta, tb = world.t_first_row[a], world.t_first_row[b]
        X, _ = cast_points(world.scene, cam, lambda s: world.world_from_cam_true(ta + s), ka[m[:, 0], :2])
        xy = project_rs(cam, lambda s: world.cam_from_world_true(tb + s), X)
        err = np.linalg.norm(xy - kb[m[:, 1], :2], axis=1)
        counts.append(int(np.sum(err < 2.0)))
    assert min(counts) >= 1500, f"GT-consistent matches between consecutive even frames: {counts}"


def test_resume_renders_only_missing_frames(tmp_path):
    P = load_preset("tiny")
    P.frames, P.camera.width, P.camera.height = 4, 64, 96
    out = tmp_path / "ds"
    generate(P, out, workers=1, progress=False, log=lambda *a: None)
    first = {p.name: p.read_bytes() for p in (out / "images").glob("*.png")}
    (out / "images" / "000001.png").unlink()
    (out / "images" / "000003.png").unlink()
    (out / "images" / "000002.png.tmp.png").write_bytes(b"partial")  # an interrupted write
    logs = []
    generate(P, out, workers=1, progress=False, log=logs.append)
    assert any("2 frames already done" in m for m in logs), logs
    assert {p.name: p.read_bytes() for p in (out / "images").glob("*")} == first
    P.seed = 99  # another configuration does not silently reuse the images
    with pytest.raises(FileExistsError):
        generate(P, out, workers=1, progress=False, log=lambda *a: None)


# ---------------------------------------------------------- trajectory, presets
def test_drive_speeds_turns_and_yaw_rate():
    P = load_preset("a")
    world_xs = np.cumsum([0, 70, 80, 65, 90, 75])
    d = Drive(world_xs, world_xs, DriveParams(length_m=300, duration_s=34, min_turns=1, max_turns=2, turn_radius=10), 5)
    t = np.arange(0, d.duration, 0.01)
    R, p = d.world_from_ins(t)
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / 0.01 * 3.6
    assert v.min() > 9.5 and v.max() < 40.5
    yaw_rate = np.linalg.norm(so3_log(R[1:] @ np.swapaxes(R[:-1], 1, 2)), axis=1) / 0.01
    assert 0.25 < yaw_rate.max() < 0.4  # the paper's ~0.31 rad/s in the turns
    heading = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    turn = heading[-1] - heading[0]
    assert abs(turn / (np.pi / 2) - np.rint(turn / (np.pi / 2))) < 0.02 and abs(turn) > 1.0  # 90-degree turns
    acc = np.diff(v / 3.6) / 0.01
    assert np.abs(acc).max() > 0.5  # it accelerates and brakes
    assert P.frames >= 118


@pytest.mark.parametrize("name", ["a", "b", "c", "d", "e"])
def test_table_I_presets(name):
    P = load_preset(name)
    assert 118 <= P.frames <= 190
    assert 276 <= P.drive.length_m <= 451
    assert (P.camera.width, P.camera.height) == (1944, 2592)
    assert P.camera.readout_time_s == pytest.approx(0.072) and P.frame_rate_hz == 4.0 and P.ins_rate_hz == 100.0
    assert 50 <= P.camera.hfov_deg <= 60
    others = [load_preset(o) for o in "abcde" if o != name]
    assert all(o.seed != P.seed for o in others)


def test_preset_a_drives_a_table_I_length():
    """The planned drive of preset a covers ~276 m in its 118 frames (4 Hz), with a 90-degree turn."""
    P = load_preset("a")
    w = Rendering(P, P.seed, {})
    t = np.arange(0.0, w.t_end, 0.01)
    R, p = w.world_from_ins_true(t)
    length = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
    assert 240 <= length <= 470, length
    yaw = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    assert abs(abs(yaw[-1] - yaw[0]) - np.pi / 2) < 0.05


def test_make_dataset_help_lists_the_effects():
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_dataset.py"), "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    for name in ("angular_velocity", "rs_direction", "--truth-out", "--effect"):
        assert name in r.stdout
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_dataset.py"), "--preset", "tiny", "--out", "/tmp/x",
                        "--effect", "warp_drive=9"], capture_output=True, text=True)
    assert r.returncode == 2 and "unknown effect" in r.stderr


def test_edge_mask_matches_the_numpy_definition():
    """The fused edge detection of render_frame equals the former numpy formulation."""
    from rspose.render.kernels import edge_mask
    from rspose.render.raster import EDGE_CONTRAST

    rng = np.random.default_rng(3)
    ids = rng.integers(0, 3, size=(37, 53)).astype(np.int32)
    for img in (rng.random((37, 53)).astype(np.float32), rng.random((37, 53)) * 0.1):
        e = np.zeros(ids.shape, bool)
        dh = (ids[:, 1:] != ids[:, :-1]) & (np.abs(img[:, 1:].astype(float) - img[:, :-1]) > EDGE_CONTRAST)
        dv = (ids[1:, :] != ids[:-1, :]) & (np.abs(img[1:, :].astype(float) - img[:-1, :]) > EDGE_CONTRAST)
        e[:, 1:] |= dh
        e[:, :-1] |= dh
        e[1:, :] |= dv
        e[:-1, :] |= dv
        out = np.empty(ids.shape, np.bool_)
        edge_mask(ids, img, EDGE_CONTRAST, out)
        assert np.array_equal(out, e)


def test_diag_long_preset_doubles_the_diag_drive():
    """diag_long: the diag camera, twice the frames (12 held-out queries instead of 6), a drive of
    ~80 m in ~14 s with a turn."""
    short, long_ = load_preset("diag"), load_preset("diag_long")
    assert long_.frames == 2 * short.frames
    assert (long_.camera.width, long_.camera.height, long_.camera.readout_time_s) == \
        (short.camera.width, short.camera.height, short.camera.readout_time_s)
    w = Rendering(long_, long_.seed, {})
    t = np.arange(0.0, w.t_end, 0.01)
    R, p = w.world_from_ins_true(t)
    yaw = np.unwrap(np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    assert np.abs(np.diff(yaw)).sum() > 1.0
    assert np.linalg.norm(np.diff(p, axis=0), axis=1).sum() > 70.0


@pytest.mark.parametrize("text, message", [
    ("name: x\ncity: {n_x: 4, n_yy: 3}\n", "unknown key 'city.n_yy'"),
    ("name: x\ndrive: {length_m: long}\n", "drive.length_m: expected float, got 'long'"),
    ("name: x\nframes: 2.5\n", "frames: expected int"),
    ("name: x\nspeed: 3\n", "unknown key 'speed'"),
    ("seed: 3\n", "missing key 'name'"),
])
def test_preset_errors_name_the_key_and_the_file(tmp_path, text, message):
    """Presets go through rspose.config: one-line errors naming the key and the file."""
    from rspose.render.generate import PresetError

    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(PresetError) as e:
        load_preset(path)
    assert str(e.value).startswith(f"{path}: ") and message in str(e.value) and "\n" not in str(e.value)


def test_preset_defaults_come_from_the_dataclasses():
    """A key a preset leaves out takes the dataclass default; tuples and lists keep their element types."""
    from rspose.render.city import CityParams
    from rspose.render.drive import DriveParams

    P = load_preset("tiny")
    assert P.city.n_x == 4 and P.city.block_min == CityParams().block_min
    assert P.drive.accel == DriveParams().accel and isinstance(P.drive.length_m, float)
    assert P.city.facade_scale == CityParams().facade_scale and P.rig.position_in_ins == [0.35, 0.0, 0.45]
