"""Measure the keypoint noise added by sensor noise and fit f(g) = k (g / 10)^p
(``image_noise_px_at_10_grey``, ``image_noise_exponent``, ``image_noise_calibration_log_sd``).

CLI of :mod:`rspose.validation.measurements.detector_noise`: the detector alone by default, the
diagnosis's own statistic with ``--through-pipeline WORK``. Prints the table and the fit; ``--csv``
writes the table (per seed and level with ``--through-pipeline``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rspose.validation.measurements import detector_noise as dn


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

    fmt = lambda x: f"{x:.4f}"  # noqa: E731
    if a.through_pipeline:
        points = dn.pipeline_response(a.preset, a.seeds, a.levels, Path(a.through_pipeline))
        print(points.to_string(index=False, float_format=fmt))
        per, what = dn.per_level_medians(points), "through the pipeline"
    else:
        per = points = dn.detector_response(a.preset, a.seed, a.frames, a.levels, a.realisations, a.radius, a.statistic)
        what = f"detector only; the sensor's own keypoint noise {float(per.loc[per.grey == 0, 'sigma_px'].iloc[0]):.4f} px"
    k, p = dn.fit_power_law(points.grey.to_numpy(float), points.excess_px.to_numpy(float))
    per["power_law_px"] = k * (per.grey / 10.0) ** p
    print(per.to_string(index=False, float_format=fmt))
    print(f"fit ({what}): f(g) = {k:.4f} px x (g / 10)^{p:.3f}; sd of log f about it "
          f"{dn.calibration_log_sd(points, k, p):.3f} (image_noise_calibration_log_sd)")
    if a.csv:
        Path(a.csv).parent.mkdir(parents=True, exist_ok=True)
        points.to_csv(a.csv, index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
