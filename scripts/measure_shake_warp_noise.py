"""Measure the keypoint noise of a rolling-shutter shake's shear on paired renders and fit
excess = k_w shear / (shear + s_w) (``shake_warp_px``, ``shake_warp_half_shear``).

CLI of :mod:`rspose.validation.measurements.shake_warp`. Prints the binned table and the law;
``--csv`` writes the table. The default seeds (9301, 9302) are not validation seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from rspose.validation.measurements import shake_warp as sw


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="diag", help="render preset (default diag)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[9301, 9302])
    ap.add_argument("--magnitudes", type=float, nargs="+", default=[0.1, 0.2, 0.3, 0.6, 0.9], help="shake rates, rad/s")
    ap.add_argument("--frames", type=int, nargs="+", default=[1, 5, 9, 13], help="frame indices")
    ap.add_argument("--radius", type=float, default=4.0, help="pairing radius, px (default 4)")
    ap.add_argument("--tail-px", type=float, default=1.0)
    ap.add_argument("--baseline-turn", type=float, default=0.003,
                    help="rad: the baseline frame C is A turned by this (the renderer's boresight effect: "
                         "every row moves, none is sheared); default 0.003 (about 1.4 px)")
    ap.add_argument("--min-shear", type=float, default=0.005, help="smallest bin shear the law is fitted on")
    ap.add_argument("--csv", type=Path, help="write the binned table here")
    a = ap.parse_args(argv)

    pairs = sw.paired_shake_differences(a.preset, a.seeds, a.magnitudes, a.frames, a.radius, a.baseline_turn)
    t = sw.binned_shear_table(pairs, a.tail_px)
    pd.set_option("display.width", 160)
    print(t.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    k, s_half = sw.fit_table(t, a.min_shear)
    print(f"\nexcess keypoint noise per axis = {k:.4f} px x shear / (shear + {s_half:.4f})"
          f"  (shake_warp_px: {k:.3f}, shake_warp_half_shear: {s_half:.4f})")
    if a.csv:
        a.csv.parent.mkdir(parents=True, exist_ok=True)
        t.to_csv(a.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
