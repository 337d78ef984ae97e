"""Measure the keypoint noise of motion blur on paired renders and fit sigma_along = k_b max(L - L_0, 0),
sigma_across = r_b sigma_along (``blur_noise_slope``, ``blur_noise_onset_px``, ``blur_across_ratio``).

CLI of :mod:`rspose.validation.measurements.blur_response`. Prints the binned table and the law;
``--csv`` writes the table, ``--from-csv`` refits one without rendering. The default seeds (9401,
9402) are not validation seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from rspose.validation.measurements import blur_response as br


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="diag", help="render preset (default diag)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[9401, 9402])
    ap.add_argument("--exposures", type=float, nargs="+", default=[0.003, 0.006, 0.01], help="exposure times, s")
    ap.add_argument("--frames", type=int, nargs="+", default=[1, 5, 9, 13], help="frame indices")
    ap.add_argument("--radius", type=float, default=4.0, help="pairing radius, px (default 4)")
    ap.add_argument("--baseline-turn", type=float, default=0.003,
                    help="rad: the baseline frame C is A turned by this without blur (default 0.003, about 1.4 px)")
    ap.add_argument("--min-pairs", type=int, default=200, help="smallest bin the law is fitted on")
    ap.add_argument("--csv", type=Path, help="write the binned table here")
    ap.add_argument("--from-csv", type=Path, help="do not render: fit the law to a binned table written by --csv")
    a = ap.parse_args(argv)

    if a.from_csv:
        t = pd.read_csv(a.from_csv).drop(columns=["law_along_px"], errors="ignore")
    else:
        t = br.binned_table(br.render_pairs(a.preset, a.seeds, a.frames, a.exposures, a.radius, a.baseline_turn))
    k, L0, r = br.fit_law(t, a.min_pairs)
    pd.set_option("display.width", 220)
    print(t.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    print(f"\nexcess keypoint noise along the image motion = {k:.4f} x max(L - {L0:.3f} px, 0), across it"
          f" {r:.3f} x that\n(blur_noise_slope: {k:.3f}, blur_noise_onset_px: {L0:.2f}, blur_across_ratio: {r:.2f};"
          f" a box of length L would be {br.BOX_FACTOR:.3f} x L)")
    if a.csv:
        a.csv.parent.mkdir(parents=True, exist_ok=True)
        t.to_csv(a.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
