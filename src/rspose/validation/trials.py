"""One validation trial: a dataset with a known effect, the pipeline, the diagnosis, the oracle.

``synthetic`` trials regenerate a render-free synthetic run (:mod:`rspose.diagnosis.synthetic`)
through the effect's forward model; ``rendered`` trials render a small dataset with
``scripts/make_dataset.py`` and run the full pipeline (:mod:`rspose.diagnosis.pipeline_access`). The
diagnosis sees only the dataset folder and the pipeline outputs. Every trial's report is saved as
``OUT/reports/trial-<seed>-<effect>.json`` (:func:`save_trial`) for rescoring.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from ..diagnosis.config import load_diagnosis_config
from ..diagnosis.diagnose import diagnose_run
from ..diagnosis.pipeline_access import pipeline_run, validation_pipeline_config
from ..diagnosis.registry import CATALOGUE
from . import REPO_ROOT
from .protocol import true_theta


def diagnosis_config() -> dict:
    """The diagnosis configuration the validation runs with (``configs/diagnosis.yaml``), plain."""
    return load_diagnosis_config(REPO_ROOT / "configs" / "diagnosis.yaml").as_dict()


def synthetic_trial(base, name: str | None, value, seed: int, cfg: dict) -> dict:
    from rspose.diagnosis.twin import ins_world
    from rspose.diagnosis.twin_run import synthesize_run

    world = ins_world(base.dataset, cfg["nominal_noise_px"], cfg["nominal_noise_dof"])
    if name:
        world = CATALOGUE[name].apply(world, np.atleast_1d(np.asarray(value, float)), base.dataset,
                                      np.random.default_rng(seed + 11))
    run = synthesize_run(base, world, seed=seed)
    d = diagnose_run(run, cfg)
    return d.report, trial_oracle(run, None, cfg, name, value, d.twin_samples)


def trial_tag(seed: int, name: str | None) -> str:
    """The folder name of a rendered trial's dataset in the work folder."""
    return f"v{seed}-{name or 'control'}".replace("_", "-")


def trial_run(ds_dir: Path, work: Path):
    """Run (or reuse, the stages are cached) the pipeline on a trial's dataset; its RunData and map config."""
    return pipeline_run(validation_pipeline_config(), ds_dir, work / "build", work / "reports")


def diagnose_folder(ds_dir: Path, cfg: dict, work: Path) -> dict:
    """Run (or reuse) the pipeline on a trial's dataset and diagnose it."""
    run, map_cfg = trial_run(ds_dir, work)
    return diagnose_run(run, cfg, map_cfg=map_cfg).report


def trial_oracle(run, map_cfg, cfg: dict, name: str | None, theta, twin_samples=None) -> dict | None:
    """The where oracle of a trial whose effect has parameters ``theta`` (None for a control)."""
    if not name:
        return None
    from rspose.diagnosis.oracle import where_oracle

    return where_oracle(run, name, theta, cfg, map_cfg=map_cfg, twin_samples=twin_samples)


def render_dataset(preset: str, tag: str, seed: int, work: Path, name: str | None = None, value=None,
                   effects: dict | None = None, route_seed: int | None = None) -> Path:
    """Render ``work/tag`` from ``preset`` with ``seed`` and, with ``name``, that effect at ``value``
    (a vector effect at its norm), plus every effect of ``effects`` ``{name: value}``, on the street of
    ``route_seed`` when given; returns the dataset folder."""
    ds_dir = work / tag
    work.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, str(REPO_ROOT / "scripts" / "make_dataset.py"), "--preset", str(yaml_with_name(preset, tag, work)),
           "--out", str(ds_dir), "--seed", str(seed), "--no-progress"]
    if route_seed is not None:
        cmd += ["--route-seed", str(route_seed)]
    given = {**({name: value} if name else {}), **(effects or {})}
    for n, v in given.items():
        cmd += ["--effect", f"{n}={v if not isinstance(v, list) else float(np.linalg.norm(v))}"]
    subprocess.run(cmd, check=True, cwd=REPO_ROOT, stdout=subprocess.DEVNULL)
    return ds_dir


def rendered_trial(preset: str, name: str | None, value, seed: int, cfg: dict, work: Path) -> dict:
    ds_dir = render_dataset(preset, trial_tag(seed, name), seed, work, name, value)
    run, map_cfg = trial_run(ds_dir, work)
    d = diagnose_run(run, cfg, map_cfg=map_cfg)
    theta = true_theta(name, value, seed) if name else None
    return d.report, trial_oracle(run, map_cfg, cfg, name, theta, d.twin_samples)


def yaml_with_name(preset: str, name: str, work: Path) -> Path:
    import yaml

    src = Path(preset) if Path(preset).exists() else REPO_ROOT / "configs" / "presets" / f"{preset}.yaml"
    d = yaml.safe_load(src.read_text())
    d["name"] = name
    out = work / f"{name}.yaml"
    out.write_text(yaml.safe_dump(d))
    return out


def jsonable(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return str(x)


def save_trial(out: Path, name: str | None, value, seed: int, at_2x_floor: bool, rep: dict,
               oracle: dict | None = None, drive: str = "diag") -> None:
    saved_dir = out / "reports"
    saved_dir.mkdir(parents=True, exist_ok=True)
    (saved_dir / f"trial-{seed:05d}-{name or 'control'}.json").write_text(
        json.dumps({"truth": name, "value": value, "seed": seed, "at_2x_floor": at_2x_floor, "drive": drive,
                    "report": rep, "where_oracle": oracle}, default=jsonable))


def saved_trials(pairs: list[str]) -> list[tuple[Path, dict, Path]]:
    """(file, trial, work folder) of the saved trials of earlier runs given as OUT:WORK, where WORK may
    list several folders separated by commas (the first holding the trial's dataset is used)."""
    todo = []
    for pair in pairs:
        old_out, _, works = pair.partition(":")
        if not works:
            raise SystemExit(f"expected OUT:WORK, got {pair!r}")
        for f in sorted(Path(old_out, "reports").glob("*.json")):
            t = json.loads(f.read_text())
            tag = trial_tag(t["seed"], t["truth"])
            work = next((Path(w) for w in works.split(",") if (Path(w) / tag / "dataset.yaml").exists()), None)
            if work is None:
                raise SystemExit(f"dataset {tag} of saved trial {f.name} not found in {works}")
            todo.append((f, t, work))
    return todo


def saved_trials_of(pairs: list[str], truth: str | None) -> list[tuple[Path, dict, Path]]:
    """:func:`_saved_trials` whose truth is ``truth`` (None: the controls), each dataset once (a
    dataset listed by two runs counts once)."""
    out, seen = [], set()
    for f, t, w in saved_trials(pairs):
        key = (w / trial_tag(t["seed"], t["truth"])).resolve()
        if t["truth"] == truth and key not in seen:
            seen.add(key)
            out.append((f, t, w))
    return out
