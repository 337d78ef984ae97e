#!/usr/bin/env python
"""Score the re-selecting methods against the paper's on report folders (issue 28's targets).

Usage: ``python scripts/score_reselect.py REPORTS_DIR... [--csv OUT]``: every ``<dir>/frames.csv``
given (or found one level below a directory). Per dataset and pair (``rs_reselect`` against
``rs_refined``, ``gs_reselect`` against ``gs_refined``): medians over each method's ``ok`` frames of
rotation, centre and speed error, their ratio (target <= 1.05), the median ratio of error to the
per-frame bound, the median over queries of the runtime ratio to ``rs_refined`` (target <= 2)
and the status counts.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

PAIRS = (("rs_reselect", "rs_refined"), ("gs_reselect", "gs_refined"))
ERRORS = (("rot", "dtheta_rad", "crb_dtheta_rad"), ("ctr", "dt_m", "crb_dt_m"), ("speed", "speed_err_kmh", "crb_speed_kmh"))


def frames_files(paths: list[str]) -> list[Path]:
    out = []
    for p in map(Path, paths):
        if (p / "frames.csv").is_file():
            out.append(p / "frames.csv")
        else:
            out += sorted(p.glob("*/frames.csv"))
    if not out:
        raise SystemExit(f"error: no frames.csv in {', '.join(paths)}")
    return out


def score(frames: pd.DataFrame, name: str) -> list[dict]:
    rows = []
    for ours, paper in PAIRS:
        a, b = frames[frames.method == ours], frames[frames.method == paper]
        if a.empty or b.empty:
            continue
        oa, ob = a[a.status == "ok"], b[b.status == "ok"]
        row = {"dataset": name, "method": ours, "versus": paper, "n": len(a), "ok": len(oa), "ok_paper": len(ob),
               "not_converged": int((a.status == "not_converged").sum())}
        for key, err, crb in ERRORS:
            ma, mb = oa[err].median(), ob[err].median()
            row[f"{key}_ours"], row[f"{key}_paper"] = ma, mb
            row[f"{key}_ratio"] = ma / mb if mb > 0 else np.nan
            r = (oa[err] / oa[crb]).replace([np.inf, -np.inf], np.nan)
            row[f"{key}_over_bound"] = r.median()
        ref = frames[frames.method == "rs_refined"].set_index("frame_id").runtime_s
        both = a.set_index("frame_id").runtime_s / ref
        row["runtime_ratio"] = both.replace([np.inf, -np.inf], np.nan).median()
        rows.append(row)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("reports", nargs="+")
    p.add_argument("--csv", default=None)
    a = p.parse_args(argv)
    rows = []
    for f in frames_files(a.reports):
        rows += score(pd.read_csv(f), f.parent.name)
    t = pd.DataFrame(rows)
    with pd.option_context("display.width", 250, "display.max_columns", 50):
        print(t.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    if a.csv:
        t.to_csv(a.csv, index=False, float_format="%.6g")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
