"""Command-line plumbing shared by the stage scripts (argument parsing, stage folders).

Every stage CLI accepts ``--dataset`` (an ``rspose-dataset/1`` folder),
``--config`` (default ``configs/pipeline.yaml``), ``--set section.key=value``
(repeatable), ``--build`` (default ``build``), ``--reports`` (default
``reports``), ``--workers`` (default 2), ``--scheduler tcp://host:port``
(Dask) and ``--force`` (rerun this stage even if its cached output is valid;
upstream stages are still reused when fresh). Upstream stages that are
missing or stale are run first.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from rspose.stages.config import load_config
from rspose.stages.executor import make_executor

REPO_ROOT = str(Path(__file__).resolve().parents[1])  # Dask workers import the stage functions from here


def parser(stage: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python -m pipeline.{stage}", description=description,
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--dataset", required=True, help="rspose-dataset/1 folder (read only)")
    p.add_argument("--config", default=None, help="pipeline YAML (default: configs/pipeline.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value (YAML syntax), repeatable")
    p.add_argument("--build", default="build", help="root of the stage caches: <build>/<name>/<stage>/")
    p.add_argument("--reports", default="reports", help="root of the reports: <reports>/<name>/")
    p.add_argument("--workers", type=int, default=int(os.environ.get("WORKERS", 2) or 2),
                   help="local worker processes for per-frame work (1: in this process)")
    p.add_argument("--scheduler", default=os.environ.get("SCHEDULER") or None,
                   help="Dask scheduler address tcp://host:port (overrides --workers)")
    p.add_argument("--force", action="store_true", help="rerun this stage even if cached")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def run_cli(stage: str, description: str, argv: list[str] | None = None) -> Path:
    from pipeline.run import run_pipeline

    args = parser(stage, description).parse_args(argv)
    cfg = load_config(args.config, args.overrides)
    ex = make_executor(args.workers, args.scheduler, quiet=args.quiet, sys_paths=[REPO_ROOT])
    try:
        dirs = run_pipeline(cfg, args.dataset, build_root=args.build, reports_root=args.reports,
                            until=stage, force={stage} if args.force else set(), executor=ex)
    finally:
        ex.close()
    print(dirs[stage])
    return dirs[stage]
