"""Two runs of one dataset compared frame by frame (``frames.csv`` of the report stage).

Contract
--------
:func:`compare_runs` takes the per-frame tables of run A (the reference) and run B and a method.
Over the query frames both runs estimated (statuses of :data:`rspose.stages.artifacts.ESTIMATED`),
and for each of the rotation error (mrad), the centre error (cm) and the absolute speed error (km/h),
it returns the medians of A and B and the median of the per-frame differences ``d = B - A``. With
them come a seeded bootstrap 95 % interval of that median (``n_boot`` resamples of the frames), the
frames where B is worse and better, and the two-sided sign test's p-value over the nonzero
differences. A median difference whose interval excludes 0 is a change; otherwise the runs do not
differ measurably. Frames without a finite difference (no speed on a global-shutter camera) are
left out of that quantity.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.stats import binomtest

from .stages.artifacts import ESTIMATED

QUANTITIES = {"rotation_mrad": 1e3, "centre_cm": 100.0, "speed_kmh": 1.0}


def _per_frame(f: pd.DataFrame, method: str) -> pd.DataFrame:
    g = f[f.method == method].set_index("frame_id")
    return pd.DataFrame({"status": g.status, "rotation_mrad": g.dtheta_rad * 1e3, "centre_cm": g.dt_m * 100.0,
                         "speed_kmh": (g.speed_est_kmh - g.speed_gt_kmh).abs()})


def compare_runs(a: pd.DataFrame, b: pd.DataFrame, method: str, n_boot: int = 2000, seed: int = 0) -> list[dict]:
    """One row per quantity (module docstring); empty when the runs share no estimated frame."""
    ga, gb = _per_frame(a, method), _per_frame(b, method)
    both = ga.index[ga.status.isin(ESTIMATED)].intersection(gb.index[gb.status.isin(ESTIMATED)])
    rng = np.random.default_rng(seed)
    rows = []
    for q in QUANTITIES:
        xa, xb = ga.loc[both, q].to_numpy(float), gb.loc[both, q].to_numpy(float)
        ok = np.isfinite(xa) & np.isfinite(xb)
        xa, xb = xa[ok], xb[ok]
        if len(xa) == 0:
            continue
        d = xb - xa
        boot = np.median(d[rng.integers(0, len(d), (n_boot, len(d)))], axis=1)
        nz = d[d != 0]
        rows.append({"method": method, "quantity": q, "n_frames": len(d), "median_A": float(np.median(xa)),
                     "median_B": float(np.median(xb)), "median_diff": float(np.median(d)),
                     "ci_low": float(np.percentile(boot, 2.5)), "ci_high": float(np.percentile(boot, 97.5)),
                     "B_worse_frames": int((d > 0).sum()), "B_better_frames": int((d < 0).sum()),
                     "sign_test_p": float(binomtest(int((nz > 0).sum()), len(nz)).pvalue) if len(nz) else 1.0})
    return rows
