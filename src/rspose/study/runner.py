"""Parallel, resumable execution of the study in chunks.

A chunk is ``block_size`` consecutive trials of one sweep point; its rows are
written to ``<work>/<run_key>/<figure>/<setting>/v<value_index>_t<start>-<stop>.csv``
(atomically: a temporary file renamed into place), so an interrupted run
continues with the chunks that have no file. Chunks are scheduled block-major
(the first block of every sweep point, then the second, ...) so that a partial
run covers every point with the same number of trials.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from .config import run_key
from .protocol import TRIAL_COLUMNS, SweepPoint, run_trial, sweep_points


@dataclass(frozen=True)
class Chunk:
    point: SweepPoint
    start: int
    stop: int
    path: Path

    @property
    def n_trials(self) -> int:
        return self.stop - self.start


def plan_chunks(cfg: dict[str, Any], work_dir: Path) -> list[Chunk]:
    """Every chunk of ``cfg['trials']`` trials per sweep point, block-major."""
    root = Path(work_dir) / run_key(cfg)
    n, b = int(cfg["trials"]), int(cfg["block_size"])
    points = sweep_points(cfg)
    chunks = []
    for start in range(0, n, b):
        stop = min(start + b, n)
        for p in points:
            # A full block is named by its full range, so a longer run reuses it.
            name = f"v{p.value_index:02d}_t{start:05d}-{start + b:05d}.csv"
            chunks.append(Chunk(p, start, stop, root / p.figure / p.setting / name))
    return chunks


def _run_chunk(cfg: dict[str, Any], chunk: Chunk) -> tuple[Chunk, float]:
    """Compute the chunk's trials and write its CSV; returns (chunk, seconds)."""
    t0 = time.perf_counter()
    rows = []
    for trial in range(chunk.start, chunk.stop):
        rows.extend(run_trial(cfg, chunk.point, trial))
    chunk.path.parent.mkdir(parents=True, exist_ok=True)
    tmp = chunk.path.with_suffix(f".tmp{os.getpid()}")
    pd.DataFrame(rows, columns=TRIAL_COLUMNS).to_csv(tmp, index=False, float_format="%.10g")
    os.replace(tmp, chunk.path)
    return chunk, time.perf_counter() - t0


def _complete(chunk: Chunk) -> bool:
    """A chunk file exists and holds all its trials (a partial last block is rerun)."""
    if not chunk.path.exists():
        return False
    trials = pd.read_csv(chunk.path, usecols=["trial"])["trial"]
    return trials.nunique() >= chunk.n_trials


def _init_worker() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def run_chunks(cfg: dict[str, Any], work_dir: Path, workers: int = 2, progress: bool = True) -> dict[str, Any]:
    """Run the missing chunks with ``workers`` processes (1 = in this process).

    Returns ``{"chunks": [...all], "computed": n, "compute_s": sum of chunk seconds, "wall_s": s}``.
    """
    from tqdm import tqdm

    chunks = plan_chunks(cfg, work_dir)
    todo = [c for c in chunks if not _complete(c)]
    n_trials = sum(c.n_trials for c in todo)
    t0 = time.perf_counter()
    compute = 0.0
    bar = tqdm(total=n_trials, unit="trial", disable=not progress, smoothing=0.05,
               desc=f"synthetic ({len(chunks) - len(todo)}/{len(chunks)} chunks cached)")
    try:
        if workers <= 1 or len(todo) <= 1:
            for c in todo:
                _, dt = _run_chunk(cfg, c)
                compute += dt
                bar.update(c.n_trials)
        else:
            with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker) as ex:
                pending = set()
                queue = list(reversed(todo))
                # Keep a bounded number of chunks in flight, so an interrupt loses little.
                while queue or pending:
                    while queue and len(pending) < 2 * workers:
                        pending.add(ex.submit(_run_chunk, cfg, queue.pop()))
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in done:
                        c, dt = f.result()
                        compute += dt
                        bar.update(c.n_trials)
    finally:
        bar.close()
    return {"chunks": chunks, "computed": len(todo), "computed_trials": n_trials, "compute_s": compute,
            "wall_s": time.perf_counter() - t0}


def complete_rounds(chunks: list[Chunk]) -> list[Chunk]:
    """The chunks of the leading blocks that exist for every sweep point (a partial run's usable part)."""
    by_start: dict[int, list[Chunk]] = {}
    for c in chunks:
        by_start.setdefault(c.start, []).append(c)
    out = []
    for start in sorted(by_start):
        if not all(c.path.exists() for c in by_start[start]):
            break
        out.extend(by_start[start])
    return out


def collect_trials(chunks: list[Chunk], allow_partial: bool = False) -> pd.DataFrame:
    """Concatenate the chunk files (only the trials of the plan).

    Missing chunks raise, unless ``allow_partial``: then only the leading blocks
    complete for every sweep point are used (:func:`complete_rounds`), so every
    point has the same number of trials.
    """
    if allow_partial:
        chunks = complete_rounds(chunks)
    frames, missing = [], []
    for c in chunks:
        if not c.path.exists():
            missing.append(c)
            continue
        df = pd.read_csv(c.path)
        frames.append(df[(df["trial"] >= c.start) & (df["trial"] < c.stop)])
    if missing and not allow_partial:
        raise FileNotFoundError(f"{len(missing)} of {len(chunks)} chunks missing (first: {missing[0].path})")
    if not frames:
        raise FileNotFoundError("no chunk results found")
    return pd.concat(frames, ignore_index=True)
