"""What every fitter returns (:class:`Fit`) and the statistics the held-out tests share.

The 90 % intervals are ``theta* +- Z90 sigma``; :func:`robust_cost` is the Cauchy loss
``rho(r) = s^2 log(1 + (r / s)^2)`` of the consistency fits; :func:`consistency_test` is the
held-out test of a fit from per-frame costs; :func:`correlation` compares two geometric fits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..config import DiagnosisConfig
from ..rundata import RunData
from ..twin import TwinWorld

Z90 = 1.6448536269514722

@dataclass
class Fit:
    name: str
    theta: np.ndarray
    magnitude: float
    interval: tuple[float, float]
    cost_ratio: float = 1.0          # robust cost after / before (geometric effects)
    note: str = ""
    direction: np.ndarray | None = None  # weighted residual change along the fit (geometric effects)
    at_bound: bool = False               # the fit stopped at the search bound (a model mismatch)
    held_gain: float = float("nan")      # held-out robust cost reduction, relative (geometric, discrete, per-frame)
    held_z: float = float("nan")         # ... its frame-level t statistic
    held_folds: tuple | None = None      # the t of each cross-fitting fold alone (fit half -> held half, reverse)
    attenuation: float = 1.0             # bootstrap attenuation removed from the magnitude (:mod:`.bias`)
    detection_interval: tuple | None = None  # the raw statistic's interval, when the magnitude's is an inverted response
    cov: np.ndarray | None = None        # sandwich covariance of theta (geometric effects)
    fold_thetas: tuple | None = None     # the raw fits of both cross-fitting folds (fit half, held half)

    def identifiable(self, realistic_max: float) -> bool:
        """The data pin the magnitude down: a finite 90 % interval no wider than twice the realistic
        maximum, and a fit inside the search bounds."""
        lo, hi = self.interval
        return bool(np.isfinite(lo) and np.isfinite(hi) and (hi - lo) <= 2.0 * realistic_max and not self.at_bound)

    def significant(self) -> bool:
        """The 90 % interval excludes zero: that of the raw statistic when there is one
        (``detection_interval``: presence is tested on the statistic; the bias-corrected magnitude's
        interval maps the statistic's spread through a response that is flat near zero)."""
        lo, hi = self.detection_interval or self.interval
        return bool((lo > 0 and hi > 0) or (lo < 0 and hi < 0))



def consistency_test(c0: np.ndarray, c1: np.ndarray) -> tuple[float, float]:
    """Held-out evidence from per-frame costs before (``c0``) and after (``c1``) the fit:
    ``d_f = c0_f - c1_f``, ``g_f = d_f / c0_f``; the relative gain ``sum d_f / sum c0_f`` and the
    t statistic ``mean(g) / (sd(g) / sqrt(n))`` over the frames (observations of one frame are not
    independent; frames nearly are). NaN with fewer than two frames."""
    c0, c1 = np.asarray(c0, float), np.asarray(c1, float)
    if len(c0) < 2:
        return float("nan"), float("nan")
    gain = float((c0 - c1).sum() / max(c0.sum(), 1e-300))
    g = (c0 - c1) / np.maximum(c0, 1e-300)      # per-frame relative gains: comparable across frames
    sd = float(np.std(g, ddof=1))
    z = float(np.mean(g) / (sd / np.sqrt(len(g)))) if sd > 0 else (np.inf if np.mean(g) > 0 else 0.0)
    return gain, z



def correlation(a: Fit, b: Fit) -> float | None:
    """Correlation of two geometric fits: |cos| of their residual directions (1 = indistinguishable)."""
    if a.direction is None or b.direction is None or len(a.direction) != len(b.direction):
        return None
    na, nb = np.linalg.norm(a.direction), np.linalg.norm(b.direction)
    if na == 0 or nb == 0:
        return None
    return float(abs(a.direction @ b.direction) / (na * nb))


def robust_cost(r: np.ndarray, scale: float) -> np.ndarray:
    """The Cauchy loss ``scale^2 log(1 + (r / scale)^2)`` of each residual."""
    return scale**2 * np.log1p((r / scale) ** 2)


@dataclass
class TwinCalibration:
    """What the noise fits compare the real run with, from the nominal twin: per-frame RMS refined
    inlier residuals (px) and the centre scatter (m, :func:`.noise.clipped_sigma_3d`) on the fit
    frames, and ``blur_twin(tau) -> RunData``, the twin synthesized with an exposure ``tau``."""
    residual_rms_px: np.ndarray
    centre_scatter_m: float
    blur_twin: Callable[[float], RunData] | None = None


@dataclass
class FitContext:
    """The inputs every fitter takes: the real run, its fit frames, the configuration, the world
    the effects are added to (the GPS/INS with the nominal noise), the consistency problem of the fit
    frames (:class:`.geometric.ConsistencyProblem`) and the twin's calibration."""
    run: RunData
    frames: list[int]
    cfg: DiagnosisConfig
    base: TwinWorld
    problem: Any
    twin: TwinCalibration
