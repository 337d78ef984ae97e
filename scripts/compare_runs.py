"""Compare two runs of one dataset frame by frame: is B better or worse than A, beyond the noise?

    python scripts/compare_runs.py reports/a/frames.csv reports_b/a/frames.csv [--method rs_refined]

For every method both runs have: the median per-frame difference B - A of the rotation (mrad), centre
(cm) and absolute speed (km/h) errors over the frames both estimated, its bootstrap 95 % interval and
the sign test (rspose.comparison), beside the status counts of both runs.
"""

from __future__ import annotations

import argparse

import pandas as pd

from rspose.comparison import compare_runs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("a", help="frames.csv of run A (the reference)")
    ap.add_argument("b", help="frames.csv of run B")
    ap.add_argument("--method", action="append", help="method(s) to compare (default: every method of both)")
    ap.add_argument("--out", help="write the table here (CSV)")
    args = ap.parse_args()
    a, b = pd.read_csv(args.a), pd.read_csv(args.b)
    methods = args.method or [m for m in a.method.unique() if m in set(b.method)]
    for m in methods:
        print(f"{m}: statuses A {a[a.method == m].status.value_counts().to_dict()}  "
              f"B {b[b.method == m].status.value_counts().to_dict()}")
    t = pd.DataFrame([r for m in methods for r in compare_runs(a, b, m)])
    pd.set_option("display.width", 200)
    print(t.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    if args.out:
        t.to_csv(args.out, index=False, float_format="%.6g")


if __name__ == "__main__":
    main()
