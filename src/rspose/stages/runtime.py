"""Running one cached stage: cache check, atomic output, time and peak memory.

Contract
--------
:func:`run_cached` computes the stage key from (stage, schema, config,
inputs). If ``out_dir`` already holds a valid output with that key and
``overwrite`` is false, it logs ``[stage] cached`` and returns. Otherwise it
calls ``body(tmp_dir)`` which writes the stage's files into ``tmp_dir`` and
may return a JSON-able summary (stored as ``summary.json`` with the top-level ``"schema"`` of
:func:`.artifacts.schema_id`); the directory is then published atomically (see :mod:`.cache`),
its manifest naming the manifest's own schema (``"schema"``), the stage's :data:`.artifacts.SCHEMA`
(``"stage_schema"``) and every file's schema id. It always logs (INFO, logger ``rspose.stages``,
:mod:`.logs`) the stage's wall time and the peak resident memory of this process and of its
finished child processes; at DEBUG also the key, config, inputs and every file written.

:func:`expected_key` is the key a stage's output has when it and every upstream stage ran with a
given configuration on a given dataset (the keys chain); :func:`require_inputs` checks a stage's
inputs against it, for running one stage on its own.
"""

from __future__ import annotations

import json
import logging
import resource
import time
from pathlib import Path
from typing import Any, Callable

from .artifacts import SUMMARY_JSON, schema_id
from .cache import MANIFEST, _normalise, is_valid, read_manifest, stage_key, stage_output


_log = logging.getLogger("rspose.stages")


def log(msg: str) -> None:
    """A stage line at INFO (shown by default, hidden by ``-q``; :mod:`.logs`)."""
    _log.info(msg)


def peak_rss_mib() -> tuple[float, float]:
    """(this process, largest finished child) peak resident set size in MiB (Linux: ru_maxrss in KiB)."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return own, children


def run_cached(
    stage: str,
    schema: int,
    out_dir: Path,
    config: Any,
    inputs: dict[str, str],
    body: Callable[[Path], dict | None],
    overwrite: bool = False,
    keep_unlisted: bool = False,
) -> Path:
    out_dir = Path(out_dir)
    key = stage_key(stage, schema, config, inputs)
    _log.debug(f"[{stage}] key {key}; schema {schema}; config {json.dumps(_normalise(config), sort_keys=True)}; "
               f"inputs {json.dumps(inputs, sort_keys=True)}")
    if not overwrite and is_valid(out_dir, key):
        log(f"[{stage}] cached: {out_dir}")
        return out_dir
    old = read_manifest(out_dir)
    if overwrite:
        reason = "forced"
    elif old is None:
        reason = "no complete output"
    elif old.get("key") != key:
        reason = "config or inputs changed"
    else:
        reason = "output files changed"
    log(f"[{stage}] running ({reason}) -> {out_dir}")
    t0 = time.perf_counter()
    record = {"schema": schema_id(None, MANIFEST), "stage_schema": schema, "config": config, "inputs": inputs}
    with stage_output(out_dir, stage, key, record, keep_unlisted, schema_of=lambda rel: schema_id(stage, rel)) as tmp:
        summary = body(tmp)
        if summary is not None:
            if "schema" in summary:
                raise ValueError(f"{stage}: a stage summary must not have its own 'schema' key")
            with open(tmp / SUMMARY_JSON, "w") as f:
                json.dump(_normalise({"schema": schema_id(stage, SUMMARY_JSON), **summary}), f, indent=1,
                          sort_keys=True, allow_nan=True)
    dt = time.perf_counter() - t0
    if _log.isEnabledFor(logging.DEBUG):
        for rel, meta in (read_manifest(out_dir) or {}).get("files", {}).items():
            _log.debug(f"[{stage}] wrote {rel} ({meta['size']} bytes, {meta.get('schema', 'no schema')})")
    own, children = peak_rss_mib()
    log(f"[{stage}] done in {dt:.1f} s; peak memory {own:.0f} MiB (this process), {children:.0f} MiB (largest worker)")
    return out_dir


def read_summary(out_dir: Path) -> dict:
    p = Path(out_dir) / SUMMARY_JSON
    return json.loads(p.read_text()) if p.exists() else {}


def expected_key(stage: str, cfg, dataset_hash: str) -> str:
    """The cache key stage ``stage`` has when it and its upstream stages ran with ``cfg`` on the dataset."""
    from .artifacts import INPUTS, SCHEMA
    from .config import stage_config

    inputs = {"dataset": dataset_hash, **{u: expected_key(u, cfg, dataset_hash) for u in INPUTS[stage]}}
    return stage_key(stage, SCHEMA[stage], stage_config(cfg, stage), inputs)


def require_inputs(stage: str, cfg, ds, dirs: dict[str, Path], make_args: str = "") -> None:
    """Raise :class:`~.cache.CacheError` (one line naming the ``make`` target to run) unless every input
    stage of ``stage`` has a complete output in ``dirs`` made with ``cfg`` from the dataset ``ds``."""
    from .artifacts import INPUTS
    from .cache import CacheError

    for u in INPUTS[stage]:
        m = read_manifest(dirs[u])
        if m is None or not is_valid(dirs[u], verify_hashes=False):
            raise CacheError(f"{stage}: input stage {u!r} has no complete output in {dirs[u]}; "
                             f"run `make {u}{make_args}` first")
        if m["key"] != expected_key(u, cfg, ds.hash()):
            raise CacheError(f"{stage}: input stage {u!r} in {dirs[u]} is stale (another configuration or "
                             f"dataset); run `make {u}{make_args}` first")
