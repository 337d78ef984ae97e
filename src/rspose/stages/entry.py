"""What every command-line entry point of the pipeline does before any work, and how it ends.

Contract
--------
* :func:`checked_dataset` runs the loader's full check (every image decoded, of the declared size)
  and the pipeline's own requirements (>= 2 map frames, i.e. even ``frame_id``, and >= 1 query
  frame, odd) and returns the :class:`~rspose.dataset.Dataset`; a problem is a
  :class:`~rspose.dataset.DatasetError`.
* :func:`claim_build_folder` records in ``<build>/<name>/dataset_source.json`` which dataset folder
  the outputs under that name are made from; a run from another folder under the same name raises
  :class:`SourceConflict` naming both (run it under another name instead). The record is
  ``{"schema": "rspose.dataset_source/<n>", "dataset": "<absolute folder>"}``.
* :func:`guarded` runs a CLI body: a user's mistake (:data:`USER_ERRORS`) is one line on stderr and
  exit status 2; Ctrl-C is one line and exit status 130. Stage outputs are published atomically
  (:mod:`.cache`), so an interrupted run leaves nothing that a later run trusts. Anything else is a
  bug of ours and keeps its traceback.
"""

from __future__ import annotations

import json
import logging
import os
import sys
from pathlib import Path
from typing import Callable, TypeVar

from ..config import ConfigError
from ..dataset import Dataset, DatasetError, load_dataset
from ..dataset.errors import issue
from .artifacts import schema_id
from .cache import CacheError
from .executor import ExecutorError

T = TypeVar("T")
_log = logging.getLogger("rspose.stages")
SOURCE_FILE = "dataset_source.json"
MIN_MAP_FRAMES = 2
MIN_QUERY_FRAMES = 1


class SourceConflict(RuntimeError):
    """Two dataset folders claim the same build folder."""


USER_ERRORS = (ConfigError, DatasetError, CacheError, ExecutorError, SourceConflict)


def pipeline_requirements(ds: Dataset) -> list[str]:
    """The pipeline's needs beyond the format, as ``file:row:field: message`` lines (empty: met)."""
    problems = []
    n_map, n_query = len(ds.map_frame_ids), len(ds.query_frame_ids)
    if n_map < MIN_MAP_FRAMES:
        problems.append(issue("frames.csv", 0, "frame_id", f"the map needs >= {MIN_MAP_FRAMES} map frames "
                              f"(even frame_id), found {n_map}"))
    if n_query < MIN_QUERY_FRAMES:
        problems.append(issue("frames.csv", 0, "frame_id", f"the pipeline needs >= {MIN_QUERY_FRAMES} query "
                              f"frame (odd frame_id), found {n_query}"))
    return problems


def checked_dataset(folder: str | Path) -> Dataset:
    """The dataset of ``folder`` after the full check and the pipeline's requirements."""
    ds = load_dataset(folder, check_images="full")
    problems = pipeline_requirements(ds)
    if problems:
        raise DatasetError(problems)
    _log.debug(f"dataset {ds.root}: {len(ds.frame_ids)} frames ({len(ds.map_frame_ids)} map, "
               f"{len(ds.query_frame_ids)} query), every image decoded and of the declared size")
    return ds


def claim_build_folder(build_dir: str | Path, dataset_root: str | Path) -> None:
    """Record (or check) that ``build_dir`` holds the outputs of ``dataset_root``."""
    build_dir = Path(build_dir)
    root = str(Path(dataset_root).resolve())
    record = build_dir / SOURCE_FILE
    content = {"schema": schema_id(None, SOURCE_FILE), "dataset": root}
    if record.is_file():
        try:
            old = json.loads(record.read_text())
            owner = old.get("dataset")
        except (OSError, ValueError, AttributeError):
            old, owner = None, None
        if owner and owner != root:
            raise SourceConflict(f"{build_dir} holds the outputs of {owner}, not of {root} (both are named "
                                 f"{build_dir.name!r}); run this one under another name (NAME=... / --name)")
        if old == content:
            return
    build_dir.mkdir(parents=True, exist_ok=True)
    tmp = record.with_name(record.name + f".{os.getpid()}.part")
    tmp.write_text(json.dumps(content) + "\n")
    os.replace(tmp, record)


def one_line(exc: BaseException) -> str:
    """The first line of an error's message, with a count of the rest."""
    lines = [ln for ln in str(exc).splitlines() if ln.strip()] or [type(exc).__name__]
    more = f" (and {len(lines) - 1} more problems)" if len(lines) > 1 else ""
    return lines[0] + more


def guarded(body: Callable[[], T]) -> T:
    """Run ``body``; a user error exits 2 with one line on stderr, Ctrl-C exits 130 with one line."""
    try:
        return body()
    except USER_ERRORS as e:
        print(f"error: {one_line(e)}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        print("interrupted: no partial stage output was published", file=sys.stderr)
        raise SystemExit(130) from None
