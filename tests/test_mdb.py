"""The minimal detectable bias (rspose.diagnosis.mdb): its closed form, its signal against the
consistency cost itself, its scaling with the noise, and its place in the decided report."""

import numpy as np
import pytest
from scipy import stats

from rspose.diagnosis.config import as_config
from rspose.diagnosis.fitters.geometric import ConsistencyProblem, problem_frame_costs
from rspose.diagnosis.mdb import _signal, attach_mdb, mdb_information, mdb_of_direction, mdb_table, power_at
from rspose.diagnosis.mdb_check import observed_run
from rspose.diagnosis.registry import CATALOGUE
from rspose.diagnosis.synthetic import make_synthetic_run
from rspose.diagnosis.twin import ins_world

CFG = as_config({"nominal_noise_dof": float("inf")})


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return make_synthetic_run(tmp_path_factory.mktemp("mdb"), seed=1, n_frames=12, n_points=900)


def _record(n, a, s, c, m_grid):
    """A direction record of ``n`` equal frames: ``A_f(m) = a m^2``, score ``s``, cost ``c``."""
    return {"direction": [1.0], "m": list(m_grid), "A": [[a * m**2 for m in m_grid]] * n, "s": [s] * n,
            "c": [c] * n, "eps": [0.0] * n}


def test_equal_frames_give_the_noncentral_t_closed_form():
    """Equal frames, no fit noise, no saturation: ``lambda = sqrt(n) m a / (2 |s|)`` and the MDB is
    the magnitude whose noncentral t reaches 80 % power at t >= 3 (``2 ncp |s| / (sqrt(n) a)``)."""
    n, a, s, c, z = 12, 4.0e4, 0.5, 1.0e9, 3.0
    d = _record(n, a, s, c, np.geomspace(1e-6, 10, 60))
    ncp = next(x for x in np.linspace(3, 8, 50001) if stats.nct.sf(z, n - 1, x) >= 0.8)
    expected = 2 * ncp * s / (np.sqrt(n) * a)
    assert mdb_of_direction(d, z, 0.0, 1.0) == pytest.approx(expected, rel=2e-3)
    # Twice the information (four times the signal per frame) halves it; power grows with m.
    d4 = _record(n, 4 * a, 2 * s, c, np.geomspace(1e-6, 10, 60))
    assert mdb_of_direction(d4, z, 0.0, 1.0) == pytest.approx(expected / 2, rel=2e-3)
    p = [power_at(m, d, z, 0.0) for m in np.geomspace(expected / 4, 4 * expected, 9)]
    assert np.all(np.diff(p) > 0) and p[0] < 0.05 and p[-1] > 0.999


def test_signal_matches_the_consistency_cost_of_data_with_the_effect(base):
    """The tabulated even part of the cost change (linear residuals, exact loss) against the
    finite-difference truth: the robust cost of data made with the effect at +-m, declared model
    against the true one, the odd (noise) part cancelled by the two signs."""
    clean = ins_world(base.dataset, 0.23)
    ref = observed_run(base, clean, 0.23, np.random.default_rng(3))
    info = mdb_information(ref, ref.query_ids, CFG)
    for name, m in (("focal_error", 0.004), ("ins_time_offset", 0.004)):
        d = info["effects"][name]["directions"][0]
        e = CATALOGUE[name]
        gains = []
        for sign in (1.0, -1.0):
            w = e.apply(clean, np.array([sign * m]), base.dataset, None)
            run = observed_run(base, w, 0.23, np.random.default_rng(3))
            prob = ConsistencyProblem(run, run.query_ids, seed=0)
            gains.append(problem_frame_costs(prob, clean, 1.0) - problem_frame_costs(prob, w, 1.0))
        truth = 0.5 * (gains[0] + gains[1]).sum()
        predicted = _signal(m, d).sum()
        assert predicted == pytest.approx(truth, rel=0.3), (name, predicted, truth)


def test_mdb_scales_with_the_noise(base):
    """Noise scaled by k: every score by k and every cost by k^2 (the cost change of the effect
    unchanged), so the MDB grows by k, whatever the frames' spread; measured records of the
    synthetic run."""
    clean = ins_world(base.dataset, 0.23)
    run = observed_run(base, clean, 0.23, np.random.default_rng(7))
    info = mdb_information(run, run.query_ids, CFG)
    for n in ("focal_error", "boresight"):
        for d in info["effects"][n]["directions"]:
            m0 = mdb_of_direction(d, 3.0, 0.01, 10.0)
            k = 2.0
            dk = {**d, "s": [k * x for x in d["s"]], "c": [k * k * x for x in d["c"]],
                  "eps": [k * k * x for x in d["eps"]], "m": [k * x for x in d["m"]],
                  "A": [[k * k * x for x in row] for row in d["A"]]}
            assert m0 is not None and mdb_of_direction(dk, 3.0, 0.01, 20.0) == pytest.approx(k * m0, rel=1e-3)
    rep = {"effects": [{"name": "boresight"}, {"name": "focal_error"}], "mdb_information": info}
    attach_mdb(rep, CFG)
    b, f = rep["effects"][0]["mdb"], rep["effects"][1]["mdb"]
    assert b["frame"] == "camera" and len(b["per_axis"]) == 3 and b["value"] >= max(b["per_axis"])
    assert f["unit"] == CATALOGUE["focal_error"].unit and f["value"] > 0


def test_attach_mdb_is_a_function_of_the_thresholds_and_names_every_effect(base):
    """decide's step: every effect gets an ``mdb`` (None with a note where none is defined), and a
    stricter test (larger t) has a larger MDB, from the same saved measurements."""
    clean = ins_world(base.dataset, 0.23)
    run = observed_run(base, clean, 0.23, np.random.default_rng(5))
    info = mdb_information(run, run.query_ids, CFG)
    names = list(CATALOGUE)
    rep = {"effects": [{"name": n} for n in names], "named": [{"name": "focal_error"}], "mdb_information": info}
    attach_mdb(rep, CFG)
    by = {e["name"]: e["mdb"] for e in rep["effects"]}
    assert by["image_noise"]["value"] is None and "noise" in by["image_noise"]["note"]
    assert by["rs_direction"]["value"] is None and "discrete" in by["rs_direction"]["note"]
    assert rep["named"][0]["mdb"] is by["focal_error"]
    assert any(n == "focal_error" for n, _ in mdb_table(rep))
    strict = {"effects": [{"name": "focal_error"}], "mdb_information": info}
    attach_mdb(strict, as_config({"nominal_noise_dof": float("inf"), "z_consistency": 5.0}))
    assert strict["effects"][0]["mdb"]["value"] > by["focal_error"]["value"]
    assert strict["effects"][0]["mdb"]["alpha"] < by["focal_error"]["alpha"]


def test_noncentral_t_tail_is_right_where_scipys_series_fails(monkeypatch):
    """Far in the tail scipy's non-central t returned 1 for a certain 0 and took ~30 s per call (the
    MDB's power grid met such arguments); the integral agrees with scipy where scipy is reliable."""
    import time

    from scipy import stats

    import rspose.diagnosis.mdb as M

    t0 = time.perf_counter()
    assert M.nct_sf(3.64722571e8, 11, -6.63089343e8) < 1e-12          # mean far below the threshold
    # x, ncp >> 1: Z is negligible, P(T >= x) -> P(sqrt(V / df) <= ncp / x), a chi2 cdf
    assert abs(M.nct_sf(3.0e8, 11, 6.0e8) - stats.chi2.cdf(11 * 2.0**2, 11)) < 1e-8
    assert time.perf_counter() - t0 < 5.0
    monkeypatch.setattr(M, "NCT_EXACT_LIMIT", -1.0)                     # the integral everywhere
    for df, ncp, x in [(11, 3.0, 2.5), (30, -2.0, 1.0), (100, 40.0, 35.0), (11, 200.0, 400.0)]:
        assert abs(M.nct_sf(x, df, ncp) - stats.nct.sf(x, df, ncp)) < 5e-4, (df, ncp, x)


def test_a_rejected_fit_below_its_mdb_says_so():
    """``named.below_mdb``: a scalar below its mdb, a vector below on every axis (not on one), nothing
    without an mdb; the reason's text carries the unit."""
    from rspose.diagnosis.named import below_mdb

    scalar = {"name": "ins_time_offset", "magnitude": 0.002, "mdb": {"value": 0.023, "unit": "s"}}
    assert below_mdb(scalar).startswith("below its mdb (0.002 s < 0.023 s)")
    assert below_mdb({**scalar, "magnitude": 0.03}) == ""
    assert below_mdb({**scalar, "mdb": {"value": None, "note": "no analytic MDB"}}) == ""
    vec = {"name": "boresight", "magnitude": 0.0099, "theta": [0.0032, 0.0021, 0.0083],
           "mdb": {"value": 0.047, "unit": "rad", "per_axis": [0.00094, 0.00136, 0.047]}}
    assert below_mdb(vec) == ""                                # pitch and yaw are above their axes' mdb
    vec["theta"] = [0.0005, 0.001, 0.02]
    assert "every axis" in below_mdb(vec) and "rad" in below_mdb(vec)
