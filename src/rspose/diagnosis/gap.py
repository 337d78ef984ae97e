"""Distances between the real and the twin distributions, and their noise floor.

For a quantity ``q`` with per-frame (or per-point) samples ``A`` (real) and
``B`` (twin), the distance is the absolute difference of medians after a
transform ``g``:

    D_q(A, B) = | median(g(A)) - median(g(B)) |,

``g = log10`` for errors and residuals (D in decades: "the real errors are
10^D times the twin's"), ``g = log10(1 - x)`` for the inlier ratio (the
outlier fraction, floored at 1e-3). The noise floor of ``q``
is the largest distance between twin runs that differ only in their random
seed (never below ``MIN_FLOOR``); ``z_q = D_q / floor_q``. The *gap* of a set
of quantities is the root mean square of their distances.

*Pooled twin* (:func:`pool`, :func:`pooled_floor`, :func:`pooled_perfect_twin_gap`): the twin's
prediction is a distribution, and one seeded run is a noisy draw of it. The held-out gap compares
the real samples with the samples of all ``K`` twin runs pooled, so the twin side's sampling noise
falls by ``sqrt(K)``: the gap of a twin that is exactly right is ``sqrt((1 + 1/K) / 2)`` of the
single-run one (0.82 for ``K = 3``). Its noise floor and its perfect-twin gap are measured by leaving
one run out: the distance of run ``i`` from the pool of the other ``K - 1``, scaled by
``sqrt((1 + 1/K) / (1 + 1/(K - 1)))`` to the spread of one draw against a pool of ``K`` (a median's
sampling spread goes as one over the root of its sample count).

The *perfect-twin gap* (:func:`perfect_twin_gap`) is what the gap would be if the twin were the
whole truth: the mean, over pairs of twin runs that differ only in their seed, of the gap between
them. A real run and a perfect twin are two such runs, so a fitted effect can shrink the gap to
about this value and no further; ``1 - perfect / before`` is the shrink ceiling.
"""

from __future__ import annotations

import itertools

import numpy as np

LOG_QUANTITIES = {"map_error_px", "residual_rs_px", "residual_refined_px", "dtheta_rad", "dt_m", "speed_err_kmh",
                  "gt_residual_px"}
# Ratios enter as the log10 of their complement (inlier ratio -> outlier fraction).
LOG_COMPLEMENT = {"inlier_ratio"}
MIN_FLOOR: dict[str, float] = {}
DEFAULT_MIN_FLOOR = 0.05  # decades


def _g(name: str, x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if name in LOG_QUANTITIES:
        return np.log10(np.maximum(x, 1e-12))
    if name in LOG_COMPLEMENT:
        return np.log10(np.maximum(1.0 - x, 1e-3))
    return x


def distance(name: str, a: np.ndarray, b: np.ndarray) -> float:
    ga, gb = _g(name, a), _g(name, b)
    if len(ga) == 0 or len(gb) == 0:
        return np.nan
    return float(abs(np.median(ga) - np.median(gb)))


def signed_shift(name: str, a: np.ndarray, b: np.ndarray) -> float:
    ga, gb = _g(name, a), _g(name, b)
    if len(ga) == 0 or len(gb) == 0:
        return np.nan
    return float(np.median(ga) - np.median(gb))


def floor(name: str, twin_samples: list[np.ndarray]) -> float:
    ds = [distance(name, a, b) for a, b in itertools.combinations(twin_samples, 2)]
    ds = [d for d in ds if np.isfinite(d)]
    return float(max(max(ds) if ds else 0.0, MIN_FLOOR.get(name, DEFAULT_MIN_FLOOR)))


def perfect_twin_gap(names: list[str], twin_samples: list[dict]) -> float:
    """Mean over pairs of twin runs (dicts quantity -> samples) of the RMS over ``names`` of their
    distances: the gap expected between a real run and a twin that is exactly right (NaN with
    fewer than two runs)."""
    pairs = [rms([distance(n, a[n], b[n]) for n in names]) for a, b in itertools.combinations(twin_samples, 2)]
    pairs = [p for p in pairs if np.isfinite(p)]
    return float(np.mean(pairs)) if pairs else np.nan


def rms(values: list[float]) -> float:
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    return float(np.sqrt(np.mean(v**2))) if len(v) else np.nan


def pool(twin_samples: list[dict]) -> dict:
    """The samples of several twin runs (dicts quantity -> samples) pooled per quantity."""
    keys = set().union(*(t.keys() for t in twin_samples)) if twin_samples else set()
    return {k: np.concatenate([np.asarray(t[k], float).ravel() for t in twin_samples if k in t]) for k in keys}


def _loo_scale(k: int) -> float:
    """Spread of one draw against a pool of ``k`` runs over that against a pool of ``k - 1``."""
    return float(np.sqrt((1.0 + 1.0 / k) / (1.0 + 1.0 / (k - 1))))


def _leave_one_out(twin_samples: list) -> list:
    """``(run i, the other runs pooled)`` for every run ``i``; runs are sample arrays or dicts of them."""
    out = []
    for i, a in enumerate(twin_samples):
        rest = [b for j, b in enumerate(twin_samples) if j != i]
        out.append((a, pool(rest) if isinstance(a, dict) else np.concatenate([np.ravel(b) for b in rest])))
    return out


def pooled_floor(name: str, twin_samples: list[np.ndarray]) -> float:
    """Noise floor of the distance to the pooled twin: the largest leave-one-out distance (scaled to
    a pool of all runs), never below ``MIN_FLOOR``; with one run only the minimum."""
    ds = []
    if len(twin_samples) >= 2:
        ds = [distance(name, a, rest) * _loo_scale(len(twin_samples)) for a, rest in _leave_one_out(twin_samples)]
        ds = [d for d in ds if np.isfinite(d)]
    return float(max(max(ds) if ds else 0.0, MIN_FLOOR.get(name, DEFAULT_MIN_FLOOR)))


def pooled_perfect_twin_gap(names: list[str], twin_samples: list[dict]) -> float:
    """The gap expected between a real run and the pool of ``K`` runs of a twin that is exactly right:
    the mean over runs ``i`` of the RMS over ``names`` of their leave-one-out distances (NaN with
    fewer than two runs)."""
    if len(twin_samples) < 2:
        return np.nan
    gaps = [rms([distance(n, a[n], rest[n]) for n in names]) * _loo_scale(len(twin_samples))
            for a, rest in _leave_one_out(twin_samples)]
    gaps = [g for g in gaps if np.isfinite(g)]
    return float(np.mean(gaps)) if gaps else np.nan
