"""Unit tests of the pipeline library (src/rspose/pipeline): cache, executor, matching, tracks,
triangulation, verification, pairs, TUM writer. Quaternions: TUM files are scalar-last.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import time

import numpy as np
import pytest

from rspose.camera import RollingShutterCamera
from rspose.geometry import quat_to_rotmat, so3_exp
from rspose.model import RSPose
from rspose.stages.cache import is_valid, read_manifest, stable_hash, stage_key, stage_output
from rspose.stages.executor import SerialExecutor, make_executor
from rspose.sfm.matching import match_descriptors
from rspose.sfm.pairs import select_pairs
from rspose.sfm.retrieval import build_vocabulary, top_k, vlad_vectors
from rspose.sfm.tracks import build_tracks
from rspose.sfm.triangulation import triangulate_filtered
from rspose.stages.artifacts import read_tum, write_tum
from rspose.sfm.verification import known_pose_inliers, sampson_px


# ------------------------------------------------------------------ cache
def test_stable_hash_is_order_free_and_value_sensitive():
    a = {"x": 1, "y": [1, 2, {"b": 2.0, "a": "s"}]}
    b = {"y": [1, 2, {"a": "s", "b": 2}], "x": 1.0}
    assert stable_hash(a) == stable_hash(b)
    assert stable_hash(a) != stable_hash({**a, "x": 2})
    assert stage_key("map", 1, a, {"f": "k"}) != stage_key("map", 2, a, {"f": "k"})
    assert stage_key("map", 1, a, {"f": "k"}) != stage_key("map", 1, a, {"f": "k2"})


def test_stage_output_publishes_atomically_and_detects_tampering(tmp_path):
    out = tmp_path / "stage"
    with stage_output(out, "s", "key1") as tmp:
        assert not out.exists()
        (tmp / "a.txt").write_text("hello")
    assert is_valid(out, "key1") and not is_valid(out, "key2")
    assert read_manifest(out)["files"]["a.txt"]["size"] == 5
    (out / "a.txt").write_text("hellO")  # same size, different content
    assert not is_valid(out, "key1")
    (out / "a.txt").write_text("hello")
    assert is_valid(out, "key1")
    (out / "a.txt").unlink()
    assert not is_valid(out, "key1")


def test_stage_output_exception_keeps_previous_output(tmp_path):
    out = tmp_path / "stage"
    with stage_output(out, "s", "k1") as tmp:
        (tmp / "a.txt").write_text("v1")
    with pytest.raises(RuntimeError):
        with stage_output(out, "s", "k2") as tmp:
            (tmp / "a.txt").write_text("v2")
            raise RuntimeError("boom")
    assert is_valid(out, "k1") and (out / "a.txt").read_text() == "v1"
    assert not list(tmp_path.glob(".stage.tmp-*"))


def test_stage_output_can_keep_files_of_other_tools(tmp_path):
    out = tmp_path / "report"
    with stage_output(out, "s", "k1") as tmp:
        (tmp / "table.csv").write_text("v1")
    (out / "diagnosis.json").write_text("{}")  # written later by another tool
    with stage_output(out, "s", "k2", keep_unlisted=True) as tmp:
        (tmp / "table.csv").write_text("v2")
    assert (out / "diagnosis.json").read_text() == "{}" and (out / "table.csv").read_text() == "v2"
    assert is_valid(out, "k2") and "diagnosis.json" not in read_manifest(out)["files"]
    with stage_output(out, "s", "k3") as tmp:
        (tmp / "table.csv").write_text("v3")
    assert not (out / "diagnosis.json").exists()


def _killed_writer(out, ready):
    with stage_output(out, "s", "k") as tmp:
        (tmp / "part.bin").write_bytes(b"x" * 1000)
        ready.set()
        time.sleep(60)


def test_killed_run_leaves_nothing_trusted(tmp_path):
    out = tmp_path / "stage"
    ctx = mp.get_context("fork")
    ready = ctx.Event()
    p = ctx.Process(target=_killed_writer, args=(out, ready))
    p.start()
    assert ready.wait(30)
    os.kill(p.pid, signal.SIGKILL)
    p.join()
    assert not out.exists() and not is_valid(out)
    assert list(tmp_path.glob(".stage.tmp-*"))  # the orphan exists but is never trusted
    with stage_output(out, "s", "k") as tmp:  # the next run cleans it and publishes
        (tmp / "part.bin").write_bytes(b"y")
    assert is_valid(out, "k") and not list(tmp_path.glob(".stage.tmp-*"))


# --------------------------------------------------------------- executor
def _maybe_fail(x):
    if x == 3:
        raise ValueError("frame 3 is broken")
    return x * x


@pytest.mark.parametrize("workers", [1, 2])
def test_executor_records_failures_and_keeps_order(workers):
    ex = make_executor(workers, quiet=True)
    try:
        out = ex.map(_maybe_fail, list(range(6)), desc="t")
    finally:
        ex.close()
    assert [o.ok for o in out] == [True, True, True, False, True, True]
    assert [o.value for o in out if o.ok] == [0, 1, 4, 16, 25]
    assert "frame 3 is broken" in out[3].error and "ValueError" in out[3].error


def _die(x):
    if x == 2:
        os._exit(3)  # the worker process dies: an executor failure, not the frame's
    return x


def test_executor_failure_is_raised_not_recorded():
    from rspose.stages.executor import ExecutorError

    ex = make_executor(2, quiet=True)
    try:
        with pytest.raises(ExecutorError, match="executor failed"):
            ex.map(_die, list(range(4)), desc="t")
    finally:
        ex.close()


# --------------------------------------------------------------- matching
def test_match_descriptors_ratio_mutual_and_labels():
    rng = np.random.default_rng(0)
    db = rng.normal(size=(300, 128)).astype(np.float32)
    q = db[:100] + 0.05 * rng.normal(size=(100, 128)).astype(np.float32)
    iq, idb, _ = match_descriptors(q, db, ratio=0.8, mutual=True)
    assert len(iq) == 100 and np.array_equal(iq, idb)
    # Duplicated database descriptors (two observations of one point) fail a plain ratio test ...
    db2 = np.r_[db, db[:100] + 0.01 * rng.normal(size=(100, 128)).astype(np.float32)]
    iq2, _, _ = match_descriptors(q, db2, ratio=0.8, mutual=False)
    assert len(iq2) < 20
    # ... but pass when the second best must belong to another label.
    labels = np.r_[np.arange(300), np.arange(100)]
    iq3, idb3, _ = match_descriptors(q, db2, ratio=0.8, mutual=False, labels=labels)
    assert len(iq3) == 100 and np.array_equal(labels[idb3], iq3)
    # Ambiguous queries are rejected.
    amb = (db[0] + db[1]) / 2
    iq4, _, _ = match_descriptors(amb[None], db, ratio=0.8, mutual=False)
    assert len(iq4) == 0


# ----------------------------------------------------------------- tracks
def test_build_tracks_components_and_conflicts():
    pm = {(0, 1): np.array([[0, 0], [1, 1], [2, 2]]), (1, 2): np.array([[0, 5], [1, 6]]),
          (0, 2): np.array([[2, 7], [3, 7]])}  # kp 2 and 3 of image 0 join via image 2 -> conflict
    track, img, kp = build_tracks(pm)
    tracks = {}
    for t, i, k in zip(track, img, kp):
        tracks.setdefault(t, []).append((i, k))
    got = sorted(sorted(v) for v in tracks.values())
    assert got == [[(0, 0), (1, 0), (2, 5)], [(0, 1), (1, 1), (2, 6)]]


# ---------------------------------------------------------- triangulation
def _rs_scene(seed=0, readout=0.05, v=(8.0, 0.0, 0.0)):
    """A rolling-shutter camera moving sideways; GT pose per scanline."""
    rng = np.random.default_rng(seed)
    cam = RollingShutterCamera.create("SIMPLE_RADIAL", 800, 600, [600.0, 400.0, 300.0, -0.05], readout)
    X = np.c_[rng.uniform(-8, 8, 400), rng.uniform(-5, 5, 400), rng.uniform(10, 30, 400)]
    poses = [RSPose(so3_exp(np.array([0, 0.02 * k, 0])), np.array([-1.0 * k, 0, 0]), np.asarray(v), np.zeros(3))
             for k in range(3)]
    return cam, X, poses


def test_triangulation_per_scanline_is_exact_and_single_pose_is_not():
    cam, X, poses = _rs_scene()
    obs = []
    for i, pose in enumerate(poses):
        xy, s = cam.project(pose, X)
        obs.append((i, xy, s, pose))
    track = np.concatenate([np.arange(len(X))] * 3)
    xy = np.concatenate([o[1] for o in obs])
    s = np.concatenate([o[2] for o in obs])
    R = np.concatenate([o[3].cam_from_world(o[2])[0] for o in obs])
    t = np.concatenate([o[3].cam_from_world(o[2])[1] for o in obs])
    ok = np.isfinite(xy).all(1) & cam.in_image(xy)
    sel = ok.reshape(3, -1).all(0)
    m = np.tile(sel, 3)
    tri = triangulate_filtered(track[m], cam.undistort(xy[m]), xy[m], R[m], t[m], cam, 1.0, 1.0, 2)
    assert len(tri.xyz) == sel.sum() > 300
    np.testing.assert_allclose(tri.xyz, X[sel], atol=1e-6)
    assert tri.error_px.max() < 1e-6
    # One pose per image (first scanline): the points move by the motion during the readout (~0.2 m here).
    R1 = np.concatenate([np.repeat(o[3].cam_from_world(0.0)[0][None], len(X), 0) for o in obs])
    t1 = np.concatenate([np.repeat(o[3].cam_from_world(0.0)[1][None], len(X), 0) for o in obs])
    tri1 = triangulate_filtered(track[m], cam.undistort(xy[m]), xy[m], R1[m], t1[m], cam, 1.0, 1.0, 2)
    kept = np.unique(track[m][tri1.obs_keep])
    err = np.linalg.norm(tri1.xyz - X[kept], axis=1)
    assert np.median(err) > 0.05


def test_triangulation_rejects_outlier_observations():
    cam, X, poses = _rs_scene(readout=0.0)
    xs, Rs, ts = [], [], []
    for pose in poses:
        xy, _ = cam.project(pose, X[:50])
        xs.append(xy); Rs.append(np.repeat(pose.R[None], 50, 0)); ts.append(np.repeat(pose.t[None], 50, 0))
    xy = np.concatenate(xs)
    xy[10] += 5.0  # one bad observation of point 10 in image 0: dropped, point kept from the other two
    xy[[20, 70, 120], 1] += np.array([3.0, -3.0, 6.0])  # point 20: across the epipolar lines in every pair
    track = np.tile(np.arange(50), 3)
    tri = triangulate_filtered(track, cam.undistort(xy), xy, np.concatenate(Rs), np.concatenate(ts), cam, 1.0, 0.5, 2)
    assert not tri.obs_keep[10] and tri.obs_keep[60] and tri.obs_keep[110]
    assert not tri.obs_keep[[20, 70, 120]].any() and len(tri.xyz) == 49
    assert tri.error_px.max() < 1e-6


def test_known_pose_verification_uses_each_scanline():
    cam, X, poses = _rs_scene()
    xa, sa = cam.project(poses[0], X)
    xb, sb = cam.project(poses[1], X)
    ok = np.isfinite(xa).all(1) & np.isfinite(xb).all(1)
    Ra, ta = poses[0].cam_from_world(sa[ok])
    Rb, tb = poses[1].cam_from_world(sb[ok])
    na, nb = cam.undistort(xa[ok]), cam.undistort(xb[ok])
    assert sampson_px(na, nb, Ra, ta, Rb, tb, cam.focal_px).max() < 1e-6
    assert known_pose_inliers(na, nb[::-1], Ra, ta, Rb, tb, cam.focal_px, 2.0).mean() < 0.2


def test_select_pairs_respects_distance_and_angle():
    C = np.c_[np.arange(6) * 2.0, np.zeros(6), np.zeros(6)]
    V = np.tile([0, 0, 1.0], (6, 1))
    V[5] = [1, 0, 0]  # looks sideways: no partner within 60 degrees
    pairs = select_pairs(C, V, max_pairs_per_frame=2, max_distance_m=4.5, max_view_angle_deg=60)
    assert pairs == [(0, 1), (0, 2), (1, 2), (2, 3), (2, 4), (3, 4)]


def test_tum_roundtrip_scalar_last(tmp_path):
    rng = np.random.default_rng(1)
    q = rng.normal(size=(3, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    Rw = quat_to_rotmat(q)  # world_from_cam, scalar-first input
    C = rng.normal(size=(3, 3))
    R = np.swapaxes(Rw, 1, 2)
    t = -np.einsum("nij,nj->ni", R, C)
    assert write_tum(tmp_path / "t.txt", np.array([0.1, 0.2, np.nan]), R, t) == 2
    rows = read_tum(tmp_path / "t.txt")
    np.testing.assert_allclose(rows[:, 1:4], C[:2], atol=1e-8)
    np.testing.assert_allclose(rows[:, 4:8], np.c_[q[:2, 1:], q[:2, :1]], atol=1e-9)  # qx qy qz qw


def test_retrieval_finds_the_image_with_the_same_appearance():
    rng = np.random.default_rng(3)
    protos = rng.normal(size=(64, 128)).astype(np.float32)  # 64 "textures"
    images = []
    for i in range(8):  # each map image shows its own subset of textures
        idx = rng.choice(64, 12, replace=False)
        images.append(np.repeat(protos[idx], 20, 0) + 0.1 * rng.normal(size=(240, 128)).astype(np.float32))
    words = build_vocabulary(images, n_words=64, seed=0)
    V = vlad_vectors(words, images)
    q = images[5][::3] + 0.1 * rng.normal(size=(80, 128)).astype(np.float32)
    qv = vlad_vectors(words, [q])[0]
    assert 5 in top_k(V, qv, 1)
    assert list(top_k(V, qv, 3)) == sorted(top_k(V, qv, 3))
    np.testing.assert_array_equal(build_vocabulary(images, n_words=64, seed=0), words)  # seeded


def test_table_counts_statuses_apart_and_estimates_are_kept():
    """Table I: n_localized counts "ok" only (medians over those); ill_conditioned, implausible and
    failed are counted apart; a flagged row keeps its pose."""
    import pandas as pd

    from pipeline.report import table_rows
    from rspose.stages import artifacts as art

    st = ["ok", "ok", "ill_conditioned", "implausible", "ransac_failed"]
    err = pd.DataFrame({"frame_id": range(5), "method": "rs_refined", "status": st,
                        "dtheta_rad": [1e-3, 3e-3, 2.0, 1.0, np.nan], "dt_m": [0.01, 0.03, 9.0, 4.0, np.nan],
                        "speed_err_kmh": [1.0, 1.0, 500.0, 300.0, np.nan],
                        "crb_dtheta_rad": [1e-3, 1e-3, np.inf, 1e-2, np.nan], "crb_dt_m": [0.01, 0.01, np.inf, 1, np.nan],
                        "crb_speed_kmh": [0.5, 0.5, np.inf, 1.0, np.nan], "vehicle_motion": False})
    t = table_rows("x", err, {}, 1.0).iloc[0]
    assert (t.n_queries, t.n_localized, t.n_ill_conditioned, t.n_implausible, t.n_failed) == (5, 2, 1, 1, 1)
    assert t.median_dtheta_rad == pytest.approx(2e-3) and t.median_ratio_dtheta == pytest.approx(2.0)
    assert t.median_ratio_speed == pytest.approx(2.0)
    pose = RSPose(np.eye(3), np.ones(3), np.ones(3), np.zeros(3))
    for status, kept in [("ok", True), ("ill_conditioned", True), ("implausible", True), ("ransac_failed", False)]:
        row = {"status": status, **art.pose_to_row(pose)}
        assert (art.pose_from_row(row) is not None) == kept
