"""The sim-to-real diagnosis of one dataset (issue 6): where, which, how far it shrinks.

1. Twin runs of the nominal world with ``n_twin_seeds`` seeds give, per
   quantity, the twin's distribution and the noise floor (:mod:`.gap`).
2. **Where**: per stage (:data:`.stats.STAGES`) the real and twin statistics
   side by side, ``z = D / floor``; the first stage with ``z >= z_threshold``
   in a quantity where the real run is *worse* than the twin.
   Hybrid runs attribute the error: the twin with a perfect map (queries
   localised against the scene itself), the twin, and the real run.
3. **Which**: every effect is fitted on the *fit* half of the query frames
   (even positions in frame order, :mod:`.fit`); a geometric or discrete fit is
   tested on the *held-out* half (robust consistency cost of its observations,
   :func:`.fit.consistency_test`), cross-fitted: the fit of the held-out half is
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
   gets a relative systematic term (:mod:`.systematic`). The verdict (:func:`decide`): ``none`` when no gap
   component (errors, consistency, residuals) is real; else the candidate (identifiable,
   non-zero, above its reporting floor, and for a geometric fit confirmed on the
   held-out half) explaining most, if it explains at least ``min_explained``;
   else ``unexplained``. Candidates whose explained share is within
   ``ambiguity_margin`` of the best form the ``ambiguous`` set when their fits
   correlate (``|rho| >= ambiguity_correlation``, rho the cosine of their
   directions in residual space, i.e. the correlation of their linearised joint
   estimates; unknown for non-geometric effects, which then count as ambiguous). Within an
   ambiguous set of confirmed geometric fits the verdict is the one with the largest held-out
   consistency gain (:func:`tie_break`).
4. **How far it shrinks** in the estimator: when the verdict is a correctable error of the declared
   model, the real observations of the held-out frames are re-run through the map, localize and
   evaluate stages with it corrected (:mod:`.correct`; ``report["correction"]``).

Reads only the dataset folder and the pipeline's outputs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from . import gap as G
from .config import RESIDUAL_MODES, TIE_BREAKS, DiagnosisConfig, as_config
from .bias import bootstrap_correct, bootstrap_ins_noise
from .correct import CORRECTABLE, corrected_errors, corrected_world, median_errors, rerun
from .effects import CATALOGUE, TWIN_PARAM_KEYS
from .fit import clipped_sigma_3d, correlation, fit_all
from .rundata import RunData
from .systematic import add_systematic
from .stats import GAP_QUANTITIES, RESIDUAL_QUANTITY, STAGES, frame_table_real, frame_table_twin, samples
from .twin import ins_world, merge_profiles, nominal_twin_world, residual_profile, run_twin, synthesize_run

TESTABLE_KINDS = ("geometric", "discrete", "per_frame")   # kinds with a held-out consistency test

@dataclass
class Diagnosis:
    report: dict
    real_table: Any
    twin_tables: list
    effect_tables: dict = field(default_factory=dict)
    real_map_error: Any = None
    twin_map_error: Any = None
    real_residuals: dict | None = None
    twin_residuals: dict | None = None
    twin_samples: list | None = None   # per nominal twin run, its samples per quantity (stats.samples)


def real_residual_profile(run: RunData) -> dict:
    prof = []
    for f in run.query_ids:
        q = run.queries[f]
        p = q.poses.get("rs_refined")
        m = q.inliers.get("rs_refined")
        if p is None or m is None or not m.any():
            continue
        prof.append(residual_profile(run.dataset.camera, p, q.xy[m], run.xyz[q.point[m]]))
    return merge_profiles(prof)


def _twin_stats_for_fits(run: RunData, twin_frames, fit_frames) -> dict:
    """Twin-side calibrations the noise fits need: per-frame RMS residuals at nominal noise, centre scatter."""
    t = twin_frames[twin_frames.frame_id.isin(fit_frames) & (twin_frames.method == "rs_refined")]
    scatter = clipped_sigma_3d(t.dt_m.to_numpy(float) ** 2)   # the statistic of fit_ins_noise
    return {"residual_rms_px": t.residual_px.to_numpy(float), "centre_scatter_m": scatter}


def _blur_twin(run: RunData, nominal, map_cfg):
    """``tau -> run``: the nominal twin with an exposure ``tau``, synthesized with one seed for every
    ``tau`` (common random numbers), which calibrates the motion-blur fit (:func:`.fit.fit_motion_blur`)."""
    blur = CATALOGUE["motion_blur"]

    def synthesize(tau: float) -> RunData:
        world = blur.apply(nominal, np.array([tau]), run.dataset, np.random.default_rng(0)) if tau > 0 else nominal
        return synthesize_run(run, world, seed=1000, map_cfg=map_cfg)

    return synthesize


def diagnose_run(run: RunData, cfg: dict | None = None, map_cfg: dict | None = None,
                 progress=None) -> Diagnosis:
    c = as_config(cfg).as_dict()
    t_start = time.perf_counter()
    ds = run.dataset
    q = run.query_ids
    fit_frames, held_frames = q[0::2], q[1::2]
    nominal = nominal_twin_world(ds, c)
    nominal.params.update({k: c[k] for k in TWIN_PARAM_KEYS})
    say = progress or (lambda msg: None)
    timings: dict[str, float] = {}
    t_phase = [time.perf_counter()]

    def phase(name: str) -> None:
        """Wall time since the previous phase ended, into ``report["timings_s"]``."""
        now = time.perf_counter()
        timings[name] = timings.get(name, 0.0) + now - t_phase[0]
        t_phase[0] = now

    # 1. Twins of the nominal world.
    twin_seeds = [1000 * (k + 1) for k in range(int(c["n_twin_seeds"]))]
    twins = []
    for k, twin_seed in enumerate(twin_seeds):
        say(f"twin run {k + 1}/{len(twin_seeds)}")
        twins.append(run_twin(run, nominal, seed=twin_seed, map_cfg=map_cfg))
    twin_tables = [frame_table_twin(t.frames) for t in twins]
    real_table = frame_table_real(run)
    real_s = samples(real_table, run.error_px)
    twin_s = [samples(tt, t.map_error_px) for tt, t in zip(twin_tables, twins)]

    phase("nominal_twins")
    # 2. Where.
    stages = stage_gaps(real_s, twin_s)

    # Hybrid: twin with a perfect map (queries localised against the scene itself).
    say("hybrid run (perfect map)")
    perfect = run_twin(run, nominal, seed=1000, map_cfg=map_cfg, perfect_map=True)
    hybrids = {
        "twin_perfect_map": _medians(frame_table_twin(perfect.frames)),
        "twin": _medians(twin_tables[0]),
        "real": _medians(real_table),
    }
    phase("hybrid")

    # 3. Which.
    held_real = samples(real_table, run.error_px, held_frames)
    held_twin = [samples(tt, t.map_error_px, held_frames) for tt, t in zip(twin_tables, twins)]
    gap_quantities = [qn for qn in GAP_QUANTITIES if np.isfinite(held_real[qn]).any()]
    pooled = bool(c["pooled_twin"])
    # The twin side of the held-out gap: every nominal twin run pooled (gap.pool), or the first run.
    held_nominal = G.pool(held_twin) if pooled else held_twin[0]
    floor_of = G.pooled_floor if pooled else G.floor
    gap_before = G.rms([G.distance(qn, held_real[qn], held_nominal[qn]) for qn in gap_quantities])
    gap_floor = G.rms([floor_of(qn, [t[qn] for t in held_twin]) for qn in gap_quantities])
    gap_perfect = (G.pooled_perfect_twin_gap if pooled else G.perfect_twin_gap)(gap_quantities, held_twin)
    rq = RESIDUAL_QUANTITY
    residual_gap = {"quantity": rq, "before": G.distance(rq, held_real[rq], held_nominal[rq]),
                    "shift": G.signed_shift(rq, held_real[rq], held_nominal[rq]),
                    "floor": floor_of(rq, [t[rq] for t in held_twin])}
    effect_seeds = twin_seeds if pooled else twin_seeds[:1]
    say("fitting effects")
    twin_stats = _twin_stats_for_fits(run, twins[0].frames, fit_frames)
    twin_stats["blur_twin"] = _blur_twin(run, nominal, map_cfg)
    fits = fit_all(run, fit_frames, c, twin_stats, held_frames)
    phase("fits")
    # Bias correction of the geometric fits the held-out test confirms (the candidates).
    for name, fit in fits.items():
        if _confirmed(fit, c) and fit.significant() and not fit.at_bound:
            say(f"bootstrap bias of {name}")
            base = ins_world(ds, c["nominal_noise_px"], c["bootstrap_noise_dof"])
            fits[name] = bootstrap_correct(fit, run, CATALOGUE[name], base, fit_frames, c["loss_scale_px"],
                                           map_cfg=map_cfg,
                                           replicates=int(c["bootstrap_replicates"]), seed=int(c["seed"]))
        elif name == "ins_noise" and fit.significant() and int(c["ins_noise_bootstrap_replicates"]) >= 2:
            if fit.magnitude < float(c["min_magnitude"].get(name, 0.0)):
                # Not a candidate whatever its correction (the floor compares the raw fit): save the runs.
                fits[name] = replace(fit, note=(fit.note + "; " if fit.note else "")
                                     + "raw fit under the reporting floor: not bias-corrected")
                continue
            say("bootstrap attenuation of ins_noise")
            base = ins_world(ds, c["nominal_noise_px"], c["bootstrap_noise_dof"])
            fits[name] = bootstrap_ins_noise(fit, run, CATALOGUE[name], base, fit_frames,
                                             twin_stats["centre_scatter_m"], map_cfg=map_cfg,
                                             replicates=int(c["ins_noise_bootstrap_replicates"]),
                                             seed=int(c["seed"]), response=str(c["ins_noise_response"]))
    phase("bootstraps")
    effects = []
    effect_tables = {}
    for name, fit in fits.items():
        say(f"twin with {name}")
        world = CATALOGUE[name].apply(nominal, fit.theta, ds, np.random.default_rng(c["seed"] + 7))
        # The same seeds as the nominal runs: common random numbers, so the difference is the effect's.
        tws = [run_twin(run, world, seed=sd, frames=held_frames, map_cfg=map_cfg) for sd in effect_seeds]
        tables = [frame_table_twin(tw.frames) for tw in tws]
        tt = pd.concat(tables, ignore_index=True)
        effect_tables[name] = tables[0]
        hs = G.pool([samples(t, tw.map_error_px, held_frames) for t, tw in zip(tables, tws)])
        after = G.rms([G.distance(qn, held_real[qn], hs[qn]) for qn in gap_quantities])
        residual_after = G.distance(rq, held_real[rq], hs[rq])
        explained = 1.0 - after / gap_before if gap_before > 0 else 0.0
        effects.append({
            "name": name, "magnitude": fit.magnitude, "interval": [float(fit.interval[0]), float(fit.interval[1])],
            "theta": [float(x) for x in np.atleast_1d(fit.theta)],
            "explained_errors": float(np.clip(explained, -1.0, 1.0)) if np.isfinite(explained) else -1.0,
            "gap_before": gap_before, "gap_after": after, "residual_after": _finite_or_none(residual_after),
            "cost_ratio": fit.cost_ratio, "note": fit.note,
            "held_gain": _finite_or_none(fit.held_gain), "held_z": _finite_or_none(fit.held_z),
            "held_z_folds": [_finite_or_none(z) for z in fit.held_folds] if fit.held_folds else None,
            "attenuation": fit.attenuation,
            "detection_interval": list(fit.detection_interval) if fit.detection_interval else None,
            "identifiable": fit.identifiable(CATALOGUE[name].realistic_range[1]),
            "significant": fit.significant(),
            "kind": CATALOGUE[name].kind,
            "median_dtheta_rad": _median(tt, "dtheta_rad"), "median_dt_m": _median(tt, "dt_m"),
        })

    names = list(fits)
    fit_correlations = {a: {b: correlation(fits[a], fits[b]) for b in names if b != a} for a in names}
    report = {
        "dataset": ds.name,
        "effects": effects,
        "fit_correlations": fit_correlations,
        "stages": stages,
        "gap": {"before": gap_before, "floor": gap_floor, "perfect_twin": _finite_or_none(gap_perfect),
                "quantities": gap_quantities,
                "residuals": {k: (_finite_or_none(v) if k != "quantity" else v) for k, v in residual_gap.items()},
                "pooled_twin": pooled,
                "definition": "errors: RMS over quantities of |median(log10 real) - median(log10 twin)|, decades, "
                              "held-out half of the query frames, the twin's runs of every seed pooled when "
                              "pooled_twin (else its first run); consistency: held-out robust cost reduction of "
                              "the best confirmed geometric fit; residuals: the distance of the refined inlier "
                              "residuals alone; perfect_twin: the mean error gap between twin runs of other "
                              "seeds (pooled: each run against the pool of the others, scaled to a pool of all), "
                              "what a twin that is exactly right would leave (the shrink ceiling is "
                              "1 - perfect_twin / before)"},
        "hybrids": hybrids,
        "split": {"fit_frames": fit_frames, "held_out_frames": held_frames},
        "config": c,
    }
    decide(report, c)
    report["prediction"] = _prediction(held_real, held_nominal, report["effects"], report["verdict"])
    say("re-running the estimator with the verdict corrected")
    report["correction"] = correction_runs(run, report, held_frames, map_cfg)
    phase("effect_twins_and_report")
    report["timings_s"] = timings
    report["runtime_s"] = time.perf_counter() - t_start
    return Diagnosis(report, real_table, twin_tables, effect_tables, run.error_px, twins[0].map_error_px,
                     real_residual_profile(run), twins[0].residuals, twin_s)


def stage_gaps(real_s: dict, twin_s: list[dict]) -> list[dict]:
    """Per stage of :data:`.stats.STAGES`: real and twin summaries and, per quantity, the distance
    ``D`` of the real samples from the first twin run's, the floor (largest distance between twin
    runs), ``z = D / floor`` and the signed shift (positive: real worse); ``z_max`` over quantities."""
    stages = []
    for stage, quantities in STAGES:
        entry = {"stage": stage, "real": {}, "twin": {}, "gap": {}}
        zmax = 0.0
        for qn in quantities:
            a = real_s[qn]
            fl = G.floor(qn, [t[qn] for t in twin_s])
            d = G.distance(qn, a, twin_s[0][qn])
            z = d / fl if np.isfinite(d) else np.nan
            entry["real"][qn] = _summary(a)
            entry["twin"][qn] = _summary(np.concatenate([t[qn] for t in twin_s]))
            entry["gap"][qn] = {"distance": d, "floor": fl, "z": z,
                                "shift": G.signed_shift(qn, a, twin_s[0][qn])}
            if np.isfinite(z):
                zmax = max(zmax, z)
        entry["z_max"] = zmax
        stages.append(entry)
    return stages


def first_gap_stage(stages: list[dict], z_threshold: float) -> str | None:
    """The first stage, in pipeline order, with ``z_worse >= z_threshold`` (None if there is none)."""
    return next((s["stage"] for s in stages if z_worse(s) >= z_threshold), None)


def tie_break(ambiguous: list[str], effects: list[dict], confirmed: set[str], rule: str) -> str:
    """The verdict among an ``ambiguous`` set (its first member explains most).

    ``explained``: that first member. ``consistency`` (default): when it is a confirmed geometric,
    discrete or per-frame fit, the confirmed member with the largest held-out consistency gain. Within the
    margin the explained shares of such a set differ by less than their noise, and what makes them
    differ most is the errors share, a distance between medians of a few held-out frames; the
    consistency gain pairs the frames and sums thousands of observations, so it is the most precise
    of the shares. Noise effects have no consistency test and never enter this comparison.
    """
    if rule not in TIE_BREAKS:
        raise ValueError(f"ambiguity_tie_break must be one of {TIE_BREAKS}, got {rule!r}")
    if rule == "explained" or ambiguous[0] not in confirmed:
        return ambiguous[0]
    gain = {e["name"]: e["held_gain"] for e in effects if e["name"] in confirmed}
    return max((n for n in ambiguous if n in confirmed), key=lambda n: gain[n])


def decide(report: dict, cfg: dict | None = None) -> dict:
    """The verdict from a report's measurements (effects, stages, gap), in place; also returned.

    A pure function of the report so that a validation can re-decide saved reports with other
    thresholds. Two components of the held-out gap: *errors* (RMS distance of the error
    distributions in decades) is real when it is >= ``gap_factor`` x its noise floor and some stage
    shows a gap (``z_threshold``); *consistency* is real when some geometric or discrete fit,
    tested on the held-out frames, reduces their robust cost by >= ``min_consistency_gain`` with a
    frame-level t >= ``z_consistency`` (the fit is *confirmed*; per-frame motion effects too). Each effect's ``explained`` is the
    mean, over the real components it can address, of its share of that component:
    ``1 - gap_after / gap_before`` for the errors, its held-out gain over the best gain for the
    consistency. A per-frame motion effect is tested like a geometric fit, the held-out costs under
    the motion the GPS/INS records against the twin's constant-velocity motion
    (:func:`.fit.motion_frame_costs`). A noise effect has no held-out consistency test (it is not a
    deterministic correction of the observations), so its share is that of the errors alone; were
    it averaged with a consistency share of 0, it could never explain more than half of a gap that
    has both components, and any geometric fit the noise lets the held-out test confirm (a focal
    error absorbing GPS/INS noise along the viewing direction) would outrank it. With only a
    consistency gap it explains 0. A third component, *residuals*, is real when the held-out refined
    inlier residuals are worse than the twin's by >= ``residual_gap_factor`` x their noise floor;
    every effect's share of it is ``1 - residual_after / residual_before``, averaged with its other
    shares. ``residual_component`` says when it counts: ``not_with_consistency_alone`` (default)
    unless consistency is the only other real component, ``always``, or ``fallback`` (only when
    neither other component is real). The errors component pools the pose errors of a few
    held-out frames, whose floors are coarse; extra keypoint noise shows first and most precisely
    in the residuals of thousands of observations, and it is the residuals that tell image noise
    (which the fit reproduces there) from GPS/INS noise (which raises them through the map). A gap
    in consistency alone is a deterministic correction that no noise can make: there the residual
    excess is the geometric effect's footprint, and counting it would let a noise fit, which
    reproduces the residuals by construction, outrank the confirmed geometric fit. With the
    residuals alone no geometric fit is confirmed, so only noise and per-frame effects can be
    candidates. Candidates are the
    effects the data pin down (identifiable), find non-zero (significant) and at or above their
    reporting floor ``min_magnitude`` (compared with the raw fit, before any bias correction: the
    floors are on the statistic clean runs were calibrated on); a geometric or discrete fit must
    also be confirmed, and so must a per-frame motion effect that had its held-out test (the
    GPS/INS may record motion the images do not show: its own noise, 30 m/s^2 of "acceleration"
    in the second differences of 0.1 m of GPS/INS noise). Before all this the magnitudes are divided by their residual attenuation
    and the intervals get their systematic term (:func:`.systematic.add_systematic`,
    ``residual_attenuation``, ``systematic_rel``), which also re-derives ``significant`` and
    ``identifiable``.
    """
    c = as_config(cfg).as_dict()
    effects, stages, gap = report["effects"], report["stages"], report["gap"]
    add_systematic(effects, c["systematic_rel"], c["residual_attenuation"])
    for s in stages:
        s["z_worse"] = z_worse(s)
    error_gap = bool(gap["before"] >= c["gap_factor"] * gap["floor"]) and any(
        s["z_worse"] >= c["z_threshold"] for s in stages)
    res = gap.get("residuals") or {}
    for e in effects:
        # The reporting floors were calibrated on the raw fits of clean runs: compare the raw fit
        # (before the bootstrap's bias correction), not the corrected magnitude.
        raw = abs(e.get("magnitude_fit", e["magnitude"])) * float(e.get("attenuation") or 1.0)
        e["above_floor"] = bool(raw >= float(c["min_magnitude"].get(e["name"], 0.0)))
    # A held-out gain counts only above the reporting floor: the GPS/INS of a clean drive records its
    # own small departures from constant velocity over a readout (a few mrad/s), which the images
    # confirm, but which are the drive, not an unmodelled effect (the geometric effects have no floor).
    confirmed = {e["name"] for e in effects if e["kind"] in TESTABLE_KINDS and e["held_z"] is not None
                 and e["above_floor"]
                 and e["held_z"] >= c["z_consistency"] and e["held_gain"] >= c["min_consistency_gain"]}
    consistency_gap = bool(confirmed)
    residual_worse = bool(res.get("before") is not None and res.get("floor") and (res.get("shift") or 0.0) > 0
                          and res["before"] >= c["residual_gap_factor"] * res["floor"])
    mode = c["residual_component"]
    if mode not in RESIDUAL_MODES:
        raise ValueError(f"residual_component must be one of {RESIDUAL_MODES}, got {mode!r}")
    residual_gap = residual_worse and {"always": True, "fallback": not (error_gap or consistency_gap),
                                       "not_with_consistency_alone": error_gap or not consistency_gap}[mode]
    best_gain = max([e["held_gain"] for e in effects if e["held_gain"] is not None and e["held_gain"] > 0
                     and e["above_floor"]], default=0.0)
    for e in effects:
        gain = max(e["held_gain"] or 0.0, 0.0) if e["above_floor"] else 0.0
        e["explained_consistency"] = gain / best_gain if best_gain > 0 else 0.0
        testable = e["kind"] in TESTABLE_KINDS
        parts = ([e["explained_errors"]] if error_gap else []) + (
            [e["explained_consistency"]] if consistency_gap and testable else [])
        if residual_gap:
            after = e.get("residual_after")
            parts.append(float(np.clip(1.0 - after / res["before"], -1.0, 1.0)) if after is not None else -1.0)
        if parts:
            e["explained"] = float(np.mean(parts))
        else:   # no real gap at all (verdict none), or only a consistency gap, which it cannot address
            e["explained"] = 0.0 if consistency_gap else e["explained_errors"]
        e["confirmed"] = e["name"] in confirmed
    effects.sort(key=lambda e: -e["explained"])
    any_gap = error_gap or consistency_gap or residual_gap
    candidates = [e for e in effects if e["identifiable"] and e["significant"] and e["above_floor"]
                  and (not _needs_confirmation(e) or e["confirmed"])]
    if not any_gap:
        verdict = "none"
    elif candidates and candidates[0]["explained"] >= c["min_explained"]:
        verdict = candidates[0]["name"]
    else:
        verdict = "unexplained"
    ambiguous, correlations = [], {}
    if verdict not in ("none", "unexplained"):
        best = candidates[0]
        for e in candidates[1:]:
            if e["explained"] < max(best["explained"] - c["ambiguity_margin"], c["min_explained"]):
                continue
            rho = report["fit_correlations"].get(best["name"], {}).get(e["name"])
            correlations[e["name"]] = rho
            if rho is None or rho >= c["ambiguity_correlation"]:
                ambiguous.append(e["name"])
        if ambiguous:
            ambiguous = [best["name"]] + ambiguous
            verdict = tie_break(ambiguous, effects, confirmed, c["ambiguity_tie_break"])
            ambiguous = [verdict] + [n for n in ambiguous if n != verdict]
    where = first_gap_stage(stages, c["z_threshold"])
    report.update(verdict=verdict, ambiguous=ambiguous, ambiguity_correlations=correlations,
                  where=(where or max(stages, key=lambda st: st["z_worse"])["stage"]) if any_gap else "none")
    gap.update(errors_real=error_gap, consistency_real=consistency_gap, residuals_real=residual_gap)
    chosen = next((e for e in effects if e["name"] == verdict), None)
    for q, p in (report.get("prediction") or {}).items():   # a re-decided report: follow the new verdict
        p["twin_fitted"] = chosen.get(f"median_{q}") if chosen else p["twin"]
    return report


def _needs_confirmation(e: dict) -> bool:
    """Geometric and discrete fits always; per-frame motion effects when they were tested (not on
    a global shutter, nor in reports made before they had a test)."""
    return e["kind"] in ("geometric", "discrete") or (e["kind"] == "per_frame" and e.get("held_z") is not None)


def z_worse(stage: dict) -> float:
    """A stage's largest z over the quantities in which the real run is *worse* than the twin
    (positive shift): an unmodelled effect degrades a stage; a real run better than the twin is a
    twin miscalibration (for example real keypoint errors correlated across views shrink the map's
    triangulation residuals), not a gap."""
    zs = [g["z"] for g in stage["gap"].values()
          if g.get("shift") is not None and g["shift"] > 0 and g.get("z") is not None and np.isfinite(g["z"])]
    return float(max(zs, default=0.0))


def _confirmed(fit, c: dict) -> bool:
    """The held-out test confirms the fit (see :func:`decide`)."""
    return bool(np.isfinite(fit.held_z) and fit.held_z >= c["z_consistency"]
                and fit.held_gain >= c["min_consistency_gain"])


def _finite_or_none(x) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def _median(table, q: str) -> float | None:
    v = table[q].to_numpy(float) if q in table else np.zeros(0)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if len(v) else None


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


def _prediction(held_real: dict, held_twin: dict, effects: list[dict], verdict: str) -> dict:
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


def _summary(x) -> dict:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"n": 0, "median": None, "p90": None}
    return {"n": int(len(x)), "median": float(np.median(x)), "p90": float(np.quantile(x, 0.9))}


def _medians(table) -> dict:
    return {q: (float(np.nanmedian(table[q])) if np.isfinite(table[q]).any() else None)
            for q in GAP_QUANTITIES + ["residual_rs_px", "residual_refined_px", "inlier_ratio"]}
