"""Sim-to-real diagnosis of one dataset (``make diagnose DATASET=...``).

Runs the pipeline up to ``evaluate`` if needed (cached stages are reused),
then :func:`rspose.diagnosis.diagnose.diagnose_run`, and writes
``reports/<name>/diagnosis.json`` and ``diagnosis.pdf``. Reads only the
dataset folder and the pipeline's outputs.
"""

from __future__ import annotations

import time
from pathlib import Path

import yaml

from pipeline._common import parser
from pipeline.run import run_pipeline
from rspose.dataset import load_dataset
from rspose.diagnosis.diagnose import DEFAULTS, diagnose_run
from rspose.diagnosis.report import verdict_text, write_json, write_pdf
from rspose.diagnosis.rundata import load_run
from rspose.stages.config import PipelineConfig, load_config, to_dict
from rspose.stages.executor import make_executor
from rspose.stages.runtime import peak_rss_mib


def main(cfg: PipelineConfig, dataset: str | Path, diag_cfg: dict | None = None, build_root: str | Path = "build",
         reports_root: str | Path = "reports", executor=None, quiet: bool = False) -> Path:
    """Diagnose ``dataset``; returns the path of ``diagnosis.json``."""
    t0 = time.perf_counter()
    dirs = run_pipeline(cfg, dataset, build_root, reports_root, until="evaluate", executor=executor)
    ds = load_dataset(dataset)
    run = load_run(ds, dirs, cfg.localize.options())
    say = (lambda m: None) if quiet else (lambda m: print(f"[diagnose] {m} ({time.perf_counter() - t0:.0f} s)", flush=True))
    diag = diagnose_run(run, diag_cfg, map_cfg=to_dict(cfg.map.triangulation), progress=say)
    out = Path(reports_root) / ds.name
    out.mkdir(parents=True, exist_ok=True)
    js = write_json(diag.report, out / "diagnosis.json")
    write_pdf(diag, out / "diagnosis.pdf")
    if not quiet:
        print(verdict_text(diag.report))
        rss, _ = peak_rss_mib()
        print(f"[diagnose] done in {time.perf_counter() - t0:.1f} s; peak memory {rss:.0f} MiB -> {js}")
    return js


def cli(argv: list[str] | None = None) -> Path:
    p = parser("diagnose", __doc__.splitlines()[0])
    p.add_argument("--diagnosis-config", default="configs/diagnosis.yaml", help="diagnosis YAML")
    args = p.parse_args(argv)
    cfg = load_config(args.config, args.overrides)
    dcfg = dict(DEFAULTS)
    if args.diagnosis_config and Path(args.diagnosis_config).exists():
        dcfg.update(yaml.safe_load(Path(args.diagnosis_config).read_text()) or {})
    ex = make_executor(args.workers, args.scheduler, quiet=args.quiet)
    try:
        return main(cfg, args.dataset, dcfg, args.build, args.reports, ex, args.quiet)
    finally:
        ex.close()


if __name__ == "__main__":
    cli()
