"""Calibration of the fitted magnitudes and their 90 % intervals on rendered trials.

The statistical interval of a fit (sandwich covariance, frame bootstrap,
parametric-bootstrap correction) assumes the twin's forward model is exact.
On rendered trials with a known truth it is not quite. Two corrections,
both calibrated on validation trials and tested on fresh ones
(docs/diagnosis_constants.md; ``scripts/calibrate_intervals.py``):

* a **residual attenuation** ``r`` per effect (``residual_attenuation``):
  the consistency fits come out low by a consistent share even after the
  bootstrap (the map they re-triangulate is the real map, built under the
  wrong hypothesis, and the twin does not reproduce all of that). The reported
  magnitude and statistical interval are the fit's divided by
  ``r = exp(mean log(fit / truth))`` of the calibration trials (effects with
  fewer than 9 calibration trials keep 1). This is a property of the
  estimator on our renders; on real data it is an assumption.
* a relative **systematic** sd ``c_kind |m|`` (``systematic_rel``, per effect
  kind) added in quadrature to each side:

    lo' = m - sqrt((m - lo)^2 + (z90 c m)^2),   hi' = m + sqrt((hi - m)^2 + (z90 c m)^2).

  The shipped ``c`` per kind and their calibration are in docs/diagnosis_constants.md.
  Noise and discrete effects get none.

The fit's magnitude and statistical interval are kept as ``magnitude_fit`` and
``interval_stat``; the function is idempotent, so saved reports can be
re-decided with other factors.
"""

from __future__ import annotations

import numpy as np

from .registry import CATALOGUE
from .fitters.base import Z90


def add_systematic(effects: list[dict], systematic_rel: dict[str, float],
                   residual_attenuation: dict[str, float] | None = None) -> list[dict]:
    """In place (also returned): each effect's ``magnitude`` and statistical interval divided by its
    residual attenuation ``r`` (``magnitude = magnitude_fit / r``; 1 for effects without one), the
    ``interval`` then widened by its kind's systematic, and the ``significant`` / ``identifiable``
    flags re-derived from the widened interval (``significant`` as it was when the interval is not
    widened: it may come from a detection interval, :class:`.fitters.base.Fit`). The fit's own magnitude is
    kept as ``magnitude_fit``; ``theta`` (the fit's parameters, which the effect twin used) is left
    as it is."""
    for e in effects:
        if "interval_stat" not in e:
            e["interval_stat"] = list(e["interval"])
            e["significant_stat"] = e.get("significant", True)
            e["identifiable_stat"] = e.get("identifiable", True)
        if "magnitude_fit" not in e:
            e["magnitude_fit"] = e["magnitude"]
        r = float((residual_attenuation or {}).get(e["name"], 1.0))
        if not r > 0:
            raise ValueError(f"residual attenuation of {e['name']} must be > 0, got {r}")
        e["residual_attenuation"] = r
        c = float(systematic_rel.get(e.get("kind", ""), 0.0))
        m = float(e["magnitude_fit"]) / r
        e["magnitude"] = m
        lo, hi = (float(x) / r for x in e["interval_stat"])
        significant = bool(e["significant_stat"])
        if c > 0 and np.isfinite(lo) and np.isfinite(hi):
            w = Z90 * c * abs(m)
            lo, hi = m - float(np.hypot(m - lo, w)), m + float(np.hypot(hi - m, w))
            if CATALOGUE[e["name"]].n_params > 1 or e.get("kind") == "noise":
                lo = max(lo, 0.0)  # a norm or a standard deviation
            significant = significant and ((lo > 0 and hi > 0) or (lo < 0 and hi < 0))
        e["interval"] = [lo, hi]
        e["significant"] = significant
        e["identifiable"] = bool(e["identifiable_stat"] and np.isfinite(lo) and np.isfinite(hi)
                                 and (hi - lo) <= 2.0 * CATALOGUE[e["name"]].realistic_range[1])
    return effects
