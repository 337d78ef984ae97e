"""The effect registry: every effect the diagnosis knows, with its name, unit, parameter count,
realistic range (used by the validation), kind, forward model (:mod:`.effects`) and fitter
(:mod:`.fitters`).

Kinds: ``geometric`` and ``discrete`` effects are fitted to the images and tested on held-out frames
by cross-fitting (``refit``); ``per_frame`` motion is read off the GPS/INS and tested on every query
frame; ``noise`` effects have no held-out test. To add an effect: write its forward model
``apply(world, theta, dataset, rng) -> TwinWorld`` in :mod:`.effects`, pick or write a fitter
``fitter(ctx, effect) -> Fit`` in :mod:`.fitters`, and add one :class:`~.effects.EffectModel` line
below (docs/diagnosis_architecture.md).
"""

from __future__ import annotations

from . import effects as E
from .effects import EffectModel
from .fitters.geometric import (fit_discrete_effect, fit_geometric_effect, refit_discrete_effect,
                                refit_geometric_effect)
from .fitters.frame_motion import fit_mount_vibration_effect, fit_timestamp_jitter_effect
from .fitters.motion_blur import fit_motion_blur_effect
from .fitters.noise import fit_image_noise_effect, fit_ins_noise_effect
from .fitters.recorded_motion import fit_recorded_motion

_GEO = dict(kind="geometric", fitter=fit_geometric_effect, refit=refit_geometric_effect)
_MOTION = dict(kind="per_frame", fitter=fit_recorded_motion)

CATALOGUE: dict[str, EffectModel] = {e.name: e for e in [
    EffectModel("angular_velocity", 1, (0.1, 1.0), E.apply_angular_velocity, unit="rad/s", **_MOTION),
    EffectModel("readout_time_error", 1, (0.05, 0.3), E.apply_readout_time_error, unit="(rel.)",
                rolling_shutter_only="global shutter: readout is 0", **_GEO),
    EffectModel("lens_distortion", 1, (0.02, 0.15), E.apply_lens_distortion, unit="(k1)", **_GEO),
    EffectModel("ins_noise", 1, (0.02, 0.2), E.apply_ins_noise, kind="noise", unit="m", fitter=fit_ins_noise_effect),
    EffectModel("ins_time_offset", 1, (0.005, 0.05), E.apply_ins_time_offset, unit="s", **_GEO),
    EffectModel("lever_arm", 3, (0.02, 0.2), E.apply_lever_arm, unit="m", **_GEO),
    EffectModel("boresight", 3, (0.002, 0.02), E.apply_boresight, unit="rad", **_GEO),
    EffectModel("focal_error", 1, (0.005, 0.05), E.apply_focal_error, unit="(rel.)", **_GEO),
    EffectModel("acceleration", 1, (1.0, 5.0), E.apply_acceleration, unit="m/s^2", **_MOTION),
    EffectModel("image_noise", 1, (4.0, 30.0), E.apply_image_noise, kind="noise", unit="grey",
                fitter=fit_image_noise_effect),
    EffectModel("motion_blur", 1, (0.002, 0.01), E.apply_motion_blur, kind="noise", unit="s",
                fitter=fit_motion_blur_effect),
    EffectModel("rs_direction", 1, (1.0, 2.0), E.apply_rs_direction, kind="discrete", unit="(code)",
                fitter=fit_discrete_effect, refit=refit_discrete_effect, rolling_shutter_only="global shutter"),
    # Camera-grade calibration and the INS clock (realistic ranges and their reasons: docs/diagnosis.md).
    EffectModel("principal_point", 2, (2.0, 20.0), E.apply_principal_point, unit="px",
                vector_frame="image (x right, y down)", **_GEO),
    EffectModel("k2", 1, (0.01, 0.1), E.apply_k2, unit="(k2)", **_GEO),
    EffectModel("tangential", 2, (3e-4, 3e-3), E.apply_tangential, unit="(p1, p2)",
                vector_frame="OPENCV (p1, p2)", **_GEO),
    EffectModel("aspect", 1, (1e-3, 1e-2), E.apply_aspect, unit="(rel.)", **_GEO),
    EffectModel("ins_clock_drift", 1, (1e-3, 1e-2), E.apply_ins_clock_drift, unit="(rel.)", **_GEO),
    EffectModel("timestamp_jitter", 1, (0.001, 0.01), E.apply_timestamp_jitter, kind="noise", unit="s",
                fitter=fit_timestamp_jitter_effect),
    EffectModel("mount_vibration", 1, (0.02, 0.2), E.apply_mount_vibration, kind="noise", unit="rad/s",
                fitter=fit_mount_vibration_effect),
]}
"""The registry, in the order the fits run and the report lists them before ranking."""

UNITS = {name: e.unit for name, e in CATALOGUE.items()}
