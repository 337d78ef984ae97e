"""What this dataset could have seen: the minimal detectable bias (MDB) of every geometric effect.

**The test.** An effect is confirmed by the cross-fitted held-out consistency test
(:func:`.fitting.fit_all`, :func:`.decision.confirmed_fits`): over the ``n`` query frames of both
folds, the relative gains ``g_f = (C_f(0) - C_f(theta_o)) / C_f(0)`` (``C_f`` the robust cost of
frame ``f``'s query observations, the map re-triangulated; ``theta_o`` the fit of the *other*
fold), the one-sided ``t = sqrt(n) mean(g) / sd(g) >= z_consistency`` and the pooled gain
``sum d_f / sum C_f(0) >= min_consistency_gain``. Under no effect ``t`` is at most a Student t with
``n - 1`` degrees of freedom (its mean is negative: a fit of noise loses on other frames), so the
false-alarm rate is at most ``alpha = P(T_{n-1} >= z_consistency)`` (0.6 % at t >= 3 with 12
frames, 0.13 % for a normal statistic).

**The statistic under an effect.** Linearise the residuals of frame ``f`` about the reference
world (the declared model, or the named joint model when there is one): with a true effect
``b = m u`` (``u`` a unit direction of the parameters), ``r_f(theta) = e_f + J_f (theta - b)``,
``J_f`` the Jacobian of frame ``f``'s query residuals through the re-triangulated map (the same
finite-difference Jacobian the consistency fit uses: the map points are profiled out by the
re-triangulation). With ``rho`` the Cauchy loss, ``K`` its curvature ``rho''/2`` and ``W`` its IRLS
weights ``rho'/(2 r)`` per residual,

    d_f = C_f(0) - C_f(theta_o) = b^T H_f b - eps^T H_f eps - 2 theta_o^T s_f,
    H_f = J_f^T K J_f,   s_f = J_f^T W e_f,   eps = theta_o - b,

so the gain's signal is ``m^2 a_f`` (``a_f = u^T H_f u``) and its noise ``2 m u^T s_f``. Other
effects of the reference model (``given``) are nuisance parameters: ``J`` is first projected off
their columns with the information of every observation, ``J~ = J - J_S (J_S^T W J_S)^-1 J_S^T W J``
(the Schur complement ``I_aa - I_ab I_bb^-1 I_ba``; the conditional fit holds them at fits that
absorbed what they could). The t statistic of the relative gains is then a noncentral t with
``n - 1`` degrees of freedom and noncentrality

    lambda(m) = sqrt(n) mean_f(mu_f) / sqrt(mean_f(v_f)),   mu_f = (m^2 a_f - tr(H_f Sigma)) / c0_f,
    v_f = 4 m^2 (u^T s_f)^2 / c0_f^2,   c0_f = c_f + m^2 a_f,

its sd widened by the spread of the ``mu_f`` over the frames (``t`` is compared with
``z sqrt(1 + var_f(mu_f) / mean_f(v_f))``); ``Sigma`` is the fold fit's sandwich covariance (map
and half the queries), ``c_f`` the frame's cost at the reference, ``(u^T s_f)^2`` the frame's
own noise (one draw per frame: the dataset's own noise level, frame-clustered as the t statistic
sees it). For small ``tr(H Sigma)`` and equal frames this is Baarda's form,

    lambda(m) = m sqrt(I_u) / 2,   I_u = (sum_f a_f / c_f)^2 / sum_f (u^T s_f / c_f)^2,
    mdb(u) = 2 (z_{1-alpha} + z_{0.8}) / sqrt(I_u),

``I_u`` the (Godambe) information about ``m`` that the held-out costs hold, given the map and the
rest; the factor 2 is the held-out test's: its noise ``2 theta^T s`` grows with the fit. The MDB is
the smallest ``m`` at which ``P(t >= z) P(gain >= g_min) >= 0.8`` (the gain ``~ N((m^2 sum a - sum
tr(H Sigma)) / sum c0, 2 m sqrt(sum (u^T s)^2) / sum c0)``), solved numerically; ``None`` when no
magnitude up to ``MAX_FACTOR`` times the realistic maximum reaches it (the relative gains saturate
with the spread of the frames).

**Directions** (parameters in the effect's own frame: the camera frame for boresight and lever
arm, :mod:`.effects`): a scalar effect has one; a vector effect gives the MDB along each axis
(``u = e_k``: the test fits the whole vector, so the other axes are fitted with it, not nuisance)
and along its least-determined direction, the unit ``u`` of least ``I_u`` (the reported ``value``:
no bias of a larger norm is hidden along any direction).

:func:`mdb_information` measures, per effect and direction, the per-frame sums the formulas read
(the diagnosis's one heavy step, ``report["mdb_information"]``); :func:`attach_mdb` turns them into
each effect's ``mdb`` (a pure function of the JSON form, called by :func:`.decision.decide` with its
thresholds).
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from .config import DiagnosisConfig
from .fitters.geometric import ConsistencyProblem, fd_jacobian, search_step_and_bound
from .fitters.base import robust_cost
from .registry import CATALOGUE, UNITS
from .rundata import RunData
from .twin import TwinWorld, ins_world

POWER = 0.8
MAX_FACTOR = 100.0          # the MDB is searched up to this times the effect's realistic maximum
MDB_KINDS = ("geometric",)  # kinds with an analytic MDB (a discrete code has no magnitude)
N_SPHERE = 2000             # directions tried for a vector's least-determined direction
N_GRID = 48                 # magnitudes the cost change is tabulated at (1e-3 to MAX_FACTOR x the realistic maximum)

TEST = ("cross-fitted held-out consistency test: one-sided t of the per-frame relative gains over all "
        "query frames >= z_consistency and pooled gain >= min_consistency_gain; power 0.8")


def _sphere(n: int) -> np.ndarray:
    """``n`` unit 3-vectors on a Fibonacci half-sphere (a direction and its opposite are one)."""
    k = np.arange(n) + 0.5
    z = k / n
    phi = np.pi * (1 + 5**0.5) * k
    rho = np.sqrt(1 - z**2)
    return np.c_[rho * np.cos(phi), rho * np.sin(phi), z]


def effect_columns(problem: ConsistencyProblem, world: TwinWorld, ds, names) -> dict[str, np.ndarray]:
    """Per effect, the finite-difference Jacobian of ``problem``'s residuals with the effect added to
    ``world`` at 0 (central differences, the fit's step)."""
    out = {}
    for n in names:
        e = CATALOGUE[n]
        step, _ = search_step_and_bound(e)

        def fun(th, e=e):
            return problem.residuals(e.apply(world, np.asarray(th, float), ds, np.random.default_rng(0)))[0]

        out[n] = fd_jacobian(fun, np.zeros(e.n_params), step)
    return out


def _project(J: np.ndarray, JS: np.ndarray | None, w: np.ndarray) -> np.ndarray:
    """``J`` projected off the columns ``JS`` in the ``W`` metric (the nuisance profiled out)."""
    if JS is None or JS.shape[1] == 0:
        return J
    A = (JS * w[:, None]).T @ JS
    coef = np.linalg.lstsq(A, (JS * w[:, None]).T @ J, rcond=None)[0]
    return J - JS @ coef


def direction_record(u, J_rows, r_rows, w_rows, c_f, eps_f, scale: float, m_grid) -> dict:
    """The per-frame measurements the MDB of direction ``u`` reads: on ``m_grid``, the even part of
    the frame's robust cost change ``A_f(m) = (C(e - m j) + C(e + m j)) / 2 - C(e)`` (``j = J u``:
    the loss exact, the residuals linear), and the score ``u^T s_f``, both over the residuals within
    the loss scale (where the loss is convex: an outlier's cost barely moves, and its ill-conditioned
    Jacobian would dominate a one-draw noise estimate), ``c_f`` and ``tr(H_f Sigma)``."""
    u = np.asarray(u, float)
    A = []
    for J, r in zip(J_rows, r_rows):
        keep = np.abs(r) <= scale          # residuals past the loss scale (outliers) carry no signal
        j, r = J[keep] @ u, r[keep]
        c = robust_cost(r, scale).sum()
        A.append([float(0.5 * (robust_cost(r - m * j, scale).sum() + robust_cost(r + m * j, scale).sum()) - c)
                  for m in m_grid])
    s = [float(((J @ u) * w * r)[np.abs(r) <= scale].sum()) for J, r, w in zip(J_rows, r_rows, w_rows)]
    return {"direction": [float(x) for x in u], "m": [float(m) for m in m_grid], "A": A, "s": s,
            "c": [float(c) for c in c_f], "eps": [float(x) for x in eps_f]}


def information_of(u, rec_H, rec_s, c) -> float:
    """``I_u = (sum_f a_f / c_f)^2 / sum_f (u^T s_f / c_f)^2`` (module docstring)."""
    a = np.array([u @ H @ u for H in rec_H]) / c
    s = np.array([u @ s for s in rec_s]) / c
    den = float(np.sum(s**2))
    return float(np.sum(a) ** 2 / den) if den > 0 else np.inf


def mdb_information(run: RunData, query_frames, cfg: DiagnosisConfig, reference: dict | None = None,
                    say=None) -> dict:
    """Per geometric effect, the per-frame measurements of its MDB (module docstring) on all
    ``query_frames``, about the ``reference`` model (``{"effects": [...], "theta": {name: params},
    "codes": {name: code}}``, e.g. the accepted joint model; None: the declared model)."""
    from .joint import JointModel   # the joint model's forward model (joint imports the fitters too)

    say = say or (lambda msg: None)
    ds, scale = run.dataset, cfg.loss_scale_px
    base = ins_world(ds, cfg.nominal_noise_px, cfg.nominal_noise_dof)
    given = [n for n in (reference or {}).get("effects", []) if n in CATALOGUE]
    if given:
        m = JointModel(given, (reference or {}).get("codes") or {})
        world = m.apply(base, m.stack((reference or {}).get("theta") or {}), ds)
    else:
        world = base
    prob = ConsistencyProblem(run, list(query_frames), seed=cfg.seed)
    names = [n for n, e in CATALOGUE.items() if e.kind in MDB_KINDS
             and not (e.rolling_shutter_only and ds.camera.is_global_shutter)]
    out = {"given": given, "frames": [int(f) for f in prob.frames], "test": TEST, "effects": {}}
    if prob.n_points == 0 or len(prob.frames) < 2:
        return out
    r, fr = prob.residuals(world)
    n_map = 2 * len(prob.map_xy)
    w = 1.0 / (1.0 + (r / scale) ** 2)   # the Cauchy loss's IRLS weights
    cost = robust_cost(r, scale)
    say(f"mdb: Jacobians of {len(names)} effects on {len(prob.frames)} query frames")
    cols = effect_columns(prob, world, ds, names)
    q_rows = {f: n_map + np.flatnonzero(fr[n_map:] == f) for f in prob.frames}
    map_frames = np.unique(fr[:n_map])
    for n in names:
        e = CATALOGUE[n]
        nuis = [x for x in given if x != n and CATALOGUE[x].kind in MDB_KINDS and x in cols]
        JS = np.concatenate([cols[x] for x in nuis], axis=1) if nuis else None
        J = _project(cols[n], JS, w)
        rows = list(q_rows.values())
        H_f = [(J[i] * w[i, None]).T @ J[i] for i in rows]
        s_f = [(J[i] * (w * r)[i, None]).sum(axis=0) for i in q_rows.values()]
        c_f = np.array([cost[i].sum() for i in q_rows.values()])
        # The fold fit's sandwich covariance: every map observation and half the query frames.
        Hm = (J[:n_map] * w[:n_map, None]).T @ J[:n_map]
        Bm = sum(np.outer(g, g) for g in (
            (J[:n_map][fr[:n_map] == f] * (w * r)[:n_map][fr[:n_map] == f, None]).sum(0) for f in map_frames))
        Hq = sum((J[i] * w[i, None]).T @ J[i] for i in q_rows.values())
        Bq = sum(np.outer(s, s) for s in s_f)
        try:
            Hinv = np.linalg.inv(Hm + 0.5 * Hq)
            Sigma = Hinv @ (Bm + 0.5 * Bq) @ Hinv
        except np.linalg.LinAlgError:
            Sigma = np.zeros((e.n_params, e.n_params))
        eps_f = [float(np.trace(H @ Sigma)) for H in H_f]
        rec = {"kind": e.kind, "unit": UNITS[n], "n_params": e.n_params, "nuisance": nuis}
        hi = abs(e.realistic_range[1])
        grid = np.geomspace(hi * 1e-3, hi * MAX_FACTOR, N_GRID)
        args = ([J[i] for i in rows], [r[i] for i in rows], [w[i] for i in rows], c_f, eps_f, scale, grid)
        if e.n_params == 1:
            rec["directions"] = [direction_record([1.0], *args)]
        else:
            axes = list(np.eye(e.n_params))
            if e.n_params == 3:
                sph = _sphere(N_SPHERE)
                info = [information_of(u, H_f, s_f, c_f) for u in sph]
                axes.append(sph[int(np.argmin(info))])
            rec["directions"] = [direction_record(u, *args) for u in axes]
            rec["least_determined"] = len(axes) - 1 if e.n_params == 3 else None
        out["effects"][n] = rec
    return out


def _signal(m: float, d: dict) -> np.ndarray:
    """Per frame ``A_f(m)`` interpolated on the tabulated grid (``m^2`` scaling below it)."""
    grid, A = np.asarray(d["m"], float), np.asarray(d["A"], float)
    if m <= grid[0]:
        return A[:, 0] * (m / grid[0]) ** 2
    # Log-log between two positive nodes (exact for a power law), linear in log m otherwise.
    x, lg = np.log(min(m, grid[-1])), np.log(grid)
    j = int(np.clip(np.searchsorted(lg, x) - 1, 0, len(lg) - 2))
    t = (x - lg[j]) / (lg[j + 1] - lg[j])
    lo, hi = A[:, j], A[:, j + 1]
    pos = (lo > 0) & (hi > 0)
    loglog = np.exp(np.log(np.where(pos, lo, 1.0)) * (1 - t) + np.log(np.where(pos, hi, 1.0)) * t)
    return np.where(pos, loglog, lo * (1 - t) + hi * t)


def mdb_reference(report: dict, c: DiagnosisConfig) -> dict | None:
    """The model the MDBs are measured about: the accepted joint model of a decided report (its
    fold-A fit; :mod:`.joint`), else the named cross-fitted single fits, or None (the declared
    model) when nothing cross-fitted is named."""
    from .named import _accepted_model, step_gain

    start = report.get("joint_start")
    named = [x["name"] for x in report.get("named", []) if CATALOGUE.get(x["name"]) is not None
             and CATALOGUE[x["name"]].kind in ("geometric", "discrete")]
    v0 = report.get("single_verdict", report.get("verdict", "none"))
    model = _accepted_model(report.get("joint"), start, c, step_gain(v0, c)) if start else None
    if model is not None and set(named) & set(model["effects"]):
        return {"effects": list(model["effects"]), "theta": model["theta"], "codes": model.get("codes") or {}}
    if not named:
        return None
    # No joint section: the named single fits.
    by = {e["name"]: e for e in report.get("effects", [])}
    theta = {n: by[n]["theta"] for n in named if CATALOGUE[n].kind == "geometric"}
    codes = {n: float(by[n]["theta"][0]) for n in named if CATALOGUE[n].kind == "discrete"}
    return {"effects": named, "theta": theta, "codes": codes}


NCT_EXACT_LIMIT = 1e3
"""Above this ``|x|`` or ``|ncp|`` :func:`nct_sf` integrates the tail itself: scipy's non-central t
tail (boost's series) there takes up to 30 s per call and can return 1 where the answer is 0
(e.g. ``sf(3.6e8, 11, -6.6e8)``)."""


def nct_sf(x: float, df: float, ncp: float) -> float:
    """``P(T >= x)`` for ``T = (Z + ncp) / sqrt(V / df)``, ``V ~ chi2(df)``: scipy's tail for moderate
    arguments, else the one-dimensional integral ``E_V[Phi(ncp - x sqrt(V / df))]`` over the chi2
    density (adaptive quadrature, split where ``x sqrt(V / df) = ncp``; within 5e-4 of scipy's tail
    where both apply: df 5-100, ``|x|, |ncp| <= 1e3``)."""
    if abs(x) <= NCT_EXACT_LIMIT and abs(ncp) <= NCT_EXACT_LIMIT:
        return float(stats.nct.sf(x, df, ncp))
    from scipy.integrate import quad

    hi = float(stats.chi2.isf(1e-16, df))
    pts = [df * (ncp / x) ** 2] if x != 0 and ncp / x > 0 and df * (ncp / x) ** 2 < hi else None

    def f(v):
        return stats.norm.cdf(ncp - x * np.sqrt(v / df)) * stats.chi2.pdf(v, df)

    val, _ = quad(f, 0.0, hi, points=pts, limit=200, epsabs=1e-13)
    return float(min(max(val, 0.0), 1.0))


def power_at(m: float, d: dict, z: float, g_min: float) -> float:
    """``P(t >= z) P(gain >= g_min)`` of the test at magnitude ``m`` along one direction's
    measurements ``d`` (module docstring)."""
    s, c, eps = (np.asarray(d[k], float) for k in ("s", "c", "eps"))
    n = len(s)
    if n < 2 or m <= 0:
        return 0.0
    a = _signal(m, d)
    c0 = c + a
    mu = (a - eps) / c0
    v = 4 * m**2 * s**2 / c0**2
    mv = float(np.mean(v))
    if mv <= 0:
        return 1.0 if np.mean(mu) > 0 else 0.0
    ncp = np.sqrt(n) * float(np.mean(mu)) / np.sqrt(mv)
    widen = np.sqrt(1.0 + float(np.var(mu)) / mv)
    p_t = nct_sf(z * widen, n - 1, ncp)
    g_mean = (a.sum() - eps.sum()) / c0.sum()
    g_sd = 2 * m * np.sqrt(np.sum(s**2)) / c0.sum()
    p_g = float(stats.norm.sf((g_min - g_mean) / g_sd)) if g_sd > 0 else float(g_mean >= g_min)
    return p_t * p_g


def mdb_of_direction(d: dict, z: float, g_min: float, m_max: float, power: float = POWER) -> float | None:
    """The smallest magnitude whose power reaches ``power`` (None below ``m_max``): a log grid,
    then bisection on the first bracket."""
    grid = np.geomspace(m_max * 1e-5, m_max, 121)
    # Up the grid to the first point with enough power (the points above it are not needed, and
    # the non-central t tail is slowest there).
    j = next((k for k, m in enumerate(grid) if power_at(m, d, z, g_min) >= power), None)
    if j is None:
        return None
    if j == 0:
        return float(grid[0])
    lo, hi = grid[j - 1], grid[j]
    for _ in range(40):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if power_at(mid, d, z, g_min) < power else (lo, mid)
    return float(hi)


def baarda_mdb(d: dict, z: float, power: float = POWER) -> float | None:
    """The closed form ``2 (z + z_power) / sqrt(I_u)`` with ``a_f`` the small-``m`` curvature
    ``A_f(m_0) / m_0^2`` (equal frames, no fit noise, normal quantiles)."""
    s, c = (np.asarray(d[k], float) for k in ("s", "c"))
    a = np.asarray(d["A"], float)[:, 0] / float(d["m"][0]) ** 2
    den = float(np.sum((s / c) ** 2))
    if den <= 0 or np.sum(a / c) <= 0:
        return None
    info = float(np.sum(a / c) ** 2 / den)
    return float(2 * (z + stats.norm.ppf(power)) / np.sqrt(info))


def false_alarm_rate(n: int, z: float) -> float:
    """The test's false-alarm bound ``P(T_{n-1} >= z)`` (module docstring)."""
    return float(stats.t.sf(z, n - 1)) if n >= 2 else float("nan")


def mdb_entry(rec: dict | None, name: str, c: DiagnosisConfig, n_frames: int) -> dict:
    """The ``mdb`` of one effect from its measurements (None: the effect has no analytic MDB)."""
    unit = UNITS.get(name, "")
    if rec is None:
        kind = CATALOGUE[name].kind if name in CATALOGUE else "?"
        why = ("a discrete code has no magnitude" if kind == "discrete" else
               f"no analytic MDB for a {kind} effect (its reporting floor applies)")
        return {"value": None, "unit": unit, "note": why}
    m_max = MAX_FACTOR * abs(CATALOGUE[name].realistic_range[1])
    z, g = c.z_consistency, c.min_consistency_gain
    vals = [mdb_of_direction(d, z, g, m_max) for d in rec["directions"]]
    out = {"unit": unit, "frame": "camera" if rec["n_params"] > 1 else None, "nuisance": rec.get("nuisance", []),
           "alpha": false_alarm_rate(n_frames, z), "power": POWER,
           "baarda": baarda_mdb(rec["directions"][-1], z)}
    if rec["n_params"] == 1:
        out["value"] = vals[0]
    else:
        out["per_axis"] = vals[:rec["n_params"]]
        # The largest over the axes and the least-determined direction; None: one is not detectable.
        worst = None if any(v is None for v in vals) else int(np.argmax(vals))
        out["value"] = None if worst is None else vals[worst]
        j = worst if worst is not None else next(i for i, v in enumerate(vals) if v is None)
        out["least_determined_direction"] = rec["directions"][j]["direction"]
    return out


def attach_mdb(report: dict, c: DiagnosisConfig) -> None:
    """Every effect's and every named entry's ``mdb`` from ``report["mdb_information"]`` (in
    place; without it every ``mdb`` is None with a note)."""
    info = report.get("mdb_information") or {}
    recs = info.get("effects") or {}
    n_frames = len(info.get("frames") or [])
    by = {}
    for e in report.get("effects", []):
        by[e["name"]] = mdb_entry(recs.get(e["name"]), e["name"], c, n_frames) if recs else {
            "value": None, "unit": UNITS.get(e["name"], ""), "note": "not measured"}
        if recs and info.get("given"):
            by[e["name"]]["given"] = list(info["given"])
        e["mdb"] = by[e["name"]]
    for x in report.get("named", []):
        if x["name"] in by:
            x["mdb"] = by[x["name"]]


def mdb_table(report: dict) -> list[tuple[str, str]]:
    """``(effect, its MDB with unit)`` for every effect that has one, in registry order."""
    rows = []
    by = {e["name"]: e for e in report.get("effects", [])}
    for n in CATALOGUE:
        m = (by.get(n) or {}).get("mdb") or {}
        if "value" not in m or m.get("note"):
            continue
        v = m["value"]
        txt = "not detectable" if v is None else f"{v:.3g} {m['unit']}".strip()
        if m.get("per_axis") is not None:
            txt += " (axes " + ", ".join("-" if a is None else f"{a:.3g}" for a in m["per_axis"]) + ")"
        rows.append((n, txt))
    return rows


__all__ = ["mdb_information", "attach_mdb", "mdb_entry", "mdb_table", "power_at", "mdb_of_direction",
           "false_alarm_rate", "TEST"]
