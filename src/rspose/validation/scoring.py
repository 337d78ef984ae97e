"""Scoring one trial's report against the truth it was made with.

``where`` is scored two ways: against :data:`EXPECTED_WHERE`, one stage per effect fixed from the
physics before any trial was run, and against the *where oracle* (:mod:`rspose.diagnosis.oracle`):
the first stage at which the twin with the trial's true effect departs from the nominal twin.
"""

from __future__ import annotations

import numpy as np


# The pre-registered hypothesis (written before any rendered trial ran, kept as written): the stage
# where each effect's gap first appears, from the physics of the pipeline. Two parts proved wrong
# (an INS time offset shows first at the map, a readout error at the ground truth) and the stage can
# depend on the magnitude, so ``where`` is primarily scored against the where oracle (module docstring).
# * noise in the observations or the GPS/INS poses (image_noise, motion_blur, ins_noise) raises
#   the map's triangulation residuals: "map";
# * motion the constant-velocity model lacks (angular_velocity, acceleration) leaves the map intact
#   (it is triangulated per scanline with the INS poses, which have the motion) and raises the
#   localisation residuals: "localize";
# * a wrong time per scanline (readout time, readout direction) gives every observation a pose
#   error that depends on where it lies in the image (up to the speed x the readout time), so the
#   views of a point disagree and the map's triangulation residuals grow: "map";
# * a static calibration or GPS/INS offset (distortion, focal length, boresight, lever arm, time
#   offset) is absorbed by the map to first order -- the rays of a mis-calibrated camera still
#   meet, in a slightly deformed map -- so the localisation against that map is self-consistent
#   and the gap first shows against the ground truth: "ground_truth". (At large magnitudes, turns
#   make a boresight or a time offset inconsistent across views and the map residuals grow too;
#   the validation counts "map" as wrong there.)
# * the camera-grade calibration (principal point, k2, tangential, aspect) and a drifting INS clock
#   (a time offset growing from the sequence middle) are static calibration or GPS/INS offsets like
#   the above: "ground_truth" (written before any trial of them);
# * per-frame random errors the GPS/INS does not carry (timestamp jitter, mount vibration) give
#   every map frame its own pose error, so the views of a point disagree: "map" (likewise).
EXPECTED_WHERE = {
    "image_noise": "map", "motion_blur": "map", "ins_noise": "map",
    "readout_time_error": "map", "rs_direction": "map",
    "angular_velocity": "localize", "acceleration": "localize",
    "lens_distortion": "ground_truth", "focal_error": "ground_truth", "boresight": "ground_truth",
    "lever_arm": "ground_truth", "ins_time_offset": "ground_truth",
    "principal_point": "ground_truth", "k2": "ground_truth", "tangential": "ground_truth",
    "aspect": "ground_truth", "ins_clock_drift": "ground_truth",
    "timestamp_jitter": "map", "mount_vibration": "map",
}


def score(report: dict, name: str | None, value, oracle: dict | None = None) -> dict:
    truth = name or "none"
    row = {"truth": truth, "verdict": report["verdict"], "where": report["where"],
           "ambiguous": ";".join(report["ambiguous"]), "gap_before": report["gap"]["before"],
           "gap_floor": report["gap"]["floor"], "gap_perfect_twin": report["gap"].get("perfect_twin"),
           "runtime_s": report["runtime_s"],
           "errors_real": report["gap"].get("errors_real"), "consistency_real": report["gap"].get("consistency_real"),
           "residuals_real": report["gap"].get("residuals_real")}
    # Predictivity: the median errors of the held-out half, real and as the twin predicts them.
    for q, p in (report.get("prediction") or {}).items():
        row.update({f"{q}_real": p["real"], f"{q}_twin": p["twin"], f"{q}_twin_fitted": p["twin_fitted"]})
    # The corrected re-run of the verdict (rspose.diagnosis.correct): the share of the held-out real
    # errors that correcting it in the estimator removes, against the same re-run uncorrected.
    corr = report.get("correction") or {}
    for q in ("dtheta_rad", "dt_m"):
        b, a = (corr.get("before") or {}).get(q), (corr.get("after") or {}).get(q)
        row[f"corrected_reduction_{q}"] = 1.0 - a / b if a is not None and b else np.nan
    # The single-verdict scores, as before the joint model (from the single-effect decision when
    # the report has one): the verdict, or the verdict or a member of its ambiguous set.
    single = report.get("single_verdict", report["verdict"])
    row["correct"] = single == truth or (truth != "none" and truth in report.get("single_ambiguous",
                                                                              report["ambiguous"]))
    row["top1"] = report["verdict"] == truth
    row.update(named_score(report, [name] if name else []))
    if name:
        mag = float(np.linalg.norm(value)) if isinstance(value, list) else float(value)
        e = next(e for e in report["effects"] if e["name"] == name)
        stat = e.get("interval_stat") or e["interval"]
        row.update(true_magnitude=mag, fitted=e["magnitude"], interval_lo=e["interval"][0], interval_hi=e["interval"][1],
                   fitted_uncalibrated=e.get("magnitude_fit", e["magnitude"]),
                   interval_stat_lo=stat[0], interval_stat_hi=stat[1],
                   rel_error=abs(e["magnitude"] - mag) / abs(mag) if mag else np.nan,
                   covered=e["interval"][0] <= mag <= e["interval"][1],
                   held_gain=e.get("held_gain"), held_z=e.get("held_z"), explained=e.get("explained"),
                   shrink=1 - e["gap_after"] / e["gap_before"] if e["gap_before"] else np.nan,
                   # What a twin that is exactly right would reach: 1 - perfect-twin gap / gap before.
                   shrink_ceiling=shrink_ceiling(report["gap"]),
                   where_expected=EXPECTED_WHERE.get(name), where_ok=report["where"] == EXPECTED_WHERE.get(name))
        # Against the oracle; unscored (None) when the effect shows in no stage or no oracle was run.
        w_or = (oracle or {}).get("where")
        row.update(where_oracle=w_or, where_oracle_ok=(report["where"] == w_or) if w_or else None)
    return row


def named_score(report: dict, truths: list[str]) -> dict:
    """Named-ness: ``named`` (the names, ';'-joined), ``n_named``, ``named_ok`` (every truth is named,
    and a control names none; a truth only in ``ambiguous`` does not count), ``n_spurious`` (named
    effects that are no truth), and per truth its named magnitude and whether its named interval
    holds the fitted magnitude of ``effects`` (both None when it is not named). A report made before
    ``named`` existed names its verdict alone."""
    named = report.get("named")
    if named is None:
        v = report["verdict"]
        named = [] if v in ("none", "unexplained") else [{"name": v}]
    names = [x["name"] for x in named]
    row = {"named": ";".join(names), "n_named": len(names),
           "named_ok": all(t in names for t in truths) and (bool(truths) or not names),
           "n_spurious": sum(n not in truths for n in names)}
    for t in truths:
        x = next((x for x in named if x["name"] == t), None)
        row["named_magnitude"] = x.get("magnitude") if x else None
    return row


def shrink_ceiling(gap: dict) -> float:
    """``1 - perfect_twin / before`` of a report's error gap (NaN when the report predates it)."""
    p, b = gap.get("perfect_twin"), gap.get("before")
    return 1.0 - p / b if p is not None and b else np.nan
