#!/usr/bin/env python
"""Synthetic study (paper Section IV-A): Figures 3, 4 and 5 with the Cramer-Rao accuracy limit.

Runs the trials of configs/synthetic.yaml in parallel chunks (cached in
<out>/_work/, so an interrupted run resumes where it stopped), then writes to
<out>: fig3/4/5 .pdf and .png, trials.csv (or trials.csv.gz above 20 MB),
summary.csv, claims.csv, timing.csv and run.json; prints the claims, the ratio
of RS + refinement's medians to the bound, the total time and the time per
trial per method.

  make synthetic          # full study -> reports/synthetic/
  make synthetic-quick    # a few trials per point -> build/synthetic_quick/
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import pandas as pd  # noqa: E402
import yaml  # noqa: E402

from rspose.study import METHOD_LABELS  # noqa: E402
from rspose.study.claims import check_claims  # noqa: E402
from rspose.study.config import FIGURES, ConfigError, load_config, run_key  # noqa: E402
from rspose.study.plots import plot_figure  # noqa: E402
from rspose.study.protocol import sweep_points  # noqa: E402
from rspose.study.runner import collect_trials, complete_rounds, plan_chunks, run_chunks  # noqa: E402
from rspose.study.summary import summarize, timing_table  # noqa: E402

MAX_CSV_BYTES = 20 * 1024 * 1024


def write_trials(trials: pd.DataFrame, out: Path) -> Path:
    """trials.csv, or trials.csv.gz when the plain file would exceed 20 MB (the other one is removed)."""
    plain, gz = out / "trials.csv", out / "trials.csv.gz"
    trials.to_csv(plain, index=False, float_format="%.6g")
    if plain.stat().st_size > MAX_CSV_BYTES:
        trials.to_csv(gz, index=False, float_format="%.6g", compression={"method": "gzip", "mtime": 0})
        plain.unlink()
        return gz
    gz.unlink(missing_ok=True)
    return plain


def print_ratio_table(summary: pd.DataFrame) -> None:
    d = summary[summary["method"] == "rs_refined"]
    print("\nRS + refinement: median error / accuracy limit (rotation, translation)")
    for fig in FIGURES:
        df = d[d["figure"] == fig]
        if df.empty:
            continue
        print(f"  {fig} ({df['sweep_param'].iloc[0]}):")
        for st, g in df.groupby("setting", sort=False):
            cells = "  ".join(f"{v:g}:{r:.2f}/{t:.2f}" if pd.notna(r) else f"{v:g}:-"
                              for v, r, t in zip(g["sweep_value"], g["ratio_rot"], g["ratio_trans"]))
            print(f"    {st:20s} {cells}")


def diagnose(cfg: dict, out: Path, n: int) -> int:
    """Known-w bound (Fig. 3 at 6 m/s, Fig. 4 at 1 px); inlier re-selection for RS + refinement (Fig. 5)
    and GS + refinement (Fig. 3 at 6, 12 m/s; Fig. 4 at 0, 1, 2 px)."""
    from rspose.study.diagnostics import known_w_bound, reselect_refinement

    t0 = time.perf_counter()
    d = pd.concat([known_w_bound(cfg, "fig3", [6.0], n), known_w_bound(cfg, "fig4", [1.0], n),
                   reselect_refinement(cfg, [0.55, 1.1, 2.2, 3.3], n),
                   reselect_refinement(cfg, [6.0, 12.0], n, figure="fig3", method="gs"),
                   reselect_refinement(cfg, [0.0, 1.0, 2.0], n, figure="fig4", method="gs")], ignore_index=True)
    out.mkdir(parents=True, exist_ok=True)
    d.to_csv(out / "diagnostics.csv", index=False, float_format="%.6g")
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(d.drop(columns=["diagnostic"]).to_string(index=False))
    print(f"diagnostics ({n} trials per point) in {time.perf_counter() - t0:.1f} s -> {out / 'diagnostics.csv'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="configs/synthetic.yaml")
    ap.add_argument("--quick", action="store_true", help="apply the config's `quick` overrides (a few trials)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2; 1 = serial)")
    ap.add_argument("--out", default=None, help="output folder (default reports/synthetic, quick: build/synthetic_quick)")
    ap.add_argument("--work", default=None, help="chunk cache (default <out>/_work)")
    ap.add_argument("--trials", type=int, default=None, help="override the trials per sweep point")
    ap.add_argument("--allow-partial", action="store_true",
                    help="report from the chunks that exist without running the missing ones")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--diagnose", type=int, default=0, metavar="N",
                    help="only run the diagnostics (rspose.study.diagnostics) on N trials per point "
                         "-> <out>/diagnostics.csv")
    ap.add_argument("--print-config", action="store_true",
                    help="print the effective configuration (defaults of rspose.study.config + the file) and exit")
    args = ap.parse_args(argv)

    try:
        cfg = load_config(args.config, quick=args.quick)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.print_config:
        print(yaml.safe_dump(cfg, sort_keys=False, default_flow_style=None), end="")
        return 0
    if args.trials is not None:
        cfg["trials"] = int(args.trials)
    out = Path(args.out or ("build/synthetic_quick" if args.quick else "reports/synthetic"))
    if args.diagnose:
        return diagnose(cfg, out, args.diagnose)
    work = Path(args.work) if args.work else out / "_work"
    out.mkdir(parents=True, exist_ok=True)
    n_points = len(sweep_points(cfg))
    load0 = os.getloadavg()
    print(f"synthetic study: {n_points} sweep points x {cfg['trials']} trials, {args.workers} workers, "
          f"work dir {work / run_key(cfg)}, load average {load0[0]:.2f}")

    t0 = time.perf_counter()
    if args.allow_partial:
        stats = {"chunks": plan_chunks(cfg, work), "computed": 0, "computed_trials": 0, "compute_s": 0.0,
                 "wall_s": 0.0}
    else:
        try:
            stats = run_chunks(cfg, work, workers=args.workers, progress=not args.no_progress)
        except KeyboardInterrupt:
            print("\ninterrupted: finished chunks are kept; rerun the same command to resume", file=sys.stderr)
            return 130
    run_wall = time.perf_counter() - t0

    trials = collect_trials(stats["chunks"], allow_partial=args.allow_partial)
    summary = summarize(trials)
    claims = check_claims(summary, cfg["claims"])
    trials_path = write_trials(trials, out)
    summary.to_csv(out / "summary.csv", index=False, float_format="%.6g")
    claims.to_csv(out / "claims.csv", index=False)
    for fig in FIGURES:
        plot_figure(summary, fig, out / fig)
    timing = timing_table(trials)
    timing.to_csv(out / "timing.csv", float_format="%.4g")
    n_done = int(trials[["figure", "setting", "sweep_value", "trial"]].drop_duplicates().shape[0])
    used = complete_rounds(stats["chunks"]) if args.allow_partial else stats["chunks"]
    mtimes = [c.path.stat().st_mtime for c in used if c.path.exists()]
    total = time.perf_counter() - t0
    load1 = os.getloadavg()
    run = {
        "run_key": run_key(cfg), "trials_per_point": int(cfg["trials"]), "sweep_points": n_points,
        "trials_reported": n_done, "trials_computed_this_run": int(stats["computed_trials"]),
        "workers": args.workers, "cpu_count": os.cpu_count(), "wall_s_this_run": round(total, 1),
        "wall_s_computing": round(run_wall, 1), "chunk_compute_s_this_run": round(stats["compute_s"], 1),
        "load_average_start": [round(x, 2) for x in load0], "load_average_end": [round(x, 2) for x in load1],
        "partial": bool(args.allow_partial), "trials_per_point_reported": n_done // n_points,
        # Span between the first and the last chunk file written (the compute wall time of a resumed or
        # interrupted run, up to the duration of the first chunk).
        "chunk_files_span_s": round(max(mtimes) - min(mtimes), 1) if mtimes else None,
    }
    (out / "run.json").write_text(json.dumps(run, indent=2) + "\n")

    print("\nClaims (paper Section IV-A):")
    for r in claims.itertuples():
        print(f"  {r.status:4s}  {r.claim}\n        {r.evidence}")
    print_ratio_table(summary)
    print("\nTime per trial per method (single core, ms):")
    for m, r in timing.iterrows():
        print(f"  {METHOD_LABELS[m]:22s} mean {r.mean_ms:7.2f}  median {r.median_ms:7.2f}  p95 {r.p95_ms:7.2f}  (n={int(r.n)})")
    if stats["computed_trials"]:
        per = run_wall * args.workers / stats["computed_trials"]
        print(f"\ncomputed {stats['computed_trials']} trials in {run_wall:.1f} s wall with {args.workers} workers "
              f"({1e3 * per:.1f} ms per trial per worker, all methods + bound + simulation)")
    if args.allow_partial:
        print(f"partial report: {n_done // n_points} of {cfg['trials']} trials per point (complete rounds); "
              f"chunk files written over {run['chunk_files_span_s']} s")
    print(f"total time {total:.1f} s (load average {load0[0]:.2f} -> {load1[0]:.2f}); outputs in {out}/ "
          f"({trials_path.name}, summary.csv, claims.csv, fig3-5.pdf/png, timing.csv, run.json)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
