#!/usr/bin/env python3
"""Calibrate the fits' residual attenuation and systematic interval term on saved trials.

Reads saved validation trials (``--calibration``): the trial reports of a
validation run (``OUT/reports/*.json``) or, for a published round that keeps
only its table, its ``trials.csv`` (``reports/diagnosis_validation/protocol_roundN/``;
its ``fitted_uncalibrated`` and ``interval_stat_*`` columns). Of each trial of an
effect of the chosen ``--kinds`` (default geometric) it takes the fitted
magnitude before calibration (``magnitude_fit``, or ``magnitude`` in reports
older than it) and the statistical interval (``interval_stat``), and prints

* per effect with at least ``--min-trials`` calibration trials, the residual
  attenuation ``r = exp(mean log(|fit| / |truth|))``, the part of the fit's
  bias that the bootstrap leaves (``residual_attenuation`` in
  configs/diagnosis.yaml);
* for a grid of systematic terms ``c`` (given to every chosen kind), the
  coverage of the 90 % intervals and the share of magnitudes within 25 % of the
  truth (:func:`rspose.diagnosis.systematic.add_systematic`), without and with
  those factors, on the calibration trials and on the ``--test`` trials;
* the ``c`` whose calibration coverage (with the factors) is nearest 90 %.

    python scripts/calibrate_intervals.py --calibration build/val_PA_final build/val_PB_final \\
        build/val_R6 --test build/val_R8
    python scripts/calibrate_intervals.py --kinds geometric noise --calibration \\
        reports/diagnosis_validation/protocol_round{5,6,7,8,9,10,11} \\
        --test reports/diagnosis_validation/protocol_round{14,15}
"""

from __future__ import annotations

import argparse
import json

from rspose.validation.calibration import attenuations, coverage, saved_trials


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calibration", nargs="+", required=True, metavar="OUT", help="validation runs to calibrate on")
    ap.add_argument("--test", nargs="*", default=[], metavar="OUT", help="validation runs to test on")
    ap.add_argument("--kinds", nargs="+", default=["geometric"], choices=("geometric", "noise", "per_frame"),
                    help="effect kinds to calibrate (default geometric)")
    ap.add_argument("--min-trials", type=int, default=9, help="calibration trials an effect needs for a factor (9)")
    ap.add_argument("--grid", type=float, nargs="*", default=[0, 0.005, 0.01, 0.015, 0.02, 0.025, 0.03, 0.04],
                    help="systematic terms c to tabulate")
    args = ap.parse_args(argv)

    kinds = tuple(args.kinds)
    cal = saved_trials(args.calibration, kinds)
    test = saved_trials(args.test, kinds) if args.test else []
    if not cal:
        raise SystemExit(f"no trials of kinds {', '.join(kinds)} in the calibration runs")
    factors = {}
    print(f"calibration: {len(cal)} trials of kinds {', '.join(kinds)}; test: {len(test)}")
    for name, (r, sd, n) in attenuations(cal).items():
        use = n >= args.min_trials
        if use:
            factors[name] = r
        print(f"  {name:20s} n={n:2d}  residual attenuation {r:.4f} (sd of log {sd:.3f})"
              f"{'' if use else '  -- too few trials, not used'}")
    print("residual_attenuation:", json.dumps({k: round(v, 4) for k, v in factors.items()}))
    best = None
    for c in args.grid:
        line = f"c={c:<6g}"
        for label, f in (("no factors", {}), ("factors", factors)):
            h, err, w = coverage(cal, c, f, kinds)
            line += f"  {label}: cal {h}/{len(cal)} (median error {err:.3f}, within 25 % {w})"
            if test:
                ht, errt, wt = coverage(test, c, f, kinds)
                line += f", test {ht}/{len(test)} ({errt:.3f}, {wt})"
            if label == "factors" and (best is None or abs(h / len(cal) - 0.9) < best[1] - 1e-12):
                best = (c, abs(h / len(cal) - 0.9))
        print(line)
    print(f"c nearest 90 % calibration coverage (with factors): {best[0]:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
