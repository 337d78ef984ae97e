#!/usr/bin/env python3
"""How the GPS/INS-noise fit responds to sigma, on saved rendered validation trials; with
``--controls``, the control trials' scatter (the reporting floor ``min_magnitude.ins_noise``).

CLI of :mod:`rspose.validation.measurements.ins_noise_response`. Runs are given as ``OUT:WORK`` as for
``validate_diagnosis.py --rediagnose``; prints one JSON line per trial and a summary.

    python scripts/ins_noise_response.py build/val_R6:build/valwork_R6 build/val_R7_ins:build/valwork_R7
    python scripts/ins_noise_response.py --controls build/val_R6:build/valwork_R6
"""

from __future__ import annotations

import argparse
import json


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pairs", nargs="+", metavar="OUT:WORK", help="a validation run's --out and --work folders")
    ap.add_argument("--multiples", type=float, nargs="*", default=[0.5, 1.0, 2.0],
                    help="sigmas of the response curve, as multiples of the truth (default 0.5 1 2)")
    ap.add_argument("--replicates", type=int, default=4, help="synthesised runs per sigma (default 4)")
    ap.add_argument("--bootstrap-replicates", type=int, default=None,
                    help="replicates of the corrected fit's bootstrap (default: ins_noise_bootstrap_replicates "
                         "of the diagnosis config)")
    ap.add_argument("--response", choices=("quadratic", "piecewise"), default=None,
                    help="the bootstrap's model of the response g(sigma) (default: ins_noise_response of the "
                         "diagnosis config; rspose.diagnosis.bias)")
    ap.add_argument("--controls", action="store_true",
                    help="the control trials' raw fits by the three statistics instead (the reporting floor)")
    args = ap.parse_args(argv)

    from rspose.diagnosis.config import DiagnosisConfig
    from rspose.validation.measurements import ins_noise_response as inr
    from rspose.validation.trials import saved_trials_of

    cfg = DiagnosisConfig().as_dict()
    trials = saved_trials_of(args.pairs, None if args.controls else "ins_noise")
    if not trials:
        ap.error(f"no saved {'control' if args.controls else 'ins_noise'} trials in the given runs")
    rows = []
    for path, trial, work in trials:
        rows.append(inr.control_row(path, trial, work, cfg) if args.controls else
                    inr.response_row(path, trial, work, cfg, args.multiples, args.replicates,
                                     args.bootstrap_replicates, args.response))
        print(json.dumps(rows[-1]), flush=True)
    print("\n".join(inr.control_summary(rows) if args.controls else inr.response_summary(rows)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
