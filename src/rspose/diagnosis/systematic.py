"""A systematic term in the 90 % intervals of the fitted magnitudes.

The statistical interval of a fit (sandwich covariance, frame bootstrap,
parametric-bootstrap correction) assumes the twin's forward model is exact.
On rendered trials with a known truth it is not quite: consistency fits come
out 2-5 % low beyond the bootstrap's correction (the map they re-triangulate
is the real map, built under the wrong hypothesis), and the per-frame motion
fits read off the GPS/INS are 4-6 % low (the rate in excess of the +-window
rate depends on the shake's time profile, which the data do not give). Each
interval therefore gets a relative systematic standard deviation
``c_kind |m|`` added in quadrature to each side:

    lo' = m - sqrt((m - lo)^2 + (z90 c m)^2),   hi' = m + sqrt((hi - m)^2 + (z90 c m)^2).

``c_kind`` (``systematic_rel`` in configs/diagnosis.yaml, per effect kind)
is calibrated on validation trials and tested on fresh ones (README,
"Interval coverage"). For geometric effects it is 0.03: the smallest value
at which the first calibration set (val_T1, val_T2) was covered in 80 %. A
re-calibration to 0.02 on protocol rounds 1-3 (the value nearest 90 % there)
did not hold on the fresh round 4 (13/18 covered with either), and over
the 66 geometric trials of rounds 1-4, 0.025 and 0.03 are the values (in
steps of 0.5 %) nearest 90 % (59/66 each). Noise and discrete effects get none.
"""

from __future__ import annotations

import numpy as np

from .effects import CATALOGUE
from .fit import Z90


def add_systematic(effects: list[dict], systematic_rel: dict[str, float]) -> list[dict]:
    """In place (also returned): each effect's ``interval`` widened by its kind's systematic, and its
    ``significant`` / ``identifiable`` flags re-derived from the widened interval (``significant`` as
    it was when the interval is not widened: it may come from a detection interval, :class:`.fit.Fit`)."""
    for e in effects:
        if "interval_stat" not in e:
            e["interval_stat"] = list(e["interval"])
            e["significant_stat"] = e.get("significant", True)
            e["identifiable_stat"] = e.get("identifiable", True)
        c = float(systematic_rel.get(e.get("kind", ""), 0.0))
        m = float(e["magnitude"])
        lo, hi = (float(x) for x in e["interval_stat"])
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
