"""Calibration of the fits' residual attenuation and systematic interval term on saved trials.

:func:`saved_trials` reads the trials of validation runs (their saved reports, or a published round's
``trials.csv``); :func:`attenuations` is the residual attenuation ``r = exp(mean log(|fit| / |truth|))``
per effect; :func:`coverage` scores intervals widened by a systematic term ``c``
(:func:`rspose.diagnosis.systematic.add_systematic`). ``scripts/calibrate_intervals.py`` is the CLI
that regenerates ``residual_attenuation`` and ``systematic_rel`` (docs/diagnosis_constants.md).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..diagnosis.registry import CATALOGUE
from ..diagnosis.systematic import add_systematic


def saved_trials(dirs: list[str], kinds: tuple[str, ...] = ("geometric",)) -> list[dict]:
    """``{name, truth, effect}`` (the truth magnitude, the report's effect entry) of the saved trials of
    an effect of ``kinds`` in ``dirs`` (a run's ``reports/`` or a round's ``trials.csv``)."""
    out = []
    for d in dirs:
        files = sorted(Path(d, "reports").glob("trial-*.json"))
        table = Path(d, "trials.csv")
        if not files and table.exists():
            out += table_trials(table, kinds)
            continue
        if not files:
            raise SystemExit(f"no saved trial reports in {d}/reports and no {d}/trials.csv")
        for f in files:
            t = json.loads(f.read_text())
            name = t["truth"]
            if not name or CATALOGUE[name].kind not in kinds:
                continue
            mag = float(np.linalg.norm(t["value"])) if isinstance(t["value"], list) else float(t["value"])
            e = next(e for e in t["report"]["effects"] if e["name"] == name)
            e = copy.deepcopy(e)
            e.setdefault("magnitude_fit", e["magnitude"])   # reports older than the calibration
            out.append({"name": name, "truth": mag, "effect": e})
    return out



def table_trials(path: Path, kinds: tuple[str, ...]) -> list[dict]:
    """The trials of a published round's ``trials.csv`` as :func:`saved_trials` entries; rows without a
    fit before calibration (rounds older than it, or an effect not fitted) are skipped."""
    t = pd.read_csv(path)
    need = {"truth", "true_magnitude", "fitted_uncalibrated", "interval_stat_lo", "interval_stat_hi"}
    if not need <= set(t.columns):
        raise SystemExit(f"{path} lacks the columns {sorted(need - set(t.columns))}")
    out = []
    for _, row in t.iterrows():
        name = row["truth"]
        if not isinstance(name, str) or name not in CATALOGUE or CATALOGUE[name].kind not in kinds:
            continue
        vals = [row[k] for k in ("true_magnitude", "fitted_uncalibrated", "interval_stat_lo", "interval_stat_hi")]
        if not all(np.isfinite(float(v)) for v in vals) or float(row["true_magnitude"]) == 0:
            continue
        truth, fit, lo, hi = (float(v) for v in vals)
        e = {"name": name, "kind": CATALOGUE[name].kind, "magnitude": fit, "magnitude_fit": fit,
             "interval": [lo, hi], "interval_stat": [lo, hi], "significant_stat": True, "identifiable_stat": True}
        out.append({"name": name, "truth": truth, "effect": e})
    return out



def coverage(trials: list[dict], c: float, factors: dict[str, float],
             kinds: tuple[str, ...] = ("geometric",)) -> tuple[int, float, int]:
    """Trials covered by the calibrated interval, the median relative magnitude error and the trials
    whose magnitude is within 25 % of the truth."""
    hits, errs = 0, []
    for t in trials:
        e = copy.deepcopy(t["effect"])
        add_systematic([e], {k: c for k in kinds}, factors)
        lo, hi = e["interval"]
        hits += bool(lo <= t["truth"] <= hi)
        errs.append(abs(abs(e["magnitude"]) / abs(t["truth"]) - 1))
    errs = np.asarray(errs, float)
    return hits, float(np.median(errs)) if len(errs) else float("nan"), int(np.sum(errs <= 0.25))



def attenuations(trials: list[dict]) -> dict[str, tuple[float, float, int]]:
    """Per effect of ``trials``: ``(r, sd of log(|fit| / |truth|), n)``, ``r = exp(mean log(|fit| / |truth|))``."""
    out = {}
    for name in sorted({t["name"] for t in trials}):
        lr = [np.log(abs(t["effect"]["magnitude_fit"]) / abs(t["truth"])) for t in trials if t["name"] == name]
        out[name] = (float(np.exp(np.mean(lr))), float(np.std(lr, ddof=1)) if len(lr) > 1 else float("nan"), len(lr))
    return out
