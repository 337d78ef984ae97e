"""The outputs of a validation round: ``trials.csv``, ``confusion.csv`` / ``.pdf`` / ``.png``,
``summary.csv``, ``per_effect.csv`` and ``detection_floors.csv`` (:func:`write_outputs`), and the
published floors files (:func:`publish_floors`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..diagnosis.registry import CATALOGUE
from .protocol import RANGES, load_floors
from .trials import diagnosis_config


def median_where(df: pd.DataFrame, col: str, flag: str) -> float:
    sel = df[df[flag].fillna(False).astype(bool)] if flag in df else df.iloc[:0]
    return float(sel[col].median()) if len(sel) else np.nan


def oracle_summary(eff: pd.DataFrame, suffix: str) -> dict:
    """``where`` against the oracle, over the trials whose effect shows in some stage."""
    if "where_oracle_ok" not in eff:
        return {}
    ok = eff.where_oracle_ok.dropna().astype(bool)
    return {f"where_accuracy_oracle{suffix}": float(ok.mean()) if len(ok) else np.nan,
            f"n_where_oracle{suffix}": int(len(ok))}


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


def write_confusion(df: pd.DataFrame, out: Path) -> None:
    """``confusion.csv`` (true effect x verdict) and its figure (``confusion.pdf``, ``.png``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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


def round_summary(df: pd.DataFrame) -> dict:
    """The round's scores over its effect trials (and its controls' none rate, its predictivity)."""
    eff = df[df.truth != "none"]
    summary = {
        "trials": int(len(df)),
        "top1_accuracy": float(eff.top1.mean()) if len(eff) else np.nan,
        "correct_incl_ambiguous": float(eff.correct.mean()) if len(eff) else np.nan,
        # Named-ness from `named` (a truth only in `ambiguous` does not count; a control names none).
        "named_rate": float(eff.named_ok.mean()) if len(eff) and "named_ok" in eff else np.nan,
        "control_named_none_rate": (float(df[df.truth == "none"].named_ok.mean())
                                    if (df.truth == "none").any() and "named_ok" in df else np.nan),
        "mean_spurious_named": float(eff.n_spurious.mean()) if len(eff) and "n_spurious" in eff else np.nan,
        "control_none_rate": float((df[df.truth == "none"].verdict == "none").mean()) if (df.truth == "none").any() else np.nan,
        "median_rel_magnitude_error": float(eff.rel_error.median()) if len(eff) else np.nan,
        "within_25pct": float((eff.rel_error <= 0.25).mean()) if len(eff) else np.nan,
        "interval_coverage": float(eff.covered.mean()) if len(eff) else np.nan,
        "median_gap_shrink": float(eff.shrink.median()) if len(eff) else np.nan,
        # ... over the trials whose held-out error gap is real (>= gap_factor x its floor): a gap
        # inside its noise floor cannot shrink below that floor.
        "median_gap_shrink_error_gap_real": median_where(eff, "shrink", "errors_real"),
        # ... and what a twin that is exactly right would reach on the same trials.
        "median_shrink_ceiling": float(eff.shrink_ceiling.median()) if len(eff) else np.nan,
        "where_accuracy": float(eff.where_ok.mean()) if len(eff) else np.nan,
        # ... over the effect trials in which a gap was found (where != none).
        "where_accuracy_detected": float(eff[eff["where"] != "none"].where_ok.mean())
        if (eff["where"] != "none").any() else np.nan,
        **oracle_summary(eff, ""),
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
            "median_gap_shrink_error_gap_real_2x_floor_round": median_where(r2, "shrink", "errors_real"),
            "where_accuracy_2x_floor_round": float(r2.where_ok.mean()),
            **oracle_summary(r2, "_2x_floor_round"),
        })
    from scipy.stats import spearmanr

    for q in ("dtheta_rad", "dt_m"):
        if f"{q}_real" in df and df[f"{q}_real"].notna().sum() >= 3:
            ok = df[[f"{q}_real", f"{q}_twin", f"{q}_twin_fitted"]].dropna()
            summary[f"predictivity_{q}_n"] = int(len(ok))
            summary[f"predictivity_{q}_before"] = float(spearmanr(ok[f"{q}_real"], ok[f"{q}_twin"])[0])
            summary[f"predictivity_{q}_after"] = float(spearmanr(ok[f"{q}_real"], ok[f"{q}_twin_fitted"])[0])
    return summary


def write_outputs(df: pd.DataFrame, out: Path) -> None:
    """Every output of a round of scored trials ``df`` (see the module docstring)."""
    df = with_drive(df)
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "trials.csv", index=False)
    write_confusion(df, out)
    eff = df[df.truth != "none"]
    summary = round_summary(df)
    pd.DataFrame([summary]).to_csv(out / "summary.csv", index=False)
    if len(eff) and "held_gain" in eff:
        # Detection floor per effect: the 50 % point of its detection curve (rspose.diagnosis.floors).
        fl = measure_floors(eff, diagnosis_config())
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
