"""Cache behaviour of the pipeline stages on a small real dataset (first 11 frames of kitti-seq1):
a config change reruns exactly the stages downstream of it, FORCE reruns one stage, a killed run
leaves nothing trusted, one frame's failure is recorded and does not stop the others, and a stage
run on a dask.distributed LocalCluster gives the same results as the local run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline import STAGES
from pipeline.run import run_pipeline, stage_dirs
from rspose.stages.cache import CacheError, input_key, is_valid, read_manifest
from rspose.config import replace
from rspose.stages.config import load_config
from rspose.stages.executor import DaskExecutor, make_executor
from rspose.dataset.subset import subset_dataset

KITTI = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "kitti-seq1"
REPO = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.xdist_group("pipeline_mini"),
              pytest.mark.skipif(not KITTI.exists(), reason=f"{KITTI} not found")]


def _state(dirs: dict) -> dict:
    out = {}
    for s, d in dirs.items():
        m = read_manifest(d)
        out[s] = (m["key"], (d / "manifest.json").stat().st_mtime_ns) if m else None
    return out


@pytest.fixture(scope="module")
def mini(tmp_path_factory):
    root = tmp_path_factory.mktemp("mini")
    ds = subset_dataset(KITTI, root / "data", 11, name="mini")
    cfg = load_config()
    ex = make_executor(2, quiet=True)
    build, reports = root / "build", root / "reports"
    dirs = run_pipeline(cfg, ds, build, reports, until="report", executor=ex)
    yield {"ds": ds, "cfg": cfg, "ex": ex, "build": build, "reports": reports, "dirs": dirs}
    ex.close()


def test_mini_run_is_complete_and_localises(mini):
    dirs = mini["dirs"]
    for s in STAGES:
        assert is_valid(dirs[s]), s
    frames = pd.read_csv(dirs["report"] / "frames.csv")
    assert sorted(frames.frame_id.unique()) == [1, 3, 5, 7, 9]
    assert len(frames) == 5 * len(mini["cfg"].localize.methods)
    ok = frames[frames.status == "ok"]
    assert len(ok) >= 12 and ok.dt_m.median() < 0.1


def test_unchanged_config_reuses_every_stage(mini):
    before = _state(mini["dirs"])
    run_pipeline(mini["cfg"], mini["ds"], mini["build"], mini["reports"], executor=mini["ex"])
    assert _state(mini["dirs"]) == before


def test_config_change_reruns_exactly_downstream(mini):
    dirs = mini["dirs"]
    before = _state(dirs)
    cfg = replace(mini["cfg"], **{"match.ratio": 0.75})
    run_pipeline(cfg, mini["ds"], mini["build"], mini["reports"], executor=mini["ex"])
    after = _state(dirs)
    for s in ("features", "map"):
        assert after[s] == before[s], f"{s} should be reused"
    for s in ("match", "localize", "evaluate", "report"):
        assert after[s][0] != before[s][0], f"{s} should be rerun with a new key"
    # A localisation-only change leaves features, map and match alone.
    cfg2 = replace(cfg, **{"localize.localizer.threshold_px": 2.5})
    run_pipeline(cfg2, mini["ds"], mini["build"], mini["reports"], executor=mini["ex"])
    after2 = _state(dirs)
    for s in ("features", "map", "match"):
        assert after2[s] == after[s]
    for s in ("localize", "evaluate", "report"):
        assert after2[s][0] != after[s][0]
    # Back to the original config: the original keys come back.
    run_pipeline(mini["cfg"], mini["ds"], mini["build"], mini["reports"], executor=mini["ex"])
    assert {s: v[0] for s, v in _state(dirs).items()} == {s: v[0] for s, v in before.items()}


def test_force_reruns_one_stage(mini):
    dirs = mini["dirs"]
    before = _state(dirs)
    run_pipeline(mini["cfg"], mini["ds"], mini["build"], mini["reports"], until="match", force={"map"},
                 executor=mini["ex"])
    after = _state(dirs)
    assert after["map"][0] == before["map"][0] and after["map"][1] != before["map"][1]
    assert after["features"] == before["features"] and after["match"] == before["match"]


def test_tampered_output_is_recomputed(mini):
    dirs = mini["dirs"]
    f = dirs["evaluate"] / "errors.csv"
    good = f.read_bytes()
    f.write_bytes(good.replace(b"ok", b"xx", 1))
    assert not is_valid(dirs["evaluate"])
    run_pipeline(mini["cfg"], mini["ds"], mini["build"], mini["reports"], until="evaluate", executor=mini["ex"])
    assert f.read_bytes() == good


def test_killed_stage_leaves_nothing_trusted(mini, tmp_path):
    build = tmp_path / "build"
    d = stage_dirs("mini", build)
    # Start from the finished features of the module run.
    import shutil

    shutil.copytree(mini["dirs"]["features"], d["features"])
    assert is_valid(d["features"])
    cmd = [sys.executable, "-m", "pipeline.map", "--dataset", str(mini["ds"]), "--build", str(build),
           "--reports", str(tmp_path / "reports"), "--workers", "1", "--quiet"]
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    while not list(d["map"].parent.glob(".map.tmp-*")) and time.time() < deadline and p.poll() is None:
        time.sleep(0.05)
    assert p.poll() is None, "map finished before it could be killed"
    time.sleep(0.5)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    assert not d["map"].exists() and not is_valid(d["map"])
    with pytest.raises(CacheError):
        input_key(d["map"], "map")
    # The next run recomputes the map, identical to the uninterrupted one.
    run_pipeline(mini["cfg"], mini["ds"], build, tmp_path / "reports", until="map", executor=mini["ex"])
    assert is_valid(d["map"]) and not list(d["map"].parent.glob(".map.tmp-*"))
    a = np.load(d["map"] / "map.npz")
    b = np.load(mini["dirs"]["map"] / "map.npz")
    for k in ("xyz", "obs_point", "obs_frame", "obs_kp"):
        np.testing.assert_array_equal(a[k], b[k])


def test_one_failed_frame_is_recorded_and_others_go_on(mini, tmp_path):
    ds = subset_dataset(KITTI, tmp_path / "data", 7, name="mini-broken", corrupt=(4, 5))
    dirs = run_pipeline(mini["cfg"], ds, tmp_path / "build", tmp_path / "reports", executor=mini["ex"])
    feats = pd.read_csv(dirs["features"] / "features.csv")
    bad = feats.set_index("frame_id").status
    assert bad[4].startswith("error") and bad[5].startswith("error") and (bad.drop([4, 5]) == "ok").all()
    frames = pd.read_csv(dirs["report"] / "frames.csv")
    assert sorted(frames.frame_id.unique()) == [1, 3, 5]
    f5 = frames[frames.frame_id == 5]
    assert len(f5) == len(mini["cfg"].localize.methods) and (f5.status == "features_failed").all() and f5.dtheta_rad.isna().all()
    others = frames[frames.frame_id != 5]
    assert (others.status == "ok").sum() >= 4


def test_dask_local_cluster_gives_the_local_results(mini, tmp_path):
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        ex = DaskExecutor(cluster, quiet=True, sys_paths=[str(REPO)])
        try:
            build = tmp_path / "build"
            d = stage_dirs("mini", build)
            import shutil

            for s in ("features", "map"):
                shutil.copytree(mini["dirs"][s], d[s])
            run_pipeline(mini["cfg"], mini["ds"], build, tmp_path / "reports", until="evaluate", executor=ex)
        finally:
            ex.close()
    for s in ("match", "localize", "evaluate"):
        assert read_manifest(d[s])["key"] == read_manifest(mini["dirs"][s])["key"]
    # Byte-identical outputs except the measured run times.
    fa, fb = read_manifest(d["match"])["files"], read_manifest(mini["dirs"]["match"])["files"]
    assert fa == fb, "match differs under Dask"
    fa, fb = read_manifest(d["localize"])["files"], read_manifest(mini["dirs"]["localize"])["files"]
    assert {k: v for k, v in fa.items() if k.startswith("inliers/")} == \
        {k: v for k, v in fb.items() if k.startswith("inliers/")}
    for s, f in (("localize", "results.csv"), ("evaluate", "errors.csv"), ("evaluate", "motion.csv")):
        a = pd.read_csv(d[s] / f).drop(columns=["runtime_s"], errors="ignore")
        b = pd.read_csv(mini["dirs"][s] / f).drop(columns=["runtime_s"], errors="ignore")
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert (pd.read_csv(d["localize"] / "results.csv").status == "ok").sum() >= 12


def test_appearance_retrieval_finds_the_neighbouring_map_frames(mini, tmp_path):
    import shutil

    build = tmp_path / "build"
    d = stage_dirs("mini", build)
    for s in ("features", "map"):
        shutil.copytree(mini["dirs"][s], d[s])
    cfg = replace(mini["cfg"], **{"match.retrieval_min_descriptors": 0, "match.retrieval_top_k": 2})
    run_pipeline(cfg, mini["ds"], build, tmp_path / "reports", until="localize", executor=mini["ex"])
    assert read_manifest(d["map"]) == read_manifest(mini["dirs"]["map"])  # reused
    for f in (3, 5, 7):
        z = np.load(d["match"] / "frames" / f"{f}.npz")
        # Chosen by appearance only; the right ones are the map frames either side.
        assert len(z["retrieved"]) == 2 and set(z["retrieved"]) <= {f - 3, f - 1, f + 1, f + 3}
    res = pd.read_csv(d["localize"] / "results.csv")
    assert (res[res.method == "rs_refined"].status == "ok").sum() >= 4


@pytest.mark.parametrize("stage", list(STAGES) + ["run"])
def test_stage_cli_help(stage):
    r = subprocess.run([sys.executable, "-m", f"pipeline.{stage}", "--help"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0 and "--dataset" in r.stdout and "--force" in r.stdout


def test_expected_keys_equal_the_keys_of_a_run(mini):
    """The key a stage would have under a config (used to check a single stage's inputs) is the key
    the orchestrated run wrote, for every stage."""
    from rspose.stages import context
    from rspose.stages.runtime import expected_key

    h = context.dataset(mini["ds"]).hash()
    for s in STAGES:
        assert read_manifest(mini["dirs"][s])["key"] == expected_key(s, mini["cfg"], h), s
    other = replace(mini["cfg"], **{"match.ratio": 0.75})
    assert expected_key("map", other, h) == expected_key("map", mini["cfg"], h)
    assert expected_key("localize", other, h) != expected_key("localize", mini["cfg"], h)


def test_one_stage_cli_reads_its_inputs_from_the_cache(mini, tmp_path):
    """python -m pipeline.<stage> runs that stage only: a missing or stale input is a one-line error
    naming the make target; with fresh inputs it reuses or runs just that stage."""
    import shutil

    build = tmp_path / "build"
    d = stage_dirs("mini", build)
    base = [sys.executable, "-m", "pipeline.match", "--dataset", str(mini["ds"]), "--build", str(build),
            "--reports", str(tmp_path / "reports"), "--workers", "1", "--quiet"]
    r = subprocess.run(base, cwd=REPO, capture_output=True, text=True)
    assert r.returncode != 0 and "`make features" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    for s in ("features", "map"):
        shutil.copytree(mini["dirs"][s], d[s])
    r = subprocess.run(base + ["--set", "map.matching.ratio=0.75"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode != 0 and "stale" in r.stderr and "`make map" in r.stderr, r.stderr
    r = subprocess.run(base + ["--set", "features.max_num_featurs=100"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode != 0 and "features.max_num_featurs" in r.stderr, r.stderr
    r = subprocess.run(base, cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert read_manifest(d["match"])["key"] == read_manifest(mini["dirs"]["match"])["key"]
    assert not d["localize"].exists()
