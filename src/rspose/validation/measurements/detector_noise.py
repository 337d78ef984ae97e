"""Keypoint noise added by sensor noise: the detector-noise law of the ``image_noise`` effect.

The diagnosis models ``image_noise`` (extra Gaussian sensor noise of g grey levels) as extra
isotropic Gaussian keypoint noise of ``f(g)`` px per axis on top of the nominal keypoint noise, with

    f(g) = k (g / 10)^p        (k = image_noise_px_at_10_grey, p = image_noise_exponent)

fitted by least squares on ``log f`` (:func:`fit_power_law`); the sd of ``log f`` about the fit is
``image_noise_calibration_log_sd`` (:func:`calibration_log_sd`). Two measurements of ``f``:

- :func:`detector_response` (the detector alone): render the linear values of a few frames, expose
  each ``realisations`` times with independent sensor noise per level g
  (:func:`rspose.render.sensor.expose`), detect SIFT (the pipeline's ``features`` config), associate
  the realisations' keypoints with the first one's (:func:`associate`) and take the spread of their
  positions about their mean, ``sigma_n(g)`` (:func:`keypoint_sigma`). Then
  ``f(g) = sqrt(sigma_n(g)^2 - sigma_n(0)^2)``.
- :func:`pipeline_response` (the diagnosis's own statistic, the calibration in use): render a drive
  per level, run the pipeline and read the ratio rho of the median per-frame RMS refined inlier
  residual, real over the nominal twin's, as ``f = nominal_noise_px sqrt(rho^2 - 1)``
  (:func:`rspose.diagnosis.fitters.noise.residual_excess_px`). This includes which keypoints the
  matching and RANSAC keep as the noise grows, and the map's own noise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

SCALE_TOLERANCE = 0.25


def associate(ref: np.ndarray, kps: np.ndarray, radius: float) -> np.ndarray:
    """Index into ``kps`` (n, >=3: x, y, scale) of each reference keypoint's match (-1: none): the
    nearest of its 4 nearest positions within ``radius`` px whose scale is within 25 % of the
    reference's."""
    from scipy.spatial import cKDTree

    out = -np.ones(len(ref), int)
    if len(kps) == 0 or len(ref) == 0:
        return out
    tree = cKDTree(kps[:, :2])
    d, j = tree.query(ref[:, :2], k=4, distance_upper_bound=radius)
    for i in range(len(ref)):
        for dist, jj in zip(d[i], j[i]):
            if np.isfinite(dist) and abs(kps[jj, 2] / ref[i, 2] - 1.0) < SCALE_TOLERANCE:
                out[i] = jj
                break
    return out


def keypoint_sigma(images: list[np.ndarray], features_cfg, radius: float,
                   statistic: str = "rms") -> tuple[float, int]:
    """Per-axis sigma of keypoint positions over K noise realisations ``images`` of one frame, and the
    number n of keypoints found in every realisation (NaN sigma under 20).

    With deviations ``dev`` of each keypoint from its mean over the realisations, sigma is
    ``sqrt(mean(dev^2) K / (K - 1))`` (``statistic="rms"``, the statistic the diagnosis fits the
    image noise with) or ``1.4826 median(|dev|) sqrt(K / (K - 1))`` (``"mad"``, the core only)."""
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
    """(k, p) of ``f = k (g / 10)^p``, least squares on ``log f`` over the levels with g > 0 and f > 0;
    ValueError with fewer than two."""
    ok = (g > 0) & np.isfinite(f) & (f > 0)
    if ok.sum() < 2:
        raise ValueError("need at least two noise levels with a positive excess")
    A = np.column_stack([np.ones(ok.sum()), np.log(g[ok] / 10.0)])
    c, *_ = np.linalg.lstsq(A, np.log(f[ok]), rcond=None)
    return float(np.exp(c[0])), float(c[1])


def calibration_log_sd(points: pd.DataFrame, k: float, p: float) -> float:
    """Sd (ddof 2) of ``log(f / (k (g/10)^p))`` over the ``points`` (columns ``grey``, ``excess_px``)
    with g > 0 and f > 0; NaN with fewer than three."""
    pts = points[(points.grey > 0) & (points.excess_px > 0)]
    if len(pts) <= 2:
        return np.nan
    return float(np.std(np.log(pts.excess_px / (k * (pts.grey / 10.0) ** p)), ddof=2))


def detector_response(preset_name: str, seed: int, frames: list[int], levels: list[float], realisations: int,
                      radius: float, statistic: str = "rms") -> pd.DataFrame:
    """Per level g (``levels`` must hold 0): ``sigma_px``, the RMS over ``frames`` of
    :func:`keypoint_sigma`; ``n_keypoints``, summed over the frames; ``excess_px``,
    ``sqrt(max(sigma(g)^2 - sigma(0)^2, 0))``. Frame k's realisations at level g draw from
    ``default_rng([seed, k, round(100 g)])``."""
    from tqdm import tqdm

    from rspose.render.generate import Rendering, load_preset
    from rspose.render.raster import render_frame
    from rspose.render.sensor import expose
    from rspose.stages.config import load_config

    preset = load_preset(preset_name)
    world = Rendering(preset, seed, {})
    feats = load_config().features
    rows = []
    for k in tqdm(frames, desc="frames"):
        t0 = float(world.t_first_row[k])
        fb = render_frame(world.scene, world.camera_true, lambda s: world.world_from_cam_true(t0 + s),
                          edge_aa=preset.render.edge_aa)
        for g in levels:
            rng = np.random.default_rng([seed, k, int(round(g * 100))])
            ims = [expose(fb.value, preset.sensor, rng, float(g)) for _ in range(realisations)]
            sig, n = keypoint_sigma(ims, feats, radius, statistic)
            rows.append({"frame": k, "grey": g, "sigma_px": sig, "n_keypoints": n})
    df = pd.DataFrame(rows)
    per = df.groupby("grey").agg(sigma_px=("sigma_px", lambda s: float(np.sqrt(np.nanmean(np.square(s))))),
                                 n_keypoints=("n_keypoints", "sum")).reset_index()
    s0 = float(per.loc[per.grey == 0, "sigma_px"].iloc[0])
    per["excess_px"] = np.sqrt(np.maximum(per.sigma_px**2 - s0**2, 0.0))
    return per


def pipeline_response(preset: str, seeds: list[int], levels: list[float], work: Path) -> pd.DataFrame:
    """Per (seed, level): ``rho``, real over nominal-twin median per-frame RMS refined residual over all
    query frames, ``excess_px`` = ``nominal_noise_px sqrt(rho^2 - 1)``, and ``n_frames`` with a
    residual. Renders and runs the pipeline in ``work`` (reused when cached); the twin's seed is 1000."""
    from tqdm import tqdm

    from rspose.diagnosis.fitters.noise import residual_excess_px
    from rspose.diagnosis.stats import residual_rms
    from rspose.diagnosis.twin import nominal_world
    from rspose.diagnosis.twin_run import run_twin

    from ..trials import diagnosis_config, render_dataset, trial_run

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


def per_level_medians(df: pd.DataFrame) -> pd.DataFrame:
    """Per level of a :func:`pipeline_response` table: the median ``rho`` and ``excess_px`` over the seeds."""
    return df.groupby("grey").agg(rho=("rho", "median"), excess_px=("excess_px", "median")).reset_index()
