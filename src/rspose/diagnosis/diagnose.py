"""The sim-to-real diagnosis of one dataset (issue 6): where, which, how far it shrinks.

1. Twin runs of the nominal world with ``n_twin_seeds`` seeds give, per
   quantity, the twin's distribution and the noise floor (:mod:`.gap`).
2. **Where** (:mod:`.where`): per stage (:data:`.stats.STAGES`) the real and twin statistics
   side by side, ``z = D / floor``; the first stage with ``z >= z_threshold``
   in a quantity where the real run is *worse* than the twin.
   Hybrid runs attribute the error: the twin with a perfect map (queries
   localised against the scene itself), the twin, and the real run.
3. **Which**: every effect is fitted on the *fit* half of the query frames
   (even positions in frame order, :mod:`.fitting`); a geometric or discrete fit is
   tested on the *held-out* half (robust consistency cost of its observations,
   :func:`.fitters.base.consistency_test`), cross-fitted: the fit of the held-out half is
   tested on the fit half too and the frames of both folds are pooled; each effect is added to the twin at its
   fitted magnitude (common random numbers: the same noise as the nominal twin)
   and the gap of the ground-truth errors is measured on the held-out half
   before and after (with ``pooled_twin``, against the nominal and the effect's
   twin runs of every seed pooled, :func:`.gap.pool`). A geometric fit the held-out test confirms is first
   freed of its attenuation by a parametric bootstrap (:mod:`.bias`), which also
   widens its interval by the size of the correction; a significant ``ins_noise``
   fit is freed of its (much larger, sigma-dependent) attenuation by inverting
   its bootstrapped response to sigma (:func:`.bias.bootstrap_ins_noise`; its
   significance stays that of the raw scatter statistic). Every interval
   gets a relative systematic term (:mod:`.systematic`). The verdict (:func:`.decision.decide`): ``none`` when no gap
   component (errors, consistency, residuals) is real; else the candidate (identifiable,
   non-zero, above its reporting floor, and for a geometric fit confirmed on the
   held-out half) explaining most, if it explains at least ``min_explained``;
   else ``unexplained``. Candidates whose explained share is within
   ``ambiguity_margin`` of the best form the ``ambiguous`` set when their fits
   correlate (``|rho| >= ambiguity_correlation``, rho the cosine of their
   directions in residual space, i.e. the correlation of their linearised joint
   estimates; unknown for non-geometric effects, which then count as ambiguous). Within an
   ambiguous set of confirmed geometric fits the verdict is the one with the largest held-out
   consistency gain (:func:`.decision.tie_break`).
4. **Several effects at once** (:mod:`.joint`, :mod:`.named`): from the single-effect decision's
   first cross-fitted candidate, effects are added one at a time while each addition passes the
   cross-fitted held-out test conditional on the effects already selected; the selected effects
   are refitted jointly (one covariance). ``named`` lists them with the per-frame and noise effects
   that pass their own tests; ``verdict`` is the first of ``named``.
5. **What it could have seen** (:mod:`.mdb`): per geometric effect, the minimal detectable bias of
   the held-out test on all query frames, about the named joint model (its other members profiled
   out); :func:`.decision.decide` writes each effect's ``mdb`` from those measurements.
6. **How far it shrinks** in the estimator: when the verdict is a correctable error of the declared
   model, the real observations of the held-out frames are re-run through the map, localize and
   evaluate stages with it corrected (:mod:`.correct`; ``report["correction"]``).
7. **Where the residual lives** (:mod:`.residual_location`): the real refined residuals' excess
   over the twin's by readout band, image region and query frame, and the bin it concentrates in
   (``report["residual_location"]``; the pointer of an ``unexplained`` verdict).

Reads only the dataset folder and the pipeline's outputs.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from . import gap as G
from .bias import correct_attenuation
from .config import DiagnosisConfig, as_config
from .correct import CORRECTABLE, corrected_errors, corrected_world, median_errors, rerun
from .decision import decide
from .effects import nominal_twin_with_params
from .fitters.base import Fit, correlation
from .fitting import blur_twin, fit_all, twin_calibration
from .joint import select_joint
from .mdb import mdb_information, mdb_reference
from .registry import CATALOGUE
from .residual_location import residual_location
from .result import DiagnosisReport, EffectEstimate, HeldOutGap
from .rundata import RunData
from .stats import GAP_QUANTITIES, RESIDUAL_QUANTITY, frame_table_real, frame_table_twin, samples
from .twin import TwinWorld
from .twin_run import merge_profiles, residual_profile, run_twin
from .where import stage_gaps


@dataclass
class Diagnosis:
    """The report (JSON form) and what its PDF plots."""
    report: dict
    real_table: Any
    twin_tables: list
    effect_tables: dict = field(default_factory=dict)
    real_map_error: Any = None
    twin_map_error: Any = None
    real_residuals: dict | None = None
    twin_residuals: dict | None = None
    twin_samples: list | None = None   # per nominal twin run, its samples per quantity (stats.samples)


@dataclass
class HeldOut:
    """The held-out frames' samples, real and nominal twin (pooled or the first run), the gap quantities."""
    real: dict
    nominal: dict
    quantities: list[str]
    gap: HeldOutGap


class _Phases:
    """Wall time per phase of the diagnosis, for ``report["timings_s"]``."""

    def __init__(self):
        self.timings: dict[str, float] = {}
        self._t = time.perf_counter()

    def end(self, name: str) -> None:
        now = time.perf_counter()
        self.timings[name] = self.timings.get(name, 0.0) + now - self._t
        self._t = now


def diagnose_run(run: RunData, cfg: DiagnosisConfig | Mapping | None = None, map_cfg: dict | None = None,
                 progress=None) -> Diagnosis:
    """The diagnosis of ``run`` (see the module docstring); ``cfg`` overrides the defaults."""
    c = as_config(cfg)
    t_start, phases, say = time.perf_counter(), _Phases(), progress or (lambda msg: None)
    q = run.query_ids
    fit_frames, held_frames = q[0::2], q[1::2]
    nominal = nominal_twin_with_params(run.dataset, c.as_dict())
    seeds = [1000 * (k + 1) for k in range(c.n_twin_seeds)]
    twins = []
    for k, twin_seed in enumerate(seeds):
        say(f"twin run {k + 1}/{len(seeds)}")
        twins.append(run_twin(run, nominal, seed=twin_seed, map_cfg=map_cfg))
    twin_tables = [frame_table_twin(t.frames) for t in twins]
    real_table = frame_table_real(run)
    twin_s = [samples(tt, t.map_error_px) for tt, t in zip(twin_tables, twins)]
    phases.end("nominal_twins")
    stages = stage_gaps(samples(real_table, run.error_px), twin_s)
    say("hybrid run (perfect map)")
    hybrids = hybrid_medians(run, nominal, twin_tables[0], real_table, map_cfg)
    phases.end("hybrid")
    held = held_out_gap(run, real_table, twins, twin_tables, held_frames, c.pooled_twin)
    say("fitting effects")
    calib = twin_calibration(run, twins[0].frames, fit_frames, blur_twin(run, nominal, map_cfg))
    fits = fit_all(run, fit_frames, c, calib, held_frames)
    phases.end("fits")
    fits = correct_attenuation(fits, run, c, fit_frames, calib.centre_scatter_m, map_cfg, say)
    phases.end("bootstraps")
    effects, effect_tables = effect_estimates(fits, run, nominal, c, held, held_frames,
                                              seeds if c.pooled_twin else seeds[:1], map_cfg, say)
    report = DiagnosisReport(run.dataset.name, effects, fit_correlations(fits), stages, held.gap, hybrids,
                             {"fit_frames": fit_frames, "held_out_frames": held_frames}, c.as_dict()).to_dict()
    decide(report, c)
    phases.end("effect_twins_and_report")
    say("joint model of the cross-fitted effects")
    report["joint"] = select_joint(run, fit_frames, held_frames, c, fits, report["joint_start"], say)
    phases.end("joint")
    decide(report, c)
    say("minimal detectable biases")
    report["mdb_information"] = mdb_information(run, q, c, mdb_reference(report, c), say)
    phases.end("mdb")
    decide(report, c)
    real_profile = real_residual_profile(run)
    report["residual_location"] = residual_location(
        real_profile, [t.residuals for t in twins], run.dataset.camera,
        {f: run.dataset.t_first_row(f) for f in q})
    report["prediction"] = prediction(held.real, held.nominal, report["effects"], report["verdict"])
    say("re-running the estimator with the verdict corrected")
    report["correction"] = correction_runs(run, report, held_frames, map_cfg)
    phases.end("effect_twins_and_report")
    report["timings_s"] = phases.timings
    report["runtime_s"] = time.perf_counter() - t_start
    return Diagnosis(report, real_table, twin_tables, effect_tables, run.error_px, twins[0].map_error_px,
                     real_profile, twins[0].residuals, twin_s)


def hybrid_medians(run: RunData, nominal: TwinWorld, twin_table, real_table, map_cfg) -> dict:
    """Medians of the twin with a perfect map (queries localised against the scene itself), the
    twin and the real run: they attribute the error to the map or the localisation."""
    perfect = run_twin(run, nominal, seed=1000, map_cfg=map_cfg, perfect_map=True)
    return {"twin_perfect_map": _medians(frame_table_twin(perfect.frames)), "twin": _medians(twin_table),
            "real": _medians(real_table)}


def held_out_gap(run: RunData, real_table, twins, twin_tables, held_frames: list[int], pooled: bool) -> HeldOut:
    """The gap of the held-out frames' errors (RMS over the quantities of the distances, :mod:`.gap`)
    against the nominal twin (every run pooled, or the first), its floor, the perfect-twin gap and
    the residual component."""
    held_real = samples(real_table, run.error_px, held_frames)
    held_twin = [samples(tt, t.map_error_px, held_frames) for tt, t in zip(twin_tables, twins)]
    quantities = [qn for qn in GAP_QUANTITIES if np.isfinite(held_real[qn]).any()]
    held_nominal = G.pool(held_twin) if pooled else held_twin[0]
    floor_of = G.pooled_floor if pooled else G.floor
    before = G.rms([G.distance(qn, held_real[qn], held_nominal[qn]) for qn in quantities])
    floor = G.rms([floor_of(qn, [t[qn] for t in held_twin]) for qn in quantities])
    perfect = (G.pooled_perfect_twin_gap if pooled else G.perfect_twin_gap)(quantities, held_twin)
    rq = RESIDUAL_QUANTITY
    residuals = {"quantity": rq, "before": G.distance(rq, held_real[rq], held_nominal[rq]),
                 "shift": G.signed_shift(rq, held_real[rq], held_nominal[rq]),
                 "floor": floor_of(rq, [t[rq] for t in held_twin])}
    gap = HeldOutGap(before, floor, _finite_or_none(perfect), quantities,
                     {k: (_finite_or_none(v) if k != "quantity" else v) for k, v in residuals.items()}, pooled)
    return HeldOut(held_real, held_nominal, quantities, gap)


def effect_estimates(fits: dict[str, Fit], run: RunData, nominal: TwinWorld, c: DiagnosisConfig, held: HeldOut,
                     held_frames: list[int], seeds: list[int], map_cfg, say) -> tuple[list[EffectEstimate], dict]:
    """Each effect added to the twin at its fitted parameters, run on the held-out frames with the
    nominal runs' seeds (common random numbers: the difference is the effect's), and the held-out
    gap measured with it; also the first effect twin's frame table per effect."""
    effects, tables_of = [], {}
    rq = RESIDUAL_QUANTITY
    for name, fit in fits.items():
        say(f"twin with {name}")
        world = CATALOGUE[name].apply(nominal, fit.theta, run.dataset, np.random.default_rng(c.seed + 7))
        tws = [run_twin(run, world, seed=sd, frames=held_frames, map_cfg=map_cfg) for sd in seeds]
        tables = [frame_table_twin(tw.frames) for tw in tws]
        tables_of[name] = tables[0]
        hs = G.pool([samples(t, tw.map_error_px, held_frames) for t, tw in zip(tables, tws)])
        after = G.rms([G.distance(qn, held.real[qn], hs[qn]) for qn in held.quantities])
        effects.append(estimate(fit, held.gap.before, after, G.distance(rq, held.real[rq], hs[rq]),
                                pd.concat(tables, ignore_index=True)))
    return effects, tables_of


def estimate(fit: Fit, gap_before: float, gap_after: float, residual_after: float, table) -> EffectEstimate:
    """The report's record of one effect's fit and its held-out gap."""
    eff = CATALOGUE[fit.name]
    explained = 1.0 - gap_after / gap_before if gap_before > 0 else 0.0
    return EffectEstimate(
        name=fit.name, magnitude=fit.magnitude, interval=[float(fit.interval[0]), float(fit.interval[1])],
        theta=[float(x) for x in np.atleast_1d(fit.theta)],
        explained_errors=float(np.clip(explained, -1.0, 1.0)) if np.isfinite(explained) else -1.0,
        gap_before=gap_before, gap_after=gap_after, residual_after=_finite_or_none(residual_after),
        cost_ratio=fit.cost_ratio, note=fit.note,
        held_gain=_finite_or_none(fit.held_gain), held_z=_finite_or_none(fit.held_z),
        held_z_folds=[_finite_or_none(z) for z in fit.held_folds] if fit.held_folds else None,
        attenuation=fit.attenuation,
        detection_interval=list(fit.detection_interval) if fit.detection_interval else None,
        identifiable=fit.identifiable(eff.realistic_range[1]), significant=fit.significant(), kind=eff.kind,
        median_dtheta_rad=_median(table, "dtheta_rad"), median_dt_m=_median(table, "dt_m"))


def fit_correlations(fits: dict[str, Fit]) -> dict:
    """Per pair of fits, :func:`.fitters.base.correlation` (None where it is not defined)."""
    names = list(fits)
    return {a: {b: correlation(fits[a], fits[b]) for b in names if b != a} for a in names}


def real_residual_profile(run: RunData) -> dict:
    prof = []
    for f in run.query_ids:
        q = run.queries[f]
        p = q.poses.get("rs_refined")
        m = q.inliers.get("rs_refined")
        if p is None or m is None or not m.any():
            continue
        prof.append(residual_profile(run.dataset.camera, p, q.xy[m], run.xyz[q.point[m]], f))
    return merge_profiles(prof)


def correction_runs(run: RunData, report: dict, frames: list[int], map_cfg: dict | None) -> dict | None:
    """The held-out real errors re-run with the verdict, and every member of its ambiguous set,
    corrected in the estimator (:mod:`.correct`), as ``effect["corrected_real"]``; returns the
    verdict's (None when it is not a correctable effect). The model as declared is re-run once."""
    names = [n for n in dict.fromkeys([report["verdict"], *report["ambiguous"]]) if n in CORRECTABLE]
    if not names:
        return None
    declared = median_errors(rerun(run, corrected_world(run, None, None), frames, map_cfg))
    by = {e["name"]: e for e in report["effects"]}
    for n in names:
        # The reported magnitude: the fit's parameters freed of their residual attenuation.
        theta = np.asarray(by[n]["theta"], float) / float(by[n].get("residual_attenuation") or 1.0)
        by[n]["corrected_real"] = corrected_errors(run, n, theta, frames, map_cfg, declared)
    return by[report["verdict"]].get("corrected_real")


def prediction(held_real: dict, held_twin: dict, effects: list[dict], verdict: str) -> dict:
    """Median errors on the held-out half: real, the nominal twin's, and the twin with the verdict's
    fitted effect (the nominal twin when the verdict is none or unexplained)."""
    def med(x):
        x = np.asarray(x, float)
        x = x[np.isfinite(x)]
        return float(np.median(x)) if len(x) else None

    best = next((e for e in effects if e["name"] == verdict), None)
    out = {}
    for q in ("dtheta_rad", "dt_m"):
        out[q] = {"real": med(held_real[q]), "twin": med(held_twin[q]),
                  "twin_fitted": best[f"median_{q}"] if best else med(held_twin[q])}
    return out


def _finite_or_none(x) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def _median(table, q: str) -> float | None:
    v = table[q].to_numpy(float) if q in table else np.zeros(0)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if len(v) else None


def _medians(table) -> dict:
    return {q: (float(np.nanmedian(table[q])) if np.isfinite(table[q]).any() else None)
            for q in GAP_QUANTITIES + ["residual_rs_px", "residual_refined_px", "inlier_ratio"]}
