"""The verdict: a pure function of a report's measurements (effects, stages, gap).

Pure so that a validation can re-decide saved reports (``diagnosis.json``, the trial reports) with
other thresholds: :func:`decide` reads and writes the report's JSON form.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .config import DiagnosisConfig, as_config
from .fitting import TESTABLE_KINDS
from .mdb import attach_mdb
from .named import joint_start, name_effects, reasons
from .systematic import add_systematic
from .where import first_gap_stage, z_worse


def decide(report: dict, cfg: DiagnosisConfig | Mapping | None = None) -> dict:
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
    (:func:`.fitters.recorded_motion.motion_frame_costs`). A noise effect has no held-out consistency test (it is not a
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

    All this gives the single-effect verdict (``single_verdict``, with its ambiguous set
    ``single_ambiguous``). The report's ``named`` and ``ambiguous`` are then composed from it and
    the joint model's measurements (``report["joint"]``) by :func:`.named.name_effects`; ``verdict``
    is the first named effect, or ``none`` / ``unexplained``; ``reasons`` says per effect why it was
    named or not (:func:`.named.reasons`); every effect and named entry gets its ``mdb`` from
    ``report["mdb_information"]`` at these thresholds (:func:`.mdb.attach_mdb`).
    """
    c = as_config(cfg)
    effects, stages, gap = report["effects"], report["stages"], report["gap"]
    add_systematic(effects, c.systematic_rel, c.residual_attenuation)
    for s in stages:
        s["z_worse"] = z_worse(s)
    error_gap = bool(gap["before"] >= c.gap_factor * gap["floor"]) and any(
        s["z_worse"] >= c.z_threshold for s in stages)
    mark_above_floor(effects, c.min_magnitude)
    confirmed = confirmed_fits(effects, c)
    consistency_gap = bool(confirmed)
    residual_gap = residual_component_real(gap.get("residuals") or {}, c, error_gap, consistency_gap)
    explained_shares(effects, gap.get("residuals") or {}, confirmed, error_gap, consistency_gap, residual_gap)
    effects.sort(key=lambda e: -e["explained"])
    any_gap = error_gap or consistency_gap or residual_gap
    single, single_ambiguous, correlations = choose_verdict(report, effects, confirmed, any_gap, c)
    candidates = candidate_effects(effects)
    named, ambiguous, ambiguous_with = name_effects(report, effects, candidates, single, single_ambiguous, c)
    verdict = named[0]["name"] if named else single
    where = first_gap_stage(stages, c.z_threshold)
    report.update(verdict=verdict, named=named, ambiguous=ambiguous, ambiguous_with=ambiguous_with,
                  single_verdict=single, single_ambiguous=single_ambiguous, ambiguity_correlations=correlations,
                  joint_start=joint_start(effects, candidates, single, single_ambiguous, c),
                  where=(where or max(stages, key=lambda st: st["z_worse"])["stage"]) if any_gap else "none")
    attach_mdb(report, c)
    report["reasons"] = reasons(report, {e["name"] for e in candidates}, c)
    gap.update(errors_real=error_gap, consistency_real=consistency_gap, residuals_real=residual_gap)
    chosen = next((e for e in effects if e["name"] == verdict), None)
    for q, p in (report.get("prediction") or {}).items():   # a re-decided report: follow the new verdict
        p["twin_fitted"] = chosen.get(f"median_{q}") if chosen else p["twin"]
    return report


def mark_above_floor(effects: list[dict], min_magnitude: dict[str, float]) -> None:
    """``above_floor`` of each effect: its raw fit (before the bootstrap's bias correction: the
    reporting floors were calibrated on the raw fits of clean runs) at or above its floor."""
    for e in effects:
        raw = abs(e.get("magnitude_fit", e["magnitude"])) * float(e.get("attenuation") or 1.0)
        e["above_floor"] = bool(raw >= float(min_magnitude.get(e["name"], 0.0)))


def confirmed_fits(effects: list[dict], c: DiagnosisConfig) -> set[str]:
    """The effects the held-out test confirms: ``held_z >= z_consistency`` and ``held_gain >=
    min_consistency_gain``, above the reporting floor (the GPS/INS of a clean drive records its own
    small departures from constant velocity over a readout, which the images confirm, but which are
    the drive, not an unmodelled effect; the geometric effects have no floor)."""
    return {e["name"] for e in effects if e["kind"] in TESTABLE_KINDS and e["held_z"] is not None
            and e["above_floor"]
            and e["held_z"] >= c.z_consistency and e["held_gain"] >= c.min_consistency_gain}


def residual_component_real(res: dict, c: DiagnosisConfig, error_gap: bool, consistency_gap: bool) -> bool:
    """The residual component counts: the held-out refined residuals worse than the twin's by
    ``>= residual_gap_factor`` x their floor, and ``residual_component`` lets it count."""
    worse = bool(res.get("before") is not None and res.get("floor") and (res.get("shift") or 0.0) > 0
                 and res["before"] >= c.residual_gap_factor * res["floor"])
    mode = c.residual_component
    return worse and {"always": True, "fallback": not (error_gap or consistency_gap),
                      "not_with_consistency_alone": error_gap or not consistency_gap}[mode]


def explained_shares(effects: list[dict], res: dict, confirmed: set[str], error_gap: bool,
                     consistency_gap: bool, residual_gap: bool) -> None:
    """Each effect's ``explained_consistency``, ``explained`` (the mean of its shares of the real
    components) and ``confirmed``, in place."""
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


def choose_verdict(report: dict, effects: list[dict], confirmed: set[str], any_gap: bool,
                   c: DiagnosisConfig) -> tuple[str, list[str], dict]:
    """``(verdict, ambiguous, correlations)`` from the ranked ``effects`` (see :func:`decide`)."""
    candidates = candidate_effects(effects)
    if not any_gap:
        return "none", [], {}
    if not (candidates and candidates[0]["explained"] >= c.min_explained):
        return "unexplained", [], {}
    best = candidates[0]
    verdict, ambiguous, correlations = best["name"], [], {}
    for e in candidates[1:]:
        if e["explained"] < max(best["explained"] - c.ambiguity_margin, c.min_explained):
            continue
        rho = report["fit_correlations"].get(best["name"], {}).get(e["name"])
        correlations[e["name"]] = rho
        if rho is None or rho >= c.ambiguity_correlation:
            ambiguous.append(e["name"])
    if ambiguous:
        ambiguous = [best["name"]] + ambiguous
        verdict = tie_break(ambiguous, effects, confirmed, c.ambiguity_tie_break)
        ambiguous = [verdict] + [n for n in ambiguous if n != verdict]
    return verdict, ambiguous, correlations


def candidate_effects(effects: list[dict]) -> list[dict]:
    """The effects that can be named, in ``effects``' order: identifiable, significant, above their
    reporting floor, and confirmed when they need it (:func:`needs_confirmation`)."""
    return [e for e in effects if e["identifiable"] and e["significant"] and e["above_floor"]
            and (not needs_confirmation(e) or e["confirmed"])]


def tie_break(ambiguous: list[str], effects: list[dict], confirmed: set[str], rule: str) -> str:
    """The verdict among an ``ambiguous`` set (its first member explains most).

    ``explained``: that first member. ``consistency`` (default): when it is a confirmed geometric,
    discrete or per-frame fit, the confirmed member with the largest held-out consistency gain. Within the
    margin the explained shares of such a set differ by less than their noise, and what makes them
    differ most is the errors share, a distance between medians of a few held-out frames; the
    consistency gain pairs the frames and sums thousands of observations, so it is the most precise
    of the shares. Noise effects have no consistency test and never enter this comparison.
    """
    if rule == "explained" or ambiguous[0] not in confirmed:
        return ambiguous[0]
    gain = {e["name"]: e["held_gain"] for e in effects if e["name"] in confirmed}
    return max((n for n in ambiguous if n in confirmed), key=lambda n: gain[n])


def needs_confirmation(e: dict) -> bool:
    """Geometric and discrete fits always; per-frame motion effects when they were tested (not on
    a global shutter, nor in reports made before they had a test)."""
    return e["kind"] in ("geometric", "discrete") or (e["kind"] == "per_frame" and e.get("held_z") is not None)
