"""The diagnosis's one access to the pipeline and its configuration.

Everything the diagnosis and its validation take from the pipeline goes through these functions:
loading the pipeline configuration, running the stages up to ``evaluate`` (cached stages are
reused), and reading the run back with the localizer and triangulation settings it ran with.
"""

from __future__ import annotations

from pathlib import Path

from ..config import to_dict
from ..stages.config import PipelineConfig
from .rundata import RunData, load_run


def load_pipeline_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()):
    """The pipeline configuration (``configs/pipeline.yaml`` when ``path`` is None) with overrides."""
    from ..stages.config import load_config

    return load_config(path, tuple(overrides))


def validation_pipeline_config():
    """The pipeline configuration of the diagnosis's own rendered runs (validation trials): the
    defaults with ``localize.methods`` the methods the diagnosis reads (:data:`.rundata.METHODS`, the
    paper's three), so methods added to the pipeline do not change or slow its validation rounds."""
    from .rundata import METHODS

    return load_pipeline_config(None, (f"localize.methods=[{', '.join(METHODS)}]",))


def localizer_config(cfg: PipelineConfig) -> dict:
    """The localizer options of a pipeline configuration (its ``min_matches`` included), as a dict."""
    return to_dict(cfg.localize.options())


def triangulation_config(cfg: PipelineConfig) -> dict:
    """The map's triangulation settings of a pipeline configuration (the twin's map uses them)."""
    return to_dict(cfg.map.triangulation)


def run_until_evaluate(cfg, dataset: str | Path, build_root: str | Path, reports_root: str | Path,
                       executor=None, name: str | None = None) -> dict:
    """Run (or reuse from the cache) the pipeline stages up to ``evaluate``; their output folders."""
    from pipeline.run import run_pipeline

    return run_pipeline(cfg, dataset, build_root, reports_root, until="evaluate", executor=executor, name=name)


def pipeline_run(cfg, dataset: str | Path, build_root: str | Path, reports_root: str | Path,
                 executor=None, name: str | None = None) -> tuple[RunData, dict]:
    """The pipeline's run of ``dataset`` (folders named ``name``, default the dataset's) as
    :class:`RunData` and its triangulation settings."""
    from ..dataset import load_dataset

    dirs = run_until_evaluate(cfg, dataset, build_root, reports_root, executor, name)
    return load_run(load_dataset(dataset), dirs, localizer_config(cfg)), triangulation_config(cfg)
