"""Consistency across recordings of one rig: a rig's calibration effects must agree between them.

A rig's calibration (camera parameters, readout, ``cam_from_ins``, the INS clock) is the same on every
sequence it records, so an effect of that kind named on one recording must agree with its fit on
another. :func:`split_halves` makes two recordings of one dataset (its first and second half of
frames); :func:`compare` reads the two diagnoses:

* a scalar effect agrees when the two 90 % intervals of its fit overlap (a looser test than a 90 %
  test of the difference: it is the reading a user makes of two reports);
* a vector effect is compared axis by axis on the axes *both* recordings determine (the axis's mdb at
  most the effect's realistic maximum on both: :func:`.semi_real.determined_axes`), each by
  ``|a_k - b_k| <= z_0.95 sqrt(s_a,k^2 + s_b,k^2)`` with ``s_k`` from the named entry's covariance
  plus its interval's systematic terms (the bootstrap correction and ``systematic_rel``, which lie
  along the value: the variance ``(half-width / z_0.95)^2 - u^T C u`` spread over the axes as
  ``u_k^2``), or, for an effect not named on that recording (or named without a covariance),
  ``mdb_k / (2 (z_{1-alpha} + z_power))``: Baarda's relation of the held-out test
  (:mod:`rspose.diagnosis.mdb`) read backwards. That standard error is conservative (too large):
  the reported per-axis mdb is the power-based one, which also carries the test's minimum gain, and
  ``alpha`` is a t tail, whose normal quantile is below the test's threshold; so this reading errs
  towards "agree". The value is the named one, else the fit over its residual attenuation. An axis neither determines is not
  tested, and a vector with no axis determined on both gets no verdict (``agree`` empty);
* an effect named on one recording while the other names an effect that either report lists as
  ambiguous with it (``ambiguous_with``) is an *ambiguous alternative*: the data cannot tell the two
  apart, so naming the other is not a disagreement of the rig, and the row says so; the other
  recording's own fit of the effect is still compared as above (``agree``);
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

from ..diagnosis.fitters.base import Z90
from ..diagnosis.registry import CATALOGUE

RIG_KINDS = ("geometric", "discrete")
"""The effect kinds that are properties of the rig (declared fields), not of one recording."""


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


def _ambiguous_pairs(*reports: dict) -> set[frozenset]:
    return {frozenset((n, w["with"])) for r in reports for n, w in (r.get("ambiguous_with") or {}).items()}


def _axis_sd(report: dict, name: str, named: dict | None) -> np.ndarray:
    """Per axis the standard error of ``name``'s value on ``report`` (module docstring)."""
    from scipy.stats import norm

    n = CATALOGUE[name].n_params
    if named is not None and named.get("covariance") is not None:
        C = np.asarray(named["covariance"], float)
        var = np.where(np.isfinite(np.diag(C)), np.maximum(np.diag(C), 0.0), np.inf)
        v = np.asarray(named.get("value") or [], float)
        if len(v) == n and np.linalg.norm(v) > 0 and named.get("interval") is not None:
            # the named interval's systematic terms (bootstrap correction, systematic_rel) lie along
            # the value: sd_sys^2 = (half-width / z90)^2 - u^T C u, spread over the axes as u_k^2
            u = v / np.linalg.norm(v)
            hw = float(named["interval"][1]) - float(named["magnitude"])
            sd_dir2 = float(u @ np.where(np.isfinite(C), C, 0.0) @ u)
            var = var + max((hw / Z90) ** 2 - sd_dir2, 0.0) * u**2
        return np.sqrt(var)
    m = _entry(report, name).get("mdb") or {}
    per = m.get("per_axis")
    if per is None or m.get("alpha") is None:
        return np.full(n, np.inf)
    k = 2.0 * (norm.ppf(1.0 - float(m["alpha"])) + norm.ppf(float(m.get("power", 0.8))))
    return np.array([np.inf if x is None else float(x) / k for x in per])


def _vector_value(report: dict, name: str, named: dict | None) -> np.ndarray:
    from .semi_real import corrected_theta, named_value

    if named is not None and named.get("value") is not None and len(named["value"]) == CATALOGUE[name].n_params:
        return named_value(named)
    return corrected_theta(report, name)


def _per_axis(a: dict, b: dict, name: str, na: dict | None, nb: dict | None) -> tuple[bool | None, str, str]:
    """(agree or None, test, reading) of a vector effect axis by axis on the axes both determine, each
    difference against Z90 (two-sided 90 %) times its standard error."""
    from .semi_real import determined_axes

    both = determined_axes(a, name) & determined_axes(b, name)
    va, vb = _vector_value(a, name, na), _vector_value(b, name, nb)
    sa, sb = _axis_sd(a, name, na), _axis_sd(b, name, nb)
    unit = CATALOGUE[name].unit
    if not both.any():
        return None, "per axis", "no axis determined on both recordings: no test"
    parts, ok = [], True
    for k in np.flatnonzero(both):
        lim = Z90 * float(np.hypot(sa[k], sb[k]))
        d = float(va[k] - vb[k])
        good = abs(d) <= lim
        ok &= good
        parts.append(f"axis {k}: {va[k]:.3g} vs {vb[k]:.3g} ({'ok' if good else 'DIFFER'}, limit {lim:.2g})")
    undet = [str(k) for k in np.flatnonzero(~both)]
    tail = f"; axes {', '.join(undet)} not determined on both" if undet else ""
    return bool(ok), "per axis", ("agree" if ok else "DISAGREE") + f" ({unit}): " + "; ".join(parts) + tail


def compare(a: dict, b: dict, labels: tuple[str, str] = ("a", "b")) -> pd.DataFrame:
    """One row per rig effect named on either report or at its bound on either (module docstring)."""
    na, nb = _named(a), _named(b)
    amb = _ambiguous_pairs(a, b)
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
        alt = None
        if (name in na) != (name in nb):
            other = nb if name in na else na
            lab_other = labels[1] if name in na else labels[0]
            alt = next((m for m in other if frozenset((name, m)) in amb), None)
        if bound:
            row.update(agree=False, test="none", statistic=np.nan,
                       reading=f"fit at its search bound on {', '.join(bound)}: the model does not fit there")
        else:
            if model.n_params > 1:
                agree, test, reading = _per_axis(a, b, name, na.get(name), nb.get(name))
            else:
                (la, ha), (lb, hb) = row[f"{labels[0]}_interval"], row[f"{labels[1]}_interval"]
                agree = bool(max(la, lb) <= min(ha, hb))
                test = "interval overlap"
                reading = ("agree (the 90 % intervals overlap)" if agree else
                           f"DISAGREE: [{la:.3g}, {ha:.3g}] and [{lb:.3g}, {hb:.3g}] {model.unit} do not overlap")
            if alt is not None:       # the other's own fit is still compared, but the names are no verdict
                test = f"{test}; ambiguous alternative"
                reading = (f"{lab_other} names {alt} instead, which the data cannot tell apart from {name} (an "
                           f"ambiguity, not a disagreement of the rig); {lab_other}'s own fit of {name}: {reading}")
            row.update(agree=agree, test=test, statistic=np.nan, reading=reading)
        rows.append(row)
    return pd.DataFrame(rows, columns=["effect", "unit", "named_on", f"{labels[0]}_magnitude", f"{labels[0]}_interval",
                                       f"{labels[0]}_value", f"{labels[1]}_magnitude", f"{labels[1]}_interval",
                                       f"{labels[1]}_value", "agree", "test", "statistic", "reading"])
