#!/usr/bin/env python3
"""Calibrate the geometric fits' residual attenuation and systematic interval term on saved trials.

Reads the saved trial reports (``OUT/reports/*.json``) of validation runs
(``--calibration``), takes each geometric effect trial's fitted magnitude
before calibration (``magnitude_fit``, or ``magnitude`` in reports older than
it) and statistical interval (``interval_stat``), and prints

* per effect with at least ``--min-trials`` calibration trials, the residual
  attenuation ``r = exp(mean log(|fit| / |truth|))``, the part of the fit's
  bias that the bootstrap leaves (``residual_attenuation`` in
  configs/diagnosis.yaml);
* for a grid of systematic terms ``c``, the coverage of the 90 % intervals
  (:func:`rspose.diagnosis.systematic.add_systematic`) with and without those
  factors, on the calibration trials and on the ``--test`` trials;
* the ``c`` whose calibration coverage (with the factors) is nearest 90 %.

    python scripts/calibrate_intervals.py --calibration build/val_PA_final build/val_PB_final \\
        build/val_R6 --test build/val_R8
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))


def geometric_trials(dirs: list[str]) -> list[dict]:
    """(name, truth magnitude, effect entry) of the saved geometric-effect trials in ``dirs``."""
    from rspose.diagnosis.effects import CATALOGUE

    out = []
    for d in dirs:
        files = sorted(Path(d, "reports").glob("trial-*.json"))
        if not files:
            raise SystemExit(f"no saved trial reports in {d}/reports")
        for f in files:
            t = json.loads(f.read_text())
            name = t["truth"]
            if not name or CATALOGUE[name].kind != "geometric":
                continue
            mag = float(np.linalg.norm(t["value"])) if isinstance(t["value"], list) else float(t["value"])
            e = next(e for e in t["report"]["effects"] if e["name"] == name)
            e = copy.deepcopy(e)
            e.setdefault("magnitude_fit", e["magnitude"])   # reports older than the calibration
            out.append({"name": name, "truth": mag, "effect": e})
    return out


def coverage(trials: list[dict], c: float, factors: dict[str, float]) -> tuple[int, float]:
    """Trials covered by the calibrated interval, and the median relative magnitude error."""
    from rspose.diagnosis.systematic import add_systematic

    hits, errs = 0, []
    for t in trials:
        e = copy.deepcopy(t["effect"])
        add_systematic([e], {"geometric": c}, factors)
        lo, hi = e["interval"]
        hits += bool(lo <= t["truth"] <= hi)
        errs.append(abs(abs(e["magnitude"]) / abs(t["truth"]) - 1))
    return hits, float(np.median(errs)) if errs else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calibration", nargs="+", required=True, metavar="OUT", help="validation runs to calibrate on")
    ap.add_argument("--test", nargs="*", default=[], metavar="OUT", help="validation runs to test on")
    ap.add_argument("--min-trials", type=int, default=9, help="calibration trials an effect needs for a factor (9)")
    ap.add_argument("--grid", type=float, nargs="*", default=[0, 0.005, 0.01, 0.015, 0.02, 0.025, 0.03, 0.04],
                    help="systematic terms c to tabulate")
    args = ap.parse_args(argv)

    cal, test = geometric_trials(args.calibration), geometric_trials(args.test) if args.test else []
    factors = {}
    print(f"calibration: {len(cal)} geometric trials; test: {len(test)}")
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
            h, err = coverage(cal, c, f)
            line += f"  {label}: cal {h}/{len(cal)} (median error {err:.3f})"
            if test:
                ht, errt = coverage(test, c, f)
                line += f", test {ht}/{len(test)} ({errt:.3f})"
            if label == "factors" and (best is None or abs(h / len(cal) - 0.9) < best[1] - 1e-12):
                best = (c, abs(h / len(cal) - 0.9))
        print(line)
    print(f"c nearest 90 % calibration coverage (with factors): {best[0]:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
