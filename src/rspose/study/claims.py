"""The paper's qualitative claims of Section IV-A as rules on the summary medians.

Each rule yields one row ``(claim, status, evidence)`` per setting, status
``PASS``, ``FAIL`` or ``N/A`` (the sweep lacks the values the rule needs); the
evidence quotes the numbers. Thresholds come from ``claims`` in the config:

* fig3 flat/grows: RS's median (rotation and translation) stays within
  ``flat_max_ratio`` x its value at 0 m/s over the whole speed sweep, while
  GS + refinement's median at the top speed is >= ``grow_min_ratio`` x its
  value at 0 m/s.
* fig4 noise: the increase of the median from the lowest to the highest noise
  is smaller for RS than for GS + refinement (rotation and translation).
* fig5 best: at every angular velocity in ``best_range_rad_s`` the median of
  RS + refinement is <= ``best_tolerance`` x the best other method's.
* fig3 inliers: GS's RANSAC inlier count (median) at ``inlier_drop_speed_mps``
  is more than ``inlier_drop_min`` below its count at 0 m/s.

Ours, not the paper's (claims named ``ours: ...``; the paper's rules above do not
look at our methods, so their verdicts do not change with them):

* at the limit: in every figure and setting, at every sweep point with pixel
  noise > 0, ``rs_reselect``'s median (rotation and translation) is <=
  ``reselect_bound_ratio`` x the accuracy limit's median.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

ERR = {"rotation": "median_rot_err_rad", "translation": "median_trans_err_m"}


def _curve(summary: pd.DataFrame, figure: str, setting: str, method: str, col: str) -> pd.Series:
    d = summary[(summary["figure"] == figure) & (summary["setting"] == setting) & (summary["method"] == method)]
    return d.set_index("sweep_value")[col].sort_index()


def _f(x: float) -> str:
    return f"{x:.3g}"


def check_claims(summary: pd.DataFrame, rules: dict[str, Any]) -> pd.DataFrame:
    """The claims table (columns ``claim, status, evidence``)."""
    rows = []
    settings = list(dict.fromkeys(summary["setting"]))

    def add(claim: str, ok: bool | None, evidence: str) -> None:
        rows.append({"claim": claim, "status": "N/A" if ok is None else ("PASS" if ok else "FAIL"),
                     "evidence": evidence})

    for st in settings:
        # Fig. 3: RS flat, GS + refinement grows.
        parts, ok = [], True
        for name, col in ERR.items():
            rs = _curve(summary, "fig3", st, "rs", col)
            gs = _curve(summary, "fig3", st, "gs_refined", col)
            if rs.empty or 0.0 not in rs.index or len(rs) < 2:
                ok = None
                break
            flat = float(rs.max() / rs.loc[0.0])
            grow = float(gs.iloc[-1] / gs.loc[0.0])
            ok = ok and flat <= rules["flat_max_ratio"] and grow >= rules["grow_min_ratio"]
            parts.append(f"{name}: RS max/at-0 = {_f(rs.max())}/{_f(rs.loc[0.0])} = x{flat:.2f} "
                         f"(flat if <= {rules['flat_max_ratio']}); GS+ref at {rs.index[-1]:g} m/s / at 0 = "
                         f"{_f(gs.iloc[-1])}/{_f(gs.loc[0.0])} = x{grow:.2f} (grows if >= {rules['grow_min_ratio']})")
        add(f"fig3 [{st}]: RS error flat with speed while GS+refinement error grows", ok,
            "; ".join(parts) if ok is not None else "speed sweep lacks 0 m/s")

        # Fig. 3: GS inlier drop at the top speed.
        inl = _curve(summary, "fig3", st, "gs_refined", "median_inliers")
        thr = _curve(summary, "fig3", st, "gs_refined", "threshold_px")
        v = float(rules["inlier_drop_speed_mps"])
        if 0.0 in inl.index and v in inl.index and inl.loc[0.0] > 0:
            drop = 1.0 - inl.loc[v] / inl.loc[0.0]
            add(f"fig3 [{st}]: GS inlier count at {v:g} m/s over {100 * rules['inlier_drop_min']:.0f} % below 0 m/s",
                bool(drop > rules["inlier_drop_min"]),
                f"median P3P-RANSAC inliers {inl.loc[0.0]:g} at 0 m/s -> {inl.loc[v]:g} at {v:g} m/s: drop "
                f"{100 * drop:.1f} % (threshold {100 * rules['inlier_drop_min']:.0f} %; RANSAC inlier threshold "
                f"{thr.loc[v]:.3g} px)")
        else:
            add(f"fig3 [{st}]: GS inlier drop at {v:g} m/s", None, f"speed sweep lacks 0 or {v:g} m/s")

        # Fig. 4: RS less sensitive to noise than GS + refinement.
        parts, ok = [], True
        for name, col in ERR.items():
            rs = _curve(summary, "fig4", st, "rs", col)
            gs = _curve(summary, "fig4", st, "gs_refined", col)
            if len(rs) < 2:
                ok = None
                break
            d_rs = float(rs.iloc[-1] - rs.iloc[0])
            d_gs = float(gs.iloc[-1] - gs.iloc[0])
            ok = ok and d_rs < d_gs
            parts.append(f"{name}: increase {rs.index[0]:g}->{rs.index[-1]:g} px RS {_f(d_rs)} vs GS+ref {_f(d_gs)} "
                         f"(RS/GS x{d_rs / d_gs:.2f})" if d_gs != 0 else f"{name}: GS+ref increase 0")
        add(f"fig4 [{st}]: RS less sensitive to pixel noise than GS+refinement", ok,
            "; ".join(parts) if ok is not None else "noise sweep has < 2 values")

        # Fig. 5: RS + refinement most accurate over the angular-velocity range.
        lo, hi = rules["best_range_rad_s"]
        parts, ok, any_pt = [], True, False
        for name, col in ERR.items():
            rr = _curve(summary, "fig5", st, "rs_refined", col)
            others = pd.concat([_curve(summary, "fig5", st, m, col) for m in ("rs", "gs_refined")], axis=1).min(axis=1)
            sel = (rr.index >= lo - 1e-9) & (rr.index <= hi + 1e-9)
            if not sel.any():
                continue
            any_pt = True
            ratio = (rr[sel] / others[sel]).replace([np.inf, -np.inf], np.nan)
            worst_at = float(ratio.idxmax()) if ratio.notna().any() else float("nan")
            worst = float(ratio.max())
            ok = ok and bool(np.all(ratio <= rules["best_tolerance"]))
            parts.append(f"{name}: RS+ref / best other <= x{worst:.2f} (worst at {worst_at:g} rad/s: "
                         f"{_f(rr.loc[worst_at])} vs {_f(others.loc[worst_at])}; tolerance x{rules['best_tolerance']})")
        add(f"fig5 [{st}]: RS+refinement most accurate over {lo:g}-{hi:g} rad/s", ok if any_pt else None,
            "; ".join(parts) if any_pt else "no sweep value in range")
    for fig in dict.fromkeys(summary["figure"]):
        for st in settings:
            d = summary[(summary["figure"] == fig) & (summary["setting"] == st) & (summary["method"] == "rs_reselect")
                        & ~((summary["sweep_param"] == "noise_px") & (summary["sweep_value"] == 0))]
            if d.empty:
                continue
            lim = float(rules["reselect_bound_ratio"])
            parts, ok = [], True
            for name, (col, bcol) in {"rotation": ("median_rot_err_rad", "bound_rot_rad"),
                                      "translation": ("median_trans_err_m", "bound_trans_m")}.items():
                ratio = (d[col] / d[bcol]).replace([np.inf, -np.inf], np.inf).fillna(np.inf)
                i = int(np.argmax(ratio.to_numpy()))
                ok = ok and bool(np.all(ratio <= lim))
                parts.append(f"{name}: worst x{float(ratio.iloc[i]):.3g} at {d['sweep_value'].iloc[i]:g} "
                             f"({_f(d[col].iloc[i])} vs limit {_f(d[bcol].iloc[i])})")
            add(f"ours: {fig} [{st}]: RS + full refinement within x{lim:g} of the accuracy limit "
                f"at every noisy point", ok, "; ".join(parts))
    return pd.DataFrame(rows, columns=["claim", "status", "evidence"])
