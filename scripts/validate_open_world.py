#!/usr/bin/env python
"""The open-world validation round on renders: drive-scaled magnitudes, pairs, out-of-catalogue effects.

    python scripts/validate_open_world.py --protocol configs/open_world.yaml \\
        --work build/open_world --out reports/diagnosis_validation/open_world/round1 --jobs 2

Phases (rspose.validation.open_world): the controls of every drive, the plan from their mdb
(plan.csv, written once before any effect trial), the effect trials, the scores (trials.csv,
summary.csv). Saved trials are not rerun, so an interrupted round resumes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rspose.config import ConfigError
from rspose.validation.open_world import run_round


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--protocol", default="configs/open_world.yaml", help="the protocol YAML")
    p.add_argument("--work", default="build/open_world", help="renders and pipeline caches")
    p.add_argument("--out", default="reports/diagnosis_validation/open_world/round1", help="the round's tables")
    p.add_argument("--jobs", type=int, default=2, help="trials run in parallel processes")
    p.add_argument("--plan-only", action="store_true", help="run the controls, write the plan, stop")
    a = p.parse_args(argv)
    try:
        run_round(Path(a.protocol), Path(a.work), Path(a.out), jobs=a.jobs, plan_only=a.plan_only)
    except ConfigError as exc:
        print(f"validate_open_world: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
