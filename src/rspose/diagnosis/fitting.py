"""Which effect: every effect of the registry fitted on the fit frames, with held-out evidence.

:func:`fit_all` looks each effect's fitter up in :data:`.registry.CATALOGUE`. With held-out
frames, geometric, discrete and per-frame motion fits get held-out evidence (``held_gain``,
``held_z``): two-fold cross-fitting, the fit of each half tested on the other half's frames
(:func:`.fitters.geometric.frame_costs`) and the per-frame costs of both folds pooled in one
:func:`.fitters.base.consistency_test`. Every frame's gain is measured by a fit that did not see
it, and the test has all query frames behind it, not half. The reported magnitude and interval
are those of the fit-half fit (whose gap shrink is measured on the held-out half).
``cross_fit: false`` tests the fit-half fit on the held-out half only. Nothing of a per-frame
motion effect is fitted to the images (it is read off the GPS/INS), so every query frame is held
out: both halves' costs under the recorded motion are pooled
(:func:`.fitters.recorded_motion.motion_frame_costs`).
"""

from __future__ import annotations

import numpy as np

from .config import DiagnosisConfig
from .effects import EffectModel
from .fitters.base import Fit, FitContext, TwinCalibration, consistency_test
from .fitters.geometric import ConsistencyProblem, frame_costs
from .fitters.recorded_motion import motion_frame_costs
from .registry import CATALOGUE
from .rundata import RunData
from .fitters.noise import clipped_sigma_3d
from .twin import TwinWorld, ins_world
from .twin_run import synthesize_run

TESTABLE_KINDS = ("geometric", "discrete", "per_frame")   # kinds with a held-out consistency test


def pool_folds(fit: Fit, *folds: tuple[np.ndarray, np.ndarray]) -> None:
    """The held-out evidence of ``fit`` from the frame costs (before, after) of one or two folds:
    one :func:`consistency_test` over all their frames, and each fold's own t when there are two."""
    if len(folds) > 1:
        fit.held_folds = tuple(consistency_test(c0, c1)[1] for c0, c1 in folds)
    fit.held_gain, fit.held_z = consistency_test(np.concatenate([c0 for c0, _ in folds]),
                                                 np.concatenate([c1 for _, c1 in folds]))


def fit_one(ctx: FitContext, effect: EffectModel) -> Fit:
    """The registry's fitter of ``effect``; a rolling-shutter-only effect on a global shutter is 0."""
    if effect.rolling_shutter_only and ctx.run.dataset.camera.is_global_shutter:
        return Fit(effect.name, np.zeros(1), 0.0, (0.0, 0.0), note=effect.rolling_shutter_only)
    return effect.fitter(ctx, effect)


def _held_out_folds(ctx: FitContext, held: ConsistencyProblem, effect: EffectModel, fit: Fit) -> list:
    """Frame costs (before, after) of the fit on the held-out frames and, cross-fitting, of the
    held-out half's fit on the fit frames."""
    ds, scale = ctx.run.dataset, ctx.cfg.loss_scale_px
    folds = [frame_costs(held, effect, ctx.base, ds, fit.theta, scale)]
    if ctx.cfg.cross_fit and len(ctx.problem.frames) >= 2 and ctx.problem.n_points > 0:
        other = effect.refit(ctx, held, effect)
        folds.append(frame_costs(ctx.problem, effect, ctx.base, ds, other.theta, scale))
        fit.fold_thetas = (np.array(fit.theta, float), np.array(other.theta, float))
    return folds


def _motion_costs(ctx: FitContext, held: ConsistencyProblem) -> list:
    """Per fold, the frame costs under constant velocity and under each per-frame effect's recorded
    motion (empty on a global shutter or without per-frame effects)."""
    motion = [n for n, e in CATALOGUE.items() if e.kind == "per_frame"]
    if not motion or ctx.run.dataset.camera.is_global_shutter:
        return []
    c = ctx.cfg
    args = (ctx.run.dataset, c.nominal_noise_px, c.motion_window_s, c.loss_scale_px)
    other_half = len(ctx.problem.frames) >= 2 and ctx.problem.n_points > 0
    return [motion_frame_costs(p, motion, *args) for p in ([held, ctx.problem] if other_half else [held])]


def fit_all(run: RunData, fit_frames: list[int], cfg: DiagnosisConfig, twin: TwinCalibration,
            held_frames: list[int] | None = None) -> dict[str, Fit]:
    """Every effect of the registry fitted on ``fit_frames``, with held-out evidence on
    ``held_frames`` (see the module docstring)."""
    base = ins_world(run.dataset, cfg.nominal_noise_px, cfg.nominal_noise_dof)
    prob = ConsistencyProblem(run, fit_frames, seed=cfg.seed)
    held = ConsistencyProblem(run, held_frames, seed=cfg.seed) if held_frames else None
    ctx = FitContext(run, list(fit_frames), cfg, base, prob, twin)
    testable = held is not None and len(held.frames) >= 2 and held.n_points > 0
    motion_costs = _motion_costs(ctx, held) if testable else []
    fits: dict[str, Fit] = {}
    for name, eff in CATALOGUE.items():
        fits[name] = fit_one(ctx, eff)
        if not testable or (eff.rolling_shutter_only and run.dataset.camera.is_global_shutter):
            continue
        if eff.kind == "per_frame":
            if motion_costs:
                pool_folds(fits[name], *[(c0, c1[name]) for c0, c1 in motion_costs])
        elif eff.refit is not None:
            pool_folds(fits[name], *_held_out_folds(ctx, held, eff, fits[name]))
    return fits


def twin_calibration(run: RunData, twin_frames, fit_frames: list[int], blur_twin=None) -> TwinCalibration:
    """What the noise fits compare with, from a nominal twin run's frame table ``twin_frames``:
    per-frame RMS residuals at nominal noise and the centre scatter (the statistic of
    :func:`.fitters.noise.fit_ins_noise`) on the fit frames."""
    t = twin_frames[twin_frames.frame_id.isin(fit_frames) & (twin_frames.method == "rs_refined")]
    scatter = clipped_sigma_3d(t.dt_m.to_numpy(float) ** 2)
    return TwinCalibration(t.residual_px.to_numpy(float), scatter, blur_twin)


def blur_twin(run: RunData, nominal: TwinWorld, map_cfg: dict | None):
    """``tau -> run``: the nominal twin with an exposure ``tau``, synthesized with one seed for every
    ``tau`` (common random numbers), which calibrates the motion-blur fit
    (:func:`.fitters.motion_blur.fit_motion_blur`)."""
    blur = CATALOGUE["motion_blur"]

    def synthesize(tau: float) -> RunData:
        world = blur.apply(nominal, np.array([tau]), run.dataset, np.random.default_rng(0)) if tau > 0 else nominal
        return synthesize_run(run, world, seed=1000, map_cfg=map_cfg)

    return synthesize
