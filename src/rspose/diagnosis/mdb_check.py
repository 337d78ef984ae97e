"""The MDB against simulation: detection rates of the reporting test at multiples of the MDB.

On a render-free synthetic run (:func:`.synthetic.make_synthetic_run`) the observations (map tracks
and query inlier matches) are regenerated through a world carrying one effect of magnitude
``factor x mdb`` along the MDB's direction (for a vector: its least-determined direction), with
Gaussian keypoint noise of ``noise_px`` per axis drawn per seed, and the effect's cross-fitted
held-out test (:func:`held_out_test`: the procedure of :func:`.fitting.fit_all` for one effect)
decides whether it is detected. :func:`detection_rates` gives the share detected per effect and
factor; a test at the MDB's definition detects 80 %.
"""

from __future__ import annotations

import copy

import numpy as np

from .config import DiagnosisConfig, as_config
from .fitters.base import consistency_test
from .fitters.geometric import ConsistencyProblem, fit_geometric, frame_costs
from .mdb import attach_mdb, mdb_information
from .motion import project_exact
from .registry import CATALOGUE
from .rundata import RunData
from .twin import TwinWorld, ins_world


def observed_run(base: RunData, world: TwinWorld, noise_px: float, rng: np.random.Generator) -> RunData:
    """``base`` with every map observation and query inlier match re-made through ``world``: the
    exact projection of its scene point plus Gaussian noise of ``noise_px`` per axis (outlier
    matches, and points the world puts behind the camera, kept as they are)."""
    cam = world.true_camera
    obs_xy = np.array(base.obs_xy, float)
    for f in np.unique(base.obs_frame):
        sel = base.obs_frame == f
        xy, _ = project_exact(cam, world.true_motion[int(f)], base.xyz[base.obs_point[sel]])
        noisy = xy + rng.normal(scale=noise_px, size=xy.shape)
        obs_xy[sel] = np.where(np.isfinite(noisy), noisy, obs_xy[sel])   # behind the camera: kept
    queries = {}
    for f, q in base.queries.items():
        q2 = copy.copy(q)
        q2.xy = np.array(q.xy, float)
        m = q.inlier_union()
        if m.any():
            xy, _ = project_exact(cam, world.true_motion[int(f)], base.xyz[q.point[m]])
            noisy = xy + rng.normal(scale=noise_px, size=xy.shape)
            q2.xy[m] = np.where(np.isfinite(noisy), noisy, q2.xy[m])
        queries[f] = q2
    out = copy.copy(base)
    out.obs_xy, out.queries = obs_xy, queries
    return out


def held_out_test(run: RunData, name: str, cfg: DiagnosisConfig) -> tuple[float, float]:
    """``(held_gain, held_z)`` of effect ``name``: fitted on each half of the query frames (even and
    odd positions), tested on the other, the frame costs of both folds pooled."""
    e, ds, scale = CATALOGUE[name], run.dataset, cfg.loss_scale_px
    base = ins_world(ds, cfg.nominal_noise_px, cfg.nominal_noise_dof)
    q = run.query_ids
    a, b = (ConsistencyProblem(run, fr, seed=cfg.seed) for fr in (q[0::2], q[1::2]))
    c0, c1 = [], []
    for fit_on, test_on in ((a, b), (b, a)):
        th = fit_geometric(fit_on, e, base, ds, scale).theta
        x0, x1 = frame_costs(test_on, e, base, ds, th, scale)
        c0.append(x0)
        c1.append(x1)
    return consistency_test(np.concatenate(c0), np.concatenate(c1))


def analytic_mdb(run: RunData, names, cfg: DiagnosisConfig) -> dict[str, dict]:
    """Per effect, its ``mdb`` entry (:mod:`.mdb`) on ``run``'s query frames, about the declared model."""
    info = mdb_information(run, run.query_ids, cfg)
    report = {"effects": [{"name": n} for n in names], "mdb_information": info}
    attach_mdb(report, cfg)
    return {e["name"]: e["mdb"] for e in report["effects"]}


def direction_of(name: str, mdb: dict) -> np.ndarray:
    """The unit parameter direction an MDB's value refers to."""
    if CATALOGUE[name].n_params == 1:
        return np.ones(1)
    return np.asarray(mdb["least_determined_direction"], float)


def detection_rates(base: RunData, names, factors=(0.5, 2.0), seeds=range(4), noise_px: float = 0.23,
                    cfg: DiagnosisConfig | dict | None = None, reference_seed: int = 10_000, say=None) -> dict:
    """Per effect: its analytic MDB (measured on a noise realisation ``reference_seed`` of ``base``
    without the effect) and, per factor, the detections of the held-out test over ``seeds``
    (module docstring)."""
    c = as_config(cfg)
    say = say or (lambda msg: None)
    clean = ins_world(base.dataset, noise_px)
    ref = observed_run(base, clean, noise_px, np.random.default_rng(reference_seed))
    mdbs = analytic_mdb(ref, names, c)
    out = {}
    for n in names:
        m = mdbs[n]
        row = {"mdb": m["value"], "unit": m["unit"], "baarda": m.get("baarda"), "alpha": m.get("alpha"),
               "rates": {}, "trials": {}}
        if m["value"] is None:
            out[n] = row
            continue
        u = direction_of(n, m)
        for fac in factors:
            theta = fac * m["value"] * u
            world = CATALOGUE[n].apply(clean, theta, base.dataset, np.random.default_rng(0))
            trials = []
            for sd in seeds:
                try:
                    g, z = held_out_test(observed_run(base, world, noise_px, np.random.default_rng(sd)), n, c)
                except np.linalg.LinAlgError:   # the map's triangulation failed: not detected
                    g, z = float("nan"), float("nan")
                det = bool(g >= c.min_consistency_gain and z >= c.z_consistency)
                trials.append({"seed": int(sd), "held_gain": float(g), "held_z": float(z), "detected": det})
                say(f"{n} x{fac:g} seed {sd}: gain {100 * g:.2f} %, t {z:.2f}, detected {det}")
            row["trials"][str(fac)] = trials
            row["rates"][str(fac)] = float(np.mean([t["detected"] for t in trials]))
        out[n] = row
    return out


__all__ = ["observed_run", "held_out_test", "analytic_mdb", "detection_rates"]
