"""Measure how SIFT keypoints move under motion blur (the twin's ``motion_blur`` forward model).

With an exposure ``tau``, every rendered row integrates the scene over ``[s - tau/2, s + tau/2]``
around its scanline time ``s``, so a feature moving at image velocity ``u`` (px/s) is smeared over a
blur length ``L = |u| tau`` px along ``u``. The twin models the blur as extra keypoint noise along the
image motion and, less, across it (:mod:`rspose.diagnosis.blur`),

    sigma_along = k_b max(L - L_0, 0)  px,  sigma_across = r_b sigma_along,

(``blur_noise_slope``, ``blur_noise_onset_px``, ``blur_across_ratio`` in ``configs/diagnosis.yaml``).
A box of length L has a standard deviation of ``L / sqrt(12)``, but a keypoint is not a random point
of the smear: the smear is
symmetric about where the feature is at the row's time, so its DoG extremum stays there on average.
How far it strays is a property of the detector, like its response to sensor noise
(``measure_detector_noise.py``) and to a shake's shear (``measure_shake_warp_noise.py``), so it is
measured here on paired renders:

1. Render a frame of a preset's drive without blur (A), and turned by ``--baseline-turn`` rad
   without blur (C) and with an exposure ``tau`` (B). The turn (the renderer's ``boresight`` effect)
   moves the features to other sub-pixel positions, as any other view does, so B and C differ by the
   blur alone: without it, B's keypoints would repeat A's, from which the 3-D points are cast.
   Scene, sensor and noise stream are the same.
2. Detect SIFT (the pipeline's ``features`` config) on all three. Cast each A keypoint onto the scene
   at its own time, project the 3-D point exactly into B and C, and pair it with the nearest keypoint
   (within ``--radius`` px, scale within 15 %, closest descriptor). Its image velocity is the central
   difference of that projection over +-1 ms.
3. Per bin of the blur length L: the robust (MAD) sigma of the B - prediction and C - prediction
   differences along and across the image motion, the excess ``sqrt(sigma_B^2 - sigma_C^2)`` of each,
   and the share of A keypoints that found a partner in B and in C (what blur does to detection).
4. Fit the law (:func:`rspose.diagnosis.blur.fit_blur_law`) by least squares over the bins with
   >= ``--min-pairs`` pairs, weighted by their pair counts.

Prints the table and ``(k_b, L_0, r_b)``. The default seeds (9401, 9402) are not validation seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from rspose.diagnosis.blur import blur_noise_px, fit_blur_law
from rspose.diagnosis.paired_renders import pair_keypoints, stream_rng

LENGTH_BINS = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 1e9)
BOX_FACTOR = 1.0 / np.sqrt(12.0)


def mad_sigma(x: np.ndarray) -> float:
    """Robust (MAD) standard deviation of a 1-D sample; NaN under 2 values."""
    if len(x) < 2:
        return np.nan
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def along_across(d: np.ndarray, flow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Components of the (n, 2) differences ``d`` along and across the (n, 2) image velocities."""
    u = flow / np.maximum(np.linalg.norm(flow, axis=1, keepdims=True), 1e-12)
    return np.einsum("ni,ni->n", d, u), u[:, 0] * d[:, 1] - u[:, 1] * d[:, 0]


def excess(sig_b: float, sig_c: float) -> float:
    """``sqrt(sig_b^2 - sig_c^2)``, 0 when the blurred sigma is not the larger; NaN if either is."""
    if not (np.isfinite(sig_b) and np.isfinite(sig_c)):
        return np.nan
    return float(np.sqrt(sig_b**2 - sig_c**2)) if sig_b > sig_c else 0.0


def paired_differences(kA: np.ndarray, kX: np.ndarray, pairs: np.ndarray, pred: np.ndarray, flow: np.ndarray):
    """Per A keypoint: whether it found a partner in frame X (``pairs``, from :func:`pair_keypoints`),
    and the partner's offset from the predicted position along and across the image motion (NaN
    without a partner)."""
    paired = np.zeros(len(kA), bool)
    paired[pairs[:, 0]] = True
    d = np.full((len(kA), 2), np.nan)
    d[pairs[:, 0]] = kX[pairs[:, 1], :2] - pred[pairs[:, 0]]
    return (paired, *along_across(d, flow))


def render_pairs(a) -> "pd.DataFrame":
    """Per A keypoint, exposure and drive frame: its blur length, whether it found a partner in B and
    in C, and its differences along and across the image motion (step 1-2 of the module docstring)."""
    import pandas as pd
    from tqdm import tqdm

    from rspose.stages.config import load_config
    from rspose.sfm.sift import extract_sift
    from rspose.render.generate import STREAM, Rendering, load_preset
    from rspose.render.raster import cast_points, project_rs, render_frame
    from rspose.render.sensor import expose

    preset = load_preset(a.preset)
    fcfg = load_config(None).features
    rows = []
    bar = tqdm(total=len(a.seeds) * len(a.frames) * len(a.exposures), desc="paired renders")
    for seed in a.seeds:
        WA = Rendering(preset, seed, {})
        WC = Rendering(preset, seed, {"boresight": a.baseline_turn})
        cam = WA.camera_true
        for k in a.frames:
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
            h = 1e-3
            ahead = project_rs(cam, lambda s: WA.cam_from_world_true(t0 + s + h), X)
            behind = project_rs(cam, lambda s: WA.cam_from_world_true(t0 + s - h), X)
            flow = (ahead - behind) / (2 * h)
            predC = project_rs(cam, lambda s: WC.cam_from_world_true(t0 + s), X)
            valid = np.isfinite(pred).all(axis=1) & np.isfinite(flow).all(axis=1)
            pairedC, alC, acC = paired_differences(kA, kC, pair_keypoints(kA, dA, kC, dC, predC, a.radius), predC, flow)
            for tau in a.exposures:
                WB = Rendering(preset, seed, {"boresight": a.baseline_turn, "motion_blur": tau})
                kB, dB = extract_sift(image(WB, WB.exposure_s), fcfg)
                pairedB, alB, acB = paired_differences(kA, kB, pair_keypoints(kA, dA, kB, dB, predC, a.radius),
                                                       predC, flow)
                length = np.linalg.norm(flow, axis=1) * tau
                rows.append(pd.DataFrame({"seed": seed, "frame": k, "exposure_s": tau, "length_px": length,
                                          "paired_blur": pairedB, "paired_base": pairedC,
                                          "along_blur": alB, "across_blur": acB,
                                          "along_base": alC, "across_base": acC})[valid])
                bar.update()
    bar.close()
    return pd.concat(rows, ignore_index=True)


def binned_table(df) -> "pd.DataFrame":
    """Step 3: per bin of the blur length, the yields, robust sigmas and excesses."""
    import pandas as pd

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


def report_law(t, min_pairs: int) -> tuple[float, float, float]:
    """Fit the law to a binned table (:func:`binned_table`), add its ``law_along_px`` column, print
    both and return ``(k_b, L_0, r_b)``."""
    import pandas as pd

    n = t.n_blur.to_numpy(float)
    w = np.where(n >= min_pairs, n, 0.0)
    k, L0, r = fit_blur_law(t.median_L_px, t.excess_along_px, t.excess_across_px, w)
    t["law_along_px"] = blur_noise_px(t.median_L_px.to_numpy(float), k, L0)
    pd.set_option("display.width", 220)
    print(t.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    print(f"\nexcess keypoint noise along the image motion = {k:.4f} x max(L - {L0:.3f} px, 0), across it"
          f" {r:.3f} x that\n(blur_noise_slope: {k:.3f}, blur_noise_onset_px: {L0:.2f}, blur_across_ratio: {r:.2f};"
          f" a box of length L would be {BOX_FACTOR:.3f} x L)")
    return k, L0, r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="diag", help="render preset (default diag)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[9401, 9402])
    ap.add_argument("--exposures", type=float, nargs="+", default=[0.003, 0.006, 0.01], help="exposure times, s")
    ap.add_argument("--frames", type=int, nargs="+", default=[1, 5, 9, 13], help="frame indices")
    ap.add_argument("--radius", type=float, default=4.0, help="pairing radius, px (default 4)")
    ap.add_argument("--baseline-turn", type=float, default=0.003,
                    help="rad: the baseline frame C is A turned by this without blur (default 0.003, about 1.4 px)")
    ap.add_argument("--min-pairs", type=int, default=200, help="smallest bin the law is fitted on")
    ap.add_argument("--csv", type=Path, help="write the binned table here")
    ap.add_argument("--from-csv", type=Path, help="do not render: fit the law to a binned table written by --csv")
    a = ap.parse_args(argv)

    import pandas as pd

    if a.from_csv:
        t = pd.read_csv(a.from_csv).drop(columns=["law_along_px"], errors="ignore")
    else:
        t = binned_table(render_pairs(a))
    report_law(t, a.min_pairs)
    if a.csv:
        a.csv.parent.mkdir(parents=True, exist_ok=True)
        t.to_csv(a.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
