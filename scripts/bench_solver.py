#!/usr/bin/env python
"""Benchmark of the rolling-shutter solver, RANSAC and refinement.

Prints, for the same N random noise-free minimal instances (random rotations,
both shutter axes, speeds 0-30 m/s, depths 5-60 m): microseconds per solve
(single Python call, the bare numba kernel, and amortised in the parallel
batched path), the mean number of real solutions and the failure rate (truth
not among the solutions to 1e-6); then one RANSAC + refinement on 2,000
matches with 50 % inliers (0.5 px noise), in milliseconds (median of repeats).

P3P section: microseconds per global-shutter P3P solve (Python API and bare
numba kernel) on N random noise-free instances with the failure rate (truth
not among the solutions to 1e-8), then ``ransac_gs`` on 1,000 matches at 25 %
and 100 % inliers (0.5 px noise, 2 px threshold, confidence 0.9999, at most
1,000 iterations) with the numba and the pycolmap backend on the same data in
the same run, in milliseconds (median of repeats), and their ratio.

SPRT section (``--sprt-only`` runs only it): the early rejection by Wald's SPRT
in the RANSAC scoring (``sprt=True``, the default) against the previous rate
rule (``sprt=False``) on the same data in the same run, interleaved: ms per
``ransac_rs`` / ``ransac_gs`` on 1,000 matches (0.5 px noise, 2 px threshold,
confidence 0.999, at most 1,000 iterations as in the synthetic study) at 10 %,
25 % and 100 % inliers, with the median iteration count, the median rotation
error vs the truth and the share of trials that recover the inlier set; then
the synthetic-study trial workload (``rspose.study.protocol.run_trial`` with
``configs/synthetic.yaml``) at fig3 12 m/s and fig5 2.2 rad/s, all four
settings, ``--study-trials`` trials each, both ways: seconds of ``run_trial``,
of the RS RANSAC and of the GS RANSAC + refinement, and the median rotation
errors of ``rs_refined`` / ``gs_refined``.

Every figure is also printed as a ``RESULT key=value`` line. ``--compare
GITREF`` runs this script twice per round in subprocesses, once with
``PYTHONPATH`` at a copy of GITREF's ``src/`` (with its
``configs/synthetic.yaml``; from ``git ls-tree`` / ``git show``, kept under
``build/bench_solver_compare/`` so its numba cache is reused) and once at the
working tree's, alternating the order over ``--rounds``
rounds, and prints for both the best round and the median of every timing and
their ratios working tree / GITREF (non-timing figures: equal or not).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

from rspose.geometry import random_rotation, so3_exp
from rspose.gs import ransac_gs
from rspose.model import RSPose
from rspose.ransac import ransac_rs
from rspose.refine import refine_rs
from rspose.simulate import make_correspondences, paper_camera, random_pose
from rspose.solvers import rs5p, rs5p_batch
from rspose.solvers import _rs_kernel as K
from rspose.solvers.p3p import WORK_SIZE, p3p, p3p_kernel, p3p_solve

DIRECTIONS = ["top_to_bottom", "left_to_right"]
TIMED_UNITS = ("_us", "_ms", "_s")   # RESULT keys ending so are timings (ratios printed); others are checks


def result(key: str, value: float) -> None:
    """One machine-readable figure (parsed by ``--compare``)."""
    print(f"RESULT {key}={value:.6g}", flush=True)


def make_instances(n: int, seed: int):
    rng = np.random.default_rng(seed)
    x = np.empty((n, 5, 2))
    X = np.empty((n, 5, 3))
    s = np.empty((n, 5))
    gts = []
    for i in range(n):
        cam = paper_camera(DIRECTIONS[i % 2])
        gt = random_pose(rng, speed_mps=(0.0, 30.0))
        c = make_correspondences(rng, cam, gt, 5, depth=(5.0, 60.0))
        x[i], X[i], s[i] = c.x, c.X, c.s
        gts.append(gt)
    return x, X, s, gts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=10000, help="number of minimal instances (default 10000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=20, help="RANSAC+refinement repeats (default 20)")
    ap.add_argument("--p3p-only", action="store_true", help="run only the P3P / ransac_gs section")
    ap.add_argument("--sprt-only", action="store_true", help="run only the SPRT on/off section")
    ap.add_argument("--sprt-repeats", type=int, default=10, help="RANSAC repeats per case in the SPRT section")
    ap.add_argument("--study-trials", type=int, default=3, help="trials per setting in the SPRT study workload")
    ap.add_argument("--study-config", default=str(Path(__file__).resolve().parents[1] / "configs" / "synthetic.yaml"),
                    help="the synthetic-study configuration of the study workload (default configs/synthetic.yaml)")
    ap.add_argument("--compare", default=None, metavar="GITREF",
                    help="time GITREF's solver / RANSAC / refinement and the working tree's in the same run")
    ap.add_argument("--rounds", type=int, default=3, help="--compare: rounds, each running both trees (default 3)")
    args, rest = ap.parse_known_args()
    if rest:
        ap.error(f"unrecognised arguments: {' '.join(rest)}")
    if args.compare:
        compare(args)
        return
    if not args.sprt_only:
        if not args.p3p_only:
            bench_rs(args)
        bench_p3p(args)
    bench_sprt(args)


def bench_rs(args) -> None:

    x, X, s, gts = make_instances(args.n, args.seed)
    # Warm up (numba compilation / cache load).
    rs5p(x[0], X[0], s[0])
    rs5p_batch(x[:8], X[:8], s[:8])

    t0 = time.perf_counter()
    sols = [rs5p(x[i], X[i], s[i]) for i in range(args.n)]
    single_us = (time.perf_counter() - t0) / args.n * 1e6

    Rs = np.empty((8, 3, 3)); ts = np.empty((8, 3)); vs = np.empty((8, 3))
    t0 = time.perf_counter()
    for i in range(args.n):
        K.solve_minimal(x[i], X[i], s[i], Rs, ts, vs)
    kernel_us = (time.perf_counter() - t0) / args.n * 1e6

    t0 = time.perf_counter()
    bR, bt, bv, counts = rs5p_batch(x, X, s)
    batch_us = (time.perf_counter() - t0) / args.n * 1e6

    fails = 0
    for i, gt in enumerate(gts):
        errs = [max(np.abs(bR[i, j] - gt.R).max(), np.abs(bt[i, j] - gt.t).max() / max(1, np.abs(gt.t).max()),
                    np.abs(bv[i, j] - gt.v).max() / max(1, np.abs(gt.v).max())) for j in range(counts[i])]
        fails += not errs or min(errs) > 1e-6
    n_single = np.array([len(p) for p in sols])
    assert np.array_equal(n_single, counts), "batched and single paths disagree"

    print(f"instances                      {args.n}")
    print(f"single call (Python API)       {single_us:8.1f} us/solve   (target <= 100)")
    print(f"single call (numba kernel)     {kernel_us:8.1f} us/solve")
    print(f"batched, amortised (2 threads) {batch_us:8.1f} us/solve   (target <= 15)")
    print(f"mean number of real solutions  {counts.mean():8.3f}")
    print(f"failure rate (truth > 1e-6)    {100.0 * fails / args.n:8.3f} %    (target <= 0.1 %)")
    result("rs5p_single_us", single_us)
    result("rs5p_kernel_us", kernel_us)
    result("rs5p_batch_us", batch_us)
    result("rs5p_failure_pct", 100.0 * fails / args.n)

    rng = np.random.default_rng(args.seed + 1)
    cam = paper_camera("top_to_bottom")
    times, r_times, f_times, errs = [], [], [], []
    for rep in range(args.repeats + 1):
        gt = RSPose(so3_exp(rng.uniform(-0.01, 0.01, 3)), rng.uniform(0, 1, 3), [6.9, 0.0, 0.0])
        c = make_correspondences(rng, cam, gt, 2000, depth=(10.0, 30.0), noise_px=0.5, outlier_ratio=0.5)
        t0 = time.perf_counter()
        rr = ransac_rs(c.x, c.X, c.s, threshold_px=2.0, focal_px=cam.focal_px, seed=rep)
        t1 = time.perf_counter()
        refine_rs(rr.pose, c.x[rr.inliers], c.X[rr.inliers], c.s[rr.inliers], focal_px=cam.focal_px)
        t2 = time.perf_counter()
        if rep == 0:
            continue  # warm-up
        times.append(t2 - t0); r_times.append(t1 - t0); f_times.append(t2 - t1)
        errs.append(np.mean(rr.inliers == c.is_inlier))
    print(f"RANSAC + refinement, 2000 matches, 50 % inliers: {1e3 * np.median(times):.1f} ms median "
          f"(RANSAC {1e3 * np.median(r_times):.1f} ms, refinement {1e3 * np.median(f_times):.1f} ms; "
          f"target <= 30); inlier classification accuracy {100 * np.mean(errs):.2f} %")
    result("ransac_rs_refine_2000_ms", 1e3 * np.median(times))
    result("ransac_rs_2000_ms", 1e3 * np.median(r_times))
    result("refine_rs_2000_ms", 1e3 * np.median(f_times))
    result("ransac_rs_2000_accuracy_pct", 100 * np.mean(errs))
    bench_vdir(args)


def bench_vdir(args) -> None:
    """The known-velocity-direction solver and its RANSAC (vehicle motion) on the same kind of frames."""
    from rspose.solvers.rs_vdir import MAX_SOLUTIONS, rs_vdir_solve
    from rspose.vehicle import VehicleMotion

    rng = np.random.default_rng(args.seed + 2)
    cam = paper_camera("top_to_bottom")
    d = np.array([1.0, 0.0, 0.0])
    Rs = np.empty((MAX_SOLUTIONS, 3, 3)); ts = np.empty((MAX_SOLUTIONS, 3)); vs = np.empty((MAX_SOLUTIONS, 3))
    times, r_times, k_times = [], [], []
    for rep in range(args.repeats + 1):
        gt = RSPose(so3_exp(rng.uniform(-0.01, 0.01, 3)), rng.uniform(0, 1, 3), 6.9 * d)
        c = make_correspondences(rng, cam, gt, 2000, depth=(10.0, 30.0), noise_px=0.5, outlier_ratio=0.5)
        t0 = time.perf_counter()
        for i in range(0, 2000, 5):
            rs_vdir_solve(c.x[i:i + 5], c.X[i:i + 5], c.s[i:i + 5], d, Rs, ts, vs)
        tk = time.perf_counter()
        rr = ransac_rs(c.x, c.X, c.s, threshold_px=2.0, focal_px=cam.focal_px, seed=rep, velocity_direction=d,
                       max_speed_mps=250 / 3.6)
        t1 = time.perf_counter()
        refine_rs(rr.pose, c.x[rr.inliers], c.X[rr.inliers], c.s[rr.inliers], focal_px=cam.focal_px,
                  vehicle=VehicleMotion(d, np.zeros(3)))
        t2 = time.perf_counter()
        if rep == 0:
            continue  # warm-up
        k_times.append((tk - t0) / 400); r_times.append(t1 - tk); times.append(t2 - tk)
    print(f"known-direction solver (numba kernel) {1e6 * np.median(k_times):8.1f} us/solve; RANSAC + refinement "
          f"with the vehicle constraint, 2000 matches, 50 % inliers: {1e3 * np.median(times):.1f} ms median "
          f"(RANSAC {1e3 * np.median(r_times):.1f} ms)")
    result("rs_vdir_kernel_us", 1e6 * np.median(k_times))
    result("ransac_vdir_2000_ms", 1e3 * np.median(r_times))
    result("ransac_vdir_refine_2000_ms", 1e3 * np.median(times))


def make_p3p_instances(n: int, seed: int):
    """Haar rotations, translations ~ N(0, 10^2), random field of view and depths 0.2-200 m."""
    rng = np.random.default_rng(seed)
    x = np.empty((n, 3, 2))
    X = np.empty((n, 3, 3))
    Rs = random_rotation(rng, n)
    ts = rng.normal(scale=10.0, size=(n, 3))
    for i in range(n):
        fov = rng.uniform(0.05, 1.5)
        depth = rng.uniform(1.0, 100.0) * rng.uniform(0.2, 2.0, 3)
        Xc = np.c_[rng.uniform(-fov, fov, (3, 2)), np.ones(3)] * depth[:, None]
        X[i] = (Xc - ts[i]) @ Rs[i]
        x[i] = Xc[:, :2] / Xc[:, 2:]
    return x, X, Rs, ts


@njit
def _p3p_loop(x, X, Rs, ts):
    """Every instance solved inside numba (no Python call overhead), one scratch buffer."""
    work = np.empty(WORK_SIZE)
    total = 0
    for i in range(x.shape[0]):
        total += p3p_solve(x[i], X[i], Rs, ts, work)
    return total


def bench_p3p(args) -> None:
    x, X, R_gt, t_gt = make_p3p_instances(args.n, args.seed + 2)
    p3p(x[0], X[0])  # warm up
    t0 = time.perf_counter()
    sols = [p3p(x[i], X[i]) for i in range(args.n)]
    single_us = (time.perf_counter() - t0) / args.n * 1e6
    Rs = np.empty((4, 3, 3)); ts = np.empty((4, 3))
    t0 = time.perf_counter()
    for i in range(args.n):
        p3p_kernel(x[i], X[i], Rs, ts)
    kernel_us = (time.perf_counter() - t0) / args.n * 1e6
    _p3p_loop(x[:2], X[:2], Rs, ts)
    t0 = time.perf_counter()
    _p3p_loop(x, X, Rs, ts)
    loop_us = (time.perf_counter() - t0) / args.n * 1e6
    fails = 0
    for i, ss in enumerate(sols):
        sc = max(1.0, np.abs(t_gt[i]).max())
        errs = [max(np.abs(R - R_gt[i]).max(), np.abs(t - t_gt[i]).max() / sc) for R, t in ss]
        fails += not errs or min(errs) > 1e-8
    print(f"P3P single call (Python API)    {single_us:8.1f} us/solve")
    print(f"P3P single call (numba kernel)  {kernel_us:8.1f} us/solve")
    print(f"P3P inside numba (as in RANSAC) {loop_us:8.2f} us/solve")
    print(f"P3P mean number of solutions    {np.mean([len(ss) for ss in sols]):8.3f}")
    print(f"P3P failure rate (truth > 1e-8) {100.0 * fails / args.n:8.3f} %")
    result("p3p_single_us", single_us)
    result("p3p_kernel_us", kernel_us)
    result("p3p_loop_us", loop_us)

    cam = paper_camera("top_to_bottom")
    for inlier_ratio in (0.25, 1.0):
        rng = np.random.default_rng(args.seed + 3)
        times = {"numba": [], "pycolmap": []}
        iters = []
        agree = []
        for rep in range(args.repeats + 1):
            gt = RSPose(so3_exp(rng.uniform(-0.01, 0.01, 3)), rng.uniform(0, 1, 3))
            c = make_correspondences(rng, cam, gt, 1000, depth=(10.0, 30.0), noise_px=0.5,
                                     outlier_ratio=1.0 - inlier_ratio)
            res = {}
            for backend in times:
                t0 = time.perf_counter()
                res[backend] = ransac_gs(c.x, c.X, threshold_px=2.0, focal_px=cam.focal_px, confidence=0.9999,
                                         max_iterations=1000, seed=rep, backend=backend)
                if rep > 0:  # rep 0: warm-up
                    times[backend].append(time.perf_counter() - t0)
            if rep > 0:
                iters.append(res["numba"].n_iterations)
                agree.append(np.mean(res["numba"].inliers == res["pycolmap"].inliers))
        tn, tp = 1e3 * np.median(times["numba"]), 1e3 * np.median(times["pycolmap"])
        print(f"ransac_gs, 1000 matches, {100 * inlier_ratio:3.0f} % inliers: numba {tn:7.2f} ms, "
              f"pycolmap {tp:7.2f} ms median; ratio pycolmap/numba {tp / tn:5.1f}x "
              f"(numba iterations {np.median(iters):.0f}; inlier masks agree {100 * np.mean(agree):.2f} %)")
        result(f"ransac_gs_{100 * inlier_ratio:.0f}pct_numba_ms", tn)
        result(f"ransac_gs_{100 * inlier_ratio:.0f}pct_pycolmap_ms", tp)
        result(f"ransac_gs_{100 * inlier_ratio:.0f}pct_iterations", float(np.median(iters)))


def bench_sprt(args) -> None:
    from rspose.geometry import rotation_angle

    cam = paper_camera("top_to_bottom")
    focal = cam.focal_px
    print("SPRT early rejection: sprt=True (new) vs sprt=False (previous rule), same data, same run")
    for name in ("rs", "gs"):
        for inlier_ratio in (0.10, 0.25, 1.0):
            rng = np.random.default_rng(args.seed + 4)
            out = {f: {"t": [], "it": [], "rot": [], "ok": []} for f in (False, True)}
            for rep in range(args.sprt_repeats + 1):
                gt = RSPose(so3_exp(rng.uniform(-0.01, 0.01, 3)), rng.uniform(0, 1, 3),
                            [6.9, 0.0, 0.0] if name == "rs" else [0.0, 0.0, 0.0])
                c = make_correspondences(rng, cam, gt, 1000, depth=(10.0, 30.0), noise_px=0.5,
                                         outlier_ratio=1.0 - inlier_ratio)
                for flag in ((False, True) if rep % 2 else (True, False)):   # alternate the order
                    t0 = time.perf_counter()
                    if name == "rs":
                        r = ransac_rs(c.x, c.X, c.s, threshold_px=2.0, focal_px=focal, confidence=0.999,
                                      max_iterations=1000, seed=rep, sprt=flag)
                    else:
                        r = ransac_gs(c.x, c.X, threshold_px=2.0, focal_px=focal, confidence=0.999,
                                      max_iterations=1000, seed=rep, sprt=flag)
                    dt = time.perf_counter() - t0
                    if rep == 0:
                        continue  # warm-up
                    o = out[flag]
                    o["t"].append(dt)
                    o["it"].append(r.n_iterations)
                    o["rot"].append(rotation_angle(r.pose.R @ gt.R.T) if r.pose is not None else np.inf)
                    o["ok"].append(r.pose is not None and np.mean(r.inliers[c.is_inlier]) >= 0.95
                                   and np.mean(c.is_inlier[r.inliers]) >= 0.97)
            t_off, t_on = (1e3 * np.median(out[f]["t"]) for f in (False, True))
            print(f"  ransac_{name}, 1000 matches, {100 * inlier_ratio:3.0f} % inliers: "
                  f"off {t_off:7.2f} ms, on {t_on:7.2f} ms median, ratio off/on {t_off / t_on:5.2f}x; "
                  f"iterations {np.median(out[False]['it']):.0f} / {np.median(out[True]['it']):.0f}; "
                  f"median rot err {1e3 * np.median(out[False]['rot']):.4f} / {1e3 * np.median(out[True]['rot']):.4f} "
                  f"mrad; inlier set found {100 * np.mean(out[False]['ok']):.0f} / "
                  f"{100 * np.mean(out[True]['ok']):.0f} %")
            for f, tag in ((False, "off"), (True, "on")):
                key = f"sprt_{name}_{100 * inlier_ratio:.0f}pct_{tag}"
                result(key + "_ms", 1e3 * np.median(out[f]["t"]))
                result(key + "_iterations", float(np.median(out[f]["it"])))
    bench_sprt_study(args)


def bench_sprt_study(args) -> None:
    """The synthetic study's trial workload with the SPRT on and off (run_trial's RANSACs patched)."""
    import functools

    import rspose.study.protocol as proto
    from rspose.study.config import load_config

    cfg = load_config(args.study_config)
    points = [p for p in proto.sweep_points(cfg)
              if (p.figure, p.sweep_value) in (("fig3", 12.0), ("fig5", 2.2))]
    orig = proto.ransac_rs, proto.ransac_gs
    res = {}
    try:
        for fig in ("fig3", "fig5"):
            pts = [p for p in points if p.figure == fig]
            acc = {f: {"total": 0.0, "rs": 0.0, "gs": 0.0, "rot_rs": [], "rot_gs": [], "inl_gs": [], "inl_rs": []}
                   for f in (False, True)}
            for k, (p, trial) in enumerate([(p, tr) for p in pts for tr in range(-1, args.study_trials)]):
                for flag in ((False, True) if k % 2 else (True, False)):
                    proto.ransac_rs = functools.partial(orig[0], sprt=flag)
                    proto.ransac_gs = functools.partial(orig[1], sprt=flag)
                    t0 = time.perf_counter()
                    rows = proto.run_trial(cfg, p, max(trial, 0))
                    dt = time.perf_counter() - t0
                    if trial < 0:
                        continue  # warm-up
                    a = acc[flag]
                    a["total"] += dt
                    by = {r["method"]: r for r in rows if r["draw"] == 0}
                    a["rs"] += by["rs"]["runtime_s"]
                    a["gs"] += by["gs_refined"]["runtime_s"]
                    a["rot_rs"].append(by["rs_refined"]["rot_err_rad"])
                    a["rot_gs"].append(by["gs_refined"]["rot_err_rad"])
                    a["inl_rs"].append(by["rs"]["n_inliers"])
                    a["inl_gs"].append(by["gs_refined"]["n_inliers"])
            res[fig] = acc
    finally:
        proto.ransac_rs, proto.ransac_gs = orig
    for fig, label in (("fig3", "fig3 12 m/s"), ("fig5", "fig5 2.2 rad/s")):
        off, on = res[fig][False], res[fig][True]
        n = len(off["rot_rs"])
        print(f"  study {label:15s} ({n} trials): run_trial off {off['total']:6.2f} s, on {on['total']:6.2f} s "
              f"(ratio {off['total'] / on['total']:4.2f}x); RS RANSAC {off['rs']:6.2f} / {on['rs']:6.2f} s "
              f"({off['rs'] / on['rs']:4.2f}x); GS RANSAC+refine {off['gs']:6.2f} / {on['gs']:6.2f} s "
              f"({off['gs'] / on['gs']:4.2f}x)")
        print(f"  {'':15s}   median rot err rs_refined {1e3 * np.nanmedian(off['rot_rs']):.4f} / "
              f"{1e3 * np.nanmedian(on['rot_rs']):.4f} mrad, gs_refined {1e3 * np.nanmedian(off['rot_gs']):.4f} / "
              f"{1e3 * np.nanmedian(on['rot_gs']):.4f} mrad; median inliers rs {np.median(off['inl_rs']):.0f} / "
              f"{np.median(on['inl_rs']):.0f}, gs {np.median(off['inl_gs']):.0f} / {np.median(on['inl_gs']):.0f}")
        for flag, tag in ((off, "off"), (on, "on")):
            result(f"study_{fig}_{tag}_run_trial_s", flag["total"])
            result(f"study_{fig}_{tag}_rs_ransac_s", flag["rs"])
            result(f"study_{fig}_{tag}_gs_ransac_refine_s", flag["gs"])
            result(f"study_{fig}_{tag}_rs_refined_rot_err_mrad", 1e3 * float(np.nanmedian(flag["rot_rs"])))


def _ref_tree(root: Path, ref: str) -> Path:
    """A copy of ``ref``'s ``src/`` and ``configs/`` under ``build/bench_solver_compare/<commit>/`` (files
    rewritten only when they differ, so numba's cache of that copy stays valid)."""
    git = lambda *a: subprocess.run(["git", *a], cwd=root, check=True, capture_output=True).stdout  # noqa: E731
    sha = git("rev-parse", "--verify", f"{ref}^{{commit}}").decode().strip()
    base = root / "build" / "bench_solver_compare" / sha[:12]
    for f in git("ls-tree", "-r", "--name-only", sha, "src", "configs").decode().split():
        data = git("show", f"{sha}:{f}")
        out = base / f
        if not (out.is_file() and out.read_bytes() == data):
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(data)
    return base


def compare(args) -> None:
    """Run this benchmark against GITREF's library and the working tree's, alternating; print the medians."""
    root = Path(__file__).resolve().parents[1]
    trees = {args.compare: _ref_tree(root, args.compare), "working tree": root}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--n", str(args.n), "--seed", str(args.seed),
           "--repeats", str(args.repeats), "--sprt-repeats", str(args.sprt_repeats),
           "--study-trials", str(args.study_trials)] + (["--p3p-only"] if args.p3p_only else []) \
        + (["--sprt-only"] if args.sprt_only else [])
    figures: dict[str, dict[str, list[float]]] = {label: {} for label in trees}
    for r in range(args.rounds):
        order = list(trees) if r % 2 == 0 else list(trees)[::-1]
        for label in order:
            print(f"--- round {r + 1}/{args.rounds}: {label}", flush=True)
            env = {**os.environ, "PYTHONPATH": str(trees[label] / "src")}  # the subprocess imports rspose from there
            study_cfg = ["--study-config", str(trees[label] / "configs" / "synthetic.yaml")]
            proc = subprocess.run(cmd + study_cfg, capture_output=True, text=True, env=env, cwd=root)
            if proc.returncode != 0:
                sys.exit(f"{label}: the benchmark failed:\n{proc.stderr[-3000:]}")
            out = proc.stdout
            print("\n".join(ln for ln in out.splitlines() if not ln.startswith("RESULT")), flush=True)
            for key, value in re.findall(r"^RESULT (\w+)=(\S+)$", out, flags=re.M):
                figures[label].setdefault(key, []).append(float(value))
    ref, new = figures[args.compare], figures["working tree"]
    print(f"\n{args.rounds} rounds: {args.compare} vs working tree; timings: the best round (least disturbed by other "
          f"load) and the median; ratio = working tree / {args.compare}")
    print(f"{'figure':40s} {args.compare + ' best':>12s} {'work best':>10s} {'ratio':>6s}   "
          f"{args.compare + ' med':>11s} {'work med':>9s} {'ratio':>6s}")
    for key in new:
        a, b = ref.get(key, [np.nan]), new[key]
        if key.endswith(TIMED_UNITS):
            a0, b0, a1, b1 = min(a), min(b), float(np.median(a)), float(np.median(b))
            print(f"{key:40s} {a0:12.4g} {b0:10.4g} {b0 / a0:6.3f}   {a1:11.4g} {b1:9.4g} {b1 / a1:6.3f}")
        else:
            same = "same" if sorted(a) == sorted(b) else "DIFF"
            print(f"{key:40s} {float(np.median(a)):12.4g} {float(np.median(b)):10.4g} {same:>6s}")


if __name__ == "__main__":
    main()
