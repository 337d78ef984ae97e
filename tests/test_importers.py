"""Importers of other layouts into rspose-dataset/1: a KITTI odometry sequence folder and an image folder
with a GPS/INS CSV and a camera YAML. Both are checked by a round trip through kitti-seq1: its frames
written in the other layout and imported again must give the same camera and the same ground truth."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from rspose.dataset import DatasetError, load_dataset
from rspose.dataset.importers import import_image_folder, import_kitti_odometry

ROOT = Path(__file__).resolve().parents[1]
KITTI = ROOT.parent / "shared" / "datasets" / "kitti-seq1"
pytestmark = pytest.mark.skipif(not (KITTI / "dataset.yaml").is_file(), reason="kitti-seq1 not available")


def _same_geometry(a, b, times):
    assert a.camera.model == b.camera.model and (a.camera.width, a.camera.height) == (b.camera.width, b.camera.height)
    np.testing.assert_allclose(a.camera.camera.params, b.camera.camera.params, rtol=1e-10)
    Ra, ta = a.cam_from_world(times)
    Rb, tb = b.cam_from_world(times)
    np.testing.assert_allclose(Ra, Rb, atol=1e-9)
    np.testing.assert_allclose(ta, tb, atol=1e-6)


def _kitti_layout(ds, seq: Path, baseline_m: float = 0.0) -> None:
    """kitti-seq1 written as a KITTI odometry sequence (image_0, calib.txt, times.txt, poses.txt)."""
    (seq / "image_0").mkdir(parents=True)
    for k, im in enumerate(ds.frames.image):
        os.symlink((KITTI / "images" / im).resolve(), seq / "image_0" / f"{k:06d}.png")
    fx, fy, cx, cy = ds.camera.camera.params
    P0 = f"{fx:.12e} 0 {cx:.12e} 0 0 {fy:.12e} {cy:.12e} 0 0 0 1 0"
    P1 = f"{fx:.12e} 0 {cx:.12e} {fx * baseline_m:.12e} 0 {fy:.12e} {cy:.12e} 0 0 0 1 0"
    (seq / "calib.txt").write_text(f"P0: {P0}\nP1: {P1}\n")
    t = ds.frames.t_first_row_s.to_numpy()
    (seq / "times.txt").write_text("".join(f"{v:.6e}\n" for v in t))
    R, tt = ds.cam_from_world(t)
    rows = [" ".join(f"{v:.12e}" for v in np.c_[r.T, -r.T @ x].ravel()) for r, x in zip(R, tt)]
    (seq / "poses.txt").write_text("\n".join(rows) + "\n")


def test_kitti_odometry_round_trip(tmp_path):
    ds = load_dataset(KITTI)
    _kitti_layout(ds, tmp_path / "seq", baseline_m=-0.54)
    new = import_kitti_odometry(tmp_path / "seq", tmp_path / "out", "kitti-import", link=True)
    assert new.name == "kitti-import" and len(new.frames) == len(ds.frames)
    assert list(new.map_frame_ids) == list(range(0, len(ds.frames), 2))
    _same_geometry(ds, new, ds.frames.t_first_row_s.to_numpy())
    # camera 1 (the same images linked as image_1) sits along the rectified baseline: X_1 = X_0 + P1[:, 3] / fx
    os.symlink(tmp_path / "seq" / "image_0", tmp_path / "seq" / "image_1")
    cam1 = import_kitti_odometry(tmp_path / "seq", tmp_path / "out1", "k1", camera=1, link=True)
    np.testing.assert_allclose(cam1.cam_from_ins[1], [-0.54, 0.0, 0.0], atol=1e-9)
    R0, t0 = new.cam_from_world(np.array([1.0]))
    R1, t1 = cam1.cam_from_world(np.array([1.0]))
    np.testing.assert_allclose(R1, R0, atol=1e-12)
    np.testing.assert_allclose(t1 - t0, [[-0.54, 0.0, 0.0]], atol=1e-9)
    with pytest.raises(DatasetError, match="exists already"):
        import_kitti_odometry(tmp_path / "seq", tmp_path / "out", "again")
    (tmp_path / "seq" / "calib.txt").unlink()
    with pytest.raises(DatasetError, match="calib.txt:0:-: file not found"):
        import_kitti_odometry(tmp_path / "seq", tmp_path / "out2", "x")


def test_image_folder_round_trip(tmp_path):
    ds = load_dataset(KITTI)
    meta = yaml.safe_load((KITTI / "dataset.yaml").read_text())
    cam = {**meta["camera"], **meta["rolling_shutter"], "cam_from_ins": meta["ins"]["cam_from_ins"]}
    (tmp_path / "camera.yaml").write_text(yaml.safe_dump(cam))
    ds.frames[["image", "t_first_row_s"]].iloc[::-1].to_csv(tmp_path / "frames.csv", index=False)  # any order
    cmd = [sys.executable, "-m", "rspose.dataset", "import", "folder", str(KITTI / "images"), str(tmp_path / "out"),
           "--frames", str(tmp_path / "frames.csv"), "--poses", str(KITTI / "ins.csv"),
           "--camera", str(tmp_path / "camera.yaml"), "--name", "folder-import", "--link"]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    new = load_dataset(tmp_path / "out", check_images="full")
    assert new.name == "folder-import" and list(new.frames.image) == list(ds.frames.image)
    assert new.platform is None and "platform" not in p.stdout
    p = subprocess.run([*cmd[:6], str(tmp_path / "out-car"), *cmd[7:], "--platform", "car"], capture_output=True,
                       text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    car = load_dataset(tmp_path / "out-car")
    assert car.meta["format"] == "rspose-dataset/1.1" and car.platform.type == "car"
    np.testing.assert_array_equal(car.platform.forward_in_ins, [1.0, 0.0, 0.0])  # the default axis
    _same_geometry(ds, new, np.linspace(0.0, 5.0, 23))
    bad = dict(cam, colour="blue")
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(bad))
    cmd2 = [sys.executable, "-m", "rspose.dataset", "import", "folder", str(KITTI / "images"), str(tmp_path / "out2"),
            "--frames", str(tmp_path / "frames.csv"), "--poses", str(KITTI / "ins.csv"),
            "--camera", str(tmp_path / "bad.yaml"), "--name", "x"]
    p = subprocess.run(cmd2, capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "colour" in p.stderr, p.stderr


def test_kitti_import_declares_a_car_platform(tmp_path):
    """--platform car --forward-in-ins 0,0,1: KITTI's INS frame is the left camera (z forward)."""
    ds = load_dataset(KITTI)
    _kitti_layout(ds, tmp_path / "seq")
    run = lambda out, *opts: subprocess.run(
        [sys.executable, "-m", "rspose.dataset", "import", "kitti", str(tmp_path / "seq"), str(tmp_path / out),
         "--name", "kitti-car", "--link", *opts], capture_output=True, text=True, cwd=ROOT)
    p = run("car", "--platform", "car", "--forward-in-ins", "0,0,2")
    assert p.returncode == 0, p.stderr
    assert "platform     car, forward_in_ins [0.0000, 0.0000, 1.0000]" in p.stdout
    new = load_dataset(tmp_path / "car")
    assert new.meta["format"] == "rspose-dataset/1.1"
    np.testing.assert_allclose(new.platform.forward_in_ins, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(new.car_forward_in_cam(), [0.0, 0.0, 1.0], atol=1e-12)
    # KITTI drives forward: the camera's own motion between frames is mostly along its z axis
    R, t = new.cam_from_world(new.frames.t_first_row_s.to_numpy()[[10, 12]])
    C = -np.einsum("nji,nj->ni", R, t)
    d = R[0] @ (C[1] - C[0])
    assert d @ new.car_forward_in_cam() > 0.99 * np.linalg.norm(d)
    plain = import_kitti_odometry(tmp_path / "seq", tmp_path / "plain", "kitti-plain", link=True)
    assert plain.platform is None and plain.meta["format"] == "rspose-dataset/1"
    for opts, what in ((["--forward-in-ins", "0,0,1"], "needs --platform"),
                       (["--platform", "car", "--forward-in-ins", "0,0,0"], "nonzero norm"),
                       (["--platform", "car", "--forward-in-ins", "0,1"], "3 finite numbers"),
                       (["--platform", "car", "--forward-in-ins", "a,b,c"], "three numbers")):
        p = run("bad", *opts)
        assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
        assert p.stderr.startswith("error: --forward-in-ins: ") and what in p.stderr, p.stderr
        assert not (tmp_path / "bad").exists()
