"""Typed configuration of the sim-to-real diagnosis: the one place its defaults live.

:class:`DiagnosisConfig` holds every key the diagnosis reads, with the values ``make diagnose``
runs with; ``configs/diagnosis.yaml`` and ``--set diagnosis.KEY=VALUE`` only override them, checked
by :mod:`rspose.config` (an unknown key or a wrong type is a one-line error naming the key and the
file). What each measured constant measures, and the command that regenerates it, is in
``docs/diagnosis_constants.md``.

:func:`as_config` turns what callers hand the diagnosis (None, a partial mapping of overrides, or a
config) into a :class:`DiagnosisConfig`; :meth:`DiagnosisConfig.as_dict` is its plain form, written
as ``diagnosis.json``'s ``config`` and carried in a twin world's ``params``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Literal

from .. import config as C

RESIDUAL_MODES = ("always", "fallback", "not_with_consistency_alone")
TIE_BREAKS = ("consistency", "explained")
INS_NOISE_RESPONSES = ("quadratic", "piecewise")


@dataclass
class DiagnosisConfig:
    """Every key of the diagnosis (the measured constants: ``docs/diagnosis_constants.md``)."""

    # The nominal twin's keypoint noise (px per axis) and its Student-t degrees of freedom.
    nominal_noise_px: float = 0.23
    nominal_noise_dof: float = 3.0
    nominal_core_noise_px: float | None = None   # the nominal twin's core noise (None: nominal_noise_px)
    nominal_unstable_share: float = 0.0          # share of tracks that are unstable features
    nominal_unstable_px: float = 0.0             # their error, RMS per axis in every view
    # image_noise forward model: f(g) = k (g / 10)^p px per axis (effects.image_noise_px).
    image_noise_px_at_10_grey: float = 0.305
    image_noise_exponent: float = 0.341
    image_noise_calibration_log_sd: float = 0.096
    motion_window_s: float = 0.1                 # the twin's constant-velocity window (+- s)
    nominal_curvature_window_s: float = 0.1      # > 0: the twin's rotation bends as the GPS/INS records
    # angular_velocity image shear: k_w shear / (shear + s_w) px per axis (warp).
    shake_warp_px: float = 0.103
    shake_warp_half_shear: float = 0.0088
    # motion_blur: k_b max(L - L_0, 0) px along the motion, r_b times that across (blur).
    blur_noise_slope: float = 0.056
    blur_noise_onset_px: float = 0.84
    blur_across_ratio: float = 0.49
    loss_scale_px: float = 1.0                   # Cauchy scale of the consistency fit
    n_twin_seeds: int = 3                        # nominal twin runs (the noise floor is their spread)
    pooled_twin: bool = True                     # held-out gap against all twin runs pooled (gap.pool)
    z_threshold: float = 3.0                     # a stage has a gap when distance / floor >= this
    gap_factor: float = 2.0                      # the error gap is real when >= this x its floor
    min_explained: float = 0.5                   # the verdict explains >= this share
    ambiguity_margin: float = 0.15
    ambiguity_correlation: float = 0.7
    ambiguity_tie_break: Literal["consistency", "explained"] = "consistency"
    # An effect is ambiguous with a named one when their fits correlate by at least this in the joint
    # information (diagnosis.named): at 0.9 the named magnitude's sd grows by 1 / sqrt(1 - 0.81) = 2.3x
    # when the other effect is fitted beside it, i.e. the data hold under a fifth of the information
    # that would tell the two apart from the one alone.
    named_ambiguity_correlation: float = 0.9
    # A joint model starts under a noise or per-frame verdict from the confirmed cross-fitted fit
    # that explains >= min_explained alone with the largest held-out gain, when that gain is >= this;
    # every later member needs it too (diagnosis.named.joint_start, step_gain). Chosen on open-world
    # rounds 1-2: GPS/INS noise alone let geometric fits confirm at <= 2.2 % gain (explaining <= 32 %).
    joint_under_noise_min_gain: float = 0.1
    z_consistency: float = 3.0                   # a fit is confirmed when its held-out t >= this ...
    min_consistency_gain: float = 0.01           # ... and its held-out gain >= this
    residual_gap_factor: float = 3.0
    residual_component: Literal["always", "fallback", "not_with_consistency_alone"] = "not_with_consistency_alone"
    cross_fit: bool = True                       # each half's fit tested on the other half
    min_magnitude: dict[str, float] = field(default_factory=lambda: {
        "angular_velocity": 0.08, "acceleration": 0.5, "ins_noise": 0.015, "motion_blur": 0.012,
        "image_noise": 3.0})                     # reporting floors, in the effects' units
    bootstrap_replicates: int = 2
    bootstrap_noise_dof: float = math.inf
    ins_noise_bootstrap_replicates: int = 8
    ins_noise_response: Literal["quadratic", "piecewise"] = "piecewise"
    systematic_rel: dict[str, float] = field(default_factory=lambda: {"geometric": 0.0175, "per_frame": 0.04})
    residual_attenuation: dict[str, float] = field(default_factory=lambda: {
        "angular_velocity": 0.9603, "boresight": 0.9201, "focal_error": 0.9689, "ins_time_offset": 0.9888,
        "lens_distortion": 1.0090, "readout_time_error": 0.9668})
    seed: int = 0

    def as_dict(self) -> dict:
        """The plain mapping of every key (JSON-able)."""
        return C.to_dict(self)


def as_config(cfg: "DiagnosisConfig | Mapping | None", source: str = "<diagnosis overrides>") -> DiagnosisConfig:
    """``cfg`` as a :class:`DiagnosisConfig`: a config is returned as is, a mapping overrides the
    defaults (checked: unknown keys and wrong types raise :class:`rspose.config.ConfigError`)."""
    if isinstance(cfg, DiagnosisConfig):
        return cfg
    return C.build(DiagnosisConfig, dict(cfg or {}), source)


def load_diagnosis_config(path: str | Path | None, overrides: list[str] | tuple[str, ...] = ()) -> DiagnosisConfig:
    """The diagnosis configuration: the file at ``path`` (a missing file is an error; None: the
    defaults) with ``KEY=VALUE`` overrides, every key and value checked."""
    return C.load(DiagnosisConfig, path, list(overrides))


def setting(params: Mapping | None, key: str):
    """``params[key]``, or the :class:`DiagnosisConfig` default of ``key`` when ``params`` lacks it
    (a twin world built outside the diagnosis carries no or partial ``params``)."""
    if params is not None and key in params:
        return params[key]
    return getattr(_defaults(), key)


@lru_cache(maxsize=1)
def _defaults() -> DiagnosisConfig:
    """One default instance for :func:`setting` (read only)."""
    return DiagnosisConfig()
