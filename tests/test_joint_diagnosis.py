"""The joint model of several effects on a render-free synthetic run with two effects at once.

A boresight and a readout-time error move the residuals in nearly orthogonal ways on the
synthetic drive (their single fits correlate by under 0.1), so the data can tell them apart: the
diagnosis must name both, with their magnitudes inside their intervals, and no third.
"""

import json

import numpy as np
import pytest

from rspose.diagnosis.decision import decide
from rspose.diagnosis.diagnose import diagnose_run
from rspose.diagnosis.joint import JointModel
from rspose.diagnosis.named import name_effects
from rspose.diagnosis.registry import CATALOGUE
from rspose.diagnosis.report import verdict_text, write_json, write_pdf
from rspose.diagnosis.synthetic import make_synthetic_run
from rspose.diagnosis.twin import ins_world
from rspose.diagnosis.twin_run import synthesize_run
from rspose.validation.scoring import named_score, score

NOISE = 0.23
# The synthetic runs are Gaussian and made by the twin's own forward models, so the residual
# attenuation measured on renders (the renderer's departures from those models) does not apply.
CFG = {"nominal_noise_px": NOISE, "nominal_noise_dof": float("inf"), "n_twin_seeds": 3, "residual_attenuation": {}}
BORESIGHT = np.array([0.004, -0.003, 0.002])
READOUT = 0.15


# One worker for the tests of the `two` run: under --dist loadgroup a module fixture is otherwise
# computed once per worker (two diagnose_runs, ~3 min each on this machine).
pytestmark = pytest.mark.xdist_group("joint-two")


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    base = make_synthetic_run(tmp_path_factory.mktemp("synth"), seed=1, noise_px=NOISE)
    world = ins_world(base.dataset, NOISE)
    for name, th in (("boresight", BORESIGHT), ("readout_time_error", [READOUT])):
        world = CATALOGUE[name].apply(world, np.asarray(th, float), base.dataset, np.random.default_rng(5))
    return diagnose_run(synthesize_run(base, world, seed=3), CFG)


def test_two_separable_effects_are_both_named_within_their_intervals(two):
    r = two.report
    named = {x["name"]: x for x in r["named"]}
    assert set(named) == {"boresight", "readout_time_error"}, [x["name"] for x in r["named"]]
    assert r["verdict"] == r["named"][0]["name"]
    b, ro = named["boresight"], named["readout_time_error"]
    truth_b = float(np.linalg.norm(BORESIGHT))
    assert b["interval"][0] <= truth_b <= b["interval"][1], (b["magnitude"], b["interval"], truth_b)
    assert ro["interval"][0] <= READOUT <= ro["interval"][1], (ro["magnitude"], ro["interval"])
    # The vector in the camera frame points along the truth; its covariance is a 3x3 block.
    v = np.asarray(b["value"])
    assert b["frame"] == "camera" and v @ BORESIGHT / (np.linalg.norm(v) * truth_b) > 0.98
    assert b["magnitude"] == pytest.approx(np.linalg.norm(v))
    cov = np.asarray(b["covariance"])
    assert cov.shape == (3, 3) and np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)
    # Its mdb: per axis and overall, in the boresight's unit, about the other named member.
    assert b["mdb"]["unit"] == "rad" and len(b["mdb"]["per_axis"]) == 3 and b["mdb"]["frame"] == "camera"
    assert b["mdb"]["value"] is not None and b["mdb"]["value"] < truth_b
    assert b["mdb"]["given"] == ["readout_time_error", "boresight"] or set(b["mdb"]["given"]) == set(named)
    assert "value" not in ro and ro["unit"] == CATALOGUE["readout_time_error"].unit
    # Each share is the held-out gain lost without it, a fraction of the joint gain.
    for x in r["named"]:
        assert 0.0 < x["explained"] <= 1.0
    assert r["named"][0]["explained"] >= r["named"][1]["explained"]
    # The joint fit is one problem: its covariance holds both effects, stacked.
    model = r["joint"]["models"][-1]
    assert set(model["effects"]) == set(named) and np.asarray(model["cov"]).shape == (4, 4)
    # The time offset, which alone trades off against the readout error, earns nothing once the
    # readout error is fitted, and is not named.
    assert "ins_time_offset" not in named
    # Every geometric candidate of a step keeps its conditional fit on both folds (the cross-talk a
    # semi-real round reads), in the effect's parameters.
    for step in r["joint"]["steps"]:
        for c in step["ranking"]:
            if CATALOGUE[c["name"]].kind == "geometric":
                assert [len(f) for f in c["theta_folds"]] == [CATALOGUE[c["name"]].n_params] * 2, c


def test_named_survives_the_json_round_trip_and_re_decides(two, tmp_path):
    r = two.report
    saved = json.loads(write_json(r, tmp_path / "diagnosis.json").read_text())
    again = decide(saved, CFG)
    assert [x["name"] for x in again["named"]] == [x["name"] for x in r["named"]]
    for a, b in zip(again["named"], r["named"]):
        assert a["magnitude"] == pytest.approx(b["magnitude"]) and a["explained"] == pytest.approx(b["explained"])
    # The selection's step is re-tested with the thresholds given: a stricter t keeps the first effect only.
    step_z = r["joint"]["steps"][0]["held_z"]
    strict = decide(json.loads(json.dumps(saved)), {**CFG, "z_consistency": step_z + 0.1})
    assert len(strict["named"]) <= 1
    if strict["named"]:
        assert strict["named"][0]["explained"] == 1.0


def test_report_says_why_each_candidate_was_named_or_rejected(two, tmp_path):
    r = two.report
    assert set(r["reasons"]) == {e["name"] for e in r["effects"]}
    for x in r["named"]:
        assert r["reasons"][x["name"]].startswith("named:") and x["unit"] in r["reasons"][x["name"]]
    others = [n for n in r["reasons"] if n not in {x["name"] for x in r["named"]}]
    assert all(r["reasons"][n].startswith(("rejected", "ambiguous", "not fitted", "not named")) for n in others)
    assert "Named together" in verdict_text(r)
    assert write_pdf(two, tmp_path / "diagnosis.pdf").stat().st_size > 10_000


def test_scoring_counts_named_effects_not_ambiguous_ones(two):
    r = two.report
    s = named_score(r, ["boresight", "readout_time_error"])
    assert s["named_ok"] and s["n_spurious"] == 0 and s["n_named"] == 2
    assert not named_score(r, ["boresight", "lens_distortion"])["named_ok"]
    # A truth that is only in `ambiguous` is not named; the single-verdict score still counts it.
    fake = {"verdict": "focal_error", "single_verdict": "focal_error", "named": [{"name": "focal_error"}],
            "ambiguous": ["lens_distortion"], "single_ambiguous": ["focal_error", "lens_distortion"]}
    assert not named_score(fake, ["lens_distortion"])["named_ok"]
    row = score({**r, **fake, "effects": r["effects"]}, "lens_distortion", 0.05)
    assert row["correct"] and not row["top1"] and not row["named_ok"]
    assert named_score({"verdict": "none", "named": []}, [])["named_ok"]


def test_named_falls_back_to_the_single_fit_without_a_joint_section(two):
    """A report saved before the joint model (no ``joint``) names its single verdict alone, and the
    single fits' correlations decide ``ambiguous``."""
    r = json.loads(json.dumps(two.report, default=float))
    r.pop("joint")
    d = decide(r, CFG)
    assert [x["name"] for x in d["named"]] == [d["single_verdict"]]
    assert d["named"][0]["explained"] == 1.0


def test_joint_forward_model_applies_its_effects_in_registry_order(tmp_path):
    base = make_synthetic_run(tmp_path / "ds", seed=2, n_frames=8, n_points=300)
    ds, world = base.dataset, ins_world(base.dataset, NOISE)
    m = JointModel(["focal_error", "ins_time_offset", "boresight"])
    assert m.names == ("ins_time_offset", "boresight", "focal_error") and m.n_params == 5
    theta = m.stack({"ins_time_offset": [0.01], "boresight": [0.002, 0.0, -0.001], "focal_error": [0.02]})
    joint = m.apply(world, theta, ds)
    seq = world
    for n, th in m.split(theta).items():
        seq = CATALOGUE[n].apply(seq, th, ds, np.random.default_rng(0))
    f = ds.frame_ids[0]
    s = np.array([0.0, 0.5])
    for a, b in zip(joint.true_motion[f].cam_from_world(s), seq.true_motion[f].cam_from_world(s)):
        assert np.allclose(a, b)
    assert np.allclose(joint.true_camera.camera.params, seq.true_camera.camera.params)
    assert not np.allclose(joint.true_camera.camera.params, world.true_camera.camera.params)


def test_cross_group_ambiguity_and_order_follow_the_single_verdict():
    """A noise verdict keeps its group first; a geometric candidate correlated with a named one
    above the limit is ambiguous, below it is not."""
    def eff(name, kind, explained, **kw):
        return {"name": name, "kind": kind, "explained": explained, "magnitude": 0.01, "interval": [0.005, 0.015],
                "theta": [0.01], "attenuation": 1.0, "residual_attenuation": 1.0, **kw}
    from rspose.diagnosis.config import as_config
    c = as_config({})
    effects = [eff("focal_error", "geometric", 0.9), eff("lens_distortion", "geometric", 0.8),
               eff("readout_time_error", "geometric", 0.7)]
    report = {"fit_correlations": {"focal_error": {"lens_distortion": 0.95, "readout_time_error": 0.5}}}
    named, amb, amb_with = name_effects(report, effects, effects, "focal_error", [], c)
    assert [x["name"] for x in named] == ["focal_error"] and amb == ["lens_distortion"]
    assert amb_with["lens_distortion"] == {"with": "focal_error", "correlation": 0.95}
    # A noise verdict is named alone (its test cannot be made conditional on other effects); the
    # geometric fit the single decision found about as good is ambiguous, the others are neither.
    noise = [eff("image_noise", "noise", 0.95)] + effects
    named, amb, _ = name_effects(report, noise, noise, "image_noise", ["image_noise", "focal_error"], c)
    assert [x["name"] for x in named] == ["image_noise"] and amb == ["focal_error"]
    assert named[0]["share_of"] == "gap" and named[0]["explained"] == 0.95
    # Two cross-fitted effects in the single decision's ambiguous set: the joint correlation decides.
    named, amb, _ = name_effects(report, effects, effects, "focal_error", ["focal_error", "readout_time_error"], c)
    assert amb == ["lens_distortion"]


def test_joint_model_under_a_noise_verdict_needs_a_large_held_out_gain():
    """Under a noise verdict a joint model starts from the confirmed cross-fitted candidate with the
    largest held-out gain, only at >= joint_under_noise_min_gain; its members are named after the
    noise verdict, which stays first. Below the gain (the size GPS/INS noise alone lets geometric
    fits confirm at) the noise is named alone, as before."""
    from rspose.diagnosis.config import as_config
    from rspose.diagnosis.named import joint_start

    def eff(name, kind, explained, gain=None, confirmed=False):
        return {"name": name, "kind": kind, "explained": explained, "magnitude": 0.01, "interval": [0.005, 0.015],
                "theta": [0.01], "attenuation": 1.0, "residual_attenuation": 1.0, "held_gain": gain,
                "held_z": None if gain is None else 5.0, "confirmed": confirmed}
    c = as_config({})
    assert c.joint_under_noise_min_gain == 0.1
    big = [eff("mount_vibration", "noise", 0.9), eff("boresight", "geometric", 0.67, 0.27, True),
           eff("ins_clock_drift", "geometric", 0.66, 0.46, True), eff("focal_error", "geometric", 0.2, 0.08)]
    assert joint_start(big, big, "mount_vibration", [], c) == "ins_clock_drift"     # the largest gain
    small = [eff("ins_noise", "noise", 0.73), eff("tangential", "geometric", 0.32, 0.022, True),
             eff("aspect", "geometric", 0.18, 0.012, True)]
    assert joint_start(small, small, "ins_noise", [], c) is None
    # a lower level alone does not start it: the fit must also explain >= min_explained alone
    low = as_config({"joint_under_noise_min_gain": 0.02})
    assert joint_start(small, small, "ins_noise", [], low) is None
    small[1]["explained"] = 0.6
    assert joint_start(small, small, "ins_noise", [], low) == "tangential"
    unconfirmed = [eff("ins_noise", "noise", 0.73), eff("focal_error", "geometric", 0.5, 0.3, False)]
    assert joint_start(unconfirmed, unconfirmed, "ins_noise", [], c) is None
    # named: the noise verdict, then the accepted joint model (here two steps, both passing)
    model = {"effects": ["ins_clock_drift", "boresight"], "theta": {"ins_clock_drift": [0.01], "boresight": [0.01]},
             "slices": {"ins_clock_drift": [0, 1], "boresight": [1, 2]}, "cov": [[1e-8, 0], [0, 1e-8]],
             "held_gain": 0.6, "drop_gain": {"ins_clock_drift": 0.27, "boresight": 0.46}, "correlations": {}}
    step = {"held_gain": 0.2, "held_z": 6.0, "added": "boresight", "at_bound": False}
    report = {"fit_correlations": {}, "joint": {"start": "ins_clock_drift", "steps": [step, {"added": None}],
                                                "models": [dict(model, effects=["ins_clock_drift"]), model]}}
    named, amb, _ = name_effects(report, big, big, "mount_vibration", ["mount_vibration", "ins_noise"], c)
    assert [x["name"] for x in named] == ["mount_vibration", "ins_clock_drift", "boresight"]
    assert named[0]["share_of"] == "gap" and named[1]["share_of"] == "joint held-out gain"
    assert amb == ["ins_noise"]
    # a later member at 5 % gain: accepted under a cross-fitted verdict, cut under the noise verdict
    step["held_gain"] = 0.05
    named, _, _ = name_effects(report, big, big, "mount_vibration", [], c)
    assert [x["name"] for x in named] == ["mount_vibration", "ins_clock_drift"]
    named, _, _ = name_effects(report, big[1:], big[1:], "ins_clock_drift", [], c)
    assert {x["name"] for x in named} == {"ins_clock_drift", "boresight"}
    # a report without a joint section names the start's single fit, as its share of the gap
    named, _, _ = name_effects({"fit_correlations": {}}, big, big, "mount_vibration", [], c)
    assert [x["name"] for x in named] == ["mount_vibration", "ins_clock_drift"]
    assert named[1]["share_of"] == "gap" and named[1]["explained"] == 0.66
