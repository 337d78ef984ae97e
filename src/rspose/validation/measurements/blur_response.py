"""Keypoint noise of motion blur: the blur law of the ``motion_blur`` effect.

With an exposure ``tau`` every rendered row integrates the scene over ``[s - tau/2, s + tau/2]``
around its scanline time ``s``, so a feature moving at image velocity ``u`` (px/s) is smeared over a
blur length ``L = |u| tau`` px along ``u``. The twin models the blur as extra keypoint noise along
the image motion and, less, across it (:mod:`rspose.diagnosis.blur`):

    sigma_along = k_b max(L - L_0, 0) px,   sigma_across = r_b sigma_along

(``blur_noise_slope``, ``blur_noise_onset_px``, ``blur_across_ratio``). A box of length L has a
standard deviation of ``L / sqrt(12)`` (:data:`BOX_FACTOR`, printed for comparison); a keypoint strays
far less, since the smear is symmetric about the feature's position at the row's time. Measured on
paired renders (:mod:`rspose.diagnosis.paired_renders`):

1. :func:`render_pairs`: render a frame without blur (A), turned by ``baseline_turn`` rad without
   blur (C) and turned with an exposure ``tau`` (B); the turn (the renderer's ``boresight`` effect)
   puts the features at other sub-pixel positions, so B and C differ by the blur alone. Scene,
   sensor and noise streams are the same. Detect SIFT (the pipeline's ``features`` config), cast
   each A keypoint onto the scene at its own time, project the 3-D point exactly into the turned
   frame and pair it with the nearest keypoint of B and of C
   (:func:`rspose.diagnosis.paired_renders.pair_keypoints`). Its image velocity is the central
   difference of its projection into A over +-1 ms.
2. :func:`binned_table`: per bin of L, the MAD sigma of the B - prediction and C - prediction
   differences along and across the image motion, the excess ``sqrt(sigma_B^2 - sigma_C^2)`` of each
   and the share of A keypoints that found a partner in B and in C (what blur does to detection).
3. :func:`fit_law`: ``(k_b, L_0, r_b)`` by :func:`rspose.diagnosis.blur.fit_blur_law`, over the bins
   with >= ``min_pairs`` blurred pairs, weighted by their pair counts.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from rspose.diagnosis.blur import blur_noise_px, fit_blur_law
from rspose.diagnosis.paired_renders import pair_keypoints, stream_rng

LENGTH_BINS = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 1e9)
BOX_FACTOR = 1.0 / np.sqrt(12.0)
FLOW_STEP_S = 1e-3


def mad_sigma(x: np.ndarray) -> float:
    """Robust standard deviation ``1.4826 median(|x - median(x)|)`` of a 1-D sample; NaN under 2 values."""
    if len(x) < 2:
        return np.nan
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def along_across(d: np.ndarray, flow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Components of the (n, 2) differences ``d`` along the (n, 2) image velocities ``flow`` (``d . u``,
    ``u`` the unit velocity) and across them (``u x d``)."""
    u = flow / np.maximum(np.linalg.norm(flow, axis=1, keepdims=True), 1e-12)
    return np.einsum("ni,ni->n", d, u), u[:, 0] * d[:, 1] - u[:, 1] * d[:, 0]


def excess(sig_b: float, sig_c: float) -> float:
    """``sqrt(sig_b^2 - sig_c^2)``, 0 when the blurred sigma is not the larger; NaN if either is NaN."""
    if not (np.isfinite(sig_b) and np.isfinite(sig_c)):
        return np.nan
    return float(np.sqrt(sig_b**2 - sig_c**2)) if sig_b > sig_c else 0.0


def paired_differences(kA: np.ndarray, kX: np.ndarray, pairs: np.ndarray, pred: np.ndarray, flow: np.ndarray):
    """Per A keypoint: whether it found a partner in frame X (``pairs``, from ``pair_keypoints``), and
    the partner's offset from the predicted position along and across the image motion (NaN without
    a partner)."""
    paired = np.zeros(len(kA), bool)
    paired[pairs[:, 0]] = True
    d = np.full((len(kA), 2), np.nan)
    d[pairs[:, 0]] = kX[pairs[:, 1], :2] - pred[pairs[:, 0]]
    return (paired, *along_across(d, flow))


def render_pairs(preset_name: str, seeds: list[int], frames: list[int], exposures: list[float], radius: float,
                 baseline_turn: float) -> pd.DataFrame:
    """Step 1: per A keypoint with a finite prediction and velocity, exposure, frame and seed: its blur
    length ``length_px``, whether it found a partner in B (``paired_blur``) and in C
    (``paired_base``), and its differences along and across the image motion in each
    (``along_blur``, ``across_blur``, ``along_base``, ``across_base``)."""
    from tqdm import tqdm

    from rspose.render.generate import STREAM, Rendering, load_preset
    from rspose.render.raster import cast_points, project_rs, render_frame
    from rspose.render.sensor import expose
    from rspose.sfm.sift import extract_sift
    from rspose.stages.config import load_config

    preset = load_preset(preset_name)
    fcfg = load_config(None).features
    rows = []
    bar = tqdm(total=len(seeds) * len(frames) * len(exposures), desc="paired renders")
    for seed in seeds:
        WA = Rendering(preset, seed, {})
        WC = Rendering(preset, seed, {"boresight": baseline_turn})
        cam = WA.camera_true
        for k in frames:
            t0 = float(WA.t_first_row[k])

            def image(W, exposure_s):
                fb = render_frame(W.scene, cam, lambda s: W.world_from_cam_true(t0 + s), edge_aa=preset.render.edge_aa,
                                  exposure_s=exposure_s, blur_samples=preset.render.blur_samples)
                return expose(fb.value, preset.sensor, stream_rng(W.seed, STREAM["noise"], k), 0.0,
                              stream_rng(W.seed, STREAM["extra_noise"], k))

            kA, dA = extract_sift(image(WA, 0.0), fcfg)
            kC, dC = extract_sift(image(WC, 0.0), fcfg)
            X, _ = cast_points(WA.scene, cam, lambda s: WA.world_from_cam_true(t0 + s), kA[:, :2])
            pred = project_rs(cam, lambda s: WA.cam_from_world_true(t0 + s), X)
            h = FLOW_STEP_S
            ahead = project_rs(cam, lambda s: WA.cam_from_world_true(t0 + s + h), X)
            behind = project_rs(cam, lambda s: WA.cam_from_world_true(t0 + s - h), X)
            flow = (ahead - behind) / (2 * h)
            predC = project_rs(cam, lambda s: WC.cam_from_world_true(t0 + s), X)
            valid = np.isfinite(pred).all(axis=1) & np.isfinite(flow).all(axis=1)
            pairedC, alC, acC = paired_differences(kA, kC, pair_keypoints(kA, dA, kC, dC, predC, radius), predC, flow)
            for tau in exposures:
                WB = Rendering(preset, seed, {"boresight": baseline_turn, "motion_blur": tau})
                kB, dB = extract_sift(image(WB, WB.exposure_s), fcfg)
                pairedB, alB, acB = paired_differences(kA, kB, pair_keypoints(kA, dA, kB, dB, predC, radius),
                                                       predC, flow)
                length = np.linalg.norm(flow, axis=1) * tau
                rows.append(pd.DataFrame({"seed": seed, "frame": k, "exposure_s": tau, "length_px": length,
                                          "paired_blur": pairedB, "paired_base": pairedC,
                                          "along_blur": alB, "across_blur": acB,
                                          "along_base": alC, "across_base": acC})[valid])
                bar.update()
    bar.close()
    return pd.concat(rows, ignore_index=True)


def binned_table(df: pd.DataFrame) -> pd.DataFrame:
    """Step 2: per bin of :data:`LENGTH_BINS` (``L_lo``, ``L_hi``), the median length, the keypoint and
    pair counts, the yields, the MAD sigmas along and across in B and C, their excesses
    (``excess_along_px``, ``excess_across_px``) and the box model ``median L / sqrt(12)``."""
    table = []
    edges = np.asarray(LENGTH_BINS)
    for lo, hi in zip(edges[:-1], edges[1:]):
        b = df[(df.length_px >= lo) & (df.length_px < hi)]
        pb, pc = b[b.paired_blur], b[b.paired_base]
        sab, scb = mad_sigma(pb.along_blur.to_numpy()), mad_sigma(pb.across_blur.to_numpy())
        sac, scc = mad_sigma(pc.along_base.to_numpy()), mad_sigma(pc.across_base.to_numpy())
        table.append({"L_lo": lo, "L_hi": hi, "median_L_px": float(b.length_px.median()) if len(b) else np.nan,
                      "n_keypoints": len(b), "n_blur": len(pb), "n_base": len(pc),
                      "yield_blur": len(pb) / len(b) if len(b) else np.nan,
                      "yield_base": len(pc) / len(b) if len(b) else np.nan,
                      "sigma_along_blur": sab, "sigma_along_base": sac,
                      "sigma_across_blur": scb, "sigma_across_base": scc,
                      "excess_along_px": excess(sab, sac), "excess_across_px": excess(scb, scc),
                      "box_model_px": float(b.length_px.median()) * BOX_FACTOR if len(b) else np.nan})
    return pd.DataFrame(table)


def fit_law(table: pd.DataFrame, min_pairs: int) -> tuple[float, float, float]:
    """Step 3 on a :func:`binned_table`: ``(k_b, L_0, r_b)``, the bins with fewer than ``min_pairs``
    blurred pairs given no weight. Adds the law's ``law_along_px`` column to ``table``."""
    n = table.n_blur.to_numpy(float)
    w = np.where(n >= min_pairs, n, 0.0)
    k, L0, r = fit_blur_law(table.median_L_px, table.excess_along_px, table.excess_across_px, w)
    table["law_along_px"] = blur_noise_px(table.median_L_px.to_numpy(float), k, L0)
    return k, L0, r
