"""Stage cache: content-addressed manifests and atomic stage outputs.

Contract
--------
A stage writes its outputs into ``<out_dir>`` only through :func:`stage_output`:
the files are first written to a fresh temporary sibling directory, the
manifest ``manifest.json`` is written last, and the directory is then renamed
into place. A run killed at any moment therefore leaves either the previous
complete output, or no output, or an orphan ``.tmp-*`` directory that nothing
trusts (and :func:`stage_output` removes on the next run).

The manifest records the cache ``key`` (a hash of the stage name, its schema
version, its configuration and the keys of its inputs), and the size and SHA-256 of
every output file, with the file's schema id (``schema``) where the caller's
``schema_of`` names one. :func:`is_valid` trusts an output only if the manifest
parses, the key equals the expected key and every listed file exists with the
recorded size and hash. Keys chain: a stage's key contains its upstream
stages' keys, so changing one configuration value invalidates exactly that
stage and the stages downstream of it.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
import uuid
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

MANIFEST = "manifest.json"


class CacheError(RuntimeError):
    """A stage input is missing, incomplete or stale."""


def _normalise(obj: Any) -> Any:
    """JSON-able, order-stable form of configs (dicts sorted, tuples -> lists, numpy -> python)."""
    if isinstance(obj, dict):
        return {str(k): _normalise(obj[k]) for k in sorted(obj, key=str)}
    if isinstance(obj, (list, tuple)):
        return [_normalise(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and obj.is_integer():
        # 1 and 1.0 in a YAML file mean the same setting.
        return int(obj)
    return obj


def stable_hash(obj: Any) -> str:
    """SHA-256 hex digest of the canonical JSON of ``obj``."""
    text = json.dumps(_normalise(obj), sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def file_sha256(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def stage_key(stage: str, schema_version: int, config: Any, inputs: dict[str, str]) -> str:
    """The cache key of a stage run: hash of name, schema, config and input keys/hashes."""
    return stable_hash({"stage": stage, "schema": schema_version, "config": config, "inputs": inputs})


def read_manifest(out_dir: Path) -> dict | None:
    """The parsed manifest of ``out_dir`` or None if absent or unreadable."""
    try:
        with open(Path(out_dir) / MANIFEST) as f:
            m = json.load(f)
        return m if isinstance(m, dict) and "key" in m and "files" in m else None
    except (OSError, ValueError):
        return None


def is_valid(out_dir: Path, key: str | None = None, verify_hashes: bool = True) -> bool:
    """True if ``out_dir`` holds a complete output (with cache key ``key`` when given)."""
    out_dir = Path(out_dir)
    m = read_manifest(out_dir)
    if m is None or (key is not None and m.get("key") != key):
        return False
    for rel, meta in m["files"].items():
        p = out_dir / rel
        try:
            if p.stat().st_size != meta["size"]:
                return False
        except OSError:
            return False
        if verify_hashes and file_sha256(p) != meta["sha256"]:
            return False
    return True


def input_key(upstream_dir: Path, stage: str) -> str:
    """Key of a complete upstream output, to chain into a downstream key; raises :class:`CacheError`."""
    upstream_dir = Path(upstream_dir)
    if not is_valid(upstream_dir, verify_hashes=False):
        raise CacheError(
            f"input stage {stage!r} has no complete output in {upstream_dir}; run `make {stage}` first"
        )
    m = read_manifest(upstream_dir)
    if m.get("stage") not in (None, stage):
        raise CacheError(f"{upstream_dir} holds stage {m.get('stage')!r}, expected {stage!r}")
    return m["key"]


def _list_files(root: Path, schema_of: Callable[[str], str | None] | None = None) -> dict[str, dict]:
    files = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.name != MANIFEST:
            rel = p.relative_to(root).as_posix()
            files[rel] = {"size": p.stat().st_size, "sha256": file_sha256(p)}
            schema = schema_of(rel) if schema_of else None
            if schema:
                files[rel]["schema"] = schema
    return files


def _clean_orphans(out_dir: Path) -> None:
    """Remove temporary directories of killed runs of this stage."""
    parent = out_dir.parent
    if not parent.exists():
        return
    for p in parent.glob(f".{out_dir.name}.tmp-*"):
        shutil.rmtree(p, ignore_errors=True)
    for p in parent.glob(f".{out_dir.name}.old-*"):
        shutil.rmtree(p, ignore_errors=True)


@contextlib.contextmanager
def stage_output(out_dir: Path, stage: str, key: str, record: dict | None = None,
                 keep_unlisted: bool = False,
                 schema_of: Callable[[str], str | None] | None = None) -> Iterator[Path]:
    """Yield a temporary directory; on normal exit publish it atomically as ``out_dir``.

    ``record`` (config, inputs, ...) is stored in the manifest for humans; the
    manifest is written after every other file; ``schema_of(relative path)`` gives each file's
    schema id (None: none recorded). On an exception the temporary
    directory is removed and ``out_dir`` is left as it was. With
    ``keep_unlisted``, files of the previous ``out_dir`` that its manifest does
    not list (written there by other tools) are carried over, unlisted.
    """
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    _clean_orphans(out_dir)
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        yield tmp
        manifest = {
            "stage": stage,
            "key": key,
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            **(record or {}),
            "files": _list_files(tmp, schema_of),
        }
        with open(tmp / (MANIFEST + ".part"), "w") as f:
            json.dump(_normalise(manifest), f, indent=1, sort_keys=True, allow_nan=True)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp / (MANIFEST + ".part"), tmp / MANIFEST)
        if keep_unlisted and out_dir.is_dir():
            listed = set((read_manifest(out_dir) or {}).get("files", {})) | {MANIFEST}
            for p in sorted(out_dir.rglob("*")):
                rel = p.relative_to(out_dir).as_posix()
                if p.is_file() and rel not in listed and not (tmp / rel).exists():
                    (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(p, tmp / rel)
        old = None
        if out_dir.exists():
            old = out_dir.parent / f".{out_dir.name}.old-{uuid.uuid4().hex[:8]}"
            os.replace(out_dir, old)
        os.replace(tmp, out_dir)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
