"""How far the nominal twin under-predicts the errors of clean (control) trials, per twin motion model.

For each control trial of a validation work folder (its dataset and cached pipeline outputs), over all
query frames: ``median log10(real) - median log10(twin)`` of the rotation, camera-centre and speed
errors (decades; positive: the real run is worse), averaged over three twin seeds, for three motions
of the nominal twin:

* ``constant_velocity`` -- the paper's model per frame (``nominal_curvature_window_s = 0``);
* ``curvature`` -- that, bent over the readout by the angular acceleration the GPS/INS records
  (``twin.angular_accel_of``, the default since session 15);
* ``gps_ins_per_scanline`` -- the GPS/INS itself per scanline (``twin.ins_world``), the most the
  motion can explain (it also carries a shake or a GPS/INS error, so it is no nominal twin).

    python scripts/control_deficits.py --work build/valwork_R16 v108000-control v108003-control --out deficits.csv
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
QUANTITIES = ["dtheta_rad", "dt_m", "speed_err_kmh"]


def _median_log(table: pd.DataFrame, q: str) -> float:
    return float(np.nanmedian(np.log10(table[q].to_numpy(float))))


def control_deficits(work: Path, name: str, cfg: dict, seeds=(1000, 2000, 3000)) -> list[dict]:
    from validate_diagnosis import _trial_run

    from rspose.diagnosis.stats import frame_table_real, frame_table_twin
    from rspose.diagnosis.twin import ins_world, nominal_twin_world, run_twin

    run, map_cfg = _trial_run(work / name, work)
    real = frame_table_real(run)
    cv = nominal_twin_world(run.dataset, {**cfg, "nominal_curvature_window_s": 0.0})
    worlds = {"constant_velocity": cv,
              "curvature": nominal_twin_world(run.dataset, {**cfg, "nominal_curvature_window_s": 0.1}),
              "gps_ins_per_scanline": ins_world(run.dataset, cv.noise_px, cv.noise_dof)}
    twin = {label: [frame_table_twin(run_twin(run, w, seed=s, map_cfg=map_cfg).frames) for s in seeds]
            for label, w in worlds.items()}
    return [{"control": name, "quantity": q,
             **{f"real_minus_{label}": _median_log(real, q) - float(np.mean([_median_log(t, q) for t in tables]))
                for label, tables in twin.items()}} for q in QUANTITIES]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("controls", nargs="+", help="trial folder names under --work (e.g. v108000-control)")
    ap.add_argument("--work", required=True, help="the validation work folder holding the trials")
    ap.add_argument("--out", default=None, help="CSV to write (default: print only)")
    args = ap.parse_args(argv)
    from validate_diagnosis import _diag_cfg

    cfg = _diag_cfg()
    rows = []
    for name in args.controls:
        rows += control_deficits(Path(args.work), name, cfg)
        print(pd.DataFrame(rows[-len(QUANTITIES):]).round(3).to_string(index=False), flush=True)
    table = pd.DataFrame(rows)
    print(table.groupby("quantity").mean(numeric_only=True).round(3).to_string())
    if args.out:
        table.round(4).to_csv(args.out, index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
