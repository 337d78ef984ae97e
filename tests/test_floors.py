"""Detection floors (rspose.diagnosis.floors) and the validation protocol built on them."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from rspose.diagnosis.floors import KINDS, detection_floor, step_floor, validatable
from rspose.validation import REPO_ROOT
from rspose.validation import calibration as CAL
from rspose.validation import protocol as P
from rspose.validation import reporting as R
from rspose.validation import trials as T
from rspose.diagnosis.registry import CATALOGUE


def test_step_floor_is_the_cut_with_fewest_misclassified_trials():
    m = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    det = np.array([False, False, True, False, True, True])
    # cuts between 2|3 and 4|5 both misclassify one trial; the smaller one is taken
    c, side = step_floor(m, det)
    assert side == 0 and c == pytest.approx(np.sqrt(6.0))
    # order and sign of the magnitudes do not matter
    perm = np.random.default_rng(1).permutation(6)
    assert step_floor(-m[perm], det[perm]) == (c, side)


def test_step_floor_recovers_the_50_percent_point_of_a_detection_curve():
    """30 trials drawn log-uniformly over a decade around m50, detected with probability
    logistic(ln(m / m50) / 0.15): 10 % to 90 % over m50 x [0.72, 1.39], so the cut is uncertain by
    about that much; over 200 seeded problems it is unbiased and mostly well inside it."""
    rng = np.random.default_rng(7)
    rel = []
    for _ in range(200):
        m50 = 10 ** rng.uniform(-2, 0)
        m = m50 * 10 ** rng.uniform(-0.5, 0.5, size=30)
        p = 1 / (1 + np.exp(-(np.log(m / m50)) / 0.15))
        floor, kind = detection_floor(m, rng.random(30) < p)
        assert kind == KINDS[0]
        rel.append(np.log(floor / m50))
    rel = np.array(rel)
    assert abs(rel.mean()) < 0.06
    assert np.median(np.abs(rel)) < 0.15
    assert (np.abs(rel) <= 0.35).mean() >= 0.9


def test_floor_when_every_or_no_trial_is_detected():
    m = np.array([0.02, 0.05, 0.1])
    # all detected, evidence ~ m^2: from the smallest trial, gain 4x the threshold and t 3x -> m / 2
    f, kind = detection_floor(m, [True] * 3, gain=[0.04, 0.5, 0.9], z=[9.0, 20, 40], scales_as_m2=True,
                              min_gain=0.01, z_min=3.0)
    assert kind == KINDS[1] and f == pytest.approx(0.02 * max(np.sqrt(0.25), np.sqrt(1 / 3)))
    # ... never above the smallest magnitude tried
    f, _ = detection_floor(m, [True] * 3, gain=[0.001, 0.5, 0.9], z=[9.0, 20, 40], scales_as_m2=True)
    assert f == pytest.approx(0.02)
    # all detected, no scaling law: an upper bound
    assert detection_floor(m, [True] * 3) == (0.02, KINDS[2])
    # none detected: above the largest magnitude tried
    assert detection_floor(m, [False] * 3) == (0.1, KINDS[3])
    assert validatable(0.05, 0.1) and not validatable(0.051, 0.1) and not validatable(np.nan, 1.0)


def test_protocol_puts_each_effect_on_its_first_validatable_drive(tmp_path):
    short = pd.DataFrame({"effect": ["boresight", "lever_arm", "focal_error"],
                          "detection_floor": [0.003, 0.17, 0.04], "validatable": [True, False, False]})
    long_ = pd.DataFrame({"effect": ["boresight", "lever_arm", "focal_error"],
                          "detection_floor": [0.002, 0.05, 0.03], "validatable": [True, True, False]})
    (tmp_path / "s.csv").write_text("# provenance line\n" + short.to_csv(index=False))
    long_.to_csv(tmp_path / "l.csv", index=False)
    proto = {"drives": [{"preset": "diag", "floors": str(tmp_path / "s.csv")},
                        {"preset": "diag_long", "floors": str(tmp_path / "l.csv")}]}
    plan, placement = P.protocol_plan(proto, ["boresight", "lever_arm", "focal_error"], 2, True)
    where = placement.set_index("effect").drive.to_dict()
    assert where["boresight"] == "diag" and where["lever_arm"] == "diag_long" and pd.isna(where["focal_error"])
    assert plan.count(("diag", None, None)) == 2 and plan.count(("diag_long", None, None)) == 2
    assert plan.count(("diag", "boresight", 0.003)) == 2 and plan.count(("diag_long", "lever_arm", 0.05)) == 2
    assert len(plan) == 8
    # the drawn magnitudes lie in [2 x floor, max]
    rng = np.random.default_rng(0)
    mags = [np.linalg.norm(P.draw_magnitude("lever_arm", rng, {"lever_arm": 0.05})) for _ in range(100)]
    assert min(mags) >= 0.1 and max(mags) <= P.RANGES["lever_arm"][1]
    # 'prefer' moves an effect to a drive where it is validatable, and only there
    pref = {**proto, "prefer": {"boresight": "diag_long", "lever_arm": "diag", "focal_error": "diag_long"}}
    plan, placement = P.protocol_plan(pref, ["boresight", "lever_arm", "focal_error"], 2, False)
    where = placement.set_index("effect").drive.to_dict()
    assert where["boresight"] == "diag_long" and where["lever_arm"] == "diag_long" and pd.isna(where["focal_error"])
    assert plan.count(("diag_long", "boresight", 0.002)) == 2 and len(plan) == 4
    with pytest.raises(ValueError, match="does not list: diag_xl"):
        P.protocol_plan({**proto, "prefer": {"boresight": "diag_xl"}}, ["boresight"], 1, False)


def test_published_protocol_floors_are_consistent():
    """configs/validation.yaml: every drive's floors file covers the catalogue, and an effect is marked
    validatable exactly when twice its floor is within its realistic range."""
    proto = yaml.safe_load((REPO_ROOT / "configs" / "validation.yaml").read_text())
    for d in proto["drives"]:
        fl = P.load_floors(REPO_ROOT / d["floors"]).set_index("effect")
        assert set(fl.index) == set(CATALOGUE)
        for name, row in fl.iterrows():
            if CATALOGUE[name].kind != "discrete":
                assert bool(row.validatable) == validatable(row.detection_floor, P.RANGES[name][1]), name


def test_publishing_the_floors_of_some_effects_keeps_the_other_rows(tmp_path):
    """--publish-floors DRIVE:CSV --effects E...: only E's rows are replaced; the header keeps its
    provenance and gains a line naming the new trials; an effect without trials is refused."""
    path = tmp_path / "diag.csv"
    R.publish_floors(pd.DataFrame([{"drive": "diag", "effect": "boresight", "detection_floor": 0.002,
                                     "kind": "k", "n_trials": 3, "n_detected": 3, "validation_from": 0.002,
                                     "validation_to": 0.02, "validatable": True}]), "diag", ["old_round"], path)
    new = pd.DataFrame([{"drive": "diag", "effect": "image_noise", "detection_floor": 5.6, "kind": "upper bound",
                         "n_trials": 8, "n_detected": 8, "validation_from": 4.0, "validation_to": 30.0,
                         "validatable": True}])
    R.publish_floors(new, "diag", ["new_round"], path, ["image_noise"])
    text = path.read_text()
    assert "old_round" in text and "image_noise: re-measured on 8 trials of new_round" in text
    fl = P.load_floors(path).set_index("effect")
    assert set(fl.index) == set(CATALOGUE)
    assert fl.loc["boresight", "detection_floor"] == 0.002 and fl.loc["image_noise", "detection_floor"] == 5.6
    assert bool(fl.loc["image_noise", "validatable"]) and fl.loc["lever_arm", "kind"] == "not measured"
    with pytest.raises(ValueError, match="focal_error"):
        R.publish_floors(new, "diag", ["new_round"], path, ["focal_error"])


def test_protocol_dry_run_prints_the_plan_and_writes_nothing(tmp_path, validate_diagnosis, capsys):
    out = tmp_path / "out"
    root = REPO_ROOT
    assert validate_diagnosis.main(["--protocol", str(root / "configs" / "validation.yaml"), "--trials", "1",
                                    "--seed", "5", "--dry-run", "--out", str(out),
                                    "--work", str(tmp_path / "work")]) == 0
    printed = capsys.readouterr().out
    assert "seed   5000  drive" in printed and "lever_arm" in printed
    assert not out.exists()


def test_ins_noise_response_script_needs_saved_ins_noise_trials(tmp_path):
    """``scripts/ins_noise_response.py`` answers --help, and refuses runs that hold no INS-noise trial."""
    import subprocess
    import sys

    script = Path(__file__).resolve().parents[1] / "scripts" / "ins_noise_response.py"
    r = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "OUT:WORK" in r.stdout
    (tmp_path / "out" / "reports").mkdir(parents=True)
    r = subprocess.run([sys.executable, str(script), f"{tmp_path / 'out'}:{tmp_path / 'work'}"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "no saved ins_noise trials" in r.stderr


def test_saved_trials_of_one_truth_count_each_dataset_once(tmp_path):
    """Two runs listing the same rendered dataset give it once; other truths are left out; None
    selects the controls."""
    import json

    work = tmp_path / "work"
    for seed, truth in ((1, "ins_noise"), (2, "boresight"), (3, None)):
        (work / T.trial_tag(seed, truth)).mkdir(parents=True)
        (work / T.trial_tag(seed, truth) / "dataset.yaml").write_text("{}")
    for run in ("a", "b"):
        rep = tmp_path / run / "reports"
        rep.mkdir(parents=True)
        for seed, truth in ((1, "ins_noise"), (2, "boresight"), (3, None)):
            (rep / f"trial-{seed}-{truth or 'control'}.json").write_text(json.dumps({"seed": seed, "truth": truth}))
    pairs = [f"{tmp_path / r}:{work}" for r in ("a", "b")]
    ins = T.saved_trials_of(pairs, "ins_noise")
    assert len(ins) == 1 and ins[0][1]["seed"] == 1 and ins[0][0].parent.parent.name == "a"
    assert [t["seed"] for _, t, _ in T.saved_trials_of(pairs, None)] == [3]
    assert T.saved_trials_of(pairs, "lever_arm") == []


def test_calibrate_intervals_measures_the_residual_attenuation_of_saved_trials(tmp_path, capsys,
                                                                              calibrate_intervals):
    """Nine saved boresight trials whose fits are 10 % low with +-1 % statistical intervals: the script
    finds the factor 0.9 (a geometric mean), the factors make all nine intervals cover the truth where
    none did, and an effect with too few trials gets no factor."""
    import json

    mod = calibrate_intervals
    rep = tmp_path / "run" / "reports"
    rep.mkdir(parents=True)
    rng = np.random.default_rng(2)
    for k, truth in enumerate(rng.uniform(0.005, 0.02, 9)):
        fit = 0.9 * truth * (1 + 0.002 * (k - 4))
        e = {"name": "boresight", "kind": "geometric", "magnitude": fit, "interval": [0.99 * fit, 1.01 * fit],
             "interval_stat": [0.99 * fit, 1.01 * fit], "significant": True, "identifiable": True,
             "significant_stat": True, "identifiable_stat": True}
        (rep / f"trial-{k:05d}-boresight.json").write_text(json.dumps(
            {"truth": "boresight", "value": [0.0, 0.0, truth], "seed": k, "report": {"effects": [e]}}))
    e = {"name": "focal_error", "kind": "geometric", "magnitude": 0.02, "interval": [0.019, 0.021],
         "significant": True, "identifiable": True}
    (rep / "trial-00100-focal_error.json").write_text(json.dumps(
        {"truth": "focal_error", "value": 0.023, "seed": 100, "report": {"effects": [e]}}))
    (rep / "trial-00101-control.json").write_text(json.dumps({"truth": None, "value": None, "seed": 101,
                                                              "report": {"effects": []}}))
    assert mod.main(["--calibration", str(tmp_path / "run"), "--grid", "0"]) == 0
    out = capsys.readouterr().out
    assert '"boresight": 0.9' in out and "focal_error" in out and "too few trials, not used" in out
    assert "no factors: cal 0/10" in out and "factors: cal 9/10" in out
    with pytest.raises(SystemExit, match="no saved trial reports"):
        mod.main(["--calibration", str(tmp_path / "empty")])


def test_calibrate_intervals_reads_a_published_rounds_table_and_noise_kinds(tmp_path, capsys, calibrate_intervals):
    """A round kept as ``trials.csv`` only: its uncalibrated fits and statistical intervals are read,
    signed truths compared signed (a negative readout error inside its negative interval is covered),
    rows without an uncalibrated fit skipped; ``--kinds noise`` calibrates the noise effects alone."""
    import pandas as pd

    mod = calibrate_intervals
    rows = []
    for k in range(9):
        truth = 0.10 + 0.01 * k
        rows.append({"truth": "ins_noise", "true_magnitude": truth, "fitted_uncalibrated": 0.8 * truth,
                     "interval_stat_lo": 0.5 * truth, "interval_stat_hi": 0.95 * truth})
    rows.append({"truth": "readout_time_error", "true_magnitude": -0.12, "fitted_uncalibrated": -0.121,
                 "interval_stat_lo": -0.125, "interval_stat_hi": -0.117})
    rows.append({"truth": "boresight", "true_magnitude": 0.01, "fitted_uncalibrated": float("nan"),
                 "interval_stat_lo": float("nan"), "interval_stat_hi": float("nan")})
    rows.append({"truth": "none", "true_magnitude": float("nan"), "fitted_uncalibrated": float("nan"),
                 "interval_stat_lo": float("nan"), "interval_stat_hi": float("nan")})
    (tmp_path / "round").mkdir()
    pd.DataFrame(rows).to_csv(tmp_path / "round" / "trials.csv", index=False)
    geo = CAL.saved_trials([str(tmp_path / "round")])
    assert [t["name"] for t in geo] == ["readout_time_error"] and geo[0]["truth"] == -0.12
    assert CAL.coverage(geo, 0.0, {})[0] == 1
    noise = CAL.saved_trials([str(tmp_path / "round")], ("noise",))
    assert len(noise) == 9 and {t["name"] for t in noise} == {"ins_noise"}
    assert mod.main(["--kinds", "noise", "--calibration", str(tmp_path / "round"), "--grid", "0"]) == 0
    out = capsys.readouterr().out
    assert '"ins_noise": 0.8' in out
    # 0.8 of the truth with [0.5, 0.95] of it: no interval covers it; divided by 0.8 all do, and all are exact.
    assert "no factors: cal 0/9 (median error 0.200, within 25 % 9)" in out
    assert "factors: cal 9/9 (median error 0.000, within 25 % 9)" in out
    (tmp_path / "bad").mkdir()
    pd.DataFrame([{"truth": "ins_noise"}]).to_csv(tmp_path / "bad" / "trials.csv", index=False)
    with pytest.raises(SystemExit, match="lacks the columns"):
        CAL.saved_trials([str(tmp_path / "bad")], ("noise",))
