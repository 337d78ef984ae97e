"""Where the unexplained residual lives: the real query residuals against the twin's, by readout
position, image region and query frame.

The refined poses' inlier residuals (raw px, :func:`.twin_run.residual_profile`) of the real run
and of the nominal twin runs (pooled) are binned three ways (:data:`PARTITIONS`):

* ``scanline``: :data:`N_BANDS` bands of the readout coordinate ``u = s / T`` in [0, 1] (``s`` the
  observation's time after the first scanline, ``T`` the declared readout time; the row or column
  by the declared direction, the image row for a global shutter);
* ``region``: a 3 x 3 grid of the image (columns left / centre / right, rows top / middle / bottom);
* ``frame``: each query frame (its declared first-row time is the report's ``t_s``).

Per bin ``b`` with ``n_b`` real residuals (``n'_b`` the twin's), ``m_b`` the median residual norm of
the real run, ``m'_b`` the twin's in the same bin, and ``rho = median real / median twin`` over all
residuals (``excess_ratio``: an even inflation, or a twin whose noise is off everywhere),

    e_b = n_b max(m_b^2 - rho^2 m'_b^2, 0),   share_b = e_b / sum_c e_c,   concentration_b = share_b / (n_b / n),
    z_b = log(m_b / (rho m'_b)) / sqrt(1 / n_b + 1 / n'_b),

the residual energy above the even level, its share, how much more of it the bin holds than its
share of the observations, and the bin's excess in standard errors of a log median (``1 / sqrt(n)``
bounds it for residual norms with tails up to a Student t with 3 degrees of freedom). The
systematic part is the bin's mean residual vector, real minus twin, over its standard error
(``bias_z``). A partition's *pointer* is its bin of largest share when that bin's concentration is at
least :data:`CONCENTRATION`, ``z_b >= ``:data:`MIN_Z` and its median at least :data:`MIN_RELATIVE`
times the even level (``m_b >= MIN_RELATIVE rho m'_b``: on clean renders the ratio of real to twin
medians varies by up to 30 % between readout bands and image regions, because SIFT's error depends
on the image content and the twin's noise model only on the keypoint scale); otherwise the excess is spread evenly and
the partition points nowhere. Bins with fewer than :data:`MIN_BIN` residuals on either side are
left out.

Along the image motion (``along_motion``, when the profiles carry ``along``): per readout band the
mean of the residuals' component along each point's image motion, real minus twin, over its
standard error; the band of largest ``|t|`` is pointed at when ``|t| >=`` :data:`MIN_T_ALONG`
(:func:`along_motion`). A timing error changes this statistic and SIFT's content should not. Its
first test failed, so it stays out of the summary: on the six clean controls of open-world round 1
the band of largest ``|t|`` reached 6.3-15.0 in five, as large as under a bent line timing (11.8-14.9)
(docs/diagnosis_validation.md#open-world-round-1-results).
"""

from __future__ import annotations

import numpy as np

N_BANDS = 8
CONCENTRATION = 1.5
MIN_Z = 3.0
MIN_RELATIVE = 1.5
MIN_T_ALONG = 5.0
MIN_BIN = 20
PARTITIONS = ("scanline", "region", "frame")
_COLS = ("left", "centre", "right")
_ROWS = ("top", "middle", "bottom")


def _labels(prof: dict, cam, partition: str) -> np.ndarray:
    """The bin label of every residual of ``prof`` under ``partition``."""
    col, row = np.asarray(prof["col"], float), np.asarray(prof["row"], float)
    if partition == "scanline":
        T = float(cam.readout_time_s)
        u = cam.time_of_pixel(np.c_[col, row]) / T if T > 0 else row / cam.height
        k = np.clip((np.asarray(u) * N_BANDS).astype(int), 0, N_BANDS - 1)
        return np.array([f"{b / N_BANDS:.3g}-{(b + 1) / N_BANDS:.3g}" for b in k])
    if partition == "region":
        i = np.clip((col / cam.width * 3).astype(int), 0, 2)
        j = np.clip((row / cam.height * 3).astype(int), 0, 2)
        return np.array([f"{_ROWS[b]} {_COLS[a]}" for a, b in zip(i, j)])
    if partition == "frame":
        return np.asarray(prof["frame"]).astype(int).astype(str)
    raise ValueError(f"unknown partition {partition!r}")


def _order(partition: str, label: str):
    if partition == "region":
        r, c = label.split()
        return _ROWS.index(r), _COLS.index(c)
    return float(label.split("-")[0]) if partition == "scanline" else int(label)


def _mean_difference(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``mean(x) - mean(y)`` over the first axis and its standard error."""
    return x.mean(axis=0) - y.mean(axis=0), np.sqrt(x.var(axis=0) / len(x) + y.var(axis=0) / len(y))


def _bins(real: dict, twin: dict, labels: tuple[np.ndarray, np.ndarray], partition: str, rho: float) -> list[dict]:
    lr, lt = labels
    rr, rt = np.asarray(real["r"], float), np.asarray(twin["r"], float)
    nr, nt = np.linalg.norm(rr, axis=1), np.linalg.norm(rt, axis=1)
    order = sorted(set(lr), key=lambda x: _order(partition, x))
    out = []
    for b in order:
        a, c = lr == b, lt == b
        if a.sum() < MIN_BIN or c.sum() < MIN_BIN:
            continue
        d, se = _mean_difference(rr[a], rt[c])
        m, mt = float(np.median(nr[a])), float(np.median(nt[c]))
        out.append({"bin": b, "n": int(a.sum()), "median_real_px": m, "median_twin_px": mt,
                    "z": float(np.log(m / (rho * mt)) / np.sqrt(1.0 / a.sum() + 1.0 / c.sum())) if m > 0 and mt > 0
                    else 0.0,
                    "bias_px": d.tolist(), "bias_z": float(np.linalg.norm(d / np.maximum(se, 1e-12)))})
    n = sum(x["n"] for x in out)
    e = np.array([x["n"] * max(x["median_real_px"] ** 2 - (rho * x["median_twin_px"]) ** 2, 0.0) for x in out])
    tot = e.sum()
    for x, eb in zip(out, e):
        x["share"] = float(eb / tot) if tot > 0 else 0.0
        x["concentration"] = x["share"] / (x["n"] / n) if n else 0.0
    return out


def residual_location(real: dict | None, twins: list[dict | None], cam, frame_times: dict[int, float] | None = None) -> dict:
    """``report["residual_location"]``: per partition its bins and pointer (module docstring), the
    overall ``excess_ratio`` and a one-line ``summary``. ``frame_times``: query frame -> declared
    first-row time (s), given to the frame pointer."""
    twins = [t for t in twins if t is not None and len(t["r"])]
    if real is None or not len(real["r"]) or not twins:
        return {"excess_ratio": None, "partitions": {}, "summary": "no residuals to locate"}
    twin = {k: np.concatenate([t[k] for t in twins]) for k in ("r", "row", "col", "frame")}
    ratio = float(np.median(np.linalg.norm(real["r"], axis=1)) / np.median(np.linalg.norm(twin["r"], axis=1)))
    labels = {p: (_labels(real, cam, p), _labels(twin, cam, p)) for p in PARTITIONS}
    out = locate({p: _bins(real, twin, labels[p], p, ratio) for p in PARTITIONS}, ratio, frame_times)
    if "along" in real and all("along" in t for t in twins):
        twin["along"] = np.concatenate([t["along"] for t in twins])
        out["along_motion"] = along_motion(real, twin, labels["scanline"])  # reported, not in the summary
    return out


def along_motion(real: dict, twin: dict, labels: tuple[np.ndarray, np.ndarray]) -> dict:
    """Per readout band, the mean residual along the image motion (``along`` of
    :func:`.twin_run.residual_profile`), real minus twin, and its t; the pointer is the band of largest
    ``|t|`` when it reaches :data:`MIN_T_ALONG`. A timing error displaces a point along its motion by
    the time error times its image speed, with a sign; SIFT's content dependence changes the size of
    the residuals, not their mean along the motion, and the twin carries the drive's own pattern.
    ``labels``: the scanline bands of the real and twin residuals (:func:`_labels`)."""
    lr, lt = labels
    ar, at = np.asarray(real["along"], float), np.asarray(twin["along"], float)
    bins = []
    for b in sorted(set(lr), key=lambda x: _order("scanline", x)):
        a, c = lr == b, lt == b
        if a.sum() < MIN_BIN or c.sum() < MIN_BIN:
            continue
        d, se = _mean_difference(ar[a], at[c])
        bins.append({"bin": b, "n": int(a.sum()), "mean_real_px": float(ar[a].mean()),
                     "mean_twin_px": float(at[c].mean()), "t": float(d / se) if se > 0 else 0.0})
    top = max(bins, key=lambda x: abs(x["t"])) if bins else None
    return {"bins": bins, "pointer": dict(top) if top is not None and abs(top["t"]) >= MIN_T_ALONG else None}


def relative_excess(b: dict, ratio: float) -> float:
    """A bin's median residual over the even level, ``m_b / (rho m'_b)``."""
    return b["median_real_px"] / (ratio * b["median_twin_px"]) if b["median_twin_px"] > 0 else float("nan")


def locate(bins: dict[str, list[dict]], ratio: float, frame_times: dict[int, float] | None = None,
           min_relative: float | None = None) -> dict:
    """Pointers and summary from the bins of every partition (:func:`_bins`; also re-reads a saved
    report's ``residual_location``); ``min_relative`` defaults to :data:`MIN_RELATIVE`."""
    min_rel = MIN_RELATIVE if min_relative is None else float(min_relative)
    parts, said = {}, []
    for p, bs in bins.items():
        top = max(bs, key=lambda x: x["share"]) if bs else None
        pointer = None
        if top is not None and top["concentration"] >= CONCENTRATION and top["z"] >= MIN_Z \
                and relative_excess(top, ratio) >= min_rel:
            pointer = {k: top[k] for k in ("bin", "share", "concentration", "z", "bias_px", "bias_z")}
            pointer["relative"] = relative_excess(top, ratio)
            if p == "frame" and frame_times is not None:
                pointer["t_s"] = frame_times.get(int(top["bin"]))
            what = {"scanline": f"scanlines {top['bin']} of the readout", "region": f"the {top['bin']} of the image",
                    "frame": f"query frame {top['bin']}"}[p]
            said.append(f"{what} ({pointer['relative']:.1f}x the even level, {100 * top['share']:.0f} % of the "
                        f"excess, {top['concentration']:.1f}x its share of the observations)")
        parts[p] = {"bins": bs, "pointer": pointer}
    level = f"the real residuals are {ratio:.2f}x the twin's overall"
    summary = (level + "; above that level the excess lives mostly in " + "; ".join(said)) if said else \
        (level + ", evenly over readout, image and frames")
    return {"excess_ratio": ratio, "partitions": parts, "summary": summary,
            "definition": "residual energy above the even level, n_b (median_real^2 - (rho median_twin)^2)+ per "
                          f"bin; pointer: the bin of largest share at >= {CONCENTRATION}x its share of the "
                          f"observations, >= {MIN_Z} standard errors and >= {min_rel}x the even level"}
