"""The open-world protocol (rspose.validation.open_world): the shipped protocol loads, sizes come from
the controls' mdb, the plan draws within its ranges and pairs the drive can tell apart, and scoring
counts what the issue's targets count."""

from __future__ import annotations

import numpy as np
import pytest

from rspose.config import ConfigError
from rspose.validation import open_world as OW
from rspose.validation.protocol import true_theta

from rspose.validation import REPO_ROOT as REPO


def _protocol(**kw):
    p = OW.load_protocol(REPO / "configs" / "open_world.yaml")
    for k, v in kw.items():
        setattr(p, k, v)
    return p


def _report(mdb: dict, corr: dict | None = None, named=(), verdict=None, where="ground_truth"):
    return {"effects": [{"name": n, "mdb": {"value": v}} for n, v in mdb.items()],
            "fit_correlations": corr or {}, "named": list(named),
            "verdict": verdict or (named[0]["name"] if named else "none"), "where": where, "ambiguous": []}


def test_shipped_protocol_loads_and_bad_ones_are_one_line_errors(tmp_path):
    p = _protocol()
    assert p.preset == "diag_long" and len(p.route_seeds) == 3
    total = p.controls_per_drive * len(p.route_seeds) + p.singles + p.pairs + p.out_of_catalogue
    assert total >= 36                                    # the issue: at least 36 trials a round
    assert p.pairs / total >= 1 / 3 and p.out_of_catalogue / total >= 1 / 6
    bad = tmp_path / "bad.yaml"
    bad.write_text("route_seeds: [1]\neffects: [boresight]\n")
    with pytest.raises(ConfigError, match="realistic_max"):
        OW.load_protocol(bad)
    bad.write_text("route_seeds: [1]\neffects: [rs_direction]\nrealistic_max: {rs_direction: 1}\n")
    with pytest.raises(ConfigError, match="magnitude"):
        OW.load_protocol(bad)
    bad.write_text("route_seeds: [1]\nout_of_catalogue_ranges: {boresight: [1, 2]}\n")
    with pytest.raises(ConfigError, match="out-of-catalogue"):
        OW.load_protocol(bad)


def test_sizes_are_the_controls_median_mdb_or_the_published_floor():
    p = _protocol(route_seeds=[5], effects=["boresight", "ins_time_offset", "ins_noise"])
    ctrl = [(OW.Trial(0, "a", "control", 5, 0), _report({"boresight": 1e-3, "ins_time_offset": 2e-3},
                                                         {"boresight": {"ins_time_offset": 0.9}})),
            (OW.Trial(1, "b", "control", 5, 1), _report({"boresight": 3e-3, "ins_time_offset": 4e-3},
                                                         {"boresight": {"ins_time_offset": -0.2}}))]
    s = OW.drive_sizes(p, ctrl)[5]
    assert s["size"]["boresight"] == pytest.approx(2e-3) and s["source"]["boresight"] == "mdb"
    assert s["size"]["ins_time_offset"] == pytest.approx(3e-3)
    assert s["source"]["ins_noise"] == "floor" and 0.02 < s["size"]["ins_noise"] < 0.1   # diag_long's floor
    assert s["corr"][("boresight", "ins_time_offset")] == pytest.approx(0.9)             # the worst control


def test_plan_draws_log_uniform_within_range_and_pairs_the_drive_tells_apart():
    p = _protocol()
    size = {"readout_time_error": 0.047, "lens_distortion": 0.0015, "ins_time_offset": 0.0012, "lever_arm": 0.41,
            "boresight": 0.00085, "focal_error": 0.0005, "principal_point": 0.32, "k2": 0.0028,
            "tangential": 0.00075, "aspect": 0.0084, "ins_clock_drift": 0.00025, "ins_noise": 0.037}
    corr = {(a, b): (0.95 if {a, b} == {"lens_distortion", "k2"} else 0.1)
            for a in p.effects for b in p.effects if a < b}
    sizes = {rs: {"size": size, "source": {}, "corr": corr} for rs in p.route_seeds}
    trials, skipped = OW.plan_trials(p, sizes, start=6)
    kinds = [t.kind for t in trials]
    assert kinds.count("single") == p.singles and kinds.count("pair") == p.pairs
    assert kinds.count("out_of_catalogue") == p.out_of_catalogue
    assert [t.index for t in trials] == list(range(6, 6 + len(trials)))
    assert len({t.tag for t in trials}) == len(trials) and all(t.tag.startswith("ow") for t in trials)
    assert {t.route_seed for t in trials} == set(p.route_seeds)
    for t in trials:
        for n, v in t.effects.items():
            if t.kind == "out_of_catalogue":
                lo, hi = p.out_of_catalogue_ranges[n]
                assert lo <= abs(v) <= hi
                continue
            lo, hi = OW.magnitude_range(p, n, size[n], t.seed)
            assert lo * (1 - 1e-9) <= abs(v) <= hi * (1 + 1e-9)
            assert hi <= 0.8 * 2 * p.realistic_max[n] / np.max(np.abs(true_theta(n, 1.0, t.seed)))
            assert t.multiples[n] == pytest.approx(abs(v) / size[n])
        if t.kind == "pair":
            assert set(t.effects) != {"lens_distortion", "k2"} and len(t.effects) == 2
    # the lever arm's lower end (0.5 x 0.41 m) is below the cap: drawable; a 1 m size is not
    assert OW.magnitude_range(p, "lever_arm", 1.0, 7) is None
    # round 2's pairs start at 2x their size; an effect that cannot reach it there (the lever arm's
    # 0.82 m against its cap) is left out of the pairs and said in the skips
    p2 = _protocol(pair_low_multiple=2.0)
    trials2, skipped2 = OW.plan_trials(p2, sizes, start=6)
    pairs = [t for t in trials2 if t.kind == "pair"]
    assert len(pairs) == p2.pairs and all(m >= 2.0 - 1e-9 for t in pairs for m in t.multiples.values())
    assert all("lever_arm" not in t.effects for t in pairs)
    assert any(r["effect"] == "lever_arm" and r["why"].startswith("2.0 x size") for r in skipped2)
    # the same protocol draws the same plan
    again, _ = OW.plan_trials(p, sizes, start=6)
    assert [t.to_row() for t in again] == [t.to_row() for t in trials]


def test_scoring_counts_named_within_tolerance_and_out_of_catalogue_confidence():
    p = _protocol()
    seed = 1007
    th = true_theta("boresight", 0.004, seed)
    t = OW.Trial(7, "owx", "pair", 21, seed, {"boresight": 0.004, "ins_time_offset": -0.01},
                 {"boresight": 0.001, "ins_time_offset": 0.002}, {"boresight": 4.0, "ins_time_offset": 5.0})
    named = [{"name": "boresight", "value": (1.1 * th).tolist(), "magnitude": 0.0044, "explained": 0.6},
             {"name": "ins_time_offset", "magnitude": -0.006, "explained": 0.4}]
    row = OW.score_trial(p, t, {"report": _report({}, named=named), "oracle": {"where": "ground_truth"}})
    assert row["named1"] and row["within1"] and row["rel_error1"] == pytest.approx(0.1)
    assert row["named2"] and not row["within2"] and row["rel_error2"] == pytest.approx(0.4)
    assert row["all_named"] and row["all_at_2x"] and not row["all_within"] and row["ok"]
    assert row["where_expected"] == "ground_truth" and row["where_ok"] and row["where_oracle_ok"]
    ooc = OW.Trial(8, "owy", "out_of_catalogue", 21, 1008, {"moving_cars": 3.0})
    rep = _report({}, named=[{"name": "image_noise", "explained": 1.0}])
    rep["effects"] = [{"name": "image_noise", "explained": 0.7}]        # its share of the gap
    conf = OW.score_trial(p, ooc, {"report": rep})
    assert not conf["ok"] and conf["confident_catalogued"] and conf["where_expected"] == "match"
    # named alone (its share of the joint gain is 1) but explaining 30 % of the gap: not confident
    rep = _report({}, named=[{"name": "boresight", "explained": 1.0, "value": [0.001, 0, 0]}])
    rep["effects"] = [{"name": "boresight", "explained": 0.3}]
    weak = OW.score_trial(p, ooc, {"report": rep})
    assert not weak["ok"] and not weak["confident_catalogued"]
    fine = OW.score_trial(p, ooc, {"report": _report({}, verdict="unexplained", where="match")})
    assert fine["ok"] and not fine["confident_catalogued"] and fine["where_ok"]
    ctl = OW.score_trial(p, OW.Trial(0, "owz", "control", 21, 1000), {"report": _report({})})
    assert ctl["ok"] and ctl["where_ok"] is None
    rows = [row, conf, fine, ctl, OW.score_trial(p, t, {"error": "RuntimeError: x"})]
    assert OW.score_trial(p, t, {"report": _report({}, named=[{"name": "boresight", "value": [],
                                                               "magnitude": 0.004}])})["within1"] is False
    s = {r["target"]: r for r in OW.summarise(p, rows)}
    assert s["controls named nothing"]["hits"] == 1
    assert s["pairs at >= 2x size: both named"]["n"] == 1 and s["pairs at >= 2x size: both named"]["hits"] == 1
    assert s["pairs at >= 2x size: both within 25 %"]["hits"] == 0
    assert s["out of catalogue: unexplained or none"]["n"] == 2 and s["out of catalogue: unexplained or none"]["hits"] == 1
    assert s["out of catalogue: confident catalogued name"]["hits"] == 1
    assert s["trials failed (not scored)"]["hits"] == 1


def test_expected_where_of_a_pair_is_the_earlier_stage():
    assert OW.expected_where(["boresight", "ins_noise"]) == "map"
    assert OW.expected_where(["nonlinear_line_timing"]) == "ground_truth"
    assert OW.expected_where([]) is None


def test_location_expectations_of_the_out_of_catalogue_effects():
    assert OW.location_ok("nonlinear_line_timing", {"scanline": "0.375-0.5", "region": None})
    assert not OW.location_ok("nonlinear_line_timing", {"scanline": "0.875-1"})
    assert not OW.location_ok("nonlinear_line_timing", {"region": "middle centre"})
    assert OW.location_ok("moving_cars", {"region": "middle left"})
    assert OW.location_ok("moving_cars", {"frame": "13"})
    assert not OW.location_ok("moving_cars", {"region": "top right", "frame": None})
    loc = {"excess_ratio": 1.0, "partitions": {"scanline": {"pointer": None, "bins": [
        {"bin": "0-0.5", "n": 100, "median_real_px": 0.3, "median_twin_px": 0.3, "z": 0.0, "share": 0.0,
         "concentration": 0.0, "bias_px": [0, 0], "bias_z": 0.0},
        {"bin": "0.5-1", "n": 100, "median_real_px": 0.6, "median_twin_px": 0.3, "z": 9.0, "share": 1.0,
         "concentration": 2.0, "bias_px": [0, 0], "bias_z": 0.0}]}}}
    assert OW._pointers(loc, reread=False) == {"scanline": None}
    assert OW._pointers(loc, reread=True) == {"scanline": "0.5-1"}


def test_a_trial_is_rendered_with_its_route_seed_and_every_effect(tmp_path, monkeypatch):
    """``render_trial`` goes through ``trials.render_dataset``: the trial's seed, its street and both
    effects of a pair reach the renderer, under the neutral tag."""
    import subprocess

    calls = []
    monkeypatch.setattr(subprocess, "run", lambda cmd, **kw: calls.append(cmd))
    t = OW.Trial(19, "owtest", "pair", 301, 1019, {"ins_time_offset": 0.029, "lever_arm": 0.198})
    ds = OW.render_trial(_protocol(), t, tmp_path)
    assert ds == tmp_path / "datasets" / "owtest"
    cmd = calls[0]
    assert cmd[cmd.index("--seed") + 1] == "1019" and cmd[cmd.index("--route-seed") + 1] == "301"
    assert [cmd[i + 1] for i, c in enumerate(cmd) if c == "--effect"] == ["ins_time_offset=0.029", "lever_arm=0.198"]
