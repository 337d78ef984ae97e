#!/usr/bin/env python
"""Exploratory: the refined residuals projected on each point's image motion, per readout band, for
the trials of a saved open-world round.

    python scripts/residual_along_motion.py --round reports/diagnosis_validation/open_world/round1 \\
        --work build/open_world [--kinds control out_of_catalogue] [--indices 8 14 17]

A timing error displaces a point along its image motion by (time error) x (image speed), so the
signed mean of r . m_hat over a readout band departs from 0; SIFT's content dependence changes the
residuals' size, not (to first order) their sign along the motion. Prints, per trial, the band
means' t statistics (8 bands of the readout) and writes them to --out (CSV). Reads the round's
cached pipeline runs; nothing is re-run.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

N_BANDS = 8


def band_t(run) -> list[float]:
    """Per readout band, the t statistic of the mean of the rs_refined residuals along the image motion
    (``along`` of the diagnosis's residual profile)."""
    from rspose.diagnosis.diagnose import real_residual_profile

    cam = run.dataset.camera
    prof = real_residual_profile(run)
    s = cam.time_of_pixel(np.c_[prof["col"], prof["row"]])
    band = np.clip((s / cam.readout_time_s * N_BANDS).astype(int), 0, N_BANDS - 1)
    out = []
    for b in range(N_BANDS):
        a = prof["along"][band == b]
        out.append(float(a.mean() / (a.std() / np.sqrt(len(a)))) if len(a) > 20 else float("nan"))
    return out


def main(argv=None) -> int:
    from rspose.diagnosis.pipeline_access import pipeline_run, validation_pipeline_config

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--round", type=Path, required=True, help="the round's output folder (its plan.csv)")
    ap.add_argument("--work", type=Path, required=True, help="the round's work folder (datasets, caches)")
    ap.add_argument("--kinds", nargs="+", default=["control", "out_of_catalogue"])
    ap.add_argument("--indices", type=int, nargs="*", default=[], help="further trials by index")
    ap.add_argument("--out", type=Path, default=None, help="CSV (default: <round>/residual_along_motion.csv)")
    a = ap.parse_args(argv)
    plan = pd.read_csv(a.round / "plan.csv")
    rows = []
    for _, t in plan.iterrows():
        if t.kind not in a.kinds and int(t["index"]) not in a.indices:
            continue
        ds = a.work / "datasets" / t.tag
        if not (ds / "dataset.yaml").exists():
            raise SystemExit(f"error: {ds}: the trial's dataset is not in --work")
        run, _ = pipeline_run(validation_pipeline_config(), ds, a.work / "build", a.work / "reports")
        z = band_t(run)
        rows.append({"index": int(t["index"]), "kind": t.kind, "effects": t.effects,
                     **{f"t_band{b}": round(v, 1) for b, v in enumerate(z)}})
        print(rows[-1], flush=True)
    pd.DataFrame(rows).to_csv(a.out or a.round / "residual_along_motion.csv", index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
