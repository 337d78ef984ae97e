"""The diagnosis's result as typed records; :meth:`DiagnosisReport.to_dict` is the JSON form that
:func:`.report.write_json` writes as ``diagnosis.json`` (the one place it is written) and that
:func:`.decision.decide` completes with the verdict.

Keys :func:`.decision.decide` adds to the JSON form: ``verdict``, ``named`` (:mod:`.named`),
``ambiguous``, ``ambiguous_with``, ``single_verdict``, ``single_ambiguous``, ``joint_start``,
``reasons``, ``ambiguity_correlations``, ``where``, per effect ``above_floor``, ``explained``, ``mdb``,
``explained_consistency``, ``confirmed`` and the systematic-widened ``magnitude`` / ``interval``
(:mod:`.systematic`), per stage ``z_worse``, in ``gap`` ``errors_real``, ``consistency_real``,
``residuals_real``; the orchestrator adds ``joint`` (the joint model's measurements,
:func:`.joint.select_joint`) between two decisions and ``mdb_information``
(:func:`.mdb.mdb_information`) before the last, then ``prediction``, ``correction``, ``timings_s``
and ``runtime_s``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

GAP_DEFINITION = (
    "errors: RMS over quantities of |median(log10 real) - median(log10 twin)|, decades, "
    "held-out half of the query frames, the twin's runs of every seed pooled when "
    "pooled_twin (else its first run); consistency: held-out robust cost reduction of "
    "the best confirmed geometric fit; residuals: the distance of the refined inlier "
    "residuals alone; perfect_twin: the mean error gap between twin runs of other "
    "seeds (pooled: each run against the pool of the others, scaled to a pool of all), "
    "what a twin that is exactly right would leave (the shrink ceiling is "
    "1 - perfect_twin / before)")


@dataclass
class EffectEstimate:
    """One effect as measured: its fit on the fit frames and the held-out gap with it in the twin."""
    name: str
    magnitude: float
    interval: list[float]
    theta: list[float]
    explained_errors: float           # 1 - gap_after / gap_before, clipped to [-1, 1]
    gap_before: float
    gap_after: float
    residual_after: float | None      # the refined-residual distance with the effect in the twin
    cost_ratio: float
    note: str
    held_gain: float | None
    held_z: float | None
    held_z_folds: list | None
    attenuation: float
    detection_interval: list | None
    identifiable: bool
    significant: bool
    kind: str
    median_dtheta_rad: float | None   # the effect twin's median held-out errors
    median_dt_m: float | None


@dataclass
class HeldOutGap:
    """The gap of the ground-truth errors on the held-out frames, and of the residuals alone."""
    before: float
    floor: float
    perfect_twin: float | None
    quantities: list[str]
    residuals: dict
    pooled_twin: bool
    definition: str = GAP_DEFINITION


@dataclass
class DiagnosisReport:
    """Everything the verdict is decided from (see the module docstring for what is added)."""
    dataset: str
    effects: list[EffectEstimate]
    fit_correlations: dict
    stages: list[dict]
    gap: HeldOutGap
    hybrids: dict
    split: dict
    config: dict = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (plain dicts and lists)."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _plain(x):
    if dataclasses.is_dataclass(x):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, list):
        return [_plain(v) for v in x]
    return x
