"""Sensor model: optics blur, exposure gain, shot + read noise, 8-bit quantisation.

    signal = gain * value                      (value: rendered linear grey, ~[0, 1])
    blurred = GaussianBlur(signal, psf_sigma_px)
    DN = round(blurred + N(0, shot_gain * blurred) + N(0, read_noise^2) + N(0, extra_sigma^2))

clipped to [0, 255]. The extra term is the ``image_noise`` effect and uses its
own random stream, so switching it on changes nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass
class SensorParams:
    gain: float = 235.0
    psf_sigma_px: float = 0.7
    read_noise: float = 1.0
    shot_gain: float = 0.01


def expose(value: np.ndarray, p: SensorParams, rng: np.random.Generator, extra_sigma: float = 0.0,
           extra_rng: np.random.Generator | None = None) -> np.ndarray:
    """Grey uint8 image from the rendered linear values (see module docstring)."""
    sig = p.gain * value.astype(np.float32)
    if p.psf_sigma_px > 0:
        sig = cv2.GaussianBlur(sig, (0, 0), p.psf_sigma_px, borderType=cv2.BORDER_REFLECT)
    sd = np.sqrt(np.maximum(p.shot_gain * sig, 0.0) + p.read_noise ** 2).astype(np.float32)
    out = sig + sd * rng.standard_normal(sig.shape, dtype=np.float32)
    if extra_sigma > 0:
        out += np.float32(extra_sigma) * (extra_rng or rng).standard_normal(sig.shape, dtype=np.float32)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
