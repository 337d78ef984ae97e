"""Measure how SIFT keypoint positions respond to sensor noise (the twin's ``image_noise`` model).

The diagnosis models the ``image_noise`` effect (extra Gaussian sensor noise of g grey levels) as
extra isotropic Gaussian keypoint noise of ``f(g)`` px per axis, added to the nominal keypoint
noise. ``f`` is a property of the detector, not of a dataset, so it is measured once here:

1. Render the linear frame values of a few frames of a preset (no effect).
2. Expose each frame ``--realisations`` times with independent sensor noise, for every extra noise
   level g (the renderer's own sensor model, :func:`rspose.render.sensor.expose`).
3. Detect SIFT (the pipeline's ``features`` config) on every exposure; associate the keypoints of
   the realisations with those of the first one (nearest within ``--radius`` px, scale within 25 %).
4. Per level, sigma_n(g) = the per-axis RMS of the keypoints' deviations from their mean over the
   realisations, scaled by sqrt(K / (K - 1)) (``--statistic rms``, the statistic the diagnosis fits
   the image noise with; the association radius plays the part of the pipeline's inlier threshold),
   or their robust MAD sigma (``--statistic mad``, the core of the distribution only).
5. f(g) = sqrt(sigma_n(g)^2 - sigma_n(0)^2): the noise that the extra grey levels add on top of
   the sensor's own. A power law f = k (g / 10)^p is fitted by least squares in log space.

With ``--through-pipeline WORK`` the response is measured instead with the diagnosis's own
statistic, which is the calibration in use: render the preset's drive (``--seeds``) at each level,
run the pipeline, and read the ratio rho of the median per-frame RMS refined inlier residual, real
over the nominal twin's (:func:`rspose.diagnosis.fit.fit_image_noise`), as
``f = nominal_noise_px sqrt(rho^2 - 1)``. This includes what the detector-only measurement leaves
out: which keypoints the matching and RANSAC keep as the noise grows, and the map's own noise.

Prints a table and the fitted (k, p); ``--csv`` writes the table. ``configs/diagnosis.yaml`` holds
the values in use (``image_noise_px_at_10_grey``, ``image_noise_exponent``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np



def associate(ref: np.ndarray, kps: np.ndarray, radius: float) -> np.ndarray:
    """Index into ``kps`` of each reference keypoint's match (-1: none): nearest position within
    ``radius`` px whose scale is within 25 % of the reference's."""
    from scipy.spatial import cKDTree

    out = -np.ones(len(ref), int)
    if len(kps) == 0 or len(ref) == 0:
        return out
    tree = cKDTree(kps[:, :2])
    d, j = tree.query(ref[:, :2], k=4, distance_upper_bound=radius)
    for i in range(len(ref)):
        for dist, jj in zip(d[i], j[i]):
            if np.isfinite(dist) and abs(kps[jj, 2] / ref[i, 2] - 1.0) < 0.25:
                out[i] = jj
                break
    return out


def keypoint_sigma(images: list[np.ndarray], features_cfg: dict, radius: float,
                   statistic: str = "rms") -> tuple[float, int]:
    """Per-axis sigma (RMS or MAD) of keypoint positions over noise realisations of one frame, and
    the number of keypoints found in every realisation."""
    from rspose.sfm.sift import extract_sift

    kps = [extract_sift(im, features_cfg)[0] for im in images]
    ref = kps[0]
    idx = np.stack([associate(ref, k, radius) for k in kps[1:]])
    keep = np.all(idx >= 0, axis=0)
    if keep.sum() < 20:
        return float("nan"), int(keep.sum())
    pos = [ref[keep, :2]] + [k[idx[r, keep], :2] for r, k in enumerate(kps[1:])]
    P = np.stack(pos)                                  # (K, n, 2)
    dev = P - P.mean(axis=0, keepdims=True)
    K = P.shape[0]
    if statistic == "mad":
        sig = 1.4826 * np.median(np.abs(dev)) * np.sqrt(K / (K - 1))
    else:
        sig = np.sqrt(np.mean(dev**2) * K / (K - 1))
    return float(sig), int(keep.sum())


def fit_power_law(g: np.ndarray, f: np.ndarray) -> tuple[float, float]:
    """(k, p) of f = k (g / 10)^p, least squares on log f over the levels with f > 0."""
    ok = (g > 0) & np.isfinite(f) & (f > 0)
    if ok.sum() < 2:
        raise ValueError("need at least two noise levels with a positive excess")
    A = np.column_stack([np.ones(ok.sum()), np.log(g[ok] / 10.0)])
    c, *_ = np.linalg.lstsq(A, np.log(f[ok]), rcond=None)
    return float(np.exp(c[0])), float(c[1])


def pipeline_response(preset: str, seeds: list[int], levels: list[float], work: Path):
    """Per (seed, level): rho (real over nominal-twin median per-frame RMS refined residual, all
    query frames) and the implied extra keypoint noise f (see the module docstring)."""
    import pandas as pd
    from tqdm import tqdm

    from rspose.diagnosis.fitters.noise import residual_excess_px
    from rspose.diagnosis.stats import residual_rms
    from rspose.diagnosis.twin import nominal_world
    from rspose.diagnosis.twin_run import run_twin

    from rspose.validation.trials import diagnosis_config, render_dataset, trial_run

    cfg = diagnosis_config()
    sigma0 = float(cfg["nominal_noise_px"])
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for seed in seeds:
        for g in tqdm(levels, desc=f"seed {seed}"):
            tag = f"noisecal{seed}-g{g:g}".replace(".", "p")
            ds_dir = render_dataset(preset, tag, seed, work, "image_noise" if g > 0 else None, g)
            run, map_cfg = trial_run(ds_dir, work)
            nominal = nominal_world(run.dataset, sigma0, cfg["motion_window_s"], cfg["nominal_noise_dof"])
            twin = run_twin(run, nominal, seed=1000, map_cfg=map_cfg)
            t = twin.frames[twin.frames.method == "rs_refined"].residual_px.to_numpy(float)
            r = np.array([residual_rms(run, f, "rs_refined") for f in run.query_ids], float)
            rho, f = residual_excess_px(r, t, sigma0)
            rows.append({"seed": seed, "grey": g, "rho": rho, "excess_px": f, "n_frames": int(np.isfinite(r).sum())})
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="diag", help="render preset (default diag)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--frames", type=int, nargs="+", default=[2, 9, 16], help="frame indices to render")
    ap.add_argument("--levels", type=float, nargs="+", default=[0, 4, 8, 12, 16, 22, 30],
                    help="extra sensor noise levels, grey (0 must be among them)")
    ap.add_argument("--realisations", type=int, default=2, help="noise realisations per level and frame")
    ap.add_argument("--radius", type=float, default=2.0,
                    help="association radius, px (default 2: the pipeline's RANSAC threshold)")
    ap.add_argument("--statistic", choices=["rms", "mad"], default="rms",
                    help="spread statistic (default rms: the diagnosis's image-noise fit uses RMS residuals)")
    ap.add_argument("--csv", default=None, help="write the table here")
    ap.add_argument("--through-pipeline", metavar="WORK", default=None,
                    help="measure through the pipeline and the diagnosis's statistic, rendering into WORK")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(501, 513)),
                    help="drives rendered with --through-pipeline (default 501-512, the calibration in use; "
                         "no validation round uses them)")
    a = ap.parse_args(argv)
    if 0 not in a.levels:
        ap.error("--levels must include 0 (the sensor's own noise)")
    if a.realisations < 2:
        ap.error("--realisations must be >= 2")

    if a.through_pipeline:
        df = pipeline_response(a.preset, a.seeds, a.levels, Path(a.through_pipeline))
        print(df.to_string(index=False, float_format=lambda x: f"{x:.4f}"))
        per = df.groupby("grey").agg(rho=("rho", "median"), excess_px=("excess_px", "median")).reset_index()
        report(per, df, "through the pipeline", a.csv)
    else:
        per = detector_response(a)
        s0 = float(per.loc[per.grey == 0, "sigma_px"].iloc[0])
        report(per, per, f"detector only; the sensor's own keypoint noise {s0:.4f} px", a.csv)
    return 0


def detector_response(a):
    """Per level: the keypoint sigma over noise realisations (pooled over the frames, RMS) and its
    excess over the level-0 sigma."""
    import pandas as pd
    from tqdm import tqdm

    from rspose.stages.config import load_config
    from rspose.render.generate import Rendering, load_preset
    from rspose.render.raster import render_frame
    from rspose.render.sensor import expose

    preset = load_preset(a.preset)
    world = Rendering(preset, a.seed, {})
    feats = load_config().features
    rows = []
    for k in tqdm(a.frames, desc="frames"):
        t0 = float(world.t_first_row[k])
        fb = render_frame(world.scene, world.camera_true, lambda s: world.world_from_cam_true(t0 + s),
                          edge_aa=preset.render.edge_aa)
        for g in a.levels:
            rng = np.random.default_rng([a.seed, k, int(round(g * 100))])
            ims = [expose(fb.value, preset.sensor, rng, float(g)) for _ in range(a.realisations)]
            sig, n = keypoint_sigma(ims, feats, a.radius, a.statistic)
            rows.append({"frame": k, "grey": g, "sigma_px": sig, "n_keypoints": n})
    df = pd.DataFrame(rows)
    per = df.groupby("grey").agg(sigma_px=("sigma_px", lambda s: float(np.sqrt(np.nanmean(np.square(s))))),
                                 n_keypoints=("n_keypoints", "sum")).reset_index()
    s0 = float(per.loc[per.grey == 0, "sigma_px"].iloc[0])
    per["excess_px"] = np.sqrt(np.maximum(per.sigma_px**2 - s0**2, 0.0))
    return per


def report(per, points, what: str, csv: str | None) -> None:
    """Fit the power law to ``points`` (grey, excess_px), print the per-level table with it, and
    write ``points`` to ``csv``."""
    k, p = fit_power_law(points.grey.to_numpy(float), points.excess_px.to_numpy(float))
    per["power_law_px"] = k * (per.grey / 10.0) ** p
    print(per.to_string(index=False, float_format=lambda x: f"{x:.4f}"))
    pts = points[(points.grey > 0) & (points.excess_px > 0)]
    log_sd = float(np.std(np.log(pts.excess_px / (k * (pts.grey / 10.0) ** p)), ddof=2)) if len(pts) > 2 else np.nan
    print(f"fit ({what}): f(g) = {k:.4f} px x (g / 10)^{p:.3f}; sd of log f about it {log_sd:.3f} "
          f"(image_noise_calibration_log_sd)")
    if csv:
        Path(csv).parent.mkdir(parents=True, exist_ok=True)
        points.to_csv(csv, index=False)


if __name__ == "__main__":
    raise SystemExit(main())
