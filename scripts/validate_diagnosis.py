#!/usr/bin/env python
"""Validate the sim-to-real diagnosis on data whose effect it is not told.

For every effect of the catalogue and a no-effect control, ``--trials``
datasets are made with that effect at a random magnitude drawn uniformly in
its validation range (seeded), the pipeline and the diagnosis run on each
(the diagnosis sees only the dataset folder and the pipeline outputs), and
the answers are scored: top-1 accuracy, |magnitude error| / truth, whether
the 90 % interval covers the truth, the gap shrink on the held-out half, and
the stage named as ``where``. Outputs in ``--out`` (default
``reports/diagnosis_validation``): ``trials.csv``, ``confusion.csv`` and
``confusion.pdf``, ``summary.csv``.

``--protocol configs/validation.yaml`` (what ``make validate-diagnosis`` runs) is
the issue's validation: each effect on the first drive of the protocol on which
its published detection floor (``configs/detection_floors/<drive>.csv``, the 50 %
point of its detection curve, :mod:`rspose.diagnosis.floors`) makes it
validatable (or on the drive its ``prefer`` mapping names, where the effect is
validatable there), its magnitudes drawn in [2 x floor, max], and the controls on
every drive used; ``protocol.csv`` says which drive each effect got, and lists
the effects validatable on none. Without it, magnitudes are uniform in the
realistic ranges on ``--preset`` (the rounds that measure the floors).

Modes: ``--mode rendered`` renders small datasets with
``scripts/make_dataset.py`` (preset ``--preset``, default ``diag``) and runs
the full pipeline; ``--mode synthetic`` regenerates a render-free synthetic
run (:mod:`rspose.diagnosis.synthetic`) through the effect's forward model,
which validates the fitting and decision logic in seconds per trial.

Every trial's report is saved (``OUT/reports/trial-*.json``). ``--rescore
OUT...`` re-decides saved reports (the verdict is a pure function of the
report); ``--rediagnose OUT:WORK...`` runs the current diagnosis again on
saved trials, reusing their datasets and cached pipeline outputs in WORK.
``--floors detection_floors.csv`` draws the magnitudes in [2 x floor, max];
such trials are flagged ``at_2x_floor`` and summarised as a round of their own.

``where`` is scored two ways: against ``EXPECTED_WHERE``, one stage per effect
fixed from the physics before any trial was run, and against the *where
oracle* (:mod:`rspose.diagnosis.oracle`): the first stage at which the twin
with the trial's true effect (magnitude and, for vectors, the renderer's
seeded axis) departs from the nominal twin, run with common random numbers.
``--oracle OUT:WORK...`` adds the oracle to saved trials.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rspose.diagnosis.config import load_diagnosis_config  # noqa: E402
from rspose.diagnosis.diagnose import decide, diagnose_run  # noqa: E402
from rspose.diagnosis.effects import CATALOGUE  # noqa: E402

# Validation magnitudes (renderer units) per effect: realistic ranges.
RANGES = {name: eff.realistic_range for name, eff in CATALOGUE.items()}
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
EXPECTED_WHERE = {
    "image_noise": "map", "motion_blur": "map", "ins_noise": "map",
    "readout_time_error": "map", "rs_direction": "map",
    "angular_velocity": "localize", "acceleration": "localize",
    "lens_distortion": "ground_truth", "focal_error": "ground_truth", "boresight": "ground_truth",
    "lever_arm": "ground_truth", "ins_time_offset": "ground_truth",
}


def draw_magnitude(name: str, rng: np.random.Generator, floors: dict | None = None):
    """A magnitude uniform in the effect's realistic range, or in [2 x floor, max] with ``floors``
    (effect -> floor). For a vector effect, a vector of that norm in a random direction: a synthetic
    trial applies it as drawn, but a rendered trial passes only its norm to the renderer, whose own
    seeded axis sets the direction (:func:`true_theta` gives the vector actually rendered)."""
    lo, hi = RANGES[name]
    if floors and floors.get(name) is not None and np.isfinite(floors[name]):
        lo = max(lo, min(2.0 * floors[name], hi))
    if name == "rs_direction":
        return float(rng.integers(1, 3))
    m = float(rng.uniform(lo, hi))
    if CATALOGUE[name].n_params == 3:
        u = rng.normal(size=3)
        return (m * u / np.linalg.norm(u)).tolist()
    if name in ("readout_time_error", "focal_error", "ins_time_offset") and rng.random() < 0.5:
        m = -m
    return m


def synthetic_trial(base, name: str | None, value, seed: int, cfg: dict) -> dict:
    from rspose.diagnosis.twin import ins_world, synthesize_run

    world = ins_world(base.dataset, cfg["nominal_noise_px"], cfg["nominal_noise_dof"])
    if name:
        world = CATALOGUE[name].apply(world, np.atleast_1d(np.asarray(value, float)), base.dataset,
                                      np.random.default_rng(seed + 11))
    run = synthesize_run(base, world, seed=seed)
    d = diagnose_run(run, cfg)
    return d.report, trial_oracle(run, None, cfg, name, value, d.twin_samples)


def trial_tag(seed: int, name: str | None) -> str:
    """The folder name of a rendered trial's dataset in the work folder."""
    return f"v{seed}-{name or 'control'}".replace("_", "-")


def true_theta(name: str, value, seed: int) -> np.ndarray:
    """The parameter vector of a rendered trial's effect: for the vector effects the renderer's seeded
    axis (:func:`rspose.render.generate.effect_axes`) times the magnitude, else ``[value]``. The
    direction of a drawn vector ``value`` plays no part (the renderer receives only its norm), so the
    saved trials' ``value`` is not the rendered vector; this is."""
    from rspose.render.generate import effect_axes

    mag = float(np.linalg.norm(value)) if isinstance(value, list) else float(value)
    if CATALOGUE[name].n_params == 1:
        return np.array([mag])
    lever_dir, bore_axis, _ = effect_axes(seed, 1)
    # declared = true + M u (lever arm); declared R = expm(M [a]) true R (boresight): theta = M u, M a.
    return mag * (lever_dir if name == "lever_arm" else bore_axis)


def _trial_run(ds_dir: Path, work: Path):
    """Run (or reuse, the stages are cached) the pipeline on a trial's dataset; its RunData and map config."""
    from pipeline.run import run_pipeline
    from rspose.dataset import load_dataset
    from rspose.diagnosis.rundata import load_run
    from rspose.stages.config import load_config

    pcfg = load_config(None, [])
    dirs = run_pipeline(pcfg, ds_dir, build_root=work / "build", reports_root=work / "reports", until="evaluate")
    ds = load_dataset(ds_dir)
    loc = {**pcfg.get("localize", {}).get("localizer", {}), "min_matches": pcfg["localize"].get("min_matches", 20)}
    return load_run(ds, dirs, loc), pcfg["map"]["triangulation"]


def diagnose_folder(ds_dir: Path, cfg: dict, work: Path) -> dict:
    """Run (or reuse) the pipeline on a trial's dataset and diagnose it."""
    run, map_cfg = _trial_run(ds_dir, work)
    return diagnose_run(run, cfg, map_cfg=map_cfg).report


def trial_oracle(run, map_cfg, cfg: dict, name: str | None, theta, twin_samples=None) -> dict | None:
    """The where oracle of a trial whose effect has parameters ``theta`` (None for a control)."""
    if not name:
        return None
    from rspose.diagnosis.oracle import where_oracle

    return where_oracle(run, name, theta, cfg, map_cfg=map_cfg, twin_samples=twin_samples)


def render_dataset(preset: str, tag: str, seed: int, work: Path, name: str | None = None, value=None) -> Path:
    """Render ``work/tag`` from ``preset`` with ``seed`` and, with ``name``, that effect at ``value``
    (a vector effect at its norm); returns the dataset folder."""
    ds_dir = work / tag
    cmd = [sys.executable, str(ROOT / "scripts" / "make_dataset.py"), "--preset", str(yaml_with_name(preset, tag, work)),
           "--out", str(ds_dir), "--seed", str(seed), "--no-progress"]
    if name:
        v = value if not isinstance(value, list) else float(np.linalg.norm(value))
        cmd += ["--effect", f"{name}={v}"]
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return ds_dir


def rendered_trial(preset: str, name: str | None, value, seed: int, cfg: dict, work: Path) -> dict:
    ds_dir = render_dataset(preset, trial_tag(seed, name), seed, work, name, value)
    run, map_cfg = _trial_run(ds_dir, work)
    d = diagnose_run(run, cfg, map_cfg=map_cfg)
    theta = true_theta(name, value, seed) if name else None
    return d.report, trial_oracle(run, map_cfg, cfg, name, theta, d.twin_samples)


def yaml_with_name(preset: str, name: str, work: Path) -> Path:
    import yaml

    src = Path(preset) if Path(preset).exists() else ROOT / "configs" / "presets" / f"{preset}.yaml"
    d = yaml.safe_load(src.read_text())
    d["name"] = name
    out = work / f"{name}.yaml"
    out.write_text(yaml.safe_dump(d))
    return out


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return str(x)


def _diag_cfg() -> dict:
    return load_diagnosis_config(ROOT / "configs" / "diagnosis.yaml").as_dict()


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
    row["correct"] = report["verdict"] == truth or (truth != "none" and truth in report["ambiguous"])
    row["top1"] = report["verdict"] == truth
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
                   shrink_ceiling=_shrink_ceiling(report["gap"]),
                   where_expected=EXPECTED_WHERE.get(name), where_ok=report["where"] == EXPECTED_WHERE.get(name))
        # Against the oracle; unscored (None) when the effect shows in no stage or no oracle was run.
        w_or = (oracle or {}).get("where")
        row.update(where_oracle=w_or, where_oracle_ok=(report["where"] == w_or) if w_or else None)
    return row


def _shrink_ceiling(gap: dict) -> float:
    """``1 - perfect_twin / before`` of a report's error gap (NaN when the report predates it)."""
    p, b = gap.get("perfect_twin"), gap.get("before")
    return 1.0 - p / b if p is not None and b else np.nan


def _median_where(df: pd.DataFrame, col: str, flag: str) -> float:
    sel = df[df[flag].fillna(False).astype(bool)] if flag in df else df.iloc[:0]
    return float(sel[col].median()) if len(sel) else np.nan


def _oracle_summary(eff: pd.DataFrame, suffix: str) -> dict:
    """``where`` against the oracle, over the trials whose effect shows in some stage."""
    if "where_oracle_ok" not in eff:
        return {}
    ok = eff.where_oracle_ok.dropna().astype(bool)
    return {f"where_accuracy_oracle{suffix}": float(ok.mean()) if len(ok) else np.nan,
            f"n_where_oracle{suffix}": int(len(ok))}


def load_floors(path: Path) -> pd.DataFrame:
    """A published detection_floors.csv (``#`` lines are its provenance header)."""
    return pd.read_csv(path, comment="#")


def protocol_plan(protocol: dict, effects: list[str], trials: int, control: bool):
    """The trials of the validation protocol (``configs/validation.yaml``): each effect on the first
    drive whose published floors make it validatable (``2 x floor <= max``), or on the drive the
    protocol's ``prefer`` names for it when it is validatable there, its magnitudes drawn in
    [2 x floor, max]; ``trials`` controls on every drive that validates some effect. Returns
    ``(plan, placement)``: plan rows ``(preset, effect or None, floor or None)`` and one placement
    row per effect (its drive or none, and its floor on every drive)."""
    plan, placement = [], []
    drives = [(d["preset"], load_floors(ROOT / d["floors"]).set_index("effect")) for d in protocol["drives"]]
    prefer = dict(protocol.get("prefer") or {})
    unknown = sorted(set(prefer.values()) - {preset for preset, _ in drives})
    if unknown:
        raise ValueError(f"protocol 'prefer' names drives it does not list: {', '.join(unknown)}")
    used = []
    for name in effects:
        row = {"effect": name, "drive": None, "realistic_max": RANGES[name][1]}
        ok = []
        for preset, fl in drives:
            row[f"floor_{preset}"] = float(fl.detection_floor.get(name, np.nan))
            if name in fl.index and bool(fl.validatable.get(name, False)):
                ok.append(preset)
        row["drive"] = prefer[name] if prefer.get(name) in ok else (ok[0] if ok else None)
        placement.append(row)
        if row["drive"]:
            floor = row[f"floor_{row['drive']}"] if CATALOGUE[name].kind != "discrete" else None
            plan += [(row["drive"], name, floor)] * trials
            used.append(row["drive"])
    controls = [(preset, None, None) for preset, _ in drives if preset in used for _ in range(trials if control else 0)]
    return controls + plan, pd.DataFrame(placement)


def measure_floors(eff: pd.DataFrame, cfg: dict) -> pd.DataFrame:
    """One row per drive and effect of the scored effect trials (with a ``drive`` on every row, as
    :func:`write_outputs` gives them): its detection floor (rspose.diagnosis.floors), the trials it
    rests on and whether [2 x floor, max] is a non-empty validation range."""
    from rspose.diagnosis.floors import detection_floor, validatable

    rows = []
    for (drive, name), g in eff.groupby(["drive", "truth"]):
        kind = CATALOGUE[name].kind
        floor, how = detection_floor(g.true_magnitude, g.correct.astype(bool), g.held_gain, g.held_z,
                                     scales_as_m2=kind in ("geometric", "discrete", "per_frame"),
                                     min_gain=cfg["min_consistency_gain"], z_min=cfg["z_consistency"])
        rows.append({"drive": drive, "effect": name, "detection_floor": floor, "kind": how, "n_trials": int(len(g)),
                     "n_detected": int(g.correct.astype(bool).sum()),
                     "validation_from": RANGES[name][0], "validation_to": RANGES[name][1],
                     "validatable": kind == "discrete" or validatable(floor, RANGES[name][1])})
    return pd.DataFrame(rows)


def publish_floors(fl: pd.DataFrame, drive: str, sources: list[str], path: Path,
                   effects: list[str] | None = None) -> None:
    """Write the floors of one drive as a published floors file (configs/detection_floors/): a
    provenance header, then one row per effect of the catalogue (those without trials on this drive
    marked "not measured", not validatable). With ``effects``, only their rows of the existing file
    are replaced, and a header line says on which trials they were re-measured."""
    fl = fl[fl.drive == drive].set_index("effect")
    if effects:
        if not path.is_file():
            raise FileNotFoundError(f"{path}: --effects updates rows of an existing floors file")
        missing = [e for e in effects if e not in fl.index]
        if missing:
            raise ValueError(f"no trials of {missing} on {drive} in {' '.join(sources)}")
        lines = path.read_text().splitlines()
        header = [ln for ln in lines if ln.startswith("#")]
        old = load_floors(path).set_index("effect")
        for name in effects:
            old.loc[name] = {**fl.loc[name].drop("drive").to_dict(), "drive": drive}
        n = int(fl.loc[effects].n_trials.sum())
        header.append(f"# {', '.join(effects)}: re-measured on {n} trials of {' '.join(sources)} "
                      f"(--publish-floors {drive}:{path} --effects {' '.join(effects)}).")
        out = old.reset_index()[["drive", "effect"] + [c for c in old.columns if c != "drive"]]
        path.write_text("\n".join(header) + "\n" + out.to_csv(index=False))
        return
    rows = []
    for name in CATALOGUE:
        if name in fl.index:
            rows.append({"drive": drive, "effect": name, **fl.loc[name].drop("drive").to_dict()})
        else:
            rows.append({"drive": drive, "effect": name, "detection_floor": np.nan, "kind": "not measured",
                         "n_trials": 0, "n_detected": 0, "validation_from": RANGES[name][0],
                         "validation_to": RANGES[name][1], "validatable": False})
    n = int(fl.n_trials.sum())
    header = (f"# Detection floors on the {drive} drive (configs/presets/{drive}.yaml), measured by\n"
              f"# rspose.diagnosis.floors on {n} rendered effect trials of: {' '.join(sources)}.\n"
              f"# Regenerate: scripts/validate_diagnosis.py --rescore <those folders> --publish-floors "
              f"{drive}:{path}\n")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + pd.DataFrame(rows).to_csv(index=False))


def with_drive(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with a ``drive`` on every row: trials saved before drives existed ran on ``diag``."""
    return df.assign(drive=df["drive"].fillna("diag") if "drive" in df else "diag")


def write_outputs(df: pd.DataFrame, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    df = with_drive(df)
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "trials.csv", index=False)
    labels = ["none"] + list(CATALOGUE) + ["unexplained"]
    cm = pd.crosstab(df.truth, df.verdict).reindex(index=[l for l in labels if l != "unexplained"], columns=labels,
                                                    fill_value=0)
    cm.to_csv(out / "confusion.csv")
    fig, ax = plt.subplots(figsize=(9, 7))
    ax.imshow(cm.to_numpy(), cmap="Blues")
    ax.set_xticks(range(len(cm.columns)), cm.columns, rotation=70, fontsize=7)
    ax.set_yticks(range(len(cm.index)), cm.index, fontsize=7)
    for i in range(cm.shape[0]):
        for j in range(cm.shape[1]):
            if cm.iat[i, j]:
                ax.text(j, i, int(cm.iat[i, j]), ha="center", va="center", fontsize=7)
    ax.set_xlabel("verdict")
    ax.set_ylabel("true effect")
    ax.set_title("Diagnosis validation: confusion matrix")
    fig.tight_layout()
    fig.savefig(out / "confusion.pdf")
    fig.savefig(out / "confusion.png", dpi=110)
    plt.close(fig)
    eff = df[df.truth != "none"]
    summary = {
        "trials": int(len(df)),
        "top1_accuracy": float(eff.top1.mean()) if len(eff) else np.nan,
        "correct_incl_ambiguous": float(eff.correct.mean()) if len(eff) else np.nan,
        "control_none_rate": float((df[df.truth == "none"].verdict == "none").mean()) if (df.truth == "none").any() else np.nan,
        "median_rel_magnitude_error": float(eff.rel_error.median()) if len(eff) else np.nan,
        "within_25pct": float((eff.rel_error <= 0.25).mean()) if len(eff) else np.nan,
        "interval_coverage": float(eff.covered.mean()) if len(eff) else np.nan,
        "median_gap_shrink": float(eff.shrink.median()) if len(eff) else np.nan,
        # ... over the trials whose held-out error gap is real (>= gap_factor x its floor): a gap
        # inside its noise floor cannot shrink below that floor.
        "median_gap_shrink_error_gap_real": _median_where(eff, "shrink", "errors_real"),
        # ... and what a twin that is exactly right would reach on the same trials.
        "median_shrink_ceiling": float(eff.shrink_ceiling.median()) if len(eff) else np.nan,
        "where_accuracy": float(eff.where_ok.mean()) if len(eff) else np.nan,
        # ... over the effect trials in which a gap was found (where != none).
        "where_accuracy_detected": float(eff[eff["where"] != "none"].where_ok.mean())
        if (eff["where"] != "none").any() else np.nan,
        **_oracle_summary(eff, ""),
    }
    for q in ("dtheta_rad", "dt_m"):   # the corrected re-run, over the trials that have one
        col = f"corrected_reduction_{q}"
        v = eff[col].dropna() if col in eff else pd.Series(dtype=float)
        summary[f"median_{col}"] = float(v.median()) if len(v) else np.nan
        summary[f"n_{col}"] = int(len(v))
    # The round drawn in [2 x floor, max] (--floors): the validation range.
    r2 = eff[eff.at_2x_floor.fillna(False).astype(bool)] if "at_2x_floor" in eff else eff.iloc[:0]
    if len(r2):
        summary.update({
            "n_2x_floor_round": int(len(r2)), "top1_2x_floor_round": float(r2.top1.mean()),
            "within_25pct_2x_floor_round": float((r2.rel_error <= 0.25).mean()),
            "interval_coverage_2x_floor_round": float(r2.covered.mean()),
            "median_gap_shrink_2x_floor_round": float(r2.shrink.median()),
            "median_gap_shrink_error_gap_real_2x_floor_round": _median_where(r2, "shrink", "errors_real"),
            "where_accuracy_2x_floor_round": float(r2.where_ok.mean()),
            **_oracle_summary(r2, "_2x_floor_round"),
        })
    from scipy.stats import spearmanr

    for q in ("dtheta_rad", "dt_m"):
        if f"{q}_real" in df and df[f"{q}_real"].notna().sum() >= 3:
            ok = df[[f"{q}_real", f"{q}_twin", f"{q}_twin_fitted"]].dropna()
            summary[f"predictivity_{q}_n"] = int(len(ok))
            summary[f"predictivity_{q}_before"] = float(spearmanr(ok[f"{q}_real"], ok[f"{q}_twin"])[0])
            summary[f"predictivity_{q}_after"] = float(spearmanr(ok[f"{q}_real"], ok[f"{q}_twin_fitted"])[0])
    pd.DataFrame([summary]).to_csv(out / "summary.csv", index=False)
    if len(eff) and "held_gain" in eff:
        # Detection floor per effect: the 50 % point of its detection curve (rspose.diagnosis.floors).
        fl = measure_floors(eff, _diag_cfg())
        fl.to_csv(out / "detection_floors.csv", index=False)
        print(fl.to_string(index=False))
        # Top-1 where the trial's magnitude is at least twice its effect's measured floor.
        est = {(d, e): f for d, e, f in zip(fl.drive, fl.effect, fl.detection_floor)}
        above = eff[[abs(m) >= 2 * est[d, t] for d, t, m in zip(eff.drive, eff.truth, eff.true_magnitude)]]
        summary["top1_above_2x_floor"] = float(above.top1.mean()) if len(above) else np.nan
        summary["correct_above_2x_floor"] = float(above.correct.mean()) if len(above) else np.nan
        summary["n_above_2x_floor"] = int(len(above))
        pd.DataFrame([summary]).to_csv(out / "summary.csv", index=False)
    per = eff.groupby(["drive", "truth"]).agg(
        top1=("top1", "mean"), rel_error=("rel_error", "median"), covered=("covered", "mean"),
        shrink=("shrink", "median"), shrink_ceiling=("shrink_ceiling", "median"), n=("top1", "size"))
    per.to_csv(out / "per_effect.csv")
    print(json.dumps(summary, indent=1))
    print(per.to_string())


def save_trial(out: Path, name: str | None, value, seed: int, at_2x_floor: bool, rep: dict,
               oracle: dict | None = None, drive: str = "diag") -> None:
    saved_dir = out / "reports"
    saved_dir.mkdir(parents=True, exist_ok=True)
    (saved_dir / f"trial-{seed:05d}-{name or 'control'}.json").write_text(
        json.dumps({"truth": name, "value": value, "seed": seed, "at_2x_floor": at_2x_floor, "drive": drive,
                    "report": rep, "where_oracle": oracle}, default=_jsonable))


def _saved_trials(pairs: list[str]) -> list[tuple[Path, dict, Path]]:
    """(file, trial, work folder) of the saved trials of earlier runs given as OUT:WORK, where WORK may
    list several folders separated by commas (the first holding the trial's dataset is used)."""
    todo = []
    for pair in pairs:
        old_out, _, works = pair.partition(":")
        if not works:
            raise SystemExit(f"expected OUT:WORK, got {pair!r}")
        for f in sorted(Path(old_out, "reports").glob("*.json")):
            t = json.loads(f.read_text())
            tag = trial_tag(t["seed"], t["truth"])
            work = next((Path(w) for w in works.split(",") if (Path(w) / tag / "dataset.yaml").exists()), None)
            if work is None:
                raise SystemExit(f"dataset {tag} of saved trial {f.name} not found in {works}")
            todo.append((f, t, work))
    return todo


def saved_trials_of(pairs: list[str], truth: str | None) -> list[tuple[Path, dict, Path]]:
    """:func:`_saved_trials` whose truth is ``truth`` (None: the controls), each dataset once (a
    dataset listed by two runs counts once)."""
    out, seen = [], set()
    for f, t, w in _saved_trials(pairs):
        key = (w / trial_tag(t["seed"], t["truth"])).resolve()
        if t["truth"] == truth and key not in seen:
            seen.add(key)
            out.append((f, t, w))
    return out


def add_oracles(pairs: list[str], cfg: dict) -> int:
    """Compute the where oracle of saved trials that lack it, in their saved files."""
    from tqdm import tqdm

    todo = [(f, t, w) for f, t, w in _saved_trials(pairs) if t["truth"] and t.get("where_oracle") is None]
    for f, t, work in tqdm(todo, desc="where oracles"):
        run, map_cfg = _trial_run(work / trial_tag(t["seed"], t["truth"]), work)
        t["where_oracle"] = trial_oracle(run, map_cfg, cfg, t["truth"], true_theta(t["truth"], t["value"], t["seed"]))
        tmp = f.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(t, default=_jsonable))
        tmp.replace(f)
    print(f"[validate-diagnosis] where oracle added to {len(todo)} saved trials")
    return 0


def rediagnose(pairs: list[str], cfg: dict, out: Path, effects: list[str] | None = None) -> int:
    """Diagnose the saved trials of earlier runs again (same datasets, cached pipeline outputs); with
    ``effects``, only the trials of those effects ("none" for the controls)."""
    from tqdm import tqdm

    rows = []
    todo = [(f, t, w) for f, t, w in _saved_trials(pairs) if effects is None or (t["truth"] or "none") in effects]
    for _, t, work in tqdm(todo, desc="re-diagnosed trials"):
        ds_dir = work / trial_tag(t["seed"], t["truth"])
        rep = diagnose_folder(ds_dir, cfg, work)
        at2 = bool(t.get("at_2x_floor", False))
        oracle = t.get("where_oracle")
        drive = t.get("drive", "diag")
        save_trial(out, t["truth"], t["value"], t["seed"], at2, rep, oracle, drive)
        rows.append({**score(rep, t["truth"], t["value"], oracle), "seed": t["seed"], "at_2x_floor": at2,
                     "drive": drive})
    write_outputs(pd.DataFrame(rows), out)
    print(f"[validate-diagnosis] re-diagnosed {len(rows)} saved trials -> {out}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=["rendered", "synthetic"], default="rendered")
    ap.add_argument("--trials", type=int, default=3, help="trials per effect (default 3)")
    ap.add_argument("--effects", nargs="*", default=None,
                    help="subset of effects (default: all; with --rediagnose, 'none' selects the controls)")
    ap.add_argument("--no-control", action="store_true")
    ap.add_argument("--protocol", default=None, metavar="YAML",
                    help="the validation protocol (configs/validation.yaml, what make validate-diagnosis runs): "
                         "each effect on the first of its drives on which the published floors make it "
                         "validatable, magnitudes in [2 x floor, max], controls on every drive used")
    ap.add_argument("--preset", default="diag", help="renderer preset for --mode rendered (without --protocol)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None,
                    help="output folder (default reports/diagnosis_validation; required with --rescore and "
                         "--rediagnose, which would otherwise overwrite the published round)")
    ap.add_argument("--work", default=None, help="work folder for datasets and builds (default: a temp dir)")
    ap.add_argument("--quick", action="store_true", help="one trial for a few effects")
    ap.add_argument("--dry-run", action="store_true", help="print the planned trials (drive, effect, magnitude) and stop")
    ap.add_argument("--jobs", type=int, default=1,
                    help="rendered trials run at once, each in its own process (default 1)")
    ap.add_argument("--floors", default=None, metavar="CSV",
                    help="detection_floors.csv of an earlier validation: draw magnitudes in [2 x floor, max] "
                         "(effects whose 2 x floor exceeds the realistic maximum are skipped)")
    ap.add_argument("--rescore", nargs="+", default=None, metavar="DIR",
                    help="do not run: re-decide the saved trial reports in DIR/reports/*.json with the current "
                         "configs/diagnosis.yaml and write the outputs to --out")
    ap.add_argument("--publish-floors", default=None, metavar="DRIVE:CSV",
                    help="with --rescore: write DRIVE's measured floors as a published floors file "
                         "(e.g. diag_long:configs/detection_floors/diag_long.csv); with --effects, replace "
                         "only those effects' rows of the existing file")
    ap.add_argument("--rediagnose", nargs="+", default=None, metavar="OUT:WORK",
                    help="do not render: run the current diagnosis again on the saved trials of an earlier run "
                         "(its --out OUT and --work WORK, whose datasets and cached pipeline outputs are reused; "
                         "WORK may list several folders, comma-separated) and save the new reports to --out")
    ap.add_argument("--oracle", nargs="+", default=None, metavar="OUT:WORK",
                    help="do not run: add the where oracle to the saved trials of an earlier run that lack it "
                         "(in OUT/reports, using the datasets and cached pipeline outputs in WORK)")
    args = ap.parse_args(argv)
    if args.out is None:
        if args.rescore or args.rediagnose:
            ap.error("--rescore and --rediagnose need an explicit --out (the default, "
                     "reports/diagnosis_validation, holds the published round)")
        args.out = str(ROOT / "reports" / "diagnosis_validation")
    effects = args.effects or list(CATALOGUE)
    trials = args.trials
    if args.quick:
        effects, trials = args.effects or ["lens_distortion", "focal_error"], 1
    cfg = _diag_cfg()
    if args.rescore:
        saved = [{"set": Path(d).name, **json.loads(f.read_text())}
                 for d in args.rescore for f in sorted(Path(d, "reports").glob("*.json"))]
        if not saved:
            ap.error(f"no saved trial reports in {args.rescore}")
        rows = []
        for t in saved:
            rep = decide(t["report"], cfg)
            rows.append({**score(rep, t["truth"], t["value"], t.get("where_oracle")), "seed": t["seed"],
                         "set": t["set"], "drive": t.get("drive", "diag"),
                         "at_2x_floor": bool(t.get("at_2x_floor", False))})
        write_outputs(pd.DataFrame(rows), Path(args.out))
        print(f"[validate-diagnosis] re-decided {len(rows)} saved trials -> {args.out}")
        if args.publish_floors:
            drive, _, path = args.publish_floors.partition(":")
            publish_floors(pd.read_csv(Path(args.out) / "detection_floors.csv"), drive,
                           [str(Path(d)) for d in args.rescore], Path(path), args.effects)
            print(f"[validate-diagnosis] published the {drive} floors -> {path}")
        return 0
    if args.rediagnose:
        return rediagnose(args.rediagnose, cfg, Path(args.out), args.effects)
    if args.oracle:
        return add_oracles(args.oracle, cfg)
    rng = np.random.default_rng(args.seed)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="rspose-validate-"))
    work.mkdir(parents=True, exist_ok=True)
    out = Path(args.out)
    # The plan: (drive preset, effect or None, floor or None, drawn in [2 x floor, max]?) per trial.
    if args.protocol:
        import yaml

        if args.mode != "rendered" or args.floors:
            ap.error("--protocol runs rendered trials and takes its floors from the protocol")
        proto = yaml.safe_load(Path(args.protocol).read_text())
        plan, placement = protocol_plan(proto, effects, trials, not args.no_control)
        if not args.dry_run:   # a dry run prints the plan and writes nothing
            out.mkdir(parents=True, exist_ok=True)
            placement.to_csv(out / "protocol.csv", index=False)
        print(placement.to_string(index=False))
        skipped = placement[placement.drive.isna()].effect.tolist()
        if skipped:
            print(f"[validate-diagnosis] validatable on no drive (2 x floor above the realistic maximum): {skipped}")
        plan = [(preset, name, floor, name is not None) for preset, name, floor in plan]
    else:
        floors = {}
        if args.floors:
            fl = load_floors(Path(args.floors))
            floors = {e: float(f) for e, f in zip(fl.effect, fl.detection_floor) if CATALOGUE[e].kind != "discrete"}
            skipped = [e for e in effects if e in floors and 2 * floors[e] > RANGES[e][1]]
            if skipped:
                print(f"[validate-diagnosis] not validatable (2 x floor above the realistic maximum): {skipped}")
            effects = [e for e in effects if e not in skipped]
        plan = [(args.preset, None, None, False)] * (0 if args.no_control else trials) + \
            [(args.preset, e, floors.get(e), bool(args.floors)) for e in effects for _ in range(trials)]
    base = None
    if args.mode == "synthetic":
        from rspose.diagnosis.synthetic import make_synthetic_run

        base = make_synthetic_run(work / "synthetic", seed=args.seed + 1, noise_px=cfg["nominal_noise_px"])
    from tqdm import tqdm

    # Magnitudes and seeds are drawn up front, in plan order: the same trials whatever --jobs.
    trials_todo = []
    for k, (preset, name, floor, at2) in enumerate(plan):
        value = draw_magnitude(name, rng, {name: floor}) if name else None
        trials_todo.append((preset, name, value, args.seed * 1000 + k, at2))
    if args.dry_run:
        for preset, name, value, seed, at2 in trials_todo:
            mag = float(np.linalg.norm(value)) if isinstance(value, list) else value
            print(f"seed {seed:6d}  drive {preset:10s}  {name or 'control':20s}  "
                  f"{'' if mag is None else f'{mag:.4g}'}{'  [2 x floor, max]' if at2 else ''}")
        return 0
    rows = []
    t0 = time.perf_counter()

    def finish(preset, name, value, seed, at2, result):
        rep, oracle = result
        row = score(rep, name, value, oracle)
        row.update(seed=seed, at_2x_floor=at2, drive=preset)  # at_2x_floor: drawn in [2 x floor, max]
        rows.append(row)
        save_trial(out, name, value, seed, at2, rep, oracle, preset)

    if args.jobs > 1 and args.mode == "rendered":
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            futures = {pool.submit(rendered_trial, preset, name, value, seed, cfg, work): (preset, name, value, seed, at2)
                       for preset, name, value, seed, at2 in trials_todo}
            for fut in tqdm(as_completed(futures), total=len(futures), desc="validation trials"):
                finish(*futures[fut], fut.result())
        rows.sort(key=lambda r: r["seed"])
    else:
        for preset, name, value, seed, at2 in tqdm(trials_todo, desc="validation trials"):
            result = synthetic_trial(base, name, value, seed, cfg) if args.mode == "synthetic" else \
                rendered_trial(preset, name, value, seed, cfg, work)
            finish(preset, name, value, seed, at2, result)
    df = pd.DataFrame(rows)
    write_outputs(df, out)
    print(f"[validate-diagnosis] {len(df)} trials in {time.perf_counter() - t0:.0f} s ({args.mode}) -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
