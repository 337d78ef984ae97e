#!/usr/bin/env python
"""Time every pipeline stage on one dataset, from scratch, and print a table.

Usage: ``python scripts/bench_pipeline.py --dataset FOLDER [--workers 2] [--build DIR]``.
Uses a fresh temporary build folder unless ``--build`` is given (then cached
stages are reused and show as ~0 s). Prints seconds per stage, per-frame
localisation time per method, and the peak memory.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from pipeline import STAGES  # noqa: E402
from pipeline.run import run_pipeline  # noqa: E402
from rspose.stages.artifacts import read_results  # noqa: E402
from rspose.stages.config import load_config  # noqa: E402
from rspose.stages.executor import make_executor  # noqa: E402
from rspose.stages.logs import configure as configure_logging  # noqa: E402
from rspose.stages.runtime import peak_rss_mib  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", required=True)
    p.add_argument("--config", default=None)
    p.add_argument("--set", dest="overrides", action="append", default=[])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--scheduler", default=None)
    p.add_argument("--build", default=None, help="build root (default: a fresh temporary folder)")
    a = p.parse_args(argv)
    configure_logging()  # the stage lines on stderr, as the stage CLIs print them
    cfg = load_config(a.config, a.overrides)
    ex = make_executor(a.workers, a.scheduler, quiet=True, sys_paths=[str(Path(__file__).resolve().parents[1])])
    with tempfile.TemporaryDirectory(prefix="rspose-bench-") as tmp:
        build = Path(a.build) if a.build else Path(tmp) / "build"
        reports = Path(tmp) / "reports"
        times = {}
        t_all = time.perf_counter()
        for s in STAGES:
            t0 = time.perf_counter()
            dirs = run_pipeline(cfg, a.dataset, build, reports, until=s, executor=ex)
            times[s] = time.perf_counter() - t0
        total = time.perf_counter() - t_all
        loc = read_results(dirs["localize"])
    ex.close()
    print(f"\npipeline on {a.dataset} with {a.workers} workers")
    print(f"{'stage':<10} {'seconds':>9}")
    for s in STAGES:
        print(f"{s:<10} {times[s]:9.1f}")
    print(f"{'total':<10} {total:9.1f}")
    ok = loc[loc.status == "ok"]
    per = ok.groupby("method").runtime_s.mean()
    print("localisation, mean seconds per query frame: " + ", ".join(f"{m} {v:.3f}" for m, v in per.items())
          + f"; all methods {per.sum():.3f}")
    own, child = peak_rss_mib()
    print(f"peak memory: {own:.0f} MiB (main process), {child:.0f} MiB (largest worker)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
