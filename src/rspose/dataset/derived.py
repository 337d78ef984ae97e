"""A new dataset folder from another's data and a new ``dataset.yaml`` (a corrected calibration).

Contract: :func:`derived_dataset` reads ``src`` (never writes it) and creates ``out`` (which must
not exist) holding ``yaml_text`` as its ``dataset.yaml`` and, under the names that text declares
(``frames.file``, ``ins.file``, ``images_dir``), symbolic links to the files ``src``'s own
``dataset.yaml`` names (absolute targets), or copies with ``copy=True``. The new folder is then
loaded and checked like any other (:func:`.load_dataset`, image headers); a problem is a
:class:`.DatasetError` of one line. The text must give the folder its own ``name``: the pipeline
keys its build and report folders by the name.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import yaml

from .dataset import Dataset, load_dataset
from .errors import DatasetError
from .reader import YAML_NAME, _safe_relpath


def _roles(meta: dict, label: str) -> dict[str, str]:
    try:
        return {"frames": meta["frames"]["file"], "ins": meta["ins"]["file"], "images": meta["images_dir"]}
    except (KeyError, TypeError):
        raise DatasetError(f"{label}: needs frames.file, ins.file and images_dir") from None


def derived_dataset(src: str | Path, yaml_text: str, out: str | Path, copy: bool = False) -> Dataset:
    """Make ``out`` from ``src``'s frames, INS and images with ``yaml_text`` as its ``dataset.yaml``
    (module docstring); returns the loaded new dataset."""
    src, out = Path(src), Path(out)
    if out.exists():
        raise DatasetError(f"{out}: already exists (the new dataset folder must be a new path)")
    source = load_dataset(src, check_images="none")
    try:
        meta = yaml.safe_load(yaml_text)
    except yaml.YAMLError as exc:
        raise DatasetError(f"{YAML_NAME}: not valid YAML: {exc}") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"{YAML_NAME}: top level must be a mapping")
    if meta.get("name") == source.name:
        raise DatasetError(f"{YAML_NAME}:name: the new dataset needs its own name, not {source.name!r}")
    have, want = _roles(source.meta, str(src / YAML_NAME)), _roles(meta, YAML_NAME)
    for role, name in want.items():
        if not _safe_relpath(name):
            raise DatasetError(f"{YAML_NAME}: {role} must be a relative name inside the folder, got {name!r}")
    out.mkdir(parents=True)
    try:
        _fill(src, out, yaml_text, have, want, copy)
        return load_dataset(out)
    except BaseException:
        shutil.rmtree(out)   # made here: a folder that does not load is not left behind
        raise


def _fill(src: Path, out: Path, yaml_text: str, have: dict, want: dict, copy: bool) -> None:
    (out / YAML_NAME).write_text(yaml_text)
    for role, name in want.items():
        target = (src / have[role]).resolve()
        dest = out / name
        dest.parent.mkdir(parents=True, exist_ok=True)
        if not copy:
            dest.symlink_to(target, target_is_directory=target.is_dir())
        elif target.is_dir():
            shutil.copytree(target, dest)
        else:
            shutil.copyfile(target, dest)
