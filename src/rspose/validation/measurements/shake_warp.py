"""Keypoint noise of a rolling-shutter shake's shear: the warp-noise law of the ``angular_velocity`` effect.

Under an extra camera rate ``w`` during the readout every scanline is displaced by
``(s - s_mid) f flow(x, w)`` (``flow`` the normalised rotational image velocity), so the local image
is sheared by

    shear(x) = f |flow(x, w)| T / n_scanlines        (px per px, T the readout time)

(:func:`rspose.diagnosis.warp.shake_shear`) and a feature's DoG extremum no longer lands where its
3-D point projects. The twin models this as extra keypoint noise per axis

    excess(shear) = k_w shear / (shear + s_w)        (k_w = shake_warp_px, s_w = shake_warp_half_shear)

(:func:`rspose.diagnosis.warp.warp_noise_px`), measured on paired renders (:mod:`rspose.diagnosis.paired_renders`):

1. :func:`paired_shake_differences`: render a frame without the effect (A), with
   ``angular_velocity = M`` (B) and turned by ``baseline_turn`` rad (C, the renderer's ``boresight``
   effect: every row moves by about the same, none is sheared), with the same scene, sensor model
   and noise streams. Detect SIFT (the pipeline's ``features`` config) on all three, cast each A
   keypoint onto the scene at its own time, project the 3-D point exactly into B and C and pair it
   with the nearest keypoint there (:func:`rspose.diagnosis.paired_renders.pair_keypoints`).
2. :func:`binned_shear_table`: per bin of the keypoint's shear (of B's shake at its A position), the
   robust sigma of the B - prediction and C - prediction differences, the share of differences above
   ``tail_px``, and the excess ``sqrt(sigma_B^2 - sigma_C^2)`` (0 when not positive).
3. :func:`fit_saturating_law`: ``(k_w, s_w)`` by least squares over the bins with >= 200 pairs and
   shear >= ``min_shear``, each bin's squared residual weighted by its pair count. At the smallest shears
   C moves the features by more than B does, so the excess there is low or clipped at 0.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from rspose.diagnosis.paired_renders import pair_keypoints, robust_sigma, stream_rng
from rspose.diagnosis.warp import shake_shear, warp_noise_px

SHEAR_BINS = (0.0, 0.0025, 0.005, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.03, 0.045, 0.06, 0.08, 0.12, 1.0)


def fit_saturating_law(shear: np.ndarray, excess: np.ndarray, n: np.ndarray, min_n: int = 200,
                       min_shear: float = 0.0) -> tuple[float, float]:
    """(k, s) of ``excess = k shear / (shear + s)`` by least squares, residuals scaled by ``sqrt(n / max n)``,
    over the bins with >= ``min_n`` pairs, a finite excess and shear >= ``min_shear``; bounds
    ``0 <= k <= 5``, ``1e-5 <= s <= 1``; NaN under two bins."""
    from scipy.optimize import least_squares

    ok = (n >= min_n) & np.isfinite(excess) & np.isfinite(shear) & (shear >= min_shear)
    if ok.sum() < 2:
        return np.nan, np.nan
    x, y, wt = shear[ok], excess[ok], np.sqrt(n[ok] / n[ok].max())
    res = least_squares(lambda q: wt * (warp_noise_px(x, q[0], q[1]) - y),
                        x0=[float(y.max()), float(np.median(x))], bounds=([0.0, 1e-5], [5.0, 1.0]))
    return float(res.x[0]), float(res.x[1])


def paired_shake_differences(preset_name: str, seeds: list[int], magnitudes: list[float], frames: list[int],
                             radius: float, baseline_turn: float) -> pd.DataFrame:
    """Step 1: per paired keypoint, magnitude, frame and seed, a row with ``kind`` ``"shake"`` (A paired
    into B) or ``"moved"`` (A paired into C), the keypoint's ``shear`` under that magnitude's shake and
    its offset ``dx, dy`` from the predicted position, px. The C pairs repeat once per magnitude, so
    both kinds of a shear bin hold the same keypoints."""
    from tqdm import tqdm

    from rspose.render.generate import STREAM, Rendering, load_preset
    from rspose.render.raster import cast_points, project_rs, render_frame
    from rspose.render.sensor import expose
    from rspose.sfm.sift import extract_sift
    from rspose.stages.config import load_config

    preset = load_preset(preset_name)
    fcfg = load_config(None).features
    rows = []
    bar = tqdm(total=len(seeds) * len(frames) * len(magnitudes), desc="paired renders")
    for seed in seeds:
        WA = Rendering(preset, seed, {})
        WC = Rendering(preset, seed, {"boresight": baseline_turn})
        shaken_worlds = {mag: Rendering(preset, seed, {"angular_velocity": mag}) for mag in magnitudes}
        cam = WA.camera_true
        for k in frames:
            t0 = float(WA.t_first_row[k])

            def image(W, stream):
                fb = render_frame(W.scene, cam, lambda s: W.world_from_cam_true(t0 + s), edge_aa=preset.render.edge_aa)
                return expose(fb.value, preset.sensor, stream_rng(W.seed, stream, k), 0.0,
                              stream_rng(W.seed, STREAM["extra_noise"], k))

            kA, dA = extract_sift(image(WA, STREAM["noise"]), fcfg)
            kC, dC = extract_sift(image(WC, STREAM["noise"]), fcfg)
            X, _ = cast_points(WA.scene, cam, lambda s: WA.world_from_cam_true(t0 + s), kA[:, :2])
            predC = project_rs(cam, lambda s: WC.cam_from_world_true(t0 + s), X)
            m0 = pair_keypoints(kA, dA, kC, dC, predC, radius)
            d0 = kC[m0[:, 1], :2] - predC[m0[:, 0]]
            for mag, WB in shaken_worlds.items():
                kB, dB = extract_sift(image(WB, STREAM["noise"]), fcfg)
                pred = project_rs(cam, lambda s: WB.cam_from_world_true(t0 + s), X)
                m = pair_keypoints(kA, dA, kB, dB, pred, radius)
                # the renderer turns the body (INS axes) by M about the frame's shake axis
                w_cam = WB.cam_from_ins_true[0] @ (mag * WB.shake_axes[k])
                sh = shake_shear(cam, w_cam, kA[:, :2].astype(float))
                d_shake = kB[m[:, 1], :2] - pred[m[:, 0]]
                for kind, idx, d in (("shake", m[:, 0], d_shake), ("moved", m0[:, 0], d0)):
                    rows.append(pd.DataFrame({"seed": seed, "magnitude": mag, "frame": k, "kind": kind,
                                              "shear": sh[idx], "dx": d[:, 0], "dy": d[:, 1]}))
                bar.update()
    bar.close()
    return pd.concat(rows, ignore_index=True)


def binned_shear_table(df: pd.DataFrame, tail_px: float) -> pd.DataFrame:
    """Step 2: per bin of :data:`SHEAR_BINS`, the median shear of the shaken pairs, the pair counts
    (``n_shake``, ``n_moved``), the robust sigmas (``sigma_shake_px``, ``sigma_moved_px``), the
    ``excess_px`` and the shares of differences longer than ``tail_px`` (``tail_shake``, ``tail_moved``)."""
    table = []
    edges = np.asarray(SHEAR_BINS)
    for lo, hi in zip(edges[:-1], edges[1:]):
        b = df[(df.shear >= lo) & (df.shear < hi)]
        shaken, moved = b[b.kind == "shake"], b[b.kind == "moved"]
        ds, dz = shaken[["dx", "dy"]].to_numpy(), moved[["dx", "dy"]].to_numpy()
        sig_b, sig_0 = robust_sigma(ds), robust_sigma(dz)
        tail_b = float(np.mean(np.linalg.norm(ds, axis=1) > tail_px)) if len(ds) else np.nan
        tail_0 = float(np.mean(np.linalg.norm(dz, axis=1) > tail_px)) if len(dz) else np.nan
        table.append({"shear_lo": lo, "shear_hi": hi,
                      "median_shear": float(shaken.shear.median()) if len(shaken) else np.nan,
                      "n_shake": len(shaken), "n_moved": len(moved), "sigma_shake_px": sig_b, "sigma_moved_px": sig_0,
                      "excess_px": float(np.sqrt(sig_b**2 - sig_0**2)) if sig_b > sig_0 else 0.0,
                      "tail_shake": tail_b, "tail_moved": tail_0})
    return pd.DataFrame(table)


def fit_table(table: pd.DataFrame, min_shear: float) -> tuple[float, float]:
    """Step 3 on a :func:`binned_shear_table`: ``(k_w, s_w)``."""
    return fit_saturating_law(table.median_shear.to_numpy(float), table.excess_px.to_numpy(float),
                              table.n_shake.to_numpy(), min_shear=min_shear)
