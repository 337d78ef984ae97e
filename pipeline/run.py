"""Run the pipeline up to a stage, reusing every fresh cached stage (the only module importing the stages).

``run_pipeline(cfg, dataset, build_root, reports_root, until, force, executor)`` returns
``{stage: output dir}`` for the stages run or reused, in order; stages named in ``force`` are rerun
even when their cache is valid. Every stage is ``main(cfg, dataset, *input_dirs, out_dir, overwrite,
executor)`` with its input folders in the order of :data:`rspose.stages.artifacts.INPUTS`. Folders:
:func:`rspose.stages.artifacts.stage_dirs`. The dataset folder is only read.

CLI: ``python -m pipeline.run --dataset FOLDER`` runs every stage (as ``make all`` does); its options
are every stage's (:mod:`pipeline._common`, ``-v`` / ``-q`` among them).
"""

from __future__ import annotations

from pathlib import Path

from rspose.stages import context
from rspose.stages.artifacts import INPUTS, STAGES, stage_dirs
from rspose.stages.config import PipelineConfig
from rspose.stages.executor import SerialExecutor

from . import evaluate, features, localize, match, report
from . import map as map_stage

MODULES = {"features": features, "map": map_stage, "match": match, "localize": localize, "evaluate": evaluate,
           "report": report}

__all__ = ["run_pipeline", "run_stage", "stage_dirs", "MODULES"]


def run_stage(stage: str, cfg: PipelineConfig, dataset: str | Path, dirs: dict[str, Path], overwrite: bool = False,
              executor=None) -> Path:
    """Run (or reuse) one stage whose inputs are complete in ``dirs``; returns its folder."""
    ds = context.dataset(dataset)
    inputs = [dirs[u] for u in INPUTS[stage]]
    return MODULES[stage].main(cfg, str(ds.root), *inputs, dirs[stage], overwrite, executor or SerialExecutor())


def run_pipeline(cfg: PipelineConfig, dataset: str | Path, build_root: str | Path = "build",
                 reports_root: str | Path = "reports", until: str = "report", force: set[str] | None = None,
                 executor=None, name: str | None = None) -> dict[str, Path]:
    """Run (or reuse) the stages up to ``until``; ``name`` names the folders (default: the dataset's)."""
    if until not in STAGES:
        raise ValueError(f"unknown stage {until!r}; stages: {STAGES}")
    if not isinstance(cfg, PipelineConfig):
        raise TypeError(f"run_pipeline needs a PipelineConfig (rspose.stages.config.load_config), got {type(cfg).__name__}")
    force = set(force or ())
    ex = executor or SerialExecutor()
    ds = context.dataset(dataset)
    d = stage_dirs(name or ds.name, build_root, reports_root)
    out: dict[str, Path] = {}
    for s in STAGES:
        out[s] = run_stage(s, cfg, ds.root, d, s in force, ex)
        if s == until:
            break
    return out


def cli(argv: list[str] | None = None) -> Path:
    from rspose.stages.entry import guarded

    return guarded(lambda: _cli(argv))


def _cli(argv: list[str] | None) -> Path:
    from pipeline._common import checked_run, executor, parse, say_result

    args, cfg = parse("run", "Run the whole pipeline (features, map, match, localize, evaluate, report).", argv)
    _, name = checked_run(args)
    ex = executor(args)
    try:
        out = run_pipeline(cfg, args.dataset, args.build, args.reports, force=set(STAGES) if args.force else set(),
                           executor=ex, name=name)["report"]
    finally:
        ex.close()
    say_result(args, out)
    return out


if __name__ == "__main__":
    cli()
