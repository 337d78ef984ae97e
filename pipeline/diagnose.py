"""Sim-to-real diagnosis of one dataset (``make diagnose DATASET=...``).

Runs the pipeline up to ``evaluate`` if needed (cached stages are reused),
then :func:`rspose.diagnosis.diagnose.diagnose_run`, and writes
``reports/<name>/diagnosis.json`` (with a top-level ``"schema"``), ``diagnosis.pdf`` and
``corrected_dataset.yaml`` (the dataset's calibration with the named effects applied,
:mod:`rspose.diagnosis.corrected`). Reads only the
dataset folder and the pipeline's outputs. ``--set diagnosis.KEY=VALUE``
overrides one diagnosis key (checked like the file); every other ``--set``
goes to the pipeline.
"""

from __future__ import annotations

import time
from pathlib import Path

from pipeline._common import checked_run, configure_logging, parser, progress_off
from rspose.diagnosis.config import DiagnosisConfig, load_diagnosis_config
from rspose.diagnosis.corrected import write_corrected
from rspose.diagnosis.diagnose import diagnose_run
from rspose.diagnosis.pipeline_access import load_pipeline_config, pipeline_run
from rspose.diagnosis.report import verdict_text, write_json, write_pdf
from rspose.stages.artifacts import schema_id
from rspose.stages.entry import guarded
from rspose.stages.executor import make_executor
from rspose.stages.runtime import peak_rss_mib

DIAGNOSIS_PREFIX = "diagnosis."
DIAGNOSIS_JSON = "diagnosis.json"  # top-level "schema": rspose.diagnosis/<n> (artifacts.GENERAL_SCHEMA)


def main(cfg, dataset: str | Path, diag_cfg: DiagnosisConfig | None = None, build_root: str | Path = "build",
         reports_root: str | Path = "reports", executor=None, quiet: bool = False, name: str | None = None) -> Path:
    """Diagnose ``dataset`` (folders named ``name``, default the dataset's); returns the path of
    ``diagnosis.json``."""
    t0 = time.perf_counter()
    run, map_cfg = pipeline_run(cfg, dataset, build_root, reports_root, executor, name)
    say = (lambda m: None) if quiet else (lambda m: print(f"[diagnose] {m} ({time.perf_counter() - t0:.0f} s)", flush=True))
    diag = diagnose_run(run, diag_cfg, map_cfg=map_cfg, progress=say)
    out = Path(reports_root) / (name or run.dataset.name)
    out.mkdir(parents=True, exist_ok=True)
    js = write_json({"schema": schema_id(None, DIAGNOSIS_JSON), **diag.report}, out / DIAGNOSIS_JSON)
    write_pdf(diag, out / "diagnosis.pdf", run.dataset)
    write_corrected(diag.report, run.dataset, out)
    if not quiet:
        print(verdict_text(diag.report))
        rss, _ = peak_rss_mib()
        print(f"[diagnose] done in {time.perf_counter() - t0:.1f} s; peak memory {rss:.0f} MiB -> {js}")
    return js


def split_overrides(overrides: list[str]) -> tuple[list[str], list[str]]:
    """``(pipeline, diagnosis)`` overrides: ``diagnosis.KEY=VALUE`` ones lose their prefix."""
    diag = [o[len(DIAGNOSIS_PREFIX):] for o in overrides if o.startswith(DIAGNOSIS_PREFIX)]
    return [o for o in overrides if not o.startswith(DIAGNOSIS_PREFIX)], diag


def cli(argv: list[str] | None = None) -> Path:
    return guarded(lambda: _cli(argv))


def _cli(argv: list[str] | None) -> Path:
    p = parser("diagnose", __doc__.splitlines()[0])
    p.add_argument("--diagnosis-config", default="configs/diagnosis.yaml", help="diagnosis YAML (overrides only)")
    args = p.parse_args(argv)
    configure_logging(args)
    pipe_sets, diag_sets = split_overrides(args.overrides)
    dcfg = load_diagnosis_config(args.diagnosis_config, diag_sets)
    cfg = load_pipeline_config(args.config, pipe_sets)
    _, name = checked_run(args)
    ex = make_executor(args.workers, args.scheduler, quiet=progress_off(args))
    try:
        return main(cfg, args.dataset, dcfg, args.build, args.reports, ex, args.quiet, name)
    finally:
        ex.close()


if __name__ == "__main__":
    cli()
