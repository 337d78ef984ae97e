"""Semi-real validation (``rspose.validation.semi_real``): copies of a dataset declaring a calibration
off by known amounts in the diagnosis's conventions, their plan, neutral names and scoring.

The convention check: a truth T, a copy D0 of T off by theta0 (the original's own error), a copy D1
of D0 off by d; the diagnosis's forward model at ``expected_theta(theta0, d)`` applied to D1's
GPS/INS world gives T's camera and motion. So the fit's change between D1 and D0 that the round
scores is the injection as the diagnosis defines it (to first order for the boresight, exactly
otherwise).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from rspose.config import ConfigError
from rspose.dataset import load_dataset
from rspose.diagnosis.registry import CATALOGUE
from rspose.diagnosis.twin import ins_world
from rspose.validation import semi_real as SR

from test_corrected import S, assert_same_camera, write

THETA0 = {"focal_error": [0.02], "principal_point": [3.0, -2.0], "boresight": [0.004, -0.002, 0.006],
          "lever_arm": [0.03, -0.05, 0.02], "ins_time_offset": [0.012]}
DELTA = {"focal_error": [-0.03], "principal_point": [-5.0, 1.5], "boresight": [-0.003, 0.005, 0.002],
         "lever_arm": [0.1, 0.04, -0.06], "ins_time_offset": [-0.02]}


def _case(deltas, index=0):
    return SR.Case(index, SR.neutral_tag(0, index), "single", {k: list(v) for k, v in deltas.items()}, {})


@pytest.mark.parametrize("effect", SR.EFFECTS)
def test_a_copy_declares_the_injection_in_the_diagnosis_convention(effect, tmp_path):
    truth = load_dataset(write(tmp_path / "t"))
    d0 = SR.write_copy(truth.root, _case({effect: THETA0[effect]}, 0), tmp_path / "d0")
    d1 = SR.write_copy(d0.root, _case({effect: DELTA[effect]}, 1), tmp_path / "d1")
    theta = SR.expected_theta(effect, np.array(THETA0[effect]), np.array(DELTA[effect]))
    w1 = CATALOGUE[effect].apply(ins_world(d1, 0.0), theta, d1, np.random.default_rng(0))
    wt = ins_world(truth, 0.0)
    assert_same_camera(w1.true_camera, truth.camera)
    # first order in the boresight composition (|theta0| |d| ~ 3e-5 rad), exact otherwise
    atol = 1e-6 if effect == "boresight" else 1e-9
    for f in truth.frame_ids:
        for a, b in zip(w1.true_motion[f].cam_from_world(S), wt.true_motion[f].cam_from_world(S)):
            np.testing.assert_allclose(a, b, atol=atol)
    # and the copy is off (the check above can fail): the wrong sign of the injection is not the truth
    wrong = CATALOGUE[effect].apply(ins_world(d1, 0.0), -theta, d1, np.random.default_rng(0))
    with pytest.raises(AssertionError):
        assert_same_camera(wrong.true_camera, truth.camera)
        for f in truth.frame_ids:
            for a, b in zip(wrong.true_motion[f].cam_from_world(S), wt.true_motion[f].cam_from_world(S)):
                np.testing.assert_allclose(a, b, atol=atol)


def test_copy_names_are_neutral_and_the_files_are_the_originals(tmp_path):
    truth = load_dataset(write(tmp_path / "t"))
    c = _case({"ins_time_offset": [0.02], "boresight": [0.0, 0.01, 0.0]}, 3)
    d = SR.write_copy(truth.root, c, tmp_path / "c")
    assert d.name == f"truth-{c.tag}" and c.tag == SR.neutral_tag(0, 3)
    for word in ("ins", "time", "offset", "boresight", "0.02"):
        assert word not in c.tag
    assert SR.neutral_tag(0, 3) != SR.neutral_tag(0, 4) != SR.neutral_tag(1, 3)
    meta = yaml.safe_load((d.root / "dataset.yaml").read_text())
    assert meta["format"] == "rspose-dataset/1.1" and meta["ins"]["time_offset_s"] == pytest.approx(-0.02)
    assert (d.root / "images").resolve() == (truth.root / "images").resolve() or \
        all((d.root / "images" / p.name).read_bytes() == p.read_bytes() for p in (truth.root / "images").iterdir())


def _report(thetas, named=(), mdb=None, at_bound=()):
    effects = []
    for n, th in thetas.items():
        e = {"name": n, "theta": list(th), "residual_attenuation": 1.0, "interval": [0.0, 0.002],
             "note": "fit at the search bound" if n in at_bound else ""}
        if mdb and n in mdb:
            e["mdb"] = {"per_axis": mdb[n], "value": max(mdb[n])} if len(mdb[n]) > 1 else {"value": mdb[n][0]}
        effects.append(e)
    return {"verdict": named[0] if named else "none", "ambiguous": [], "effects": effects,
            "named": [{"name": n, "magnitude": float(np.linalg.norm(thetas[n])), "value": list(thetas[n])}
                      for n in named]}


def test_plan_reads_the_mdb_per_axis_and_the_protocol_is_checked(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text(yaml.safe_dump({"seed": 2, "singles": [
        {"effect": "boresight", "axis": 1, "mdb_multiples": [2.0, -4.0]},
        {"effect": "focal_error", "values": [-0.01]}],
        "pairs": [[{"effect": "boresight", "axis": 0, "mdb_multiple": 3.0},
                   {"effect": "ins_time_offset", "value": 0.05}]]}))
    orig = _report({"boresight": [0.003, 0.002, 0.008], "focal_error": [0.1], "ins_time_offset": [0.001]},
                   named=("boresight",), mdb={"boresight": [0.001, 0.0015, 0.05], "ins_time_offset": [0.02]})
    cases = SR.plan(SR.load_protocol(p), orig)
    assert [c.kind for c in cases] == ["single", "single", "single", "pair"]
    np.testing.assert_allclose(cases[0].deltas["boresight"], [0.0, 0.003, 0.0])
    np.testing.assert_allclose(cases[1].deltas["boresight"], [0.0, -0.006, 0.0])
    assert cases[1].mdb_multiples["boresight"] == pytest.approx(4.0)
    assert np.isnan(cases[2].mdb_multiples["focal_error"])    # no mdb in the report
    assert cases[3].deltas == {"boresight": [0.003, 0.0, 0.0], "ins_time_offset": [0.05]}
    assert cases[3].mdb_multiples["ins_time_offset"] == pytest.approx(2.5)
    for bad in ({"singles": [{"effect": "k2", "values": [0.01]}]},                     # not a declared value
                {"singles": [{"effect": "boresight", "values": [0.01]}]},               # vector without axis
                {"singles": [{"effect": "focal_error", "axis": 0, "values": [0.01]}]},  # scalar with axis
                {"singles": [{"effect": "focal_error", "values": [0.01], "mdb_multiples": [1.0]}]},
                {"singles": [], "colour": 1}):
        p.write_text(yaml.safe_dump(bad))
        with pytest.raises(ConfigError):
            SR.load_protocol(p)


def test_score_reads_the_change_the_named_flag_and_cross_talk():
    proto = SR.SemiRealProtocol()
    orig = _report({"boresight": [0.003, 0.002, 0.008], "ins_time_offset": [0.001], "focal_error": [0.1],
                    "k2": [0.004]}, named=("boresight",), at_bound=("focal_error",))
    case = SR.Case(0, "sr0", "single", {"boresight": [0.004, 0.0, 0.0]}, {"boresight": 4.0})
    th0 = np.array([0.003, 0.002, 0.008])
    expected = SR.expected_theta("boresight", th0, np.array([0.004, 0.0, 0.0])) - th0
    # the copy: boresight moved by 0.6 of the expected change, k2 by 1.5 half-widths (0.0015), focal at bound
    copy = _report({"boresight": list(th0 + 0.6 * expected), "ins_time_offset": [0.0012], "focal_error": [0.1],
                    "k2": [0.0055]}, named=("boresight",), at_bound=("focal_error",))
    (row,) = SR.score(case, orig, copy, proto)
    assert row["named"] and row["scored_for_named"]
    assert row["change_error_rel"] == pytest.approx(0.4, rel=1e-9)
    assert not row["within_tolerance"]
    assert row["worst_cross_talk_effect"] == "k2" and row["worst_cross_talk"] == pytest.approx(1.5)
    assert not row["cross_talk_ok"]
    copy["effects"][0]["theta"] = list(SR.expected_theta("boresight", np.array([0.003, 0.002, 0.008]),
                                                         np.array([0.004, 0.0, 0.0])))
    copy["effects"][3]["theta"] = [0.0045]
    (row,) = SR.score(case, orig, copy, proto)
    assert row["change_error_rel"] < 1e-12 and row["within_tolerance"] and row["cross_talk_ok"]
    s = SR.summarise([row])
    assert s.loc[0, "named_at_2x_mdb"] == 1 and s.loc[0, "within_tolerance"] == 1
    json.dumps(row)   # a row is plain data


def test_consistency_of_rig_effects_across_two_recordings(tmp_path):
    """``validation.consistency.compare``: a vector named on both is compared on the axes both
    recordings determine (an undetermined roll is left out); a vector named on one is tested with the
    other's fit and its mdb's standard error; a named effect against the other's ambiguous alternative
    is said and its own fit still compared; a scalar by its intervals; a fit at its bound agrees with nothing; a per-frame
    effect is not a rig effect. ``split_halves`` gives the first half of the frames and the rest."""
    from rspose.validation.consistency import compare, split_halves

    def rep(bore, cov, ins_iv, named, bound=(), roll_mdb=0.047, amb=None, hw=0.0005):
        effects = [{"name": n, "theta": [0.0] * CATALOGUE[n].n_params, "magnitude": 0.0, "interval": [0.0, 0.0],
                    "note": "fit at the search bound" if n in bound else ""} for n in CATALOGUE]
        for e in effects:
            if e["name"] == "ins_time_offset":
                e.update(magnitude=sum(ins_iv) / 2, interval=list(ins_iv))
            if e["name"] == "boresight":
                e.update(theta=list(bore), magnitude=float(np.linalg.norm(bore)),
                         mdb={"per_axis": [0.001, 0.0014, roll_mdb], "alpha": 0.003, "power": 0.8})
        m = float(np.linalg.norm(bore))
        nm = [{"name": "boresight", "magnitude": m, "interval": [m - hw, m + hw],
               "value": list(bore), "covariance": (np.eye(3) * cov).tolist()}] if "boresight" in named else []
        nm += [{"name": "angular_velocity", "magnitude": 0.3, "interval": [0.2, 0.4]}] if "angular_velocity" in named else []
        nm += [{"name": "principal_point", "magnitude": 2.0, "interval": [1.0, 3.0], "value": [1.5, -1.3]}] \
            if "principal_point" in named else []
        return {"effects": effects, "named": nm, "ambiguous_with": amb or {}}

    a = rep([0.003, 0.002, 0.008], 1e-6, (0.001, 0.004), ("boresight", "angular_velocity"))
    b = rep([0.0035, 0.0015, -0.02], 1e-6, (0.003, 0.006), ("boresight",))     # the roll differs, undetermined
    t = compare(a, b).set_index("effect")
    assert bool(t.loc["boresight", "agree"]) and t.loc["boresight", "test"] == "per axis"
    assert "axes 2 not determined on both" in t.loc["boresight", "reading"]
    assert "angular_velocity" not in t.index and "ins_time_offset" not in t.index   # not a rig effect / not named
    c = rep([0.003, 0.002, 0.008], 1e-6, (0.001, 0.004), ("boresight",), roll_mdb=0.005)
    d = rep([0.003, 0.002, -0.008], 1e-6, (0.001, 0.004), ("boresight",), roll_mdb=0.005)
    t = compare(c, d).set_index("effect")                                       # a determined roll: 16 mrad apart
    assert not bool(t.loc["boresight", "agree"]) and "axis 2" in t.loc["boresight", "reading"]
    # a joint covariance of 1 urad, but an interval of +-0.4 mrad from the systematic terms: 2 % apart agrees
    g = rep([0.0004, 0.0031, -0.0028], 1e-12, (0.001, 0.004), ("boresight",), roll_mdb=0.005, hw=0.0004)
    h = rep([0.0004, 0.00317, -0.00285], 1e-12, (0.001, 0.004), ("boresight",), roll_mdb=0.005, hw=0.0004)
    assert bool(compare(g, h).set_index("effect").loc["boresight", "agree"])
    h = rep([0.0004, 0.0041, -0.0028], 1e-12, (0.001, 0.004), ("boresight",), roll_mdb=0.005, hw=0.0004)
    assert not bool(compare(g, h).set_index("effect").loc["boresight", "agree"])   # 1 mrad apart does not
    b = rep([0.006, 0.002, -0.004], 1e-6, (0.005, 0.009), ("boresight",), bound=("lever_arm",))
    t = compare(a, b).set_index("effect")
    assert not bool(t.loc["boresight", "agree"]) and t.loc["boresight", "reading"].startswith("DISAGREE")
    assert not bool(t.loc["lever_arm", "agree"]) and "search bound on b" in t.loc["lever_arm", "reading"]
    # named on one only: the other's fit, with its mdb's standard error (0.001 / 2 / (z_0.997 + z_0.8) ~ 1.4e-4)
    e = rep([0.0032, 0.0021, 0.0], 1e-6, (0.001, 0.004), ())
    t = compare(a, e).set_index("effect")
    assert bool(t.loc["boresight", "agree"]) and t.loc["boresight", "named_on"] == "a"
    e = rep([0.0, 0.0, 0.0], 1e-6, (0.001, 0.004), ())
    assert not bool(compare(a, e).set_index("effect").loc["boresight", "agree"])
    # named as its ambiguous alternative on the other: no verdict
    f = rep([0.0, 0.0, 0.0], 1e-6, (0.001, 0.004), ("principal_point",),
            amb={"boresight": {"with": "principal_point", "correlation": 0.99}})
    t = compare(a, f).set_index("effect")
    assert t.loc["boresight", "test"] == "per axis; ambiguous alternative"
    assert "b names principal_point" in t.loc["boresight", "reading"]
    assert not bool(t.loc["boresight", "agree"])         # b's own boresight fit (zero) is 3 mrad off
    f["effects"] = [e if e["name"] != "boresight" else {**e, "theta": [0.0031, 0.0019, 0.0]} for e in f["effects"]]
    assert bool(compare(a, f).set_index("effect").loc["boresight", "agree"])
    a["named"].append({"name": "ins_time_offset", "magnitude": 0.0025, "interval": [0.001, 0.004]})
    t = compare(a, b).set_index("effect")
    assert not bool(t.loc["ins_time_offset", "agree"])                  # [1, 4] ms against [5, 9] ms
    truth = load_dataset(write(tmp_path / "t"))
    h1, h2 = split_halves(truth.root, tmp_path / "h")
    f1, f2 = load_dataset(h1), load_dataset(h2)
    assert list(f1.frame_ids) + list(f2.frame_ids) == list(truth.frame_ids) and len(f1.frame_ids) == 3


def test_score_reads_the_determined_axes_and_the_unambiguous_cross_talk():
    """A boresight whose roll mdb exceeds the realistic maximum: the change is also scored on pitch and
    yaw alone; a principal point the original lists as ambiguous with it is left out of the second
    cross-talk reading."""
    proto = SR.SemiRealProtocol()
    orig = _report({"boresight": [0.003, 0.002, 0.008], "principal_point": [1.5, -2.0], "k2": [0.004]},
                   named=("boresight",), mdb={"boresight": [0.001, 0.0014, 0.047]})
    orig["ambiguous"] = ["principal_point"]
    case = SR.Case(0, "sr0", "single", {"boresight": [0.004, 0.0, 0.0]}, {"boresight": 4.0})
    th0 = np.array([0.003, 0.002, 0.008])
    expected = SR.expected_theta("boresight", th0, np.array([0.004, 0.0, 0.0])) - th0
    moved = th0 + expected + np.array([0.0, 0.0, 0.008])          # roll wanders by 8 mrad
    copy = _report({"boresight": list(moved), "principal_point": [4.5, -2.0], "k2": [0.0042]}, named=("boresight",))
    np.testing.assert_array_equal(SR.determined_axes(orig, "boresight"), [True, True, False])
    (row,) = SR.score(case, orig, copy, proto)
    assert not row["within_tolerance"] and row["within_tolerance_determined"]
    assert row["change_error_rel_determined"] < 1e-12
    assert not row["cross_talk_ok"] and row["worst_cross_talk_effect"] == "principal_point"
    assert row["cross_talk_ok_unambiguous"] and row["worst_cross_talk_unambiguous_effect"] == "k2"


def test_a_copy_that_cannot_be_a_dataset_is_reported_not_run(tmp_path):
    """``check_copy``: an INS offset that moves a frame outside the INS rows is not a dataset (reason
    given, nothing left behind); a valid copy is made; an existing folder declaring other values than
    the plan's is refused (a changed protocol never reuses another case's copy)."""
    truth = load_dataset(write(tmp_path / "t"))          # INS rows 0..2 s, frames 0.2..1.45 s
    far = _case({"ins_time_offset": [-1.0]}, 0)
    why = SR.check_copy(truth.root, far, tmp_path / "w" / far.tag)
    assert why.startswith("not a valid dataset") and not (tmp_path / "w" / far.tag).exists()
    ok = _case({"ins_time_offset": [0.05]}, 1)
    assert SR.check_copy(truth.root, ok, tmp_path / "w" / ok.tag) == ""
    assert load_dataset(tmp_path / "w" / ok.tag).ins_time_offset_s == pytest.approx(-0.05)
    other = SR.Case(1, ok.tag, "single", {"ins_time_offset": [0.06]}, {})
    assert "other values" in SR.check_copy(truth.root, other, tmp_path / "w" / ok.tag)


def test_no_determined_axes_reading_for_an_injection_along_an_undetermined_axis():
    proto = SR.SemiRealProtocol()
    orig = _report({"boresight": [0.003, 0.002, 0.008]}, named=("boresight",), mdb={"boresight": [0.001, 0.0014, 0.047]})
    th0 = np.array([0.003, 0.002, 0.008])
    case = SR.Case(0, "sr0", "single", {"boresight": [0.0, 0.0, 0.01]}, {"boresight": 0.2})
    expected = SR.expected_theta("boresight", th0, np.array([0.0, 0.0, 0.01])) - th0
    copy = _report({"boresight": list(th0 + expected)}, named=("boresight",))
    (row,) = SR.score(case, orig, copy, proto)
    assert row["within_tolerance"] and np.isnan(row["change_error_rel_determined"])
    assert not row["within_tolerance_determined"]


def test_summary_leaves_out_the_copies_not_run():
    proto = SR.SemiRealProtocol()
    orig = _report({"ins_time_offset": [0.001]}, mdb={"ins_time_offset": [0.02]})
    case = SR.Case(0, "sr0", "single", {"ins_time_offset": [0.04]}, {"ins_time_offset": 2.0})
    copy = _report({"ins_time_offset": [0.041]}, named=("ins_time_offset",))
    rows = SR.score(case, orig, copy, proto) + [{"index": 1, "tag": "sr1", "kind": "single",
                                                 "effect": "ins_time_offset", "injected": [0.2], "not_run": "no"}]
    s = SR.summarise(rows)
    assert s.loc[0, "n"] == 1 and s.loc[0, "named_at_2x_mdb"] == 1 and s.loc[0, "within_tolerance"] == 1


def test_cross_talk_of_the_conditional_fits():
    """The other effects' fits given the selected ones (``joint.steps[-1].ranking[].theta_folds``):
    their move between original and copy in half-widths of the original's interval; None when a
    report has no conditional fits."""
    proto = SR.SemiRealProtocol()

    def with_joint(rep, k2_folds):
        rep["joint"] = {"steps": [{"effects": ["boresight"], "ranking": [
            {"name": "k2", "theta_folds": k2_folds}, {"name": "aspect", "theta_folds": None}]}]}
        return rep

    orig = with_joint(_report({"boresight": [0.003, 0.002, 0.008], "k2": [0.004]}, named=("boresight",)),
                      [[0.004], [0.0042]])
    case = SR.Case(0, "sr0", "single", {"boresight": [0.004, 0.0, 0.0]}, {"boresight": 4.0})
    copy = with_joint(_report({"boresight": [0.007, 0.002, 0.008], "k2": [0.009]}, named=("boresight",)),
                      [[0.0045], [0.0047]])
    (row,) = SR.score(case, orig, copy, proto)
    assert not row["cross_talk_ok_unambiguous"]                       # the single k2 fit moved 5 half-widths
    assert row["worst_cross_talk_conditional_effect"] == "k2"
    assert row["worst_cross_talk_conditional"] == pytest.approx(0.5) and row["cross_talk_ok_conditional"]
    del copy["joint"]
    (row,) = SR.score(case, orig, copy, proto)
    assert row["cross_talk_ok_conditional"] is None
