"""Run the pipeline up to a stage, reusing every fresh cached stage.

``run_pipeline(cfg, dataset, build_root, reports_root, until, force, executor)``
returns ``{stage: output dir}`` for the stages run or reused, in order;
stages named in ``force`` are rerun even when their cache is valid. Output
folders: ``<build_root>/<dataset name>/<stage>/`` and, for the report,
``<reports_root>/<dataset name>/``. The dataset folder is only read.

CLI: ``python -m pipeline.run --dataset FOLDER`` (= ``make all``).
"""

from __future__ import annotations

from pathlib import Path

from rspose.stages import context
from rspose.stages.executor import SerialExecutor

from . import STAGES


def stage_dirs(dataset_name: str, build_root: str | Path = "build", reports_root: str | Path = "reports") -> dict[str, Path]:
    b = Path(build_root) / dataset_name
    d = {s: b / s for s in STAGES}
    d["report"] = Path(reports_root) / dataset_name
    return d


def run_pipeline(cfg: dict, dataset: str | Path, build_root: str | Path = "build", reports_root: str | Path = "reports",
                 until: str = "report", force: set[str] | None = None, executor=None) -> dict[str, Path]:
    from . import evaluate, features, localize, match, report
    from . import map as map_stage

    if until not in STAGES:
        raise ValueError(f"unknown stage {until!r}; stages: {STAGES}")
    force = set(force or ())
    ex = executor or SerialExecutor()
    ds = context.dataset(dataset)
    root = str(ds.root)
    d = stage_dirs(ds.name, build_root, reports_root)
    out: dict[str, Path] = {}
    steps = {
        "features": lambda: features.main(cfg, root, d["features"], "features" in force, ex),
        "map": lambda: map_stage.main(cfg, root, d["features"], d["map"], "map" in force, ex),
        "match": lambda: match.main(cfg, root, d["features"], d["map"], d["match"], "match" in force, ex),
        "localize": lambda: localize.main(cfg, root, d["match"], d["localize"], "localize" in force, ex),
        "evaluate": lambda: evaluate.main(cfg, root, d["localize"], d["evaluate"], "evaluate" in force, ex),
        "report": lambda: report.main(cfg, root, d["map"], d["match"], d["localize"], d["evaluate"], d["report"],
                                      "report" in force),
    }
    for s in STAGES:
        out[s] = steps[s]()
        if s == until:
            break
    return out


if __name__ == "__main__":
    from pipeline._common import run_cli

    run_cli("report", "Run the whole pipeline (features, map, match, localize, evaluate, report).")
