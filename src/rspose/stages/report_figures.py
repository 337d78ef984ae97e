"""The figures of the report stage (paper Table I, Figures 2, 6, 7 and the 3D map), one Figure each.

Every function returns a :class:`matplotlib.figure.Figure`; :func:`save` puts them, in order, on the
pages of one PDF and writes those given a file name also as PNG (:data:`PNG_DPI` dots per inch). Legends
and tables name the methods as the paper does (:func:`method_label`, from the one mapping
:data:`rspose.study.METHOD_LABELS`: ``rs`` = RS, ``rs_refined`` = RS + refinement, ``gs_refined`` = GS +
refinement; ours, ``rs_reselect`` and ``gs_reselect``, "... + full refinement (ours)" and dashed in the
histograms); the CSV files keep the method ids. Every axis states its unit. The figures are
:class:`matplotlib.figure.Figure` objects made without pyplot (no global state, any backend).

Histograms count values on ``[0, vmax]`` in equal bins, the last bin also counting everything above
``vmax`` (paper Figure 6: "the last bin expands to infinity").
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pandas as pd

from ..study import METHOD_LABELS, RESELECT_METHODS

PNG_DPI = 120
PAGE = (11.69, 8.27)  # landscape A4, inches
WIDE = (11.69, 5.0)
STYLE = {"font.size": 11, "axes.labelsize": 11, "axes.titlesize": 12, "xtick.labelsize": 10,
         "ytick.labelsize": 10, "legend.fontsize": 10}
TABLE_FONT_PT = 11
NOTES_FONT_PT = 9
MAP_MAX_POINTS = 20000
AXIS_NAMES = ("x", "y", "z")


def method_label(method: str) -> str:
    """The paper's name of a method id (the id itself if the paper has none)."""
    return METHOD_LABELS.get(method, method)


def _ls(method: str) -> str:
    """Line style of a method: ours (not the paper's) dashed."""
    return "--" if method in RESELECT_METHODS else "-"


def _fmt(x: float, missing: str = "–", digits: int = 3) -> str:
    return missing if not np.isfinite(x) else f"{x:.{digits}g}"


def _figure(size=WIDE):
    from matplotlib.figure import Figure

    return Figure(figsize=size)


def _styled(fn):
    """Build the figure with :data:`STYLE` (fonts are fixed when the axes and texts are made)."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kw):
        import matplotlib

        with matplotlib.rc_context(STYLE):
            return fn(*args, **kw)

    return wrapper


def _lw(i: int) -> float:
    """Line width of the i-th method's histogram: thinner in turn, so identical histograms stay visible."""
    return max(3.0 - 0.9 * i, 1.0)


def _open_hist(ax, values, vmax: float, bins: int, label: str, lw: float = 1.5, ls: str = "-") -> None:
    """Step histogram on [0, vmax] whose last bin also counts everything above vmax."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    edges = np.linspace(0, vmax, bins + 1)
    ax.hist(np.minimum(v, vmax * (1 - 1e-9)), bins=edges, histtype="step", lw=lw, ls=ls, label=label)
    ticks = edges[:: max(1, bins // 4)]
    ax.set_xticks(ticks)
    ax.set_xticklabels([f"{x:g}" for x in ticks[:-1]] + [f"≥{ticks[-1]:g}" if ticks[-1] == vmax else f"{ticks[-1]:g}"])
    ax.set_xlim(0, vmax)


@_styled
def table_figure(ds_name: str, table: pd.DataFrame, paper: pd.DataFrame, paper_method: str,
                 notes: list[str], global_shutter: bool) -> object:
    """Table I page: our rows per method (statuses, medians over ``ok`` frames), the paper's rows
    (a)-(e) with our ``paper_method`` row beside them, and the notes."""
    fig = _figure(PAGE)
    fig.suptitle(f"rspose — {ds_name}: Table I (paper Section IV-B)", fontsize=14)
    nq = int(table.n_queries.iloc[0]) if len(table) else 0
    speed_missing = "n/a (GS)" if global_shutter else "–"
    ours = [[method_label(r.method),
             f"{r.n_localized} / {r.n_ill_conditioned} / {r.n_implausible} / {r.n_not_converged} / {r.n_failed}",
             _fmt(r.median_dtheta_rad), _fmt(r.median_dt_m), _fmt(r.median_speed_err_kmh, speed_missing)]
            for r in table.itertuples()]
    ax = fig.add_axes([0.04, 0.62, 0.92, 0.26])
    ax.axis("off")
    ax.set_title(f"Ours, {ds_name}: {nq} query frames; medians over the localised frames", fontsize=12, loc="left")
    t = ax.table(cellText=ours, colLabels=["method", "localised / ill-conditioned /\nimplausible /\nnot converged / failed",
                                           "median rotation\nerror δθ (rad)", "median centre\nerror δt (m)",
                                           "median speed\nerror (km/h)"], bbox=[0, 0, 1, 1], cellLoc="center")
    t.auto_set_font_size(False)
    t.set_fontsize(TABLE_FONT_PT)
    mine = table[table.method == paper_method]
    rows = [[f"paper {p.dataset}", f"{p.n_cameras}", f"{p.n_points3D}", f"{p.length_m:.2f}",
             _fmt(p.median_dtheta_rad, digits=4), _fmt(p.median_dt_m, digits=4), _fmt(p.median_speed_err_kmh, digits=4)]
            for p in paper.itertuples()]  # the paper's digits (at most 4 significant)
    if len(mine):
        m = mine.iloc[0]
        rows.append([f"ours: {ds_name}", f"{m.n_cameras}", f"{m.n_points3D}", f"{m.length_m:.2f}",
                     _fmt(m.median_dtheta_rad), _fmt(m.median_dt_m), _fmt(m.median_speed_err_kmh, speed_missing)])
    ax = fig.add_axes([0.04, 0.24, 0.92, 0.30])
    ax.axis("off")
    ax.set_title(f"The paper's Table I (Streetview, {method_label(paper_method)}; speed from its Figure 7) "
                 "beside ours", fontsize=12, loc="left")
    t = ax.table(cellText=rows, colLabels=["dataset", "map cameras", "map 3D points", "length (m)",
                                           "median δθ (rad)", "median δt (m)", "median speed\nerror (km/h)"],
                 bbox=[0, 0, 1, 1], cellLoc="center")
    t.auto_set_font_size(False)
    t.set_fontsize(TABLE_FONT_PT)
    if len(mine):
        for j in range(7):
            t[len(rows), j].set_text_props(fontweight="bold")
    wrapped = "\n".join(textwrap.fill(n, 140, subsequent_indent="  ") for n in notes)
    fig.text(0.04, 0.2, wrapped, fontsize=NOTES_FONT_PT, va="top", family="monospace")
    return fig


@_styled
def error_figure(ok: pd.DataFrame, methods: list[str], bins: int, rot_max_rad: float, trans_max_m: float):
    """Paper Figure 6 (rows 3-4): rotation and translation error histograms per method (``ok`` frames)."""
    fig = _figure()
    axs = fig.subplots(1, 2)
    for i, mth in enumerate(methods):
        g = ok[ok.method == mth]
        _open_hist(axs[0], g.dtheta_rad, rot_max_rad, bins, method_label(mth), _lw(i), _ls(mth))
        _open_hist(axs[1], g.dt_m, trans_max_m, bins, method_label(mth), _lw(i), _ls(mth))
    axs[0].set_xlabel("rotation error δθ (rad), Eq. 10")
    axs[1].set_xlabel("translation error δt (m), Eq. 11")
    for a in axs:
        a.set_ylabel("query frames (count)")
        a.legend()
    fig.suptitle("Error distributions (paper Figure 6; last bin open to infinity)")
    fig.tight_layout()
    return fig


@_styled
def speed_figure(t_s: np.ndarray, speed_gt_kmh: np.ndarray, ok: pd.DataFrame, t_of: dict[int, float],
                 methods: list[str], bins: int, speed_max_kmh: float, global_shutter: bool):
    """Paper Figure 7: GPS/INS and estimated speed over time; speed-error histogram per method."""
    fig = _figure()
    axs = fig.subplots(1, 2)
    axs[0].plot(t_s, speed_gt_kmh, "-", color="k", label="GPS/INS (all frames)")
    for i, mth in enumerate(methods):
        g = ok[(ok.method == mth) & ok.speed_est_kmh.notna()]
        if len(g):
            axs[0].plot([t_of[int(f)] for f in g.frame_id], g.speed_est_kmh, ".", label=f"estimated, {method_label(mth)}")
            _open_hist(axs[1], g.speed_err_kmh, speed_max_kmh, bins, method_label(mth), _lw(i), _ls(mth))
    axs[0].set_xlabel("time (s)")
    axs[0].set_ylabel("speed (km/h)")
    axs[0].legend()
    axs[1].set_xlabel("|speed error| (km/h)")
    axs[1].set_ylabel("query frames (count)")
    if global_shutter:
        axs[1].text(0.5, 0.5, "global shutter: speed unobservable\nfrom one image", ha="center",
                    transform=axs[1].transAxes)
    else:
        axs[1].legend()
    fig.suptitle("Speed from a single image (paper Figure 7; last bin open to infinity)")
    fig.tight_layout()
    return fig


@_styled
def motion_figure(motion: pd.DataFrame, t_of: dict[int, float], global_shutter: bool):
    """Paper Figure 2: largest rotation and position error over each query's readout of the model
    "first scanline's orientation, constant linear velocity" against the GPS/INS poses."""
    fig = _figure()
    axs = fig.subplots(1, 2)
    t = [t_of[int(f)] for f in motion.frame_id]
    axs[0].plot(t, motion.rot_err_max_rad, ".-")
    axs[0].set_ylabel("max rotation error over readout (rad)")
    axs[1].plot(t, motion.pos_err_max_m, ".-")
    axs[1].set_ylabel("max position error over readout (m)")
    for a in axs:
        a.set_xlabel("time of the query frame (s)")
    fig.suptitle("Motion-model check (paper Figure 2): GPS/INS vs. constant linear velocity, angular velocity "
                 "ignored" + (" — readout 0 s, trivially zero" if global_shutter else ""), fontsize=11)
    fig.tight_layout()
    return fig


def view_axes(up_in_world: np.ndarray) -> tuple[int, int, int, float]:
    """(a, b, k, s): the world axis ``k`` nearest ``up_in_world``, ``s`` = +-1 its sign, and the other two
    axes ``a, b`` ordered so that ``e_a x e_b = s e_k`` (a top view looking down)."""
    up = np.asarray(up_in_world, float)
    k = int(np.argmax(np.abs(up)))
    s = 1.0 if up[k] >= 0 else -1.0
    a, b = (k + 1) % 3, (k + 2) % 3
    return (a, b, k, s) if s > 0 else (b, a, k, s)


@_styled
def map_figure(xyz: np.ndarray, gt_centres: np.ndarray, est_centres: np.ndarray, est_method: str,
               up_in_world: np.ndarray, max_points: int = MAP_MAX_POINTS, seed: int = 0):
    """Paper Figure 6 (row 2): the map's 3D points (a seeded subsample of at most ``max_points``, the
    central 98 % per axis) with the GPS/INS camera centres of the query frames and the estimated ones
    of ``est_method``; a top view (looking down ``up_in_world``) and a perspective view, equal aspect, m."""
    fig = _figure(PAGE)
    xyz = np.asarray(xyz, float).reshape(-1, 3)
    xyz = xyz[np.isfinite(xyz).all(1)]
    n_all = len(xyz)
    if len(xyz) > max_points:
        xyz = xyz[np.sort(np.random.default_rng(seed).choice(len(xyz), max_points, replace=False))]
    if len(xyz):
        lo, hi = np.percentile(xyz, [1, 99], axis=0)
        xyz = xyz[((xyz >= lo) & (xyz <= hi)).all(1)]
    gt = np.asarray(gt_centres, float).reshape(-1, 3)
    est = np.asarray(est_centres, float).reshape(-1, 3)
    a, b, k, s = view_axes(up_in_world)
    name = lambda i, sign=1.0: ("−" if sign < 0 else "") + f"{AXIS_NAMES[i]} (m)"
    est_label = f"estimated, {method_label(est_method)} ({len(est)} frames)"
    from matplotlib.ticker import MaxNLocator

    grid = fig.add_gridspec(1, 2, width_ratios=[1, 1.4])
    ax = fig.add_subplot(grid[0])
    ax.scatter(xyz[:, a], xyz[:, b], s=0.5, c="0.45", alpha=0.6, lw=0, label=f"map points ({len(xyz)} of {n_all})")
    ax.plot(gt[:, a], gt[:, b], "-", color="k", lw=1.2, label=f"GPS/INS, query frames ({len(gt)})")
    ax.plot(est[:, a], est[:, b], "x", color="tab:red", ms=5, label=est_label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(name(a))
    ax.set_ylabel(name(b))
    ax.set_title("top view")
    leg = ax.legend(loc="best")
    leg.legend_handles[0].set_sizes([20])
    ax3 = fig.add_subplot(grid[1], projection="3d")
    up = lambda p: s * p[:, k]
    ax3.scatter(xyz[:, a], xyz[:, b], up(xyz), s=0.5, c="0.45", alpha=0.5, lw=0)
    ax3.plot(gt[:, a], gt[:, b], up(gt), "-", color="k", lw=1.2)
    ax3.plot(est[:, a], est[:, b], up(est), "x", color="tab:red", ms=4)
    allp = np.vstack([p for p in (xyz[:, [a, b, k]], gt[:, [a, b, k]], est[:, [a, b, k]]) if len(p)] or [np.zeros((1, 3))])
    allp[:, 2] *= s
    lo, hi = allp.min(0), allp.max(0)
    span = np.maximum(hi - lo, 1e-6)
    ax3.set_xlim(lo[0], hi[0])
    ax3.set_ylim(lo[1], hi[1])
    ax3.set_zlim(lo[2], hi[2])
    ax3.set_box_aspect(span)  # equal aspect: one metre is one metre on every axis
    ax3.view_init(elev=30, azim=-60)
    ax3.zaxis.set_major_locator(MaxNLocator(3))
    ax3.set_xlabel(name(a))
    ax3.set_ylabel(name(b))
    ax3.set_zlabel(name(k, s))
    ax3.set_title("perspective view")
    fig.suptitle("Map and trajectory (paper Figure 6, second row)")
    return fig


@_styled
def example_figure(image: np.ndarray, width: int, height: int, xy: np.ndarray, inl: np.ndarray, proj: np.ndarray,
                   title: str):
    """One query frame with its inlier and outlier matches and the inlier 3D points reprojected (px)."""
    fig = _figure(PAGE)
    ax = fig.add_subplot(1, 1, 1)
    ax.imshow(image, cmap="gray", extent=(0, width, height, 0))
    ax.plot(xy[~inl, 0], xy[~inl, 1], ".", ms=2, color="tab:orange", label=f"outliers ({(~inl).sum()})")
    ax.plot(xy[inl, 0], xy[inl, 1], "o", ms=3, mfc="none", color="lime", label=f"inliers ({inl.sum()})")
    ax.plot(proj[:, 0], proj[:, 1], "+", ms=4, color="red", label="inlier 3D points reprojected (rolling shutter)")
    ax.set_xlabel("x (px)")
    ax.set_ylabel("y (px)")
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=9)
    return fig


def save(pages: list[tuple[object, str | None]], pdf_path: Path, png_dir: Path) -> list[Path]:
    """Each figure on one page of ``pdf_path``, in order; those with a name also as ``png_dir/<name>``
    at :data:`PNG_DPI`; returns the PNG paths."""
    from matplotlib.backends.backend_pdf import PdfPages

    pngs = []
    with PdfPages(pdf_path) as pdf:
        for fig, png in pages:
            pdf.savefig(fig)
            if png:
                pngs.append(Path(png_dir) / png)
                fig.savefig(pngs[-1], dpi=PNG_DPI)
    return pngs
