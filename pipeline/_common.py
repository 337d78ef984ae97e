"""Command-line plumbing shared by the stage scripts (argument parsing, one stage from the cache).

Every stage CLI accepts ``--dataset`` (an ``rspose-dataset/1`` folder), ``--config`` (default
``configs/pipeline.yaml``), ``--set section.key=value`` (repeatable), ``--build`` (default
``build``), ``--reports`` (default ``reports``), ``--workers`` (default 2), ``--scheduler
tcp://host:port`` (Dask), ``--force`` (rerun this stage even if its cached output is valid),
``-v/--verbose`` (debug detail), ``-q/--quiet`` (nothing but warnings and errors: no progress bars,
no stage lines, no output path) and ``--no-progress`` (the messages without progress bars); the
messages go through :mod:`logging` (:mod:`rspose.stages.logs`; logger ``pipeline`` here).
``python -m pipeline.<stage>`` runs that one stage; its inputs must be complete and fresh in the
cache (else a one-line error names the ``make <upstream>`` to run; the Make targets chain them).
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path
from typing import Callable

from rspose.stages.artifacts import INPUTS, stage_dirs
from rspose.stages.config import load_config
from rspose.stages.entry import checked_dataset, claim_build_folder, guarded
from rspose.stages import logs
from rspose.stages.executor import make_executor
from rspose.stages.runtime import require_inputs

REPO_ROOT = str(Path(__file__).resolve().parents[1])  # Dask workers import the stage functions from here
log = logging.getLogger("pipeline")


def parser(stage: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python -m pipeline.{stage}", description=description,
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--dataset", required=True, help="rspose-dataset/1 folder (read only)")
    p.add_argument("--name", default=None,
                   help="name of the run's build and report folders (default: the dataset's name)")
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
    add_verbosity(p)
    return p


def add_verbosity(p: argparse.ArgumentParser) -> None:
    """``-v/--verbose``, ``-q/--quiet`` and ``--no-progress`` (every pipeline CLI has them)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("-v", "--verbose", action="store_true", help="also debug detail (keys, inputs, files written)")
    g.add_argument("-q", "--quiet", action="store_true",
                   help="only warnings and errors: no progress bars, no stage lines, no output path")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (messages as usual)")


def configure_logging(args) -> int:
    """Set up :mod:`logging` for the flags of :func:`add_verbosity`; returns the verbosity."""
    level = logs.verbosity(args.verbose, args.quiet)
    logs.configure(level)
    return level


def parse(stage: str, description: str, argv: list[str] | None = None):
    """(arguments, :class:`~rspose.stages.config.PipelineConfig`); a bad configuration raises
    :class:`~rspose.config.ConfigError` (run inside :func:`rspose.stages.entry.guarded`)."""
    args = parser(stage, description).parse_args(argv)
    configure_logging(args)
    log.debug(f"{stage}: arguments {vars(args)}")
    return args, load_config(args.config, args.overrides)


def checked_run(args) -> tuple:
    """(dataset, run name) after the dataset's full check and the claim of its build folder."""
    ds = checked_dataset(args.dataset)
    name = args.name or ds.name
    claim_build_folder(Path(args.build) / name, ds.root)
    return ds, name


def progress_off(args) -> bool:
    return args.no_progress or logs.progress_off(logs.verbosity(args.verbose, args.quiet))


def executor(args):
    return make_executor(args.workers, args.scheduler, quiet=progress_off(args), sys_paths=[REPO_ROOT])


def say_result(args, path: Path) -> None:
    """The CLI's result (the output folder) on stdout, unless ``-q``."""
    if not args.quiet:
        print(path, flush=True)


def run_cli(stage: str, description: str, main: Callable, argv: list[str] | None = None) -> Path:
    """CLI of one stage: ``main(cfg, dataset, *input_dirs, out_dir, overwrite, executor)``, its inputs
    checked in the cache first."""
    return guarded(lambda: _run_one(stage, description, main, argv))


def _run_one(stage: str, description: str, main: Callable, argv: list[str] | None) -> Path:
    args, cfg = parse(stage, description, argv)
    ds, name = checked_run(args)
    dirs = stage_dirs(name, args.build, args.reports)
    make_args = f" DATASET={args.dataset}" + (f" CONFIG={args.config}" if args.config else "")
    if args.name:
        make_args += f" NAME={args.name}"
    if args.overrides:
        make_args += ' SET="' + " ".join(args.overrides) + '"'
    require_inputs(stage, cfg, ds, dirs, make_args)
    log.debug(f"{stage}: inputs {[str(dirs[u]) for u in INPUTS[stage]]} -> {dirs[stage]}")
    ex = executor(args)
    try:
        out = main(cfg, str(ds.root), *[dirs[u] for u in INPUTS[stage]], dirs[stage], args.force, ex)
    finally:
        ex.close()
    say_result(args, out)
    return out
