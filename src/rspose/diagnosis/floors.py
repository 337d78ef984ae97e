"""Detection floors: the smallest magnitude of an effect the diagnosis detects, measured on trials.

The floor of an effect on a drive is the 50 % point of its detection curve: the magnitude ``m*``
that best separates the trials whose effect was named (detected) from those where it was not,

    m* = argmin_c  #{detected, |m| < c} + #{missed, |m| >= c},

taken at the geometric mean of the two trial magnitudes it falls between (ties: the smallest such
``c``). This is a step-function fit of the detection rate to the trials, and needs trials on both
sides to be a measurement:

* the cut below every trial (every trial detected, or too few missed to move it): the floor lies
  below the smallest magnitude tried. For effects whose held-out evidence scales like ``m^2``
  (geometric, discrete and per-frame motion effects: the gain and the frame t both grow with the
  square of a small effect), it is estimated from the smallest trial,
  ``max(m sqrt(min_gain / gain), m sqrt(z_min / z))``, capped at that trial's magnitude; for the
  others it is that smallest magnitude, an upper bound.
* the cut above every trial (no trial detected, or too few): the floor lies above the largest
  magnitude tried (reported as that magnitude).

An effect is *validatable* on a drive when ``2 m* <= max`` of its realistic range: the issue's
validation draws magnitudes in ``[2 m*, max]``.
"""

from __future__ import annotations

import numpy as np

KINDS = ("50 % point of the detection curve", "estimate (held-out evidence ~ m^2)",
         "upper bound (smallest magnitude tried, all detected)", "above the largest magnitude tried")


def step_floor(m: np.ndarray, detected: np.ndarray) -> tuple[float, int]:
    """The 50 % point of the detection curve (module docstring) and where it lies: ``(c, -1)`` below
    every trial, ``(c, 1)`` above every trial (``c`` is then that end's magnitude), ``(c, 0)`` between
    two trials."""
    m = np.abs(np.asarray(m, float))
    det = np.asarray(detected, bool)
    order = np.argsort(m, kind="stable")
    m, det = m[order], det[order]
    # errors when the cut lies just below trial k (trials 0..k-1 called missed, k..n-1 detected)
    det_below = np.concatenate([[0], np.cumsum(det)])
    miss_above = np.concatenate([[0], np.cumsum((~det)[::-1])])[::-1]
    k = int(np.argmin(det_below + miss_above))  # the first minimum: the smallest cut
    if k == 0:
        return float(m[0]), -1
    if k == len(m):
        return float(m[-1]), 1
    return (float(np.sqrt(m[k - 1] * m[k])) if m[k - 1] > 0 else float(m[k])), 0


def detection_floor(m, detected, gain=None, z=None, scales_as_m2: bool = False,
                    min_gain: float = 0.01, z_min: float = 3.0) -> tuple[float, str]:
    """``(floor, kind)`` of one effect from its trials' magnitudes and detections (module docstring)."""
    m = np.abs(np.asarray(m, float))
    detected = np.asarray(detected, bool)
    if len(m) == 0:
        return float("nan"), "no trials"
    c, side = step_floor(m, detected)
    if side == 0:
        return c, KINDS[0]
    if side == 1:
        return c, KINDS[3]
    i = int(np.argmin(m))  # the detection curve is above 50 % at every magnitude tried
    if scales_as_m2 and gain is not None and z is not None:
        g, t = float(np.asarray(gain, float)[i]), float(np.asarray(z, float)[i])
        if g > 0 and t > 0:
            est = max(m[i] * np.sqrt(min_gain / g), m[i] * np.sqrt(z_min / t))
            return float(min(est, m[i])), KINDS[1]
    return float(m[i]), KINDS[2]


def validatable(floor: float, realistic_max: float) -> bool:
    """Whether ``[2 floor, max]`` is a non-empty validation range."""
    return bool(np.isfinite(floor) and 2.0 * floor <= realistic_max)
