"""Re-using saved trials: re-deciding their reports (:func:`rescore`, the verdict is a pure function
of the report), running the current diagnosis again on their datasets (:func:`rediagnose`), and
adding the where oracle to them (:func:`add_oracles`).
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from ..diagnosis.decision import decide
from .protocol import true_theta
from .reporting import publish_floors, write_outputs
from .scoring import score
from .trials import diagnose_folder, jsonable, save_trial, saved_trials, trial_oracle, trial_run, trial_tag


def add_oracles(pairs: list[str], cfg: dict) -> int:
    """Compute the where oracle of saved trials that lack it, in their saved files."""
    from tqdm import tqdm

    todo = [(f, t, w) for f, t, w in saved_trials(pairs) if t["truth"] and t.get("where_oracle") is None]
    for f, t, work in tqdm(todo, desc="where oracles"):
        run, map_cfg = trial_run(work / trial_tag(t["seed"], t["truth"]), work)
        t["where_oracle"] = trial_oracle(run, map_cfg, cfg, t["truth"], true_theta(t["truth"], t["value"], t["seed"]))
        tmp = f.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(t, default=jsonable))
        tmp.replace(f)
    print(f"[validate-diagnosis] where oracle added to {len(todo)} saved trials")
    return 0


def rediagnose(pairs: list[str], cfg: dict, out: Path, effects: list[str] | None = None) -> int:
    """Diagnose the saved trials of earlier runs again (same datasets, cached pipeline outputs); with
    ``effects``, only the trials of those effects ("none" for the controls)."""
    from tqdm import tqdm

    rows = []
    todo = [(f, t, w) for f, t, w in saved_trials(pairs) if effects is None or (t["truth"] or "none") in effects]
    for _, t, work in tqdm(todo, desc="re-diagnosed trials"):
        ds_dir = work / trial_tag(t["seed"], t["truth"])
        rep = diagnose_folder(ds_dir, cfg, work)
        at2 = bool(t.get("at_2x_floor", False))
        oracle = t.get("where_oracle")
        drive = t.get("drive", "diag")
        save_trial(out, t["truth"], t["value"], t["seed"], at2, rep, oracle, drive)
        rows.append({**score(rep, t["truth"], t["value"], oracle), "seed": t["seed"], "at_2x_floor": at2,
                     "drive": drive})
    write_outputs(pd.DataFrame(rows), out)
    print(f"[validate-diagnosis] re-diagnosed {len(rows)} saved trials -> {out}")
    return 0


def rescore(dirs: list[str], cfg: dict, out: Path, publish: str | None = None,
            effects: list[str] | None = None) -> int:
    """Re-decide the saved trial reports of ``dirs`` (``DIR/reports/*.json``) with ``cfg`` and write
    the round's outputs to ``out``; with ``publish`` (``DRIVE:CSV``) also write that drive's
    measured floors as a published floors file (only the rows of ``effects`` when given)."""
    saved = [{"set": Path(d).name, **json.loads(f.read_text())}
             for d in dirs for f in sorted(Path(d, "reports").glob("*.json"))]
    if not saved:
        raise SystemExit(f"no saved trial reports in {dirs}")
    rows = []
    for t in saved:
        rep = decide(t["report"], cfg)
        rows.append({**score(rep, t["truth"], t["value"], t.get("where_oracle")), "seed": t["seed"],
                     "set": t["set"], "drive": t.get("drive", "diag"),
                     "at_2x_floor": bool(t.get("at_2x_floor", False))})
    write_outputs(pd.DataFrame(rows), Path(out))
    print(f"[validate-diagnosis] re-decided {len(rows)} saved trials -> {out}")
    if publish:
        drive, _, path = publish.partition(":")
        publish_floors(pd.read_csv(Path(out) / "detection_floors.csv"), drive, [str(Path(d)) for d in dirs],
                       Path(path), effects)
        print(f"[validate-diagnosis] published the {drive} floors -> {path}")
    return 0
