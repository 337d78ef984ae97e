"""The GPS/INS-noise fit's response to sigma, and the control trials' scatter, on saved rendered trials.

The measurement behind :func:`rspose.diagnosis.bias.bootstrap_ins_noise` (``ins_noise_bootstrap_replicates``,
``ins_noise_response``) and the reporting floor ``min_magnitude.ins_noise`` (docs/diagnosis.md,
docs/diagnosis_constants.md). Each saved trial (:func:`rspose.validation.trials.saved_trials_of`) is
re-read from its dataset and cached pipeline outputs (the stages are reused, not re-run) and its
nominal twin is run (seed 1000); the fit frames are every second query frame.

- :func:`scatter_sigmas`: the per-axis sigma of the refined centres' deviations ``e`` from their
  median, net of the twin's own scatter, by three statistics of the squared deviations
  ``d^2 = |e - median(e)|^2``: ``clipped`` (the fit's,
  :func:`rspose.diagnosis.fitters.noise.clipped_sigma_3d`), ``mean`` (``sqrt(mean(d^2) / 3)``) and
  ``median`` (``sqrt(median(d^2) / m_3)``, ``m_3`` = 2.366 the median of chi-square with 3 dof); each
  is ``sqrt(max(s_real^2 - s_twin^2, 0))``.
- :func:`response_row` (an ``ins_noise`` trial of truth sigma): those sigmas over the truth, the
  response ``g(m sigma) / (m sigma)`` (mean refit of ``replicates`` synthesised runs,
  :func:`rspose.diagnosis.bias.ins_noise_refits`) at multiples m of the truth, and the fit corrected
  by the bootstrap in use: its ratio to the truth, its 90 % interval's relative half-width and
  whether the interval covers the truth. :func:`response_summary` summarises those rows.
- :func:`control_row` (a control trial): the three sigmas in metres. :func:`control_summary` gives
  their median, 90th percentile and maximum, what the reporting floor is set from.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
from scipy.stats import chi2

CHI2_3_MEDIAN = float(chi2.median(3))
STATISTICS = ("clipped", "mean", "median")
TWIN_SEED = 1000


def scatter_sigmas(run, frames, twin_dt) -> dict[str, float]:
    """``{statistic: sigma}`` of the refined centres of ``frames`` about their median, net of the twin's
    centre errors ``twin_dt`` (m), for the :data:`STATISTICS` (module docstring)."""
    from rspose.diagnosis.fitters.noise import centre_errors, clipped_sigma_3d

    e = centre_errors(run, frames)
    d2 = np.sum((e - np.median(e, axis=0)) ** 2, axis=1)
    t2 = np.asarray(twin_dt, float) ** 2
    stats = {"clipped": clipped_sigma_3d, "mean": lambda x: np.sqrt(np.mean(x) / 3),
             "median": lambda x: np.sqrt(np.median(x) / CHI2_3_MEDIAN)}
    return {k: float(np.sqrt(max(fn(d2) ** 2 - fn(t2) ** 2, 0.0))) for k, fn in stats.items()}


def trial_twin(trial: dict, work: Path, cfg: dict):
    """A saved rendered trial re-read and twinned: ``(run, map_cfg, fit_frames, calibration, sigmas)``,
    ``calibration`` from :func:`rspose.diagnosis.fitting.twin_calibration` and ``sigmas`` from
    :func:`scatter_sigmas`. The pipeline's printed output is suppressed."""
    from rspose.diagnosis.fitting import twin_calibration
    from rspose.diagnosis.twin import nominal_world
    from rspose.diagnosis.twin_run import run_twin

    from ..trials import trial_run, trial_tag

    with contextlib.redirect_stdout(io.StringIO()):
        run, map_cfg = trial_run(work / trial_tag(trial["seed"], trial["truth"]), work)
    fit_frames = run.query_ids[0::2]
    nominal = nominal_world(run.dataset, cfg["nominal_noise_px"], cfg["motion_window_s"], cfg["nominal_noise_dof"])
    twin = run_twin(run, nominal, seed=TWIN_SEED, map_cfg=map_cfg)
    calibration = twin_calibration(run, twin.frames, fit_frames)
    tt = twin.frames[twin.frames.frame_id.isin(fit_frames) & (twin.frames.method == "rs_refined")]
    return run, map_cfg, fit_frames, calibration, scatter_sigmas(run, fit_frames, tt.dt_m.dropna().to_numpy())


def control_row(path: Path, trial: dict, work: Path, cfg: dict) -> dict:
    """A control trial's ``trial`` (its run folder / file name), ``drive`` and ``<statistic>_m`` sigmas."""
    sigmas = trial_twin(trial, work, cfg)[-1]
    return {"trial": f"{path.parent.parent.name}/{path.name}", "drive": trial.get("drive") or "diag",
            **{f"{k}_m": v for k, v in sigmas.items()}}


def response_row(path: Path, trial: dict, work: Path, cfg: dict, multiples: list[float], replicates: int,
                 bootstrap_replicates: int | None = None, response: str | None = None) -> dict:
    """An ``ins_noise`` trial's ``<statistic>_ratio`` (sigma over the truth), ``corrected_ratio``,
    ``covered``, ``half_width_rel`` and ``g/sigma at <m>x`` per multiple. The bootstrap uses
    ``bootstrap_replicates`` and ``response`` (default: the config's ``ins_noise_bootstrap_replicates``,
    ``ins_noise_response``) and the config's ``seed``."""
    from rspose.diagnosis.bias import bootstrap_ins_noise, ins_noise_refits
    from rspose.diagnosis.fitters.noise import fit_ins_noise
    from rspose.diagnosis.registry import CATALOGUE
    from rspose.diagnosis.twin import ins_world

    eff = CATALOGUE["ins_noise"]
    run, map_cfg, fit_frames, stats, sigmas = trial_twin(trial, work, cfg)
    truth = float(trial["value"])
    base = ins_world(run.dataset, cfg["nominal_noise_px"], cfg["bootstrap_noise_dof"])
    curve = {m: float(np.mean(ins_noise_refits(run, eff, base, fit_frames, stats.centre_scatter_m, m * truth,
                                               replicates, 0, map_cfg))) / (m * truth)
             for m in multiples}
    raw = fit_ins_noise(run, fit_frames, stats.centre_scatter_m)
    fixed = bootstrap_ins_noise(raw, run, eff, base, fit_frames, stats.centre_scatter_m, map_cfg=map_cfg,
                                replicates=bootstrap_replicates or int(cfg["ins_noise_bootstrap_replicates"]),
                                seed=int(cfg["seed"]), response=response or cfg["ins_noise_response"])
    covered = bool(fixed.interval[0] <= truth <= fixed.interval[1])
    return {"trial": path.name, "truth": truth, **{f"{k}_ratio": v / truth for k, v in sigmas.items()},
            "corrected_ratio": fixed.magnitude / truth, "covered": covered,
            "half_width_rel": (fixed.interval[1] - fixed.interval[0]) / 2 / fixed.magnitude,
            **{f"g/sigma at {m:g}x": v for m, v in curve.items()}}


def control_summary(rows: list[dict]) -> list[str]:
    """One line per statistic over :func:`control_row` rows: median, 90th percentile and maximum, mm,
    and how many controls are 0."""
    lines = []
    for k in (f"{k}_m" for k in STATISTICS):
        x = np.array([row[k] for row in rows], float)
        lines.append(f"{k}: {len(x)} controls, median {np.median(x) * 1e3:.1f} mm, 90th percentile "
                     f"{np.quantile(x, 0.9) * 1e3:.1f} mm, max {x.max() * 1e3:.1f} mm, "
                     f"zero in {int(np.sum(x == 0))}")
    return lines


def response_summary(rows: list[dict]) -> list[str]:
    """Over :func:`response_row` rows: per statistic the median ratio, its relative spread and range; then
    the corrected ratio's median and range, how many are within 25 % of the truth and covered, and the
    median relative half-width."""
    r = {k: np.array([row[k] for row in rows], float)
         for k in [f"{k}_ratio" for k in STATISTICS] + ["corrected_ratio"]}
    lines = []
    for k in (f"{k}_ratio" for k in STATISTICS):
        x = r[k]
        lines.append(f"{k}: median {np.median(x):.2f}, relative spread {np.std(x) / np.median(x):.2f}, "
                     f"range {x.min():.2f}-{x.max():.2f}")
    x = r["corrected_ratio"]
    lines.append(f"corrected / truth: median {np.median(x):.2f}, range {x.min():.2f}-{x.max():.2f}, "
                 f"within 25 % {int(np.sum(np.abs(x - 1) <= 0.25))}/{len(x)}, "
                 f"covered {sum(row['covered'] for row in rows)}/{len(rows)}, median relative half-width "
                 f"{np.median([row['half_width_rel'] for row in rows]):.2f}")
    return lines
