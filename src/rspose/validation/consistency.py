"""Consistency across recordings of one rig: a rig's calibration effects must agree between them.

A rig's calibration (camera parameters, readout, ``cam_from_ins``, the INS clock) is the same on every
sequence it records, so an effect of that kind named on one recording must agree with its fit on
another. :func:`split_halves` makes two recordings of one dataset (its first and second half of
frames); :func:`compare` reads the two diagnoses:

* a scalar effect agrees when the two 90 % intervals of its fit overlap (a looser test than a 90 %
  test of the difference: it is the reading a user makes of two reports);
* a vector effect named on both, each with its covariance, agrees when the difference of the two
  values passes the chi-square test at 90 % with the sum of their covariances (pseudo-inverse),
  ``d^T (C_a + C_b)^+ d <= chi2_k(0.9)``; otherwise (named on one only, or without a covariance) when
  the intervals of the norm overlap, which cannot see a change of direction;
* a fit at its search bound on either recording agrees with nothing: the model does not fit there,
  and the row says so.

Rows are written for every rig effect named on at least one of the two, and for every rig effect
whose fit stops at its bound on one of them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from scipy.stats import chi2

from ..diagnosis.registry import CATALOGUE

RIG_KINDS = ("geometric", "discrete")
"""The effect kinds that are properties of the rig (declared fields), not of one recording."""
LEVEL = 0.9


def split_halves(source: Path, work: Path) -> tuple[Path, Path]:
    """``work/<name>-h1`` and ``-h2``: the first ``n // 2`` frames and the rest of ``source`` (made once)."""
    from ..dataset.subset import subset_dataset

    meta = yaml.safe_load((source / "dataset.yaml").read_text())
    n = len(pd.read_csv(source / meta["frames"]["file"]))
    out = []
    for k, (skip, count) in enumerate(((0, n // 2), (n // 2, n - n // 2)), start=1):
        name = f"{meta['name']}-h{k}"
        dst = work / name
        if not (dst / "dataset.yaml").exists():
            subset_dataset(source, dst, count, name=name, skip=skip)
        out.append(dst)
    return out[0], out[1]


def _entry(report: dict, name: str) -> dict:
    return next(e for e in report["effects"] if e["name"] == name)


def _at_bound(e: dict) -> bool:
    return "search bound" in str(e.get("note", ""))


def _named(report: dict) -> dict:
    return {n["name"]: n for n in report.get("named") or []}


def compare(a: dict, b: dict, labels: tuple[str, str] = ("a", "b")) -> pd.DataFrame:
    """One row per rig effect named on either report or at its bound on either (module docstring)."""
    na, nb = _named(a), _named(b)
    rows = []
    for name, model in CATALOGUE.items():
        if model.kind not in RIG_KINDS:
            continue
        ea, eb = _entry(a, name), _entry(b, name)
        bound = [lab for lab, e in zip(labels, (ea, eb)) if _at_bound(e)]
        if not (name in na or name in nb or bound):
            continue
        row = {"effect": name, "unit": model.unit, "named_on": ",".join(lab for lab, n in zip(labels, (na, nb))
                                                                          if name in n)}
        for lab, e, n in zip(labels, (ea, eb), (na, nb)):
            x = n.get(name)
            row[f"{lab}_magnitude"] = float((x or e)["magnitude"])
            row[f"{lab}_interval"] = list((x or e)["interval"])
            row[f"{lab}_value"] = list(x["value"]) if x and x.get("value") is not None else None
        if bound:
            row.update(agree=False, test="none", statistic=np.nan,
                       reading=f"fit at its search bound on {', '.join(bound)}: the model does not fit there")
        elif model.n_params > 1 and name in na and name in nb and na[name].get("covariance") is not None \
                and nb[name].get("covariance") is not None:
            d = np.asarray(na[name]["value"], float) - np.asarray(nb[name]["value"], float)
            C = np.asarray(na[name]["covariance"], float) + np.asarray(nb[name]["covariance"], float)
            C = np.where(np.isfinite(C), C, 0.0)
            stat = float(d @ np.linalg.pinv(C) @ d)     # a direction neither recording determines adds nothing
            lim = float(chi2.ppf(LEVEL, model.n_params))
            row.update(agree=stat <= lim, test=f"chi2_{model.n_params}", statistic=stat,
                       reading=(f"agree (chi2 {stat:.3g} <= {lim:.3g})" if stat <= lim else
                                f"DISAGREE: the two values differ by {np.linalg.norm(d):.3g} {model.unit} "
                                f"(chi2 {stat:.3g} > {lim:.3g})"))
        else:
            (la, ha), (lb, hb) = row[f"{labels[0]}_interval"], row[f"{labels[1]}_interval"]
            overlap = max(la, lb) <= min(ha, hb)
            row.update(agree=bool(overlap), test="interval overlap", statistic=np.nan,
                       reading=("agree (the 90 % intervals overlap)" if overlap else
                                f"DISAGREE: [{la:.3g}, {ha:.3g}] and [{lb:.3g}, {hb:.3g}] {model.unit} do not overlap"))
        rows.append(row)
    return pd.DataFrame(rows, columns=["effect", "unit", "named_on", f"{labels[0]}_magnitude", f"{labels[0]}_interval",
                                       f"{labels[0]}_value", f"{labels[1]}_magnitude", f"{labels[1]}_interval",
                                       f"{labels[1]}_value", "agree", "test", "statistic", "reading"])
