#!/usr/bin/env python
"""Semi-real validation of the diagnosis: copies of a real dataset declaring a calibration off by
known amounts (the images and GPS/INS stay real), each diagnosed under a neutral name; the change of
each fit against the original's is scored against the injection (rspose.validation.semi_real).

Outputs in --out: plan.csv (written before any copy runs), reports/<tag>.json (one per copy and
the original; a saved copy is not rerun), trials.csv, summary.csv.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rspose.validation import REPO_ROOT


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default=str(REPO_ROOT.parent / "shared" / "datasets" / "kitti-seq1"),
                    help="the real dataset folder (read only)")
    ap.add_argument("--protocol", default=str(REPO_ROOT / "configs" / "semi_real.yaml"))
    ap.add_argument("--work", default=str(REPO_ROOT / "build" / "semi_real"),
                    help="copies, stage caches and pipeline reports")
    ap.add_argument("--out", default=str(REPO_ROOT / "reports" / "diagnosis_validation" / "semi_real"))
    ap.add_argument("--jobs", type=int, default=2, help="copies diagnosed at once (one process each)")
    ap.add_argument("--only", type=int, nargs="*", default=None, help="only these copy indices (plan.csv)")
    a = ap.parse_args(argv)
    if not (Path(a.dataset) / "dataset.yaml").exists():
        raise SystemExit(f"error: {a.dataset}: not a dataset folder (no dataset.yaml)")
    from rspose.validation.semi_real import run_round

    run_round(Path(a.dataset), Path(a.protocol), Path(a.work), Path(a.out), a.jobs, a.only)


if __name__ == "__main__":
    main()
