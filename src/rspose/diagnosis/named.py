"""``named`` and ``ambiguous``: the effects a report names, a pure function of its JSON form.

:func:`.decision.decide` first takes the single-effect verdict ``V0`` (the candidate explaining
most of the gap, ambiguous sets broken by held-out gain; ``single_verdict``), then composes:

* the **joint group**: the joint model of cross-fitted effects (:mod:`.joint`) started at
  :func:`joint_start`, truncated at the first selection step that fails :func:`step_passes` under
  the current thresholds (so a saved report can be re-decided; a looser threshold cannot extend the
  selection past the step where it stopped). Each member's ``explained`` is its share of the
  joint model's held-out gain: ``(G(M) - G(M - i)) / G(M)``, clipped to [0, 1] (1 for a model of
  one effect). Its parameters are the joint fit of the fit half divided by the effect's own
  attenuations (the bootstrap's, ``attenuation``, measured with the effect alone, and the
  residual one); the 90 % interval is ``m +- z90 sqrt(sd^2 + sd_corr^2 + (c m)^2)``: ``sd`` from
  the joint covariance (along the fitted direction for a vector), ``sd_corr = |m| |1 - r_b|`` the
  size of the bootstrap correction, ``c`` its kind's ``systematic_rel`` (the single-effect terms of
  :mod:`.bias` and :mod:`.systematic`; a norm's lower end stops at 0). A model of one effect is that
  effect's single fit, so its entry keeps the effect's own ``magnitude`` and ``interval``. A vector
  effect also gives ``value`` (in the camera frame: the boresight's rotation vector ``a`` of
  ``declared cam_from_ins rotation = expm([a]) true``, the lever arm's ``d`` of ``declared
  cam_from_ins translation = true + d``), ``covariance`` (its block of the joint covariance, in the
  same units) and ``mdb`` (null here; :func:`.decision.decide` fills every entry's ``mdb`` from :mod:`.mdb`).
* per-frame and noise effects keep their own tests (candidate: identifiable, significant, above
  its reporting floor, confirmed by its held-out test when it has one). Such an effect is named
  only when it is ``V0`` (``share_of: gap``, its share of the gap): its test cannot be made
  conditional on other effects, and any geometric error raises the pose errors and residuals it
  explains (in a synthetic run with a lens distortion alone, three noise effects, motion blur and
  image noise among them, passed their own tests and explained over half the gap). Under such a
  verdict a geometric fit confirmed by the held-out test may be the noise absorbed along its
  direction (GPS/INS noise alone let fits confirm at up to 2.2 % held-out gain), or a real effect
  that the noise fit absorbed (two large geometric effects read as mount vibration). So a joint
  model starts there only from a confirmed cross-fitted candidate that explains at least
  ``min_explained`` of the gap alone (it would be the verdict without the noise), the one of
  largest held-out gain, and only when that gain is at least ``joint_under_noise_min_gain``; every
  later member needs that gain too (:func:`step_gain`). The accepted members are named after
  ``V0``, which stays the verdict. A report without a joint section names the start's single fit
  (``share_of: gap``).
* ``verdict`` is the first named effect, or ``none`` / ``unexplained`` as the single-effect
  decision says (``named`` is then empty).
* ``ambiguous``: every cross-fitted candidate outside the joint model whose fit correlation with
  a named member, from their joint information (:mod:`.joint`), is at least
  ``named_ambiguity_correlation``; and every member of ``V0``'s single-effect ambiguous set that
  is not named, unless both it and ``V0`` are cross-fitted (then the joint information decides):
  it explains about as much as ``V0``, and no joint information tells them apart. Reports without a joint section use the single fits' ``fit_correlations``.

:func:`reasons` says for every effect why it was named or not, with units.
"""

from __future__ import annotations

import numpy as np

from .config import DiagnosisConfig
from .fitters.base import Z90
from .registry import CATALOGUE, UNITS

CROSS_FITTED = ("geometric", "discrete")
VECTOR_FRAME = "camera"


def step_passes(step: dict, c: DiagnosisConfig, min_gain: float | None = None) -> bool:
    """A selection step is accepted: conditional held-out gain at least ``min_gain`` (default the
    single-effect test's ``min_consistency_gain``) and t at least ``z_consistency``, and no parameter
    at its search bound."""
    g, z = step.get("held_gain"), step.get("held_z")
    gain = c.min_consistency_gain if min_gain is None else min_gain
    return bool(g is not None and z is not None and g >= gain and z >= c.z_consistency
                and not step.get("at_bound"))


def step_gain(verdict0: str, c: DiagnosisConfig) -> float:
    """The held-out gain a joint model's added effect needs: ``min_consistency_gain`` under a
    cross-fitted verdict, ``joint_under_noise_min_gain`` under a per-frame or noise one (module
    docstring)."""
    cross = verdict0 in CATALOGUE and CATALOGUE[verdict0].kind in CROSS_FITTED
    return c.min_consistency_gain if cross else max(c.min_consistency_gain, c.joint_under_noise_min_gain)


def joint_start(effects: list[dict], candidates: list[dict], verdict0: str, ambiguous0: list[str],
                c: DiagnosisConfig) -> str | None:
    """The joint model's first effect: ``V0`` when it is a cross-fitted effect; under a per-frame or
    noise verdict, of the confirmed cross-fitted candidates that explain at least ``min_explained``
    of the gap alone (each would be a verdict without the noise), the one with the largest held-out
    gain, when that gain is >= ``joint_under_noise_min_gain``; else None (none, unexplained, or no
    such candidate)."""
    if verdict0 in ("none", "unexplained"):
        return None
    if CATALOGUE[verdict0].kind in CROSS_FITTED:
        return verdict0
    gains = [(float(e["held_gain"]), e["name"]) for e in candidates
             if e["kind"] in CROSS_FITTED and e.get("confirmed") and e.get("held_gain") is not None
             and e["explained"] >= c.min_explained]
    if not gains:
        return None
    gain, name = max(gains)
    return name if gain >= step_gain(verdict0, c) else None


def _accepted_model(joint: dict | None, start: str, c: DiagnosisConfig, min_gain: float | None = None) -> dict | None:
    if not joint or joint.get("start") != start or not joint.get("models"):
        return None
    k = 0
    for step in joint.get("steps", []):
        if step.get("added") is None or k + 1 >= len(joint["models"]) or not step_passes(step, c, min_gain):
            break
        k += 1
    return joint["models"][k]


def _vector_fields(value, cov, frame: str = VECTOR_FRAME) -> dict:
    return {"value": [float(x) for x in value], "frame": frame,
            "covariance": None if cov is None else np.asarray(cov, float).tolist(), "mdb": None}


def _joint_entry(name: str, model: dict, entry: dict, explained: float, c: DiagnosisConfig) -> dict:
    eff = CATALOGUE[name]
    out = {"name": name, "unit": UNITS[name], "kind": eff.kind, "share_of": "joint held-out gain",
           "explained": float(explained)}
    if eff.kind == "discrete":
        code = float(model["codes"].get(name, entry["magnitude"]))
        return {**out, "magnitude": code, "interval": [code, code]}
    r_b = float(entry.get("attenuation") or 1.0)
    att = r_b * float(entry.get("residual_attenuation") or 1.0)
    value = np.atleast_1d(np.asarray(model["theta"][name], float)) / att
    cov = None
    if model.get("cov") is not None:
        a, b = model["slices"][name]
        cov = np.asarray(model["cov"], float)[a:b, a:b] / att**2
    if len(model["effects"]) == 1:
        mag, interval = float(entry["magnitude"]), [float(x) for x in entry["interval"]]
    else:
        mag = eff.magnitude(value)
        u = value / np.linalg.norm(value) if eff.n_params > 1 and np.linalg.norm(value) > 0 else np.ones(len(value))
        sd = float(np.sqrt(max(u @ cov @ u, 0.0))) if cov is not None and np.all(np.isfinite(cov)) else np.inf
        c_sys = float(c.systematic_rel.get(eff.kind, 0.0))
        hw = Z90 * float(np.sqrt(sd**2 + (abs(mag) * abs(1.0 - r_b))**2 + (c_sys * mag)**2))
        lo = mag - hw
        interval = [max(lo, 0.0) if eff.n_params > 1 else lo, mag + hw]
    out.update(magnitude=float(mag), interval=[float(x) for x in interval])
    if eff.n_params > 1:
        out.update(_vector_fields(value, cov, eff.vector_frame))
    return out


def _single_entry(entry: dict, share_of: str, explained: float) -> dict:
    eff = CATALOGUE[entry["name"]]
    out = {"name": entry["name"], "unit": UNITS[entry["name"]], "kind": eff.kind, "share_of": share_of,
           "explained": float(explained), "magnitude": float(entry["magnitude"]),
           "interval": [float(x) for x in entry["interval"]]}
    if eff.n_params > 1:
        value = (np.asarray(entry["theta"], float) / float(entry.get("residual_attenuation") or 1.0)
                 if entry.get("theta") is not None else [])
        out.update(_vector_fields(value, None, eff.vector_frame))
    return out


def name_effects(report: dict, effects: list[dict], candidates: list[dict], verdict0: str, ambiguous0: list[str],
                 c: DiagnosisConfig) -> tuple[list[dict], list[str], dict]:
    """``(named, ambiguous, ambiguous_with)`` (module docstring); ``ambiguous_with`` maps each
    ambiguous effect to the named one it cannot be told apart from and the correlation (None across
    the groups)."""
    by = {e["name"]: e for e in effects}
    if verdict0 in ("none", "unexplained"):
        return [], [], {}
    start = joint_start(effects, candidates, verdict0, ambiguous0, c)
    joint_group, correlations = [], {}
    if start is not None:
        model = _accepted_model(report.get("joint"), start, c, step_gain(verdict0, c))
        if model is None and start != verdict0:   # no joint section (a report saved before the rule)
            joint_group = [_single_entry(by[start], "gap", by[start]["explained"])]
            correlations = {start: dict(report.get("fit_correlations", {}).get(start, {}))}
        elif model is None:   # no joint section for this start: the single fit alone
            joint_group = [_single_entry(by[start], "joint held-out gain", 1.0)]
            correlations = {start: dict(report.get("fit_correlations", {}).get(start, {}))}
        else:
            g_all = float(model["held_gain"] or 0.0)
            for n in model["effects"]:
                drop = (model.get("drop_gain") or {}).get(n)
                share = 1.0 if len(model["effects"]) == 1 else (
                    float(np.clip((g_all - drop) / g_all, 0.0, 1.0)) if g_all > 0 and drop is not None else 0.0)
                joint_group.append(_joint_entry(n, model, by[n], share, c))
            correlations = model.get("correlations") or {}
        joint_group.sort(key=lambda x: -x["explained"])
    joint_names = {x["name"] for x in joint_group}
    if start is None:
        named = [_single_entry(by[verdict0], "gap", by[verdict0]["explained"])]
    elif start != verdict0:     # a joint model under a per-frame or noise verdict: V0 first
        named = [_single_entry(by[verdict0], "gap", by[verdict0]["explained"])] + joint_group
    else:
        named = joint_group
    named_names = {x["name"] for x in named}
    ambiguous, ambiguous_with = [], {}
    for e in candidates:
        n = e["name"]
        if n in named_names or e["kind"] not in CROSS_FITTED:
            continue
        rhos = [(correlations.get(m, {}).get(n), m) for m in joint_names]
        rhos = [(r, m) for r, m in rhos if r is not None]
        if rhos:
            rho, m = max(rhos)
            if rho >= c.named_ambiguity_correlation:
                ambiguous.append(n)
                ambiguous_with[n] = {"with": m, "correlation": float(rho)}
    for n in ambiguous0:
        # the joint information decides between two cross-fitted effects
        both_cross = start is not None and CATALOGUE[n].kind in CROSS_FITTED and CATALOGUE[verdict0].kind in CROSS_FITTED
        if n not in named_names and n not in ambiguous and not both_cross:
            ambiguous.append(n)
            ambiguous_with[n] = {"with": verdict0, "correlation": None}
    return named, ambiguous, ambiguous_with


def _fmt(x: float, unit: str) -> str:
    return f"{x:.4g} {unit}".strip()


def gain_text(gain, z) -> str:
    """A held-out gain (relative, shown in %) and its t; n/a where missing."""
    g = f"{100 * gain:.2f} %" if gain is not None and np.isfinite(gain) else "n/a"
    t = f"{z:.1f}" if z is not None and np.isfinite(z) else "n/a"
    return f"held-out gain {g}, t {t}"


def reasons(report: dict, candidates: set[str], c: DiagnosisConfig) -> dict[str, str]:
    """Per effect of the report, why it was named or not (a sentence with units)."""
    named = {x["name"]: x for x in report.get("named", [])}
    amb = report.get("ambiguous_with", {})
    joint = report.get("joint") or {}
    ranked = {}
    for k, step in enumerate(joint.get("steps", [])):
        for r in step.get("ranking", []):
            ranked[r["name"]] = (k, step, r)     # its last step: where it was left out
    out = {}
    for e in report["effects"]:
        n, u = e["name"], UNITS.get(e["name"], "")
        gain = (gain_text(e["held_gain"], e["held_z"]) if e.get("held_gain") is not None
                and e.get("held_z") is not None else "no held-out test")
        if "search bound" in (e.get("note") or ""):
            gain = f"its fit stops at its search bound ({_fmt(e['magnitude'], u)}), {gain}"
        if n in named:
            x = named[n]
            out[n] = (f"named: {_fmt(x['magnitude'], u)} [{x['interval'][0]:.3g}, {x['interval'][1]:.3g}], "
                      f"{100 * x['explained']:.0f} % of the {x['share_of']}; alone {gain}")
        elif n in amb:
            a = amb[n]
            rho = f" (fit correlation {a['correlation']:.2f} >= {c.named_ambiguity_correlation:g})" \
                if a["correlation"] is not None else " (explains about as much; no joint information)"
            out[n] = f"ambiguous with {a['with']}{rho}; alone {_fmt(e['magnitude'], u)}, {gain}"
        elif e.get("note") and "global shutter" in e["note"]:
            out[n] = f"not fitted: {e['note']}"
        elif n in ranked:
            k, step, r = ranked[n]
            given = ", ".join(x for x in step["effects"] if x != step["added"])
            if r.get("at_bound"):
                out[n] = (f"rejected: given {given}, its conditional fit stops at its search bound "
                          f"({gain_text(r['held_gain'], r['held_z'])}); alone {gain}")
            elif step["added"] == n:
                why = ("bound hit in the joint fit" if step.get("at_bound") else
                       f"below threshold: needs >= {100 * c.min_consistency_gain:g} % and t >= {c.z_consistency:g}")
                out[n] = (f"rejected: added to {given}, {gain_text(step['held_gain'], step['held_z'])} "
                          f"({why}); alone {gain}")
            else:
                out[n] = (f"rejected: given {given}, conditional {gain_text(r['held_gain'], r['held_z'])} "
                          f"(below the best addition's); alone {gain}")
        elif "search bound" in (e.get("note") or ""):
            out[n] = f"rejected: fit at its search bound ({_fmt(e['magnitude'], u)}): the model does not fit"
        elif not e.get("identifiable", True):
            out[n] = f"rejected: not identifiable (interval {e['interval'][0]:.3g} to {e['interval'][1]:.3g} {u})"
        elif not e.get("above_floor", True):
            floor = c.min_magnitude.get(n, 0.0)
            out[n] = f"rejected: below its reporting floor ({_fmt(e['magnitude'], u)} < {_fmt(floor, u)})"
        elif not e.get("significant", True):
            out[n] = f"rejected: interval includes 0 ({e['interval'][0]:.3g} to {e['interval'][1]:.3g} {u})"
        elif e["kind"] in CROSS_FITTED and not e.get("confirmed"):
            out[n] = (f"rejected: not confirmed on held-out frames ({gain}; needs >= "
                      f"{100 * c.min_consistency_gain:g} % and t >= {c.z_consistency:g})")
        elif n in candidates and e["explained"] >= c.min_explained:
            v0 = report.get("single_verdict", report["verdict"])
            out[n] = (f"not named: explains {100 * e['explained']:.0f} % of the gap, the single-effect verdict "
                      f"{v0} more; " + ("a per-frame or noise effect is named only as that verdict"
                                        if e["kind"] not in CROSS_FITTED else
                                        "under a per-frame or noise verdict a joint model starts only from "
                                        f"a confirmed fit with held-out gain >= "
                                        f"{100 * c.joint_under_noise_min_gain:g} %"))
        elif n in candidates:
            out[n] = f"rejected: explains {100 * e['explained']:.1f} % of the gap (< {100 * c.min_explained:.0f} %)"
        else:
            out[n] = f"rejected: {gain}, explains {100 * e['explained']:.0f} %"
        below = below_mdb(e) if "search bound" not in (e.get("note") or "") else ""   # a bound hit wants more
        if below and out[n].startswith("rejected"):
            out[n] += f"; {below}"
    return out


def below_mdb(e: dict) -> str:
    """"below its mdb (fit < mdb)" for an effect whose fit is below the minimal detectable bias of
    this dataset (:mod:`.mdb`): a scalar's magnitude below its mdb, a vector's every component below
    the mdb of its axis; else ""."""
    m = e.get("mdb") or {}
    v, mag = m.get("value"), e.get("magnitude")
    if v is None or mag is None or m.get("note") or not np.isfinite(v):
        return ""
    u = m.get("unit", UNITS.get(e["name"], ""))
    axes = m.get("per_axis")
    if axes is not None:
        th = np.abs(np.atleast_1d(np.asarray(e.get("theta", []), float)))
        ax = np.array([np.inf if a is None else a for a in axes], float)
        if th.shape != ax.shape or not np.all(th < ax):
            return ""
        return (f"below its mdb on every axis ([{', '.join(f'{x:.3g}' for x in th)}] < "
                f"[{', '.join(f'{x:.3g}' for x in ax)}] {u}): this dataset could not have shown it")
    if not abs(mag) < v:
        return ""
    return f"below its mdb ({_fmt(abs(mag), u)} < {_fmt(v, u)}): this dataset could not have shown it"
