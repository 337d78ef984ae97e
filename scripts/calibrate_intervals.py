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
import copy
import json
from pathlib import Path

import numpy as np



def saved_trials(dirs: list[str], kinds: tuple[str, ...] = ("geometric",)) -> list[dict]:
    """``{name, truth, effect}`` (the truth magnitude, the report's effect entry) of the saved trials of
    an effect of ``kinds`` in ``dirs`` (a run's ``reports/`` or a round's ``trials.csv``)."""
    from rspose.diagnosis.registry import CATALOGUE

    out = []
    for d in dirs:
        files = sorted(Path(d, "reports").glob("trial-*.json"))
        table = Path(d, "trials.csv")
        if not files and table.exists():
            out += _table_trials(table, kinds)
            continue
        if not files:
            raise SystemExit(f"no saved trial reports in {d}/reports and no {d}/trials.csv")
        for f in files:
            t = json.loads(f.read_text())
            name = t["truth"]
            if not name or CATALOGUE[name].kind not in kinds:
                continue
            mag = float(np.linalg.norm(t["value"])) if isinstance(t["value"], list) else float(t["value"])
            e = next(e for e in t["report"]["effects"] if e["name"] == name)
            e = copy.deepcopy(e)
            e.setdefault("magnitude_fit", e["magnitude"])   # reports older than the calibration
            out.append({"name": name, "truth": mag, "effect": e})
    return out


def _table_trials(path: Path, kinds: tuple[str, ...]) -> list[dict]:
    """The trials of a published round's ``trials.csv`` as :func:`saved_trials` entries; rows without a
    fit before calibration (rounds older than it, or an effect not fitted) are skipped."""
    import pandas as pd

    from rspose.diagnosis.registry import CATALOGUE

    t = pd.read_csv(path)
    need = {"truth", "true_magnitude", "fitted_uncalibrated", "interval_stat_lo", "interval_stat_hi"}
    if not need <= set(t.columns):
        raise SystemExit(f"{path} lacks the columns {sorted(need - set(t.columns))}")
    out = []
    for _, row in t.iterrows():
        name = row["truth"]
        if not isinstance(name, str) or name not in CATALOGUE or CATALOGUE[name].kind not in kinds:
            continue
        vals = [row[k] for k in ("true_magnitude", "fitted_uncalibrated", "interval_stat_lo", "interval_stat_hi")]
        if not all(np.isfinite(float(v)) for v in vals) or float(row["true_magnitude"]) == 0:
            continue
        truth, fit, lo, hi = (float(v) for v in vals)
        e = {"name": name, "kind": CATALOGUE[name].kind, "magnitude": fit, "magnitude_fit": fit,
             "interval": [lo, hi], "interval_stat": [lo, hi], "significant_stat": True, "identifiable_stat": True}
        out.append({"name": name, "truth": truth, "effect": e})
    return out


def coverage(trials: list[dict], c: float, factors: dict[str, float],
             kinds: tuple[str, ...] = ("geometric",)) -> tuple[int, float, int]:
    """Trials covered by the calibrated interval, the median relative magnitude error and the trials
    whose magnitude is within 25 % of the truth."""
    from rspose.diagnosis.systematic import add_systematic

    hits, errs = 0, []
    for t in trials:
        e = copy.deepcopy(t["effect"])
        add_systematic([e], {k: c for k in kinds}, factors)
        lo, hi = e["interval"]
        hits += bool(lo <= t["truth"] <= hi)
        errs.append(abs(abs(e["magnitude"]) / abs(t["truth"]) - 1))
    errs = np.asarray(errs, float)
    return hits, float(np.median(errs)) if len(errs) else float("nan"), int(np.sum(errs <= 0.25))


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
    for name in sorted({t["name"] for t in cal}):
        lr = [np.log(abs(t["effect"]["magnitude_fit"]) / abs(t["truth"])) for t in cal if t["name"] == name]
        # the statistical interval: interval_stat, or interval in reports older than the systematic term
        r = float(np.exp(np.mean(lr)))
        use = len(lr) >= args.min_trials
        if use:
            factors[name] = r
        print(f"  {name:20s} n={len(lr):2d}  residual attenuation {r:.4f} (sd of log {np.std(lr, ddof=1) if len(lr) > 1 else np.nan:.3f})"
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
