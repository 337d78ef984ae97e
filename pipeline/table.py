"""Table I over several datasets (paper Table I): ``reports/table_I.csv``, ``reports/table_I.pdf`` and
``reports/table_I.manifest.json`` (their schema ids and checksums, docs/outputs.md).

Runs (or reuses, if cached) the whole pipeline on each dataset, then
concatenates their ``reports/<name>/table_I.csv`` rows, in the order given.
Columns: :data:`rspose.stages.artifacts.TABLE_COLS`.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import pandas as pd

from rspose.stages import artifacts as art
from rspose.stages.config import PipelineConfig, load_config
from rspose.stages.entry import checked_dataset, claim_build_folder, guarded
from rspose.stages.executor import make_executor

from ._common import add_verbosity, configure_logging
from .run import run_pipeline


def main(cfg: PipelineConfig, datasets: list[str | Path], out_dir: str | Path = "reports", build_root: str | Path = "build",
         executor=None, quiet: bool = False) -> Path:
    """Write ``<out_dir>/table_I.csv``, ``.pdf`` and ``table_I.manifest.json`` for ``datasets``; returns the CSV path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    frames = []
    for d in datasets:
        dirs = run_pipeline(cfg, d, build_root=build_root, reports_root=out_dir, executor=executor)
        frames.append(art.read_table(dirs["report"] / art.TABLE_CSV))
    table = pd.concat(frames, ignore_index=True)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv = out_dir / art.TABLE_CSV
    tmp = csv.with_suffix(".csv.part")
    art.write_table(tmp, table)
    os.replace(tmp, csv)
    fig, ax = plt.subplots(figsize=(16.5, 1.0 + 0.42 * len(table)))   # A3 landscape width: every column legible
    ax.axis("off")
    shown = table.copy()
    for c in ("length_m", "median_dtheta_rad", "median_dt_m", "median_speed_err_kmh"):
        shown[c] = shown[c].map(lambda x: f"{x:.5g}")
    t = ax.table(cellText=shown.values, colLabels=[c.replace("_", " ") for c in shown.columns], loc="center")
    t.auto_set_font_size(False)
    t.set_fontsize(9)
    t.scale(1, 1.5)
    fig.savefig(out_dir / "table_I.pdf.part", format="pdf", bbox_inches="tight")
    plt.close(fig)
    os.replace(out_dir / "table_I.pdf.part", out_dir / "table_I.pdf")
    art.write_table_manifest(out_dir, [str(d) for d in datasets])
    if not quiet:
        print(table.to_string(index=False))
    return csv


def cli(argv: list[str] | None = None) -> Path:
    p = argparse.ArgumentParser(prog="python -m pipeline.table", description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--datasets", nargs="+", required=True, help="rspose-dataset/1 folders")
    p.add_argument("--config", default=None)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    p.add_argument("--build", default="build")
    p.add_argument("--reports", default="reports")
    p.add_argument("--workers", type=int, default=int(os.environ.get("WORKERS", 2) or 2))
    p.add_argument("--scheduler", default=os.environ.get("SCHEDULER") or None)
    add_verbosity(p)
    a = p.parse_args(argv)
    configure_logging(a)
    return guarded(lambda: _table(a))


def _table(a) -> Path:
    from ._common import REPO_ROOT, progress_off

    cfg = load_config(a.config, a.overrides)
    for folder in a.datasets:
        ds = checked_dataset(folder)
        claim_build_folder(Path(a.build) / ds.name, ds.root)
    ex = make_executor(a.workers, a.scheduler, quiet=progress_off(a), sys_paths=[REPO_ROOT])
    try:
        return main(cfg, a.datasets, a.reports, a.build, ex, quiet=a.quiet)
    finally:
        ex.close()


if __name__ == "__main__":
    cli()
