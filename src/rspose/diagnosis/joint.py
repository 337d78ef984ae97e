"""The joint model of several cross-fitted effects: forward selection, a joint refit, and the
measurements :mod:`.named` decides ``named`` and ``ambiguous`` from.

**Forward model.** :class:`JointModel` applies its effects (geometric or discrete) to a world one
after the other, in registry order, each with its slice of the stacked parameter vector
``theta = (theta_1, ..., theta_k)``; a discrete effect takes no parameter (its code is held). Its
consistency fit (:func:`.fitters.geometric.consistency_fit`) is one problem with the parameters
stacked, and its frame-clustered sandwich covariance is that of the stacked vector: effects that
move the residuals alike share their uncertainty in its off-diagonal blocks.

**Selection** (two folds: A the fit half, B the held-out half of the query frames; every fit of
one fold is tested on the other fold's frames, the per-frame costs of both folds pooled in one
:func:`.fitters.base.consistency_test`, as for a single effect):

1. ``S = [start]``: the single-effect decision's first cross-fitted candidate
   (:func:`.named.joint_start`); its fold fits are the single fits.
2. Every other cross-fitted effect ``E`` is fitted on each fold with ``S`` held at that fold's fit
   (the conditional fit) and ranked by its conditional held-out gain: the costs under ``S`` against
   ``S + E``, pooled over both folds. A conditional fit at its search bound is not eligible (the
   model does not fit the data).
3. The best ``E`` is refitted jointly with ``S`` on each fold. The step's test is the cross-fitted
   test of ``S + E`` against ``S``: per frame ``C_f(S) - C_f(S + E)``, each fold's models fitted on
   the other fold. It passes (:func:`.named.step_passes`) with ``held_gain >=
   min_consistency_gain``, ``held_z >= z_consistency`` and no parameter at its search bound: the
   thresholds of the single-effect test, so each addition is tested at the same false-alarm rate
   (one-sided ``t >= 3`` over the query frames: 0.6 % for a Student t with 11 degrees of freedom, 12
   query frames; 0.13 % for a normal statistic). The selection stops at the first step that fails
   (recorded with its ranking, so the report can say why).

**Measurements of each accepted model M** (``models``): the fit-half joint ``theta`` and
covariance; ``held_gain`` ``G(M)``, its cross-fitted gain against the declared model; per member
``i`` the gain ``G(M - i)`` of the model without it (refitted on both folds); and per member ``N``
and every other geometric effect ``C`` the correlation of their fits from the joint information
at M's fold-A fit: with ``j_N = J_N u_N``, ``j_C = J_C u_C`` the residual change per unit of
magnitude along each fit's direction ``u`` (``C`` added to M at 0),
``rho = |j_N^T W j_C| / sqrt(j_N^T W j_N  j_C^T W j_C)`` (``W`` the Cauchy weights): the
correlation of the two magnitudes' linearised joint estimates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .config import DiagnosisConfig
from .fitters.base import Fit, consistency_test
from .fitters.geometric import (ConsistencyProblem, consistency_fit, fit_discrete, fit_geometric,
                                problem_frame_costs, search_step_and_bound)
from .registry import CATALOGUE
from .rundata import RunData
from .twin import TwinWorld, ins_world

CROSS_FITTED_KINDS = ("geometric", "discrete")


class JointModel:
    """Several cross-fitted effects applied in registry order; ``codes``: the held code of each
    discrete member."""

    def __init__(self, names, codes: dict | None = None):
        self.names = tuple(n for n in CATALOGUE if n in set(names))
        self.codes = dict(codes or {})
        self.effects = [CATALOGUE[n] for n in self.names]
        self.slices, k = {}, 0
        for e in self.effects:
            if e.kind != "discrete":
                self.slices[e.name] = (k, k + e.n_params)
                k += e.n_params
        self.n_params = k

    def apply(self, world: TwinWorld, theta, ds) -> TwinWorld:
        theta = np.asarray(theta, float)
        for e in self.effects:
            if e.kind == "discrete":
                th = np.array([float(self.codes.get(e.name, 0.0))])
            else:
                a, b = self.slices[e.name]
                th = theta[a:b]
            world = e.apply(world, th, ds, np.random.default_rng(0))
        return world

    def step_and_bound(self) -> tuple[np.ndarray, np.ndarray]:
        """Per stacked parameter, its effect's step and search bound (:func:`search_step_and_bound`)."""
        steps, bounds = np.zeros(self.n_params), np.zeros(self.n_params)
        for n, (a, b) in self.slices.items():
            steps[a:b], bounds[a:b] = search_step_and_bound(CATALOGUE[n])
        return steps, bounds

    def stack(self, parts: dict) -> np.ndarray:
        """The stacked vector from per-effect parameters (missing effects at 0)."""
        out = np.zeros(self.n_params)
        for n, (a, b) in self.slices.items():
            if n in parts:
                out[a:b] = np.atleast_1d(np.asarray(parts[n], float))
        return out

    def split(self, theta) -> dict:
        return {n: np.asarray(theta, float)[a:b] for n, (a, b) in self.slices.items()}


@dataclass
class FoldFits:
    """A model fitted on both folds: per fold its parameters and discrete codes, and the per-frame
    costs of each fold's frames under the *other* fold's fit."""
    names: tuple
    theta: dict            # fold -> {effect: params}
    codes: dict            # fold -> {effect: code}
    costs: dict            # fold -> per-frame costs of that fold under the other fold's fit
    cov_a: np.ndarray | None = None
    at_bound: bool = False
    extra: dict = field(default_factory=dict)


class _Folds:
    """The two cross-fitting folds of a run and the cache of models fitted on both."""

    def __init__(self, run: RunData, fit_frames, held_frames, cfg: DiagnosisConfig):
        self.run, self.ds, self.scale = run, run.dataset, cfg.loss_scale_px
        self.base = ins_world(run.dataset, cfg.nominal_noise_px, cfg.nominal_noise_dof)
        self.prob = {"a": ConsistencyProblem(run, fit_frames, seed=cfg.seed),
                     "b": ConsistencyProblem(run, held_frames, seed=cfg.seed)}
        self.declared = {f: problem_frame_costs(p, self.base, self.scale) for f, p in self.prob.items()}
        self.cache: dict[tuple, FoldFits] = {}

    @staticmethod
    def other(fold: str) -> str:
        return "b" if fold == "a" else "a"

    def world(self, names, theta: dict, codes: dict) -> TwinWorld:
        m = JointModel(names, codes)
        return m.apply(self.base, m.stack(theta), self.ds)

    def pooled(self, c0: dict, c1: dict) -> tuple[float, float, list]:
        """Gain, t and each fold's t of costs ``c1`` against ``c0`` (per fold, per frame)."""
        folds = [consistency_test(c0[f], c1[f])[1] for f in ("b", "a")]
        g, z = consistency_test(np.concatenate([c0["b"], c0["a"]]), np.concatenate([c1["b"], c1["a"]]))
        return g, z, folds

    def single(self, name: str, fit: Fit) -> FoldFits:
        """The single effect's model from its two raw fold fits (:func:`.fitting.fit_all`)."""
        key = (name,)
        if key not in self.cache:
            ta, tb = (np.atleast_1d(np.asarray(t, float)) for t in fit.fold_thetas)
            e = CATALOGUE[name]
            if e.kind == "discrete":
                theta, codes = {"a": {}, "b": {}}, {"a": {name: float(ta[0])}, "b": {name: float(tb[0])}}
            else:
                theta, codes = {"a": {name: ta}, "b": {name: tb}}, {"a": {}, "b": {}}
            ff = FoldFits(key, theta, codes, {}, cov_a=fit.cov, at_bound=fit.at_bound)
            self._cross_costs(ff)
            self.cache[key] = ff
        return self.cache[key]

    def _cross_costs(self, ff: FoldFits) -> None:
        for f in ("a", "b"):
            o = self.other(f)
            ff.costs[f] = problem_frame_costs(self.prob[f], self.world(ff.names, ff.theta[o], ff.codes[o]),
                                              self.scale)

    def joint(self, names, x0: dict, codes: dict) -> FoldFits:
        """The model of ``names`` fitted jointly on each fold from ``x0[fold]`` (per-effect
        parameters), discrete members held at ``codes[fold]``."""
        m = JointModel(names)
        key = m.names
        if key in self.cache:
            return self.cache[key]
        step, bound = m.step_and_bound()
        theta, cov, at_bound = {}, None, False
        for f in ("a", "b"):
            mf = JointModel(names, codes[f])
            if m.n_params == 0:
                theta[f] = {}
                continue
            cf = consistency_fit(self.prob[f], lambda th, mf=mf: mf.apply(self.base, th, self.ds), m.n_params,
                                 step, bound, self.scale, x0=mf.stack(x0[f]))
            theta[f] = mf.split(cf.theta)
            at_bound = at_bound or cf.at_bound
            if f == "a":
                cov = cf.cov
        ff = FoldFits(key, theta, {f: dict(codes[f]) for f in codes}, {}, cov_a=cov, at_bound=at_bound)
        self._cross_costs(ff)
        self.cache[key] = ff
        return ff

    def conditional(self, s: FoldFits, name: str) -> tuple[dict, dict, dict, bool]:
        """``name`` fitted on each fold with ``s`` held at that fold's fit: (params, codes, costs of
        each fold under ``s`` + the other fold's conditional fit, whether a fit stopped at its bound)."""
        e = CATALOGUE[name]
        theta, codes, costs, at_bound = {}, {}, {}, False
        worlds = {f: self.world(s.names, s.theta[f], s.codes[f]) for f in ("a", "b")}
        for f in ("a", "b"):
            if e.kind == "discrete":
                fit = fit_discrete(self.prob[f], e, worlds[f], self.ds, self.scale)
                codes[f], theta[f] = float(fit.theta[0]), None
            else:
                fit = fit_geometric(self.prob[f], e, worlds[f], self.ds, self.scale)
                theta[f], codes[f] = np.asarray(fit.theta, float), None
                at_bound = at_bound or fit.at_bound
        for f in ("a", "b"):
            o = self.other(f)
            th = np.array([codes[o]]) if e.kind == "discrete" else theta[o]
            w = e.apply(worlds[o], th, self.ds, np.random.default_rng(0))
            costs[f] = problem_frame_costs(self.prob[f], w, self.scale)
        return theta, codes, costs, at_bound

    def correlations(self, ff: FoldFits, candidates: dict[str, np.ndarray]) -> dict:
        """Per continuous member ``N`` of ``ff`` and candidate ``C`` (its fit direction ``u_C``), the
        correlation of their fits from the joint information at ``ff``'s fold-A fit (module docstring)."""
        prob, codes, theta = self.prob["a"], ff.codes["a"], ff.theta["a"]
        world = self.world(ff.names, theta, codes)
        r = prob.residuals(world)[0]
        w = 1.0 / (1.0 + (r / self.scale) ** 2)

        def along(effect, base_theta, u, apply_to):
            h = search_step_and_bound(effect)[0]
            plus = prob.residuals(apply_to(base_theta + h * u))[0]
            minus = prob.residuals(apply_to(base_theta - h * u))[0]
            return (plus - minus) / (2 * h)

        cols = {}
        for n in ff.names:
            e = CATALOGUE[n]
            if e.kind == "discrete":
                continue
            th = np.atleast_1d(theta[n])
            u = _unit(th)

            def apply_n(x, n=n):
                return self.world(ff.names, {**theta, n: x}, codes)
            cols[n] = along(e, th, u, apply_n)
        cand = {}
        for c, u_c in candidates.items():
            if c not in ff.names:
                ec = CATALOGUE[c]
                cand[c] = along(ec, np.zeros(ec.n_params), _unit(u_c),
                                lambda x, ec=ec: ec.apply(world, x, self.ds, np.random.default_rng(0)))
        out = {}
        for n, jn in cols.items():
            out[n] = {}
            for c, jc in cand.items():
                den = float(np.sqrt((jn * w) @ jn * ((jc * w) @ jc)))
                out[n][c] = float(abs((jn * w) @ jc) / den) if den > 0 else None
        return out


def _ranking(ranking: list[dict]) -> list[dict]:
    """A step's candidates as the report keeps them: the held-out test and, for a geometric
    candidate, ``theta_folds``, its conditional fit on each fold (the selected effects held at
    theirs): what that effect's fit is once the named ones are modelled."""
    out = []
    for r in ranking:
        th = r.get("theta") or {}
        folds = [None if th.get(f) is None else [float(x) for x in np.atleast_1d(th[f])] for f in ("a", "b")]
        out.append({**{k: r[k] for k in ("name", "held_gain", "held_z", "at_bound")},
                    "theta_folds": folds if any(x is not None for x in folds) else None})
    return out


def _unit(v) -> np.ndarray:
    v = np.atleast_1d(np.asarray(v, float))
    n = np.linalg.norm(v)
    return v / n if n > 0 else np.eye(len(v))[0]


def _plain(theta: dict) -> dict:
    return {n: [float(x) for x in np.atleast_1d(v)] for n, v in theta.items()}


def model_record(folds: _Folds, ff: FoldFits, drops: dict | None, correlations: dict) -> dict:
    """The JSON form of an accepted model (see the module docstring)."""
    g, z, zf = folds.pooled(folds.declared, ff.costs)
    m = JointModel(ff.names)
    return {"effects": list(ff.names), "theta": _plain(ff.theta["a"]), "codes": dict(ff.codes["a"]),
            "slices": {n: list(s) for n, s in m.slices.items()},
            "cov": None if ff.cov_a is None else np.asarray(ff.cov_a, float).tolist(),
            "held_gain": g, "held_z": z, "held_z_folds": zf, "at_bound": bool(ff.at_bound),
            "drop_gain": drops, "correlations": correlations}


def select_joint(run: RunData, fit_frames, held_frames, cfg: DiagnosisConfig, fits: dict[str, Fit],
                 start: str | None, say=None) -> dict | None:
    """The forward selection from ``start`` and the measurements of every accepted model (module
    docstring), as the report's ``joint`` section; None without a start or without both folds."""
    say = say or (lambda msg: None)
    pool = [n for n, e in CATALOGUE.items() if e.kind in CROSS_FITTED_KINDS and fits.get(n) is not None
            and fits[n].fold_thetas is not None]
    if start is None or start not in pool:
        return None
    folds = _Folds(run, fit_frames, held_frames, cfg)
    directions = {n: _unit(fits[n].fold_thetas[0]) for n in pool if CATALOGUE[n].kind == "geometric"}
    s = folds.single(start, fits[start])
    accepted, steps = [s], []
    while True:
        remaining = [n for n in pool if n not in s.names]
        if not remaining:
            break
        say(f"joint model: conditional fits given {', '.join(s.names)}")
        ranking = []
        for n in remaining:
            theta, codes, costs, at_bound = folds.conditional(s, n)
            g, z, _ = folds.pooled(s.costs, costs)
            ranking.append({"name": n, "held_gain": g, "held_z": z, "at_bound": at_bound, "theta": theta,
                            "codes": codes})
        ranking.sort(key=lambda r: -(r["held_gain"] if np.isfinite(r["held_gain"]) else -np.inf))
        eligible = [r for r in ranking if not r["at_bound"]]   # a fit at its bound: the model does not fit
        if not eligible:
            steps.append({"added": None, "effects": list(s.names), "held_gain": None, "held_z": None,
                          "held_z_folds": None, "at_bound": True, "ranking": _ranking(ranking)})
            break
        best = eligible[0]
        say(f"joint model: refit with {best['name']}")
        names = s.names + (best["name"],)
        x0 = {f: {**s.theta[f], **({best["name"]: best["theta"][f]} if best["theta"][f] is not None else {})}
              for f in ("a", "b")}
        codes = {f: {**s.codes[f], **({best["name"]: best["codes"][f]} if best["codes"][f] is not None else {})}
                 for f in ("a", "b")}
        m = folds.joint(names, x0, codes)
        g, z, zf = folds.pooled(s.costs, m.costs)
        step = {"added": best["name"], "effects": list(m.names), "held_gain": g, "held_z": z, "held_z_folds": zf,
                "at_bound": bool(m.at_bound), "ranking": _ranking(ranking)}
        steps.append(step)
        if not (g >= cfg.min_consistency_gain and z >= cfg.z_consistency and not m.at_bound):
            break
        accepted.append(m)
        s = m
    models = []
    for k, ff in enumerate(accepted):
        drops = None
        if len(ff.names) > 1:
            drops = {}
            for n in ff.names:
                rest = tuple(x for x in ff.names if x != n)
                say(f"joint model: {', '.join(ff.names)} without {n}")
                sub = (folds.single(rest[0], fits[rest[0]]) if len(rest) == 1 else
                       folds.joint(rest, {f: {x: v for x, v in ff.theta[f].items() if x != n} for f in ("a", "b")},
                                   {f: {x: v for x, v in ff.codes[f].items() if x != n} for f in ("a", "b")}))
                drops[n] = folds.pooled(folds.declared, sub.costs)[0]
        models.append(model_record(folds, ff, drops, folds.correlations(ff, directions)))
    return {"start": start, "steps": steps, "models": models,
            "definition": "forward selection of cross-fitted effects; models[k] holds k + 1 effects, "
                          "fitted jointly (theta, cov: fit half, stacked by slices); steps[k] the test of "
                          "models[k + 1] against models[k]"}


__all__ = ["JointModel", "select_joint", "CROSS_FITTED_KINDS"]
