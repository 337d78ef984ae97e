#!/usr/bin/env python3
"""How the GPS/INS-noise fit responds to sigma, on saved rendered validation trials.

The measurement behind ``rspose.diagnosis.bias.bootstrap_ins_noise`` (README,
"Bias correction"). For every saved ``ins_noise`` trial of the given
validation runs (``OUT:WORK`` as for ``validate_diagnosis.py --rediagnose``):

* the raw scatter fit over the truth, for the mean of squared deviations (the
  statistic in use) and for the median one (``median / 2.366``, the median of
  chi-square with 3 degrees of freedom), each net of the twin's own scatter;
* the response ``g(sigma) / sigma`` (mean refit of ``--replicates``
  synthesised runs) at ``--multiples`` of the truth;
* the fit corrected by the current bootstrap, and whether its 90 % interval
  covers the truth.

It reads the trials' datasets and cached pipeline outputs (the stages are
reused, not re-run) and prints one block per trial and a summary.

    python scripts/ins_noise_response.py build/val_R6:build/valwork_R6 build/val_R7_ins:build/valwork_R7
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))

CHI2_3_MEDIAN = 2.366


def scatter_sigmas(run, frames, twin_dt) -> tuple[float, float]:
    """Per-axis sigma of the refined centres about their median, net of the twin's scatter: from the
    mean and from the median of the squared deviations."""
    from rspose.diagnosis.fit import centre_errors

    e = centre_errors(run, frames)
    d2 = np.sum((e - np.median(e, axis=0)) ** 2, axis=1)
    t2 = np.asarray(twin_dt, float) ** 2
    mean_sig = np.sqrt(max(np.mean(d2) / 3 - np.mean(t2) / 3, 0.0))
    med_sig = np.sqrt(max(np.median(d2) / CHI2_3_MEDIAN - np.median(t2) / CHI2_3_MEDIAN, 0.0))
    return float(mean_sig), float(med_sig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pairs", nargs="+", metavar="OUT:WORK", help="a validation run's --out and --work folders")
    ap.add_argument("--multiples", type=float, nargs="*", default=[0.5, 1.0, 2.0],
                    help="sigmas of the response curve, as multiples of the truth (default 0.5 1 2)")
    ap.add_argument("--replicates", type=int, default=4, help="synthesised runs per sigma (default 4)")
    args = ap.parse_args(argv)

    from validate_diagnosis import _saved_trials, _trial_run, trial_tag

    from rspose.diagnosis.bias import bootstrap_ins_noise, ins_noise_refits
    from rspose.diagnosis.diagnose import DEFAULTS, _twin_stats_for_fits
    from rspose.diagnosis.effects import CATALOGUE
    from rspose.diagnosis.fit import fit_ins_noise
    from rspose.diagnosis.twin import ins_world, nominal_world, run_twin

    c, eff = DEFAULTS, CATALOGUE["ins_noise"]
    trials = [(f, t, w) for f, t, w in _saved_trials(args.pairs) if t["truth"] == "ins_noise"]
    if not trials:
        ap.error("no saved ins_noise trials in the given runs")
    rows = []
    for f, t, work in trials:
        with contextlib.redirect_stdout(io.StringIO()):
            run, map_cfg = _trial_run(work / trial_tag(t["seed"], t["truth"]), work)
        ds, truth = run.dataset, float(t["value"])
        fit_frames = run.query_ids[0::2]
        nominal = nominal_world(ds, c["nominal_noise_px"], c["motion_window_s"], c["nominal_noise_dof"])
        twin = run_twin(run, nominal, seed=1000, map_cfg=map_cfg)
        stats = _twin_stats_for_fits(run, twin.frames, fit_frames)
        tt = twin.frames[twin.frames.frame_id.isin(fit_frames) & (twin.frames.method == "rs_refined")]
        mean_sig, med_sig = scatter_sigmas(run, fit_frames, tt.dt_m.dropna().to_numpy())
        base = ins_world(ds, c["nominal_noise_px"], c["bootstrap_noise_dof"])
        curve = {m: float(np.mean(ins_noise_refits(run, eff, base, fit_frames, stats["centre_scatter_m"], m * truth,
                                                   args.replicates, 0, map_cfg))) / (m * truth)
                 for m in args.multiples}
        raw = fit_ins_noise(run, fit_frames, stats["centre_scatter_m"])
        fixed = bootstrap_ins_noise(raw, run, eff, base, fit_frames, stats["centre_scatter_m"], map_cfg=map_cfg,
                                    replicates=int(c["ins_noise_bootstrap_replicates"]), seed=int(c["seed"]))
        covered = bool(fixed.interval[0] <= truth <= fixed.interval[1])
        rows.append({"trial": f.name, "truth": truth, "mean_ratio": mean_sig / truth, "median_ratio": med_sig / truth,
                     "corrected_ratio": fixed.magnitude / truth, "covered": covered,
                     **{f"g/sigma at {m:g}x": v for m, v in curve.items()}})
        print(json.dumps(rows[-1]), flush=True)
    r = {k: np.array([row[k] for row in rows], float) for k in ("mean_ratio", "median_ratio", "corrected_ratio")}
    for k in ("mean_ratio", "median_ratio"):
        x = r[k]
        print(f"{k}: median {np.median(x):.2f}, relative spread {np.std(x) / np.median(x):.2f}, "
              f"range {x.min():.2f}-{x.max():.2f}")
    x = r["corrected_ratio"]
    print(f"corrected / truth: median {np.median(x):.2f}, range {x.min():.2f}-{x.max():.2f}, "
          f"within 25 % {int(np.sum(np.abs(x - 1) <= 0.25))}/{len(x)}, "
          f"covered {sum(row['covered'] for row in rows)}/{len(rows)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
