"""Measure how SIFT keypoints move under a rolling-shutter shake beyond the geometric motion
(the twin's ``angular_velocity`` warp-noise model).

Under an extra camera rate ``w`` during the readout, every scanline is displaced by
``(s - s_mid) * f * flow(x, w)`` (``flow`` the normalised rotational image velocity), so the local
image is sheared by

    shear(x) = f |flow(x, w)| * T / n_scanlines        (px per px, T the readout time)

and a feature's DoG extremum no longer lands where the 3-D point projects. That error is a
property of the detector, like its response to sensor noise (``measure_detector_noise.py``),
so it is measured once here on paired renders:

1. Render a frame of a preset's drive without the effect (A), with ``angular_velocity = M`` (B),
   and turned by ``--baseline-turn`` rad (C, the renderer's ``boresight`` effect: every row moves by
   about the same, none is sheared). The scene, sensor model and noise stream are the same; B
   differs from A by the shake, C by a rigid move that puts the features at other sub-pixel
   positions like any other view does.
2. Detect SIFT (the pipeline's ``features`` config) on all three. Cast each A keypoint onto the
   scene at its own time, project the 3-D point exactly into B and into C (:func:`project_rs`) and
   pair it with the keypoint nearest to that prediction (within ``--radius`` px, scale within 15 %,
   closest descriptor).
3. Per bin of the keypoint's shear (of B's shake, at its A position): the per-axis robust (MAD)
   sigma of the B - prediction and C - prediction differences, and the share of differences above
   ``--tail-px``. The excess ``sqrt(sigma_B^2 - sigma_C^2)`` is the shear's keypoint noise per axis.
4. Fit ``excess = k shear / (shear + s)`` (linear in a small shear, saturating at k) by least
   squares over the bins with >= 200 pairs and shear >= ``--min-shear`` (default 0.005), weighted
   by their pair counts. At the smallest shears the shake moves the features by less than C does
   (under a pixel at mid-readout), so the baseline over-states their sub-pixel noise and the excess
   comes out low or negative (clipped at 0): the fit errs towards less warp noise there.

Prints the table and (k, p). ``configs/diagnosis.yaml`` holds the values in use
(``shake_warp_px``, ``shake_warp_half_shear``). The default seeds (9301, 9302) are not
validation seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from rspose.diagnosis.paired_renders import pair_keypoints, robust_sigma, stream_rng
from rspose.diagnosis.warp import shake_shear, warp_noise_px

SHEAR_BINS = (0.0, 0.0025, 0.005, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.03, 0.045, 0.06, 0.08, 0.12, 1.0)







def fit_saturating_law(shear: np.ndarray, excess: np.ndarray, n: np.ndarray, min_n: int = 200,
                       min_shear: float = 0.0) -> tuple[float, float]:
    """(k, s) of ``excess = k shear / (shear + s)`` by least squares weighted by the pair counts, over
    the bins with >= ``min_n`` pairs, a finite excess and shear >= ``min_shear``."""
    from scipy.optimize import least_squares

    ok = (n >= min_n) & np.isfinite(excess) & np.isfinite(shear) & (shear >= min_shear)
    if ok.sum() < 2:
        return np.nan, np.nan
    x, y, wt = shear[ok], excess[ok], np.sqrt(n[ok] / n[ok].max())
    res = least_squares(lambda q: wt * (warp_noise_px(x, q[0], q[1]) - y),
                        x0=[float(y.max()), float(np.median(x))], bounds=([0.0, 1e-5], [5.0, 1.0]))
    return float(res.x[0]), float(res.x[1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="diag", help="render preset (default diag)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[9301, 9302])
    ap.add_argument("--magnitudes", type=float, nargs="+", default=[0.1, 0.2, 0.3, 0.6, 0.9], help="shake rates, rad/s")
    ap.add_argument("--frames", type=int, nargs="+", default=[1, 5, 9, 13], help="frame indices")
    ap.add_argument("--radius", type=float, default=4.0, help="pairing radius, px (default 4)")
    ap.add_argument("--tail-px", type=float, default=1.0)
    ap.add_argument("--baseline-turn", type=float, default=0.003,
                    help="rad: the baseline frame C is A turned by this (the renderer's boresight effect: "
                         "every row moves, none is sheared); default 0.003 (about 1.4 px)")
    ap.add_argument("--min-shear", type=float, default=0.005, help="smallest bin shear the law is fitted on")
    ap.add_argument("--csv", type=Path, help="write the binned table here")
    a = ap.parse_args(argv)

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
    bar = tqdm(total=len(a.seeds) * len(a.frames) * len(a.magnitudes), desc="paired renders")
    for seed in a.seeds:
        WA = Rendering(preset, seed, {})
        WC = Rendering(preset, seed, {"boresight": a.baseline_turn})
        shaken_worlds = {mag: Rendering(preset, seed, {"angular_velocity": mag}) for mag in a.magnitudes}
        cam = WA.camera_true
        for k in a.frames:
            t0 = float(WA.t_first_row[k])

            def image(W, stream):
                fb = render_frame(W.scene, cam, lambda s: W.world_from_cam_true(t0 + s), edge_aa=preset.render.edge_aa)
                return expose(fb.value, preset.sensor, stream_rng(W.seed, stream, k), 0.0,
                              stream_rng(W.seed, STREAM["extra_noise"], k))

            # A, the turned frame C and their pairing do not depend on the magnitude
            kA, dA = extract_sift(image(WA, STREAM["noise"]), fcfg)
            kC, dC = extract_sift(image(WC, STREAM["noise"]), fcfg)
            X, _ = cast_points(WA.scene, cam, lambda s: WA.world_from_cam_true(t0 + s), kA[:, :2])
            predC = project_rs(cam, lambda s: WC.cam_from_world_true(t0 + s), X)
            m0 = pair_keypoints(kA, dA, kC, dC, predC, a.radius)
            d0 = kC[m0[:, 1], :2] - predC[m0[:, 0]]
            for mag, WB in shaken_worlds.items():
                kB, dB = extract_sift(image(WB, STREAM["noise"]), fcfg)
                pred = project_rs(cam, lambda s: WB.cam_from_world_true(t0 + s), X)
                m = pair_keypoints(kA, dA, kB, dB, pred, a.radius)
                # the shake rate in camera axes: the renderer turns the body (INS axes) by M about the frame's axis
                w_cam = WB.cam_from_ins_true[0] @ (mag * WB.shake_axes[k])
                sh = shake_shear(cam, w_cam, kA[:, :2].astype(float))
                # The C pairs are binned by this magnitude's shear too, so both sides of a bin hold the same
                # keypoints (n_moved counts a C pair once per magnitude).
                d_shake = kB[m[:, 1], :2] - pred[m[:, 0]]
                for kind, idx, d in (("shake", m[:, 0], d_shake), ("moved", m0[:, 0], d0)):
                    rows.append(pd.DataFrame({"seed": seed, "magnitude": mag, "frame": k, "kind": kind,
                                              "shear": sh[idx], "dx": d[:, 0], "dy": d[:, 1]}))
                bar.update()
    bar.close()
    df = pd.concat(rows, ignore_index=True)
    table = []
    edges = np.asarray(SHEAR_BINS)
    for lo, hi in zip(edges[:-1], edges[1:]):
        b = df[(df.shear >= lo) & (df.shear < hi)]
        shaken, moved = b[b.kind == "shake"], b[b.kind == "moved"]
        ds, dz = shaken[["dx", "dy"]].to_numpy(), moved[["dx", "dy"]].to_numpy()
        sig_b, sig_0 = robust_sigma(ds), robust_sigma(dz)
        tail_b = float(np.mean(np.linalg.norm(ds, axis=1) > a.tail_px)) if len(ds) else np.nan
        tail_0 = float(np.mean(np.linalg.norm(dz, axis=1) > a.tail_px)) if len(dz) else np.nan
        table.append({"shear_lo": lo, "shear_hi": hi, "median_shear": float(shaken.shear.median()) if len(shaken) else np.nan,
                      "n_shake": len(shaken), "n_moved": len(moved), "sigma_shake_px": sig_b, "sigma_moved_px": sig_0,
                      "excess_px": float(np.sqrt(sig_b**2 - sig_0**2)) if sig_b > sig_0 else 0.0,
                      "tail_shake": tail_b, "tail_moved": tail_0})
    t = pd.DataFrame(table)
    pd.set_option("display.width", 160)
    print(t.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    k, s_half = fit_saturating_law(t.median_shear.to_numpy(float), t.excess_px.to_numpy(float),
                                   t.n_shake.to_numpy(), min_shear=a.min_shear)
    print(f"\nexcess keypoint noise per axis = {k:.4f} px x shear / (shear + {s_half:.4f})"
          f"  (shake_warp_px: {k:.3f}, shake_warp_half_shear: {s_half:.4f})")
    if a.csv:
        a.csv.parent.mkdir(parents=True, exist_ok=True)
        t.to_csv(a.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
