"""Check the analytic minimal detectable bias against simulation: detection rates of the
cross-fitted held-out test at multiples of the MDB, on the render-free synthetic run.

CLI of :func:`rspose.diagnosis.mdb_check.detection_rates`. Prints one line per effect and factor
(the share of seeds detected) and writes the trials as JSON with ``--json``. A test at its MDB
detects 80 %; the issue's targets are >= 90 % at 2x and <= 30 % at 0.5x.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from rspose.diagnosis.mdb_check import detection_rates
from rspose.diagnosis.synthetic import make_synthetic_run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--effects", nargs="+", default=["focal_error", "ins_time_offset", "boresight"])
    ap.add_argument("--factors", type=float, nargs="+", default=[0.5, 1.0, 2.0], help="multiples of the MDB")
    ap.add_argument("--seeds", type=int, default=6, help="noise seeds per effect and factor (0..N-1)")
    ap.add_argument("--noise-px", type=float, default=0.23, help="keypoint noise, px per axis")
    ap.add_argument("--frames", type=int, default=24, help="frames of the synthetic drive (half are queries)")
    ap.add_argument("--points", type=int, default=2500, help="scene points of the synthetic drive")
    ap.add_argument("--drive-seed", type=int, default=1, help="seed of the synthetic drive and scene")
    ap.add_argument("--json", type=Path, help="write the trials here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        base = make_synthetic_run(tmp, seed=args.drive_seed, n_frames=args.frames, n_points=args.points,
                                  noise_px=args.noise_px)
        out = detection_rates(base, args.effects, args.factors, range(args.seeds), args.noise_px,
                              {"nominal_noise_px": args.noise_px, "nominal_noise_dof": float("inf")})
    for n, row in out.items():
        rates = ", ".join(f"{f}x: {100 * r:.0f} %" for f, r in row["rates"].items())
        print(f"{n}: mdb {row['mdb']:.4g} {row['unit']} (closed form {row['baarda'] or float('nan'):.3g}, "
              f"alpha {100 * (row['alpha'] or float('nan')):.2g} %); detected {rates}" if row["mdb"] is not None
              else f"{n}: no mdb")
    print(f"{time.perf_counter() - t0:.0f} s")
    if args.json:
        args.json.write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()}, "effects": out},
                                        indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
