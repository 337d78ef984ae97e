"""Keypoint noise of a motion-blurred image (the twin's ``motion_blur`` forward model).

An exposure ``tau`` smears a feature moving at image velocity ``u`` (px/s) over the blur length
``L = |u| tau`` px. The smear is symmetric about where the feature is at the row's time, so a
keypoint stays there on average; it strays by extra noise that starts once the smear passes about a
pixel and then grows linearly:

    sigma_along(L)  = k_b max(L - L_0, 0)        px, along u,
    sigma_across(L) = r_b sigma_along(L)          px, across u,

``k_b = blur_noise_slope``, ``L_0 = blur_noise_onset_px``, ``r_b = blur_across_ratio`` in
``configs/diagnosis.yaml``: a property of the detector and the renderer, measured on paired renders
by ``scripts/measure_blur_response.py`` (``make measure-blur-response``). For comparison, a box of
length L has a standard deviation of ``L / sqrt(12)``, about six times the measured slope. The features
that blur removes need no model: the twin regenerates the observations the real run has.
"""

from __future__ import annotations

import numpy as np

from .config import DiagnosisConfig

# Measured on diag seeds 9401-9402 (make measure-blur-response; configs/diagnosis.yaml holds the values in use).
DEFAULT_SLOPE = DiagnosisConfig.blur_noise_slope
DEFAULT_ONSET_PX = DiagnosisConfig.blur_noise_onset_px
DEFAULT_ACROSS_RATIO = DiagnosisConfig.blur_across_ratio
# The diagnosis config keys of that law, which a TwinWorld carries in its params.
BLUR_KEYS = ("blur_noise_slope", "blur_noise_onset_px", "blur_across_ratio")


def blur_noise_px(length_px, slope: float = DEFAULT_SLOPE, onset_px: float = DEFAULT_ONSET_PX) -> np.ndarray:
    """``sigma_along = k_b max(L - L_0, 0)``: the extra keypoint noise (px) along the image motion of a
    feature blurred over ``length_px``."""
    return float(slope) * np.maximum(np.asarray(length_px, float) - float(onset_px), 0.0)


def fit_blur_law(length_px, along_px, across_px, weights) -> tuple[float, float, float]:
    """``(k_b, L_0, r_b)`` of the law from binned measurements: the blur lengths of the bins, the
    excess noise along and across the image motion in each, and their weights (pair counts).
    ``k_b, L_0`` by weighted least squares on the along excess; ``r_b`` by weighted least squares of
    the across excess on ``sigma_along(L)``. Non-finite bins are ignored."""
    from scipy.optimize import least_squares

    L, al, ac, w = (np.asarray(v, float) for v in (length_px, along_px, across_px, weights))
    ok = np.isfinite(L) & np.isfinite(al) & np.isfinite(w) & (w > 0)
    if ok.sum() < 2:
        return np.nan, np.nan, np.nan
    sw = np.sqrt(w[ok] / w[ok].max())
    res = least_squares(lambda q: sw * (blur_noise_px(L[ok], q[0], q[1]) - al[ok]),
                        x0=[0.05, 1.0], bounds=([0.0, 0.0], [2.0, 10.0]))
    k, L0 = (float(v) for v in res.x)
    ok2 = ok & np.isfinite(ac)
    m = blur_noise_px(L[ok2], k, L0)
    r = float(np.sum(w[ok2] * m * ac[ok2]) / np.sum(w[ok2] * m * m)) if np.any(m > 0) else np.nan
    return k, L0, r
