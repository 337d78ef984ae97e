#!/usr/bin/env python3
"""How the GPS/INS-noise fit responds to sigma, on saved rendered validation trials.

The measurement behind ``rspose.diagnosis.bias.bootstrap_ins_noise`` (README,
"Bias correction"). For every saved ``ins_noise`` trial of the given
validation runs (``OUT:WORK`` as for ``validate_diagnosis.py --rediagnose``):

* the raw scatter fit over the truth by three statistics of the squared
  deviations, each net of the twin's own scatter: the one in use (the mean
  with gross outliers rejected, ``rspose.diagnosis.fit.clipped_sigma_3d``),
  the plain mean (used before) and the median (``median / 2.366``, the
  median of chi-square with 3 degrees of freedom);
* the response ``g(sigma) / sigma`` (mean refit of ``--replicates``
  synthesised runs) at ``--multiples`` of the truth;
* the fit corrected by the current bootstrap, its 90 % interval's relative
  half-width, and whether the interval covers the truth.

With ``--controls`` it reads the control trials (no effect) instead and
prints their raw fits by the three statistics, in metres: what the reporting
floor ``min_magnitude.ins_noise`` (configs/diagnosis.yaml) is set from.

It reads the trials' datasets and cached pipeline outputs (the stages are
reused, not re-run) and prints one block per trial and a summary.

    python scripts/ins_noise_response.py build/val_R6:build/valwork_R6 build/val_R7_ins:build/valwork_R7
    python scripts/ins_noise_response.py --controls build/val_R6:build/valwork_R6
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json

import numpy as np
from scipy.stats import chi2


CHI2_3_MEDIAN = float(chi2.median(3))
STATISTICS = ("clipped", "mean", "median")


def scatter_sigmas(run, frames, twin_dt) -> dict[str, float]:
    """Per-axis sigma of the refined centres about their median, net of the twin's scatter, by three
    statistics of the squared deviations: ``clipped`` (the fit's, :func:`clipped_sigma_3d`), the plain
    ``mean`` (the fit's before) and the ``median`` (/ 2.366, the median of chi-square with 3 dof)."""
    from rspose.diagnosis.fitters.noise import centre_errors, clipped_sigma_3d

    e = centre_errors(run, frames)
    d2 = np.sum((e - np.median(e, axis=0)) ** 2, axis=1)
    t2 = np.asarray(twin_dt, float) ** 2
    stats = {"clipped": clipped_sigma_3d, "mean": lambda x: np.sqrt(np.mean(x) / 3),
             "median": lambda x: np.sqrt(np.median(x) / CHI2_3_MEDIAN)}
    return {k: float(np.sqrt(max(fn(d2) ** 2 - fn(t2) ** 2, 0.0))) for k, fn in stats.items()}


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

    from rspose.validation.trials import saved_trials_of, trial_run, trial_tag

    from rspose.diagnosis.bias import bootstrap_ins_noise, ins_noise_refits
    from rspose.diagnosis.config import DiagnosisConfig
    from rspose.diagnosis.fitting import twin_calibration
    from rspose.diagnosis.registry import CATALOGUE
    from rspose.diagnosis.fitters.noise import fit_ins_noise
    from rspose.diagnosis.twin import ins_world, nominal_world
    from rspose.diagnosis.twin_run import run_twin

    c, eff = DiagnosisConfig().as_dict(), CATALOGUE["ins_noise"]
    trials = saved_trials_of(args.pairs, None if args.controls else "ins_noise")
    if not trials:
        ap.error(f"no saved {'control' if args.controls else 'ins_noise'} trials in the given runs")
    rows = []
    for f, t, work in trials:
        with contextlib.redirect_stdout(io.StringIO()):
            run, map_cfg = trial_run(work / trial_tag(t["seed"], t["truth"]), work)
        ds = run.dataset
        fit_frames = run.query_ids[0::2]
        nominal = nominal_world(ds, c["nominal_noise_px"], c["motion_window_s"], c["nominal_noise_dof"])
        twin = run_twin(run, nominal, seed=1000, map_cfg=map_cfg)
        stats = twin_calibration(run, twin.frames, fit_frames)
        tt = twin.frames[twin.frames.frame_id.isin(fit_frames) & (twin.frames.method == "rs_refined")]
        sigmas = scatter_sigmas(run, fit_frames, tt.dt_m.dropna().to_numpy())
        if args.controls:
            rows.append({"trial": f"{f.parent.parent.name}/{f.name}", "drive": t.get("drive") or "diag",
                         **{f"{k}_m": v for k, v in sigmas.items()}})
            print(json.dumps(rows[-1]), flush=True)
            continue
        truth = float(t["value"])
        base = ins_world(ds, c["nominal_noise_px"], c["bootstrap_noise_dof"])
        curve = {m: float(np.mean(ins_noise_refits(run, eff, base, fit_frames, stats.centre_scatter_m, m * truth,
                                                   args.replicates, 0, map_cfg))) / (m * truth)
                 for m in args.multiples}
        raw = fit_ins_noise(run, fit_frames, stats.centre_scatter_m)
        fixed = bootstrap_ins_noise(raw, run, eff, base, fit_frames, stats.centre_scatter_m, map_cfg=map_cfg,
                                    replicates=args.bootstrap_replicates or int(c["ins_noise_bootstrap_replicates"]),
                                    seed=int(c["seed"]), response=args.response or c["ins_noise_response"])
        covered = bool(fixed.interval[0] <= truth <= fixed.interval[1])
        rows.append({"trial": f.name, "truth": truth, **{f"{k}_ratio": v / truth for k, v in sigmas.items()},
                     "corrected_ratio": fixed.magnitude / truth, "covered": covered,
                     "half_width_rel": (fixed.interval[1] - fixed.interval[0]) / 2 / fixed.magnitude,
                     **{f"g/sigma at {m:g}x": v for m, v in curve.items()}})
        print(json.dumps(rows[-1]), flush=True)
    if args.controls:
        for k in (f"{k}_m" for k in STATISTICS):
            x = np.array([row[k] for row in rows], float)
            print(f"{k}: {len(x)} controls, median {np.median(x) * 1e3:.1f} mm, 90th percentile "
                  f"{np.quantile(x, 0.9) * 1e3:.1f} mm, max {x.max() * 1e3:.1f} mm, "
                  f"zero in {int(np.sum(x == 0))}")
        return 0
    r = {k: np.array([row[k] for row in rows], float) for k in [f"{k}_ratio" for k in STATISTICS] + ["corrected_ratio"]}
    for k in (f"{k}_ratio" for k in STATISTICS):
        x = r[k]
        print(f"{k}: median {np.median(x):.2f}, relative spread {np.std(x) / np.median(x):.2f}, "
              f"range {x.min():.2f}-{x.max():.2f}")
    x = r["corrected_ratio"]
    print(f"corrected / truth: median {np.median(x):.2f}, range {x.min():.2f}-{x.max():.2f}, "
          f"within 25 % {int(np.sum(np.abs(x - 1) <= 0.25))}/{len(x)}, "
          f"covered {sum(row['covered'] for row in rows)}/{len(rows)}, median relative half-width "
          f"{np.median([row['half_width_rel'] for row in rows]):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
