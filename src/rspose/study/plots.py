"""Figures laid out like the paper's Figures 3-5.

One column per setting (sideways motion first, then forward, as in the paper),
row 1 the median rotation error (rad), row 2 the median translation error (m),
one curve per method and the accuracy limit (CRB) dashed. The y axes are
logarithmic: a median that is 0 or below the axis (e.g. the exact 0 px noise
point of Fig. 4) is drawn as an open triangle on the bottom edge; its value is
in summary.csv. Failed medians (more than half the trials failed) are left out.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from . import BOUND, METHOD_LABELS, METHODS  # noqa: E402

STYLE = {"gs_refined": ("tab:red", "s", "-"), "rs": ("tab:blue", "o", "-"), "rs_refined": ("tab:green", "^", "-"),
         "rs_reselect": ("tab:purple", "D", ":"), "gs_reselect": ("tab:orange", "P", ":")}
"""Colour, marker and line style per method; ours (not the paper's) dotted."""
XLABEL = {"speed_mps": "translational velocity [m/s]", "noise_px": "pixel noise std [px]",
          "angular_rad_s": "angular velocity [rad/s]"}
TITLES = {
    "fig3": "Fig. 3: increasing translational velocity (0.5 px noise, zero angular velocity)",
    "fig4": "Fig. 4: increasing pixel noise (6.9 m/s, zero angular velocity)",
    "fig5": "Fig. 5: increasing angular velocity (6.9 m/s, 0.5 px noise)",
}
ROWS = [("median_rot_err_rad", "bound_rot_rad", "median rotation error [rad]"),
        ("median_trans_err_m", "bound_trans_m", "median translation error [m]")]


def plot_figure(summary: pd.DataFrame, figure: str, out_stem: Path) -> list[Path]:
    """Write ``<out_stem>.pdf`` and ``.png`` for one figure; returns the paths."""
    d = summary[summary["figure"] == figure]
    if d.empty:
        raise ValueError(f"no summary rows for {figure}")
    settings = list(dict.fromkeys(d["setting"]))
    n_trials = int(d["n_trials"].min())
    off_scale = False
    fig, axes = plt.subplots(2, len(settings), figsize=(3.6 * len(settings), 6.4), squeeze=False,
                             constrained_layout=True)
    for j, st in enumerate(settings):
        ds = d[d["setting"] == st]
        for i, (col, bcol, ylabel) in enumerate(ROWS):
            ax = axes[i, j]
            vals = np.concatenate([ds[col].to_numpy(float), ds[bcol].to_numpy(float)])
            pos = vals[np.isfinite(vals) & (vals > 0)]
            # The axis floor: below the smallest value at non-zero noise (exact 0-px results are off-scale).
            noisy = ds[ds["sweep_value"] > 0] if ds["sweep_param"].iloc[0] == "noise_px" else ds
            nv = np.concatenate([noisy[col].to_numpy(float), noisy[bcol].to_numpy(float)])
            nv = nv[np.isfinite(nv) & (nv > 0)]
            if len(pos) == 0:
                continue
            lo = (nv.min() if len(nv) else pos.min()) / 2.0
            hi = pos.max() * 2.0
            for m in METHODS:
                dm = ds[ds["method"] == m].sort_values("sweep_value")
                x, y = dm["sweep_value"].to_numpy(float), dm[col].to_numpy(float)
                if dm.empty:
                    continue
                c, mk, ls = STYLE[m]
                fin = np.isfinite(y)
                on = fin & (y >= lo)
                ax.plot(x[on], y[on], color=c, marker=mk, ms=4, lw=1.3, ls=ls, label=METHOD_LABELS[m])
                below = fin & (y < lo)
                if below.any():
                    off_scale = True
                    ax.plot(x[below], np.full(below.sum(), lo), ls="none", marker="v", ms=8, mfc="none", mec=c, mew=1.3,
                            clip_on=False)
            db = ds[ds["method"] == METHODS[0]].sort_values("sweep_value")
            xb, yb = db["sweep_value"].to_numpy(float), db[bcol].to_numpy(float)
            ok = np.isfinite(yb) & (yb > 0)
            ax.plot(xb[ok], yb[ok], color="k", ls="--", lw=1.2, label=METHOD_LABELS[BOUND])
            ax.set_yscale("log")
            ax.set_ylim(lo, hi)
            ax.grid(True, which="both", alpha=0.25)
            if i == 0:
                sh, mo = st.split("_")
                ax.set_title(f"{sh} shutter, {mo} motion", fontsize=10)
            if i == 1:
                ax.set_xlabel(XLABEL[ds["sweep_param"].iloc[0]])
            if j == 0:
                ax.set_ylabel(ylabel)
    axes[0, 0].legend(fontsize=7, loc="best")
    note = ("\nopen triangles on the bottom edge: median below the axis (0 px noise: exact to ~1e-15; "
            "values in summary.csv)") if off_scale else ""
    fig.suptitle(f"{TITLES.get(figure, figure)} - median over {n_trials} trials{note}", fontsize=10)
    paths = []
    for ext in ("pdf", "png"):
        p = Path(f"{out_stem}.{ext}")
        fig.savefig(p, dpi=110)
        paths.append(p)
    plt.close(fig)
    return paths
