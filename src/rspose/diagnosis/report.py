"""``diagnosis.json`` and ``diagnosis.pdf`` of one dataset.

The PDF reads in five minutes: page 1 holds the one-paragraph verdict, the
where-plot (gap over noise floor per stage), the ranked effects with their
fitted magnitudes, units and 90 % intervals, and the gap before and after adding
each effect to the twin; page 2 the named effects (magnitudes with units),
the minimal detectable bias of every geometric effect (:mod:`.mdb`) and,
for every effect, why it was named or rejected (held-out gain and t, bound hit,
below its floor, threshold or mdb, ambiguous with another), and the forward
selection's steps; with the dataset (as ``make diagnose`` writes it), a page
with the mdb table and the corrected calibration, declared and corrected fields
side by side; then the real and twin statistics of every stage side by side,
and the refined inlier residuals against image row, column, radius and depth,
real next to twin.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backends.backend_pdf import PdfPages  # noqa: E402

from .mdb import mdb_table  # noqa: E402
from .named import gain_text  # noqa: E402
from .registry import UNITS  # noqa: E402
from .stats import STAGES  # noqa: E402



def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    return obj


def write_json(report: dict, path: Path) -> Path:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(_clean(report), indent=2))
    tmp.replace(path)
    return path


def verdict_text(r: dict) -> str:
    g = r["gap"]
    v = r["verdict"]
    head = (f"Dataset {r['dataset']}: the real errors differ from the twin's by {g['before']:.2f} decades "
            f"(noise floor {g['floor']:.2f}) on the held-out query frames. ")
    if v == "none":
        return (head + "No stage shows a gap above its noise floor: the declared model explains the data. "
                + mdb_sentence(r))
    where = f"The gap first appears at the {r['where']} stage. "
    if v == "unexplained":
        best = r["effects"][0] if r["effects"] else None
        tail = (f"No effect of the catalogue explains enough of it (best: {best['name']}, "
                f"{100 * best['explained']:.0f} %)." if best else "No effect was fitted.")
        loc = (r.get("residual_location") or {}).get("summary")
        return head + where + tail + (f" Where it lives: {loc}." if loc else "")
    residuals_only = g.get("residuals_real") and not g.get("errors_real")
    if g.get("residuals_real"):
        res = g["residuals"]
        lead = "The error gap is within its floor, but" if residuals_only else "Besides,"
        where += (f"{lead} the refined residuals are {res['before']:.2f} decades above the twin's "
                  f"({res['before'] / res['floor']:.1f} floors). ")
    e = next(x for x in r["effects"] if x["name"] == v)
    if residuals_only:
        shrink = f"the residual gap from {g['residuals']['before']:.2f} to {e['residual_after']:.2f} decades"
    else:
        shrink = f"the gap from {e['gap_before']:.2f} to {e['gap_after']:.2f} decades"
        if g.get("perfect_twin") is not None:
            shrink += f" (a twin that is exactly right would leave about {g['perfect_twin']:.2f})"
    alone = "Alone, the best" if len(r.get("named") or []) > 1 else "The best"
    s = (f"{alone} explanation is {v} = {e['magnitude']:.4g} {UNITS.get(v, '')} "
         f"(90 % interval {e['interval'][0]:.3g} to {e['interval'][1]:.3g}); adding it to the twin shrinks "
         f"{shrink} ({100 * e['explained']:.0f} % explained). ")
    corr = r.get("correction")
    if corr and corr["before"].get("dt_m") is not None and corr["after"].get("dt_m") is not None:
        b, a = corr["before"], corr["after"]
        s += (f"Re-running the estimator on the real observations with it corrected, the held-out median errors "
              f"go from {1e3 * b['dtheta_rad']:.2f} to {1e3 * a['dtheta_rad']:.2f} mrad and from "
              f"{100 * b['dt_m']:.2f} to {100 * a['dt_m']:.2f} cm. ")
    named = r.get("named") or []
    if len(named) > 1:
        s += "Named together (joint model): " + "; ".join(named_text(x) for x in named) + ". "
    amb = r.get("ambiguous_with") or {}
    if r["ambiguous"]:
        s += "The data cannot tell apart: " + ", ".join(
            f"{n} from {amb[n]['with']}" + (f" (fit correlation {amb[n]['correlation']:.2f})"
                                            if amb.get(n, {}).get("correlation") is not None else
                                            " (it explains about as much)") if n in amb else n
            for n in r["ambiguous"] if n != v) + "."
    top = r["effects"][0]
    if top["name"] != v and top["name"] in (r.get("single_ambiguous") or []):
        s += (f" {top['name']} explains {100 * top['explained']:.0f} %, but {v} gains more on the held-out "
              f"frames' consistency, the most precise of the shares.")
    return head + where + s


def mdb_sentence(r: dict) -> str:
    """"No effect above these sizes" with the MDB of every effect that has one (:mod:`.mdb`)."""
    rows = mdb_table(r)
    if not rows:
        return ""
    info = next((e["mdb"] for e in r.get("effects", []) if (e.get("mdb") or {}).get("alpha") is not None), {})
    test = (f" (the held-out test at its false-alarm rate of at most {100 * info['alpha']:.2g} %, "
            f"with 80 % power)") if info else ""
    return "No effect above these sizes" + test + ": " + "; ".join(f"{n} {t}" for n, t in rows) + "."


def mdb_lines(r: dict) -> list[str]:
    """The MDB table as text lines (effect, minimal detectable bias with unit)."""
    rows = mdb_table(r)
    if not rows:
        return []
    w = max(len(n) for n, _ in rows)
    return ["Minimal detectable bias (80 % power, the held-out test; vectors: largest over the axes and the "
            "least-determined direction, camera frame):"] + [f"  {n:<{w}}  {t}" for n, t in rows]


def named_text(x: dict) -> str:
    """One named effect: its magnitude with unit, interval and share (and a vector's value)."""
    u = x.get("unit", "")
    t = (f"{x['name']} = {x['magnitude']:.4g} {u} (90 % interval {x['interval'][0]:.3g} to "
         f"{x['interval'][1]:.3g} {u}; {100 * x['explained']:.0f} % of the {x.get('share_of', 'gap')})")
    if x.get("value") is not None:
        t += f", vector [{', '.join(f'{v:.3g}' for v in x['value'])}] {u} in the {x.get('frame', 'camera')} frame"
    return t


def _page1(pdf, r):
    fig = plt.figure(figsize=(8.27, 11.69))
    fig.text(0.06, 0.96, f"Sim-to-real diagnosis — {r['dataset']}", fontsize=15, weight="bold")
    import textwrap
    fig.text(0.06, 0.93, "\n".join(textwrap.wrap(verdict_text(r), 105)), fontsize=8.5, va="top")
    ax = fig.add_axes([0.1, 0.60, 0.85, 0.2])
    names = [s["stage"] for s in r["stages"]]
    z = [s["z_max"] for s in r["stages"]]
    ax.bar(names, z, color=["tab:red" if zz >= r["config"]["z_threshold"] else "tab:gray" for zz in z])
    ax.axhline(r["config"]["z_threshold"], color="k", ls="--", lw=1, label="threshold")
    ax.set_ylabel("gap / noise floor")
    ax.set_title("Where: the gap per stage (first red bar = where it appears)")
    ax.legend(fontsize=8)
    ax2 = fig.add_axes([0.22, 0.08, 0.26, 0.42])
    eff = r["effects"]
    y = np.arange(len(eff))[::-1]
    ax2.barh(y, [100 * e["explained"] for e in eff], color="tab:blue")
    ax2.set_yticks(y, [e["name"] for e in eff], fontsize=7)
    ax2.axvline(100 * r["config"]["min_explained"], color="k", ls="--", lw=1)
    ax2.set_xlabel("% of the gap explained (held-out half)")
    ax2.set_xlim(-100, 100)
    ax2.set_title("Which: ranked effects", fontsize=10)
    ax3 = fig.add_axes([0.52, 0.08, 0.46, 0.42])
    ax3.axis("off")
    rows = [[("* " if e["name"] == r["verdict"] else "") + e["name"], f"{e['magnitude']:.3g}",
             f"[{e['interval'][0]:.2g}, {e['interval'][1]:.2g}]", UNITS.get(e["name"], ""),
             f"{e['gap_before']:.2f}", f"{e['gap_after']:.2f}"] for e in eff]
    tb = ax3.table(cellText=rows, colLabels=["effect", "fit", "90 % int.", "unit", "gap before", "after"],
                   loc="upper center", fontsize=6)
    tb.auto_set_font_size(False)
    tb.set_fontsize(6)
    tb.scale(1.0, 1.25)
    perfect = r["gap"].get("perfect_twin")
    ax3.set_title("Fitted magnitudes and the gap (decades; * the verdict)"
                  + (f"\na twin that is exactly right would leave about {perfect:.2f}" if perfect is not None else ""),
                  fontsize=10)
    pdf.savefig(fig)
    plt.close(fig)


def _page_reasons(pdf, r):
    """Every named effect, and per effect why it was named or rejected (``reasons``)."""
    import textwrap
    fig = plt.figure(figsize=(8.27, 11.69))
    fig.text(0.06, 0.96, "Named effects and why each candidate was named or rejected", fontsize=13, weight="bold")
    lines = ["Named: " + ("; ".join(named_text(x) for x in r.get("named") or []) or f"none ({r['verdict']})"), ""]
    for name, why in (r.get("reasons") or {}).items():
        lines += textwrap.wrap(f"{name}: {why}", 110, subsequent_indent="    ")
    lines += [""] + mdb_lines(r)
    joint = r.get("joint") or {}
    if joint.get("steps"):
        lines += ["", f"Forward selection from {joint['start']} (conditional held-out tests):"]
        for st in (x for x in joint["steps"] if x.get("added")):
            lines.append(f"  + {st['added']}: {gain_text(st['held_gain'], st['held_z'])}"
                         + (", bound hit" if st.get("at_bound") else ""))
    fig.text(0.06, 0.93, "\n".join(lines), fontsize=7.5, va="top", family="monospace")
    pdf.savefig(fig)
    plt.close(fig)


def _page2(pdf, diag):
    r = diag.report
    qs = [(st, q) for st, qq in STAGES for q in qq]
    fig, axes = plt.subplots(3, 3, figsize=(8.27, 11.69))
    real = diag.real_table
    twin = diag.twin_tables[0]
    for ax, (st, q) in zip(axes.ravel(), qs):
        if q == "map_error_px":
            a = np.asarray(diag.real_map_error, float)
            b = np.asarray(diag.twin_map_error, float)
        else:
            a = real[q].to_numpy(float)
            b = twin[q].to_numpy(float)
        a, b = a[np.isfinite(a)], b[np.isfinite(b)]
        if len(a) and len(b):
            lo = min(a.min(), b.min())
            hi = max(a.max(), b.max())
            log = q != "inlier_ratio" and lo > 0
            bins = np.geomspace(lo, hi, 25) if log and hi > lo else 25
            ax.hist(a, bins=bins, alpha=0.6, label="real", density=True)
            ax.hist(b, bins=bins, alpha=0.6, label="twin", density=True)
            if log and hi > lo:
                ax.set_xscale("log")
            ax.legend(fontsize=7)
        g = next(s for s in r["stages"] if s["stage"] == st)["gap"][q]
        d_txt = f"{g['distance']:.2f}" if g["distance"] is not None and np.isfinite(g["distance"]) else "n/a"
        z_txt = f"{g['z']:.1f}" if g["z"] is not None and np.isfinite(g["z"]) else "n/a"
        ax.set_title(f"{st}: {q}\nD={d_txt}, z={z_txt}", fontsize=8)
    for ax in axes.ravel()[len(qs):]:
        ax.axis("off")
    fig.suptitle("Real and twin statistics per stage", fontsize=12)
    fig.tight_layout()
    pdf.savefig(fig)
    plt.close(fig)


def _page3(pdf, diag):
    fig, axes = plt.subplots(4, 2, figsize=(8.27, 11.69), sharey="row")
    for col, (label, res) in enumerate((("real", diag.real_residuals), ("twin", diag.twin_residuals))):
        if res is None or len(res["r"]) == 0:
            continue
        rn = np.linalg.norm(res["r"], axis=1)
        for row, key in enumerate(("row", "col", "radius", "depth")):
            ax = axes[row, col]
            x = res[key]
            ax.plot(x, rn, ".", ms=1, alpha=0.3, rasterized=True)
            # Binned median.
            qb = np.quantile(x, np.linspace(0, 1, 11))
            mid = 0.5 * (qb[1:] + qb[:-1])
            med = [np.median(rn[(x >= a) & (x <= b)]) if np.any((x >= a) & (x <= b)) else np.nan
                   for a, b in zip(qb[:-1], qb[1:])]
            ax.plot(mid, med, "r-", lw=1.5)
            ax.set_xlabel(key)
            ax.set_ylim(0, np.quantile(rn, 0.99) if len(rn) else 1)
            if col == 0:
                ax.set_ylabel("|residual| px")
            if row == 0:
                ax.set_title(f"{label}: refined inlier residuals")
    fig.tight_layout()
    pdf.savefig(fig)
    plt.close(fig)


def corrected_lines(r: dict, ds) -> list[str]:
    """The corrected calibration as text: every declared field the named effects change, declared
    and corrected side by side, the effects applied and those not applied with the reason
    (:func:`.corrected.corrected_calibration`; the same values as ``corrected_dataset.yaml``)."""
    from .corrected import _fields, _plain_camera_block, corrected_calibration, named_effects

    corr = corrected_calibration(ds, named_effects(r))
    lines = ["Corrected calibration (corrected_dataset.yaml; each named effect applied through its forward model):"]
    if not corr.applied:
        lines.append("  nothing applied (no calibration effect named): the declared calibration stands.")
    before, after = _fields(corr.declared), _fields(corr.corrected)
    for f in (before, after):     # as corrected_dataset.yaml writes it (an OPENCV without distortion: PINHOLE)
        f["camera"] = _plain_camera_block(f["camera"], ds.camera.model)
    for name, theta, keys in corr.applied:
        lines.append(f"  {name} = [{', '.join(f'{x:.4g}' for x in theta)}] {UNITS.get(name, '')}".rstrip()
                     + f": changes {', '.join(keys) or 'no field'}")
    for k in after:
        if after[k] != before[k]:
            lines += [f"  {k}:", f"    declared   {before[k]}", f"    corrected  {after[k]}"]
    lines += [f"  not applied: {n} ({why})" for n, why in corr.not_applied]
    return lines


def _page_corrected(pdf, r, ds):
    import textwrap
    fig = plt.figure(figsize=(8.27, 11.69))
    fig.text(0.06, 0.96, "What this dataset could have seen, and the corrected calibration", fontsize=13,
             weight="bold")
    lines = mdb_lines(r) or ["No minimal detectable bias (no geometric effect fitted)."]
    lines += [""] + [w for line in corrected_lines(r, ds) for w in textwrap.wrap(line, 110, subsequent_indent="      ")]
    fig.text(0.06, 0.93, "\n".join(lines), fontsize=7.5, va="top", family="monospace")
    pdf.savefig(fig)
    plt.close(fig)


def write_pdf(diag, path: Path, ds=None) -> Path:
    tmp = path.with_suffix(".pdf.tmp")
    with PdfPages(tmp) as pdf:
        _page1(pdf, diag.report)
        _page_reasons(pdf, diag.report)
        if ds is not None:
            _page_corrected(pdf, diag.report, ds)
        _page2(pdf, diag)
        _page3(pdf, diag)
    tmp.replace(path)
    return path


__all__ = ["write_json", "write_pdf", "verdict_text", "named_text", "mdb_sentence", "mdb_lines", "corrected_lines"]
