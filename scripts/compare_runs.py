"""Compare two runs of one dataset frame by frame: is B better or worse than A, beyond the noise?

    python scripts/compare_runs.py reports/a/frames.csv reports_b/a/frames.csv [--method rs_refined]

For every method both runs have, over the query frames both estimated (statuses ok, ill_conditioned,
implausible), the median of the per-frame differences B - A of the rotation error (mrad), the centre
error (cm) and the absolute speed error (km/h), a seeded bootstrap 95 % interval of that median, and
the two-sided sign test's p-value. The status counts of both runs are printed beside them. A median
difference whose interval excludes 0 is a change; otherwise the two runs do not differ measurably.
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd
from scipy.stats import binomtest

ESTIMATED = ("ok", "ill_conditioned", "implausible")
QUANTITIES = {"rotation_mrad": ("dtheta_rad", 1e3), "centre_cm": ("dt_m", 100.0), "speed_kmh": (None, 1.0)}


def _errors(f: pd.DataFrame) -> pd.DataFrame:
    f = f.copy()
    f["speed_abs_kmh"] = (f.speed_est_kmh - f.speed_gt_kmh).abs()
    return f


def compare(a: pd.DataFrame, b: pd.DataFrame, method: str, n_boot: int = 2000, seed: int = 0) -> list[dict]:
    ga, gb = a[a.method == method].set_index("frame_id"), b[b.method == method].set_index("frame_id")
    both = ga.index[ga.status.isin(ESTIMATED)].intersection(gb.index[gb.status.isin(ESTIMATED)])
    rng = np.random.default_rng(seed)
    rows = []
    for name, (col, scale) in QUANTITIES.items():
        col = col or "speed_abs_kmh"
        d = (gb.loc[both, col] - ga.loc[both, col]).to_numpy(float) * scale
        d = d[np.isfinite(d)]
        if len(d) == 0:
            continue
        boot = np.median(d[rng.integers(0, len(d), (n_boot, len(d)))], axis=1)
        nz = d[d != 0]
        p = binomtest(int((nz > 0).sum()), len(nz)).pvalue if len(nz) else 1.0
        rows.append({"method": method, "quantity": name, "n_frames": len(d),
                     "median_A": float(np.median(ga.loc[both, col]) * scale),
                     "median_B": float(np.median(gb.loc[both, col]) * scale),
                     "median_diff": float(np.median(d)), "ci_low": float(np.percentile(boot, 2.5)),
                     "ci_high": float(np.percentile(boot, 97.5)), "B_worse_frames": int((d > 0).sum()),
                     "B_better_frames": int((d < 0).sum()), "sign_test_p": float(p)})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("a", help="frames.csv of run A (the reference)")
    ap.add_argument("b", help="frames.csv of run B")
    ap.add_argument("--method", action="append", help="method(s) to compare (default: every method of both)")
    ap.add_argument("--out", help="write the table here (CSV)")
    args = ap.parse_args()
    a, b = _errors(pd.read_csv(args.a)), _errors(pd.read_csv(args.b))
    methods = args.method or [m for m in a.method.unique() if m in set(b.method)]
    for m in methods:
        ca = a[a.method == m].status.value_counts().to_dict()
        cb = b[b.method == m].status.value_counts().to_dict()
        print(f"{m}: statuses A {ca}  B {cb}")
    t = pd.DataFrame([r for m in methods for r in compare(a, b, m)])
    pd.set_option("display.width", 200)
    print(t.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    if args.out:
        t.to_csv(args.out, index=False, float_format="%.6g")


if __name__ == "__main__":
    main()
