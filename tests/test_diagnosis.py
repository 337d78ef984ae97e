"""Sim-to-real diagnosis on render-free synthetic runs whose effect is known (and not told).

A synthetic drive with a turn, a facade scene, a map and matches
(:mod:`rspose.diagnosis.synthetic`) is regenerated through a world with one
effect of the catalogue; the real estimators run on it; the diagnosis must
name the effect, fit its magnitude, and shrink the gap, and call a clean run
``none``. It never sees the world it was made with.
"""

import json

import numpy as np
import pandas as pd
import pytest

from rspose.diagnosis.config import as_config
from rspose.diagnosis.decision import decide
from rspose.diagnosis.named import step_passes
from rspose.diagnosis.diagnose import diagnose_run
from rspose.diagnosis.registry import CATALOGUE
from rspose.diagnosis.report import write_json, write_pdf
from rspose.diagnosis.synthetic import make_synthetic_run
from rspose.diagnosis.twin import ins_world
from rspose.diagnosis.twin_run import synthesize_run
from rspose.geometry import so3_log
from rspose.validation import protocol as P

NOISE = 0.23
CFG = {"nominal_noise_px": NOISE, "nominal_noise_dof": float("inf"), "n_twin_seeds": 3}  # the synthetic runs are Gaussian


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return make_synthetic_run(tmp_path_factory.mktemp("synth"), seed=1, noise_px=NOISE)


def _diagnose(base, effect=None, theta=None, seed=3):
    world = ins_world(base.dataset, NOISE)
    if effect:
        world = CATALOGUE[effect].apply(world, np.asarray(theta, float), base.dataset, np.random.default_rng(5))
    run = synthesize_run(base, world, seed=seed)
    return diagnose_run(run, CFG)


def test_control_is_none(base, tmp_path):
    d = _diagnose(base)
    r = d.report
    assert r["verdict"] == "none", r["verdict"]
    assert r["named"] == [] and r["joint"] is None
    assert r["where"] == "none"
    assert not r["gap"]["errors_real"] and not r["gap"]["consistency_real"]
    # The JSON has the pinned keys and the PDF is written.
    js = json.loads(write_json(r, tmp_path / "diagnosis.json").read_text())
    for key in ("dataset", "verdict", "where", "ambiguous", "effects", "stages"):
        assert key in js
    assert {"name", "magnitude", "interval", "explained", "gap_before", "gap_after"} <= set(js["effects"][0])
    assert {"stage", "real", "twin", "gap"} <= set(js["stages"][0])
    assert write_pdf(d, tmp_path / "diagnosis.pdf").stat().st_size > 10_000


@pytest.mark.parametrize("effect,theta", [("lens_distortion", [0.05]),
                                          pytest.param("readout_time_error", [0.15], marks=pytest.mark.heavy)])
def test_effect_is_named_fitted_and_explains_the_gap(base, effect, theta, tmp_path, validate_diagnosis):
    r = _diagnose(base, effect, theta).report
    assert r["verdict"] == effect, (r["verdict"], [(e["name"], e["explained"]) for e in r["effects"][:3]])
    e = next(e for e in r["effects"] if e["name"] == effect)
    # One effect: the joint model names it alone (no spurious second), with its own fit.
    assert [x["name"] for x in r["named"]] == [effect], r["named"]
    assert r["named"][0]["magnitude"] == e["magnitude"] and r["named"][0]["explained"] == 1.0
    assert r["joint"]["steps"] and not step_passes(r["joint"]["steps"][-1], as_config(CFG))
    assert abs(e["magnitude"] - theta[0]) <= 0.25 * theta[0]
    assert e["interval"][0] <= theta[0] * 1.05 and e["interval"][1] >= theta[0] * 0.95
    assert e["gap_after"] <= 0.5 * e["gap_before"]
    # The perfect-twin gap (twin runs of other seeds against each other) lies under the gap before,
    # and the validation scores the shrink against the ceiling it sets.
    assert 0.0 < r["gap"]["perfect_twin"] < e["gap_before"]
    assert r["where"] != "none"
    if e["kind"] == "geometric":
        # Confirmed on the held-out frames: their robust cost drops clearly.
        assert e["confirmed"] and e["held_gain"] >= 0.05 and e["held_z"] >= 3.0
    # Corrected in the estimator (the verdict re-run on the real observations): the held-out real
    # errors fall, the camera centre's to well under that of the model as declared.
    c = r["correction"]
    assert c["effect"] == effect and c["after"]["n_localised"] == c["before"]["n_localised"] > 0
    assert c["after"]["dt_m"] < 0.6 * c["before"]["dt_m"] and c["after"]["dtheta_rad"] < c["before"]["dtheta_rad"]
    from rspose.diagnosis.report import verdict_text
    assert f"from {100 * c['before']['dt_m']:.2f} to {100 * c['after']['dt_m']:.2f} cm" in verdict_text(r)
    # The verdict is a pure function of the saved measurements: the same config re-decides the
    # same way; a reporting floor above the fitted magnitude removes the effect from the verdict.
    saved = json.loads(json.dumps(r, default=float))
    assert decide(saved, CFG)["verdict"] == effect
    floor = {**CFG, "min_magnitude": {effect: 2 * theta[0]}}
    assert decide(json.loads(json.dumps(r, default=float)), floor)["verdict"] != effect
    # The validation re-scores saved trial reports (scripts/validate_diagnosis.py --rescore).
    saved_dir = tmp_path / "saved" / "reports"
    saved_dir.mkdir(parents=True)
    (saved_dir / "trial-00000.json").write_text(json.dumps({"truth": effect, "value": theta[0], "seed": 0,
                                                            "report": saved}, default=float))
    vd = validate_diagnosis
    with pytest.raises(SystemExit):   # no --out: it would overwrite the published round
        vd.main(["--rescore", str(tmp_path / "saved")])
    assert vd.main(["--rescore", str(tmp_path / "saved"), "--out", str(tmp_path / "out")]) == 0
    trials = pd.read_csv(tmp_path / "out" / "trials.csv")
    assert list(trials.truth) == [effect] and trials.top1.all()
    assert trials.corrected_reduction_dt_m.iloc[0] == pytest.approx(1 - c["after"]["dt_m"] / c["before"]["dt_m"])
    assert trials.shrink_ceiling.iloc[0] == pytest.approx(1 - r["gap"]["perfect_twin"] / r["gap"]["before"])
    summary = pd.read_csv(tmp_path / "out" / "summary.csv")
    assert summary.n_corrected_reduction_dt_m.iloc[0] == 1 and summary.median_corrected_reduction_dt_m.iloc[0] > 0.4
    for f in ("confusion.csv", "summary.csv", "per_effect.csv", "detection_floors.csv"):
        assert (tmp_path / "out" / f).stat().st_size > 0


@pytest.mark.heavy
def test_quick_validation_runs_end_to_end(tmp_path, validate_diagnosis):
    """`make validate-diagnosis-quick` in small: a control and one effect, render-free."""
    vd = validate_diagnosis
    assert vd.main(["--mode", "synthetic", "--quick", "--effects", "lens_distortion", "--out", str(tmp_path)]) == 0
    trials = pd.read_csv(tmp_path / "trials.csv")
    assert sorted(trials.truth) == ["lens_distortion", "none"]
    assert trials.set_index("truth").loc["none", "verdict"] == "none"
    assert trials.set_index("truth").loc["lens_distortion", "top1"]
    assert (tmp_path / "confusion.pdf").stat().st_size > 0


@pytest.mark.heavy
def test_time_offset_and_readout_trade_off(base):
    r = _diagnose(base, "ins_time_offset", [0.02]).report
    assert r["verdict"] == "ins_time_offset" or "ins_time_offset" in r["ambiguous"]
    e = next(e for e in r["effects"] if e["name"] == "ins_time_offset")
    assert abs(e["magnitude"] - 0.02) <= 0.005
    # The two trade off in this data: their fits move the residuals alike (reported correlation),
    # and the readout fit alone also lowers the held-out cost.
    assert r["fit_correlations"]["ins_time_offset"]["readout_time_error"] >= 0.7
    ro = next(e for e in r["effects"] if e["name"] == "readout_time_error")
    assert ro["held_gain"] > 0.1


def test_validation_draws_from_twice_the_detection_floor():
    rng = np.random.default_rng(0)
    lo, hi = P.RANGES["lens_distortion"]
    plain = [P.draw_magnitude("lens_distortion", rng) for _ in range(200)]
    floored = [P.draw_magnitude("lens_distortion", rng, {"lens_distortion": 0.05}) for _ in range(200)]
    assert min(plain) >= lo and max(plain) <= hi and min(plain) < 0.1
    assert min(floored) >= 0.1 and max(floored) <= hi


def test_bootstrap_removes_the_fit_attenuation(base):
    """The consistency fit is attenuated (the re-triangulated map absorbs part of an effect); a
    parametric bootstrap at the fitted value measures the attenuation and removes it, and the
    widened interval covers the truth."""
    from rspose.diagnosis.bias import bootstrap_correct
    from rspose.diagnosis.fitters.geometric import ConsistencyProblem, fit_geometric

    k1 = 0.08
    eff = CATALOGUE["lens_distortion"]
    ds = base.dataset
    world = eff.apply(ins_world(ds, NOISE), np.array([k1]), ds, np.random.default_rng(5))
    run = synthesize_run(base, world, seed=4)
    frames = run.query_ids[0::2]
    raw = fit_geometric(ConsistencyProblem(run, frames), eff, ins_world(ds, NOISE), ds, 1.0)
    fixed = bootstrap_correct(raw, run, eff, ins_world(ds, NOISE), frames, 1.0, replicates=2)
    assert raw.magnitude < k1, "the raw fit is attenuated"
    assert 0.8 < fixed.attenuation < 1.0
    assert abs(fixed.magnitude - k1) < 0.5 * abs(raw.magnitude - k1)
    assert fixed.interval[0] <= k1 <= fixed.interval[1]
    assert fixed.interval[1] - fixed.interval[0] >= raw.interval[1] - raw.interval[0]



@pytest.mark.heavy
def test_bootstrap_corrects_a_vector_fit_along_its_direction(base):
    """A boresight fit is attenuated too; the bootstrap measures the attenuation by projecting the
    refits on the fitted direction (not by their norms, which noise biases up) and scales the whole
    vector: same direction, norm closer to the truth, interval covering it."""
    from rspose.diagnosis.bias import bootstrap_correct
    from rspose.diagnosis.fitters.geometric import ConsistencyProblem, fit_geometric

    eff = CATALOGUE["boresight"]
    ds = base.dataset
    truth = 0.012 * np.array([0.36, -0.48, 0.8])
    run = synthesize_run(base, eff.apply(ins_world(ds, NOISE), truth, ds, np.random.default_rng(5)), seed=4)
    frames = run.query_ids[0::2]
    raw = fit_geometric(ConsistencyProblem(run, frames), eff, ins_world(ds, NOISE), ds, 1.0)
    fixed = bootstrap_correct(raw, run, eff, ins_world(ds, NOISE), frames, 1.0, replicates=2)
    m = np.linalg.norm(truth)
    assert raw.magnitude < m, "the raw fit is attenuated"
    assert 0.75 <= fixed.attenuation < 1.0
    assert fixed.theta == pytest.approx(raw.theta / fixed.attenuation)
    assert fixed.magnitude == pytest.approx(np.linalg.norm(fixed.theta))
    assert abs(fixed.magnitude - m) < 0.5 * abs(raw.magnitude - m)
    assert fixed.interval[0] <= m <= fixed.interval[1]


def test_twin_keypoint_noise_is_heavy_tailed_with_the_requested_rms():
    """Student-t keypoint noise: the requested per-axis RMS, a smaller median radius than a
    Gaussian of the same RMS (what clean SIFT keypoints show), Gaussian for dof = inf."""
    from rspose.diagnosis.twin_noise import keypoint_noise

    rng = np.random.default_rng(0)
    g = keypoint_noise(rng, 200_000, 0.23)
    t = keypoint_noise(rng, 200_000, 0.23, dof=5.0)
    for x in (g, t):
        assert abs(np.sqrt(np.mean(x**2)) - 0.23) < 0.01
    med_g, med_t = np.median(np.linalg.norm(g, axis=1)), np.median(np.linalg.norm(t, axis=1))
    assert abs(med_g - 0.23 * np.sqrt(2 * np.log(2))) < 0.003          # Rayleigh median
    # Bivariate t(5): median radius^2 = rms^2 (nu - 2) / nu * 2 * median F(2, nu).
    f_med = 5 / 2 * (2 ** (2 / 5) - 1)
    assert abs(med_t - 0.23 * np.sqrt(3 / 5 * 2 * f_med)) < 0.003
    assert med_t < 0.9 * med_g
    with pytest.raises(ValueError):
        keypoint_noise(rng, 10, 0.23, dof=2.0)


def test_twin_keypoint_noise_grows_with_the_keypoint_scale(tmp_path):
    """Scale law: RMS noise_px * (max(scale, ref) / ref)^beta per keypoint, through the twin's
    projection; beta = 0 or unknown scales leave the noise as it was (same random stream)."""
    from rspose.diagnosis.motion import project_exact
    from rspose.diagnosis.twin import nominal_world
    from rspose.diagnosis.twin_noise import keypoint_noise_factor, noisy_projection
    from rspose.diagnosis.synthetic import make_synthetic_run

    run = make_synthetic_run(tmp_path / "ds", seed=3)
    world = nominal_world(run.dataset, 0.2)
    f = run.query_ids[0]
    X = run.xyz[:4000 if len(run.xyz) > 4000 else len(run.xyz)]
    n = len(X)
    scale = np.where(np.arange(n) % 2 == 0, 0.8, 4.0)          # half below ref (factor 1), half 2x ref
    law = world.with_changes(noise_scale_ref_px=2.0, noise_scale_exponent=0.5)
    fac = keypoint_noise_factor(law, scale, n)[:, 0]
    assert fac[0] == 1.0 and fac[1] == pytest.approx(np.sqrt(2.0), rel=1e-12)
    assert np.all(keypoint_noise_factor(world, scale, n) == 1.0)
    assert np.all(keypoint_noise_factor(law, None, n) == 1.0)
    exact, _ = project_exact(world.true_camera, world.true_motion[f], X)
    rng = lambda: np.random.default_rng(5)  # noqa: E731
    e_law = noisy_projection(law, world.true_motion[f], X, rng(), scale) - exact
    e_nom = noisy_projection(world, world.true_motion[f], X, rng(), scale) - exact
    assert np.allclose(e_law[0::2], e_nom[0::2], atol=1e-9)                  # factor 1: the same draws
    assert np.allclose(e_law[1::2], np.sqrt(2.0) * e_nom[1::2], atol=1e-9)   # factor sqrt(2)
    assert np.allclose(noisy_projection(law, world.true_motion[f], X, rng(), None) - exact, e_nom, atol=1e-9)
    rms = np.sqrt(np.mean(e_nom**2))
    assert abs(rms - 0.2) < 0.02


def test_twin_track_share_repeats_part_of_the_noise_in_every_view(tmp_path):
    """noise = sqrt(1 - c) e_obs + sqrt(c) b_point: the same RMS, and two observations of one point
    correlated by c; c = 0 draws no track errors and leaves the noise as it was."""
    from rspose.diagnosis.motion import project_exact
    from rspose.diagnosis.synthetic import make_synthetic_run
    from rspose.diagnosis.twin import nominal_world
    from rspose.diagnosis.twin_noise import noisy_projection, track_offsets

    run = make_synthetic_run(tmp_path / "ds", seed=4)
    world = nominal_world(run.dataset, 0.2)
    assert track_offsets(world, 10, 0) is None
    shared_world = world.with_changes(noise_track_share=0.6)
    b = track_offsets(shared_world, len(run.xyz), 7)
    assert b.shape == (len(run.xyz), 2) and np.array_equal(b, track_offsets(shared_world, len(run.xyz), 7))
    f0, f1 = run.query_ids[:2]
    X = run.xyz
    e = []
    for f, seed in ((f0, 1), (f1, 2)):
        m = world.true_motion[f]
        exact, _ = project_exact(world.true_camera, m, X)
        e.append(noisy_projection(shared_world, m, X, np.random.default_rng(seed), shared=b) - exact)
        plain = noisy_projection(world, m, X, np.random.default_rng(seed)) - exact
        assert np.allclose(noisy_projection(world, m, X, np.random.default_rng(seed), shared=b) - exact, plain,
                           atol=1e-9)
    ok = np.isfinite(e[0]).all(axis=1) & np.isfinite(e[1]).all(axis=1)
    a, c = e[0][ok].ravel(), e[1][ok].ravel()
    assert abs(np.sqrt(np.mean(a**2)) - 0.2) < 0.03
    assert abs(np.corrcoef(a, c)[0, 1] - 0.6) < 0.1


def test_twin_unstable_features_spoil_every_view_of_their_tracks(tmp_path):
    """A share c of the tracks are unstable: every observation of them (map and query views) gets
    the wide Gaussian error instead of the core noise; the other tracks keep the same draws; the
    nominal twin world takes the share, its width and the core noise from the diagnosis config."""
    from rspose.diagnosis.motion import project_exact
    from rspose.diagnosis.synthetic import make_synthetic_run
    from rspose.diagnosis.twin import nominal_twin_world, nominal_world
    from rspose.diagnosis.twin_noise import noisy_projection, unstable_tracks

    run = make_synthetic_run(tmp_path / "ds", seed=6)
    world = nominal_world(run.dataset, 0.2)
    assert unstable_tracks(world, 10, 0) is None
    w = world.with_changes(noise_contamination=0.1, noise_contamination_px=1.5)
    u = unstable_tracks(w, 20_000, 4)
    assert abs(u.mean() - 0.1) < 0.01 and np.array_equal(u, unstable_tracks(w, 20_000, 4))
    X = run.xyz
    u = unstable_tracks(w, len(X), 4)
    wide_rms = []
    for f in run.query_ids[:2]:
        m = w.true_motion[f]
        exact, _ = project_exact(w.true_camera, m, X)
        e = noisy_projection(w, m, X, np.random.default_rng(f), unstable=u) - exact
        plain = noisy_projection(world, m, X, np.random.default_rng(f)) - exact
        ok = np.isfinite(e).all(axis=1)
        assert np.allclose(e[ok & ~u], plain[ok & ~u], atol=1e-9)
        wide_rms.append(np.sqrt(np.mean(e[ok & u] ** 2)))
    assert np.allclose(wide_rms, 1.5, rtol=0.1)
    cfg = {"nominal_noise_px": 0.23, "nominal_noise_dof": 3.0, "motion_window_s": 0.1}
    nom = nominal_twin_world(run.dataset, cfg)
    assert nom.noise_px == 0.23 and nom.noise_contamination == 0.0
    nom = nominal_twin_world(run.dataset, {**cfg, "nominal_core_noise_px": 0.19, "nominal_unstable_share": 0.06,
                                           "nominal_unstable_px": 0.7})
    assert (nom.noise_px, nom.noise_dof, nom.noise_contamination, nom.noise_contamination_px) == (0.19, 3.0, 0.06, 0.7)


def test_systematic_term_widens_the_fitted_intervals_by_kind():
    """A relative systematic sd c |m| is added in quadrature to each side of a geometric or per-frame
    interval; noise intervals stay; re-applying changes nothing; significance follows the new interval."""
    from rspose.diagnosis.fitters.base import Z90
    from rspose.diagnosis.systematic import add_systematic

    def eff(name, kind, m, lo, hi):
        return {"name": name, "kind": kind, "magnitude": m, "interval": [lo, hi], "significant": True,
                "identifiable": True}

    es = [eff("focal_error", "geometric", 0.02, 0.019, 0.0205), eff("acceleration", "per_frame", 2.0, 1.9, 2.1),
          eff("image_noise", "noise", 5.0, 4.0, 6.0), eff("readout_time_error", "geometric", 0.01, 0.002, 0.018)]
    add_systematic(es, {"geometric": 0.03, "per_frame": 0.04})
    w = Z90 * 0.03 * 0.02
    assert es[0]["interval"] == pytest.approx([0.02 - np.hypot(0.001, w), 0.02 + np.hypot(0.0005, w)], rel=1e-12)
    assert es[0]["interval_stat"] == [0.019, 0.0205]
    w = Z90 * 0.04 * 2.0
    assert es[1]["interval"] == pytest.approx([2.0 - np.hypot(0.1, w), 2.0 + np.hypot(0.1, w)], rel=1e-12)
    assert es[2]["interval"] == [4.0, 6.0]
    assert es[3]["significant"]
    again = json.loads(json.dumps(es))
    assert add_systematic(again, {"geometric": 0.03, "per_frame": 0.04}) == es
    # A large systematic takes the readout interval across zero: no longer significant.
    add_systematic(es, {"geometric": 0.6})
    assert es[3]["interval"][0] < 0 and not es[3]["significant"]
    assert es[0]["significant"]
    add_systematic(es, {})
    assert es[0]["interval"] == [0.019, 0.0205] and es[3]["significant"]


def test_residual_attenuation_divides_the_magnitude_and_interval_before_the_systematic_term():
    """magnitude = magnitude_fit / r, the statistical interval likewise, then the systematic term on
    the calibrated magnitude; idempotent (re-deciding does not divide twice), r = 1 for effects
    without a factor, and a non-positive factor is refused."""
    from rspose.diagnosis.fitters.base import Z90
    from rspose.diagnosis.systematic import add_systematic

    def entry():
        return [{"name": "boresight", "kind": "geometric", "magnitude": 0.009, "interval": [0.008, 0.010],
                 "significant": True, "identifiable": True},
                {"name": "focal_error", "kind": "geometric", "magnitude": -0.02, "interval": [-0.021, -0.019],
                 "significant": True, "identifiable": True}]

    es = add_systematic(entry(), {"geometric": 0.0}, {"boresight": 0.9})
    assert es[0]["magnitude"] == pytest.approx(0.01) and es[0]["magnitude_fit"] == 0.009
    assert es[0]["interval"] == pytest.approx([0.008 / 0.9, 0.010 / 0.9])
    assert es[1]["magnitude"] == -0.02 and es[1]["residual_attenuation"] == 1.0
    again = add_systematic(es, {"geometric": 0.0}, {"boresight": 0.9})
    assert again[0]["magnitude"] == pytest.approx(0.01)
    wide = add_systematic(entry(), {"geometric": 0.05}, {"boresight": 0.9})[0]
    half = np.hypot(0.001 / 0.9, Z90 * 0.05 * 0.01)
    assert wide["interval"] == pytest.approx([0.01 - half, 0.01 + half])
    # Re-deciding without factors restores the fit's own magnitude.
    assert add_systematic(es, {"geometric": 0.0})[0]["magnitude"] == 0.009
    with pytest.raises(ValueError, match="residual attenuation"):
        add_systematic(entry(), {}, {"boresight": 0.0})


def test_where_oracle_names_the_first_stage_a_known_effect_reaches(base):
    """The oracle runs the twin with the true effect and the nominal twin with the same random
    numbers: with a zero effect the two runs are identical (no stage, z = 0 everywhere); a 30 ms
    INS time offset shows at the ground truth at least, and the oracle's stage is the first one whose
    z reaches the threshold."""
    from rspose.diagnosis.oracle import where_oracle
    from rspose.diagnosis.stats import STAGES

    zero = where_oracle(base, "ins_time_offset", [0.0], CFG)
    assert zero["where"] is None and max(zero["z_worse"].values()) == 0.0
    hit = where_oracle(base, "ins_time_offset", [0.03], CFG)
    order = [s for s, _ in STAGES]
    assert hit["z_worse"]["ground_truth"] >= 3.0
    assert hit["where"] == next(s for s in order if hit["z_worse"][s] >= 3.0)


def test_clipped_sigma_3d_is_the_gaussian_sigma_and_drops_badly_localised_frames():
    """sigma^2 = mean(|d|^2) / 3 over the frames with |d|^2 <= 9 median(|d|^2): for isotropic Gaussian
    deviations it is the mean-of-squares estimate (unbiased, its spread 0.408 / sqrt(n)), while one
    frame localised 20 sigma off in six, which multiplies the plain mean of squares several times,
    is dropped."""
    from rspose.diagnosis.fitters.noise import clipped_sigma_3d

    rng = np.random.default_rng(5)
    ests = [clipped_sigma_3d(np.sum((0.07 * rng.standard_normal((400, 3))) ** 2, axis=1)) for _ in range(50)]
    assert np.mean(ests) == pytest.approx(0.07, rel=0.01)
    assert np.std(ests) / 0.07 == pytest.approx(0.408 / np.sqrt(400), rel=0.3)
    d2 = np.sum((0.07 * rng.standard_normal((6, 3))) ** 2, axis=1)
    assert clipped_sigma_3d(d2) == pytest.approx(np.sqrt(np.mean(d2) / 3), rel=1e-12)  # nothing to drop
    bad = d2.copy()
    bad[0] = 3 * (20 * 0.07) ** 2
    assert clipped_sigma_3d(bad) == pytest.approx(np.sqrt(np.mean(d2[1:]) / 3), rel=1e-12)
    assert np.sqrt(np.mean(bad) / 3) > 4 * np.sqrt(np.mean(d2) / 3)
    assert clipped_sigma_3d(np.array([np.nan, np.inf])) == 0.0


def test_ins_noise_bootstrap_undoes_the_map_absorbing_the_gps_ins_error(base):
    """The map is triangulated with the same noisy GPS/INS poses, so the localised centres follow part
    of the error and the raw scatter fit is low; the bootstrap (each replicate with its own error
    realisation) measures the response of the fit to sigma and inverts it at the raw fit. The estimator is noisy (six fit frames
    over 5.5 s against a 2 s correlation), so the test is over six seeded realisations: the corrected
    fits are unbiased on average where the raw ones are far too low, and their intervals cover sigma."""
    from rspose.diagnosis.bias import bootstrap_ins_noise
    from rspose.diagnosis.fitters.noise import centre_errors, clipped_sigma_3d, fit_ins_noise

    eff = CATALOGUE["ins_noise"]
    ds = base.dataset
    clean = synthesize_run(base, ins_world(ds, NOISE), seed=4)
    frames = clean.query_ids[0::2]
    scatter = clipped_sigma_3d(np.sum(centre_errors(clean, frames) ** 2, axis=1))   # the fit's statistic
    raw_log, fixed_log, covered, atts = [], [], 0, []
    for sigma in (0.05, 0.1):
        for k in range(3):
            world = eff.apply(ins_world(ds, NOISE), np.array([sigma]), ds, np.random.default_rng(11 + k))
            run = synthesize_run(base, world, seed=4)
            raw = fit_ins_noise(run, frames, scatter)
            fixed = bootstrap_ins_noise(raw, run, eff, ins_world(ds, NOISE), frames, scatter, replicates=8)
            raw_log.append(np.log(raw.magnitude / sigma))
            fixed_log.append(np.log(fixed.magnitude / sigma))
            covered += fixed.interval[0] <= sigma <= fixed.interval[1]
            atts.append(fixed.attenuation)
            if raw.significant():   # presence is tested on the raw statistic, not the corrected interval
                assert fixed.significant() and fixed.detection_interval == raw.interval
    # The raw fits are 25-66 % low (mean log ratio -0.57). One realisation of six fit frames scatters
    # by about 30 %, so the test is on the bias over the six: the correction removes most of it.
    assert np.mean(raw_log) < -0.3, raw_log
    assert abs(np.mean(fixed_log)) < 0.5 * abs(np.mean(raw_log)), (raw_log, fixed_log)
    assert covered >= 4, covered
    assert min(atts) < 0.8 and max(atts) <= 1.25
    # Too few replicates to measure a spread: left alone.
    assert bootstrap_ins_noise(raw, run, eff, ins_world(ds, NOISE), frames, scatter, replicates=1) is raw


def test_image_noise_fit_inverts_the_detector_response(base):
    """The twin adds ``f(g) = k (g/10)^p`` px of Gaussian keypoint noise; the fit reads g back from the
    ratio of per-frame RMS residuals (real over nominal twin), within its interval; a clean run fits
    (near) zero. Three realisations, each with its own twin."""
    from rspose.diagnosis.effects import image_noise_grey, image_noise_px
    from rspose.diagnosis.fitters.noise import fit_image_noise
    from rspose.diagnosis.stats import residual_rms

    assert image_noise_grey(image_noise_px(17.0)) == pytest.approx(17.0, rel=1e-12)
    assert image_noise_px(10.0) == pytest.approx(0.305) and image_noise_px(0.0) == 0.0
    g_true = 15.0
    world = ins_world(base.dataset, NOISE)
    noisy = CATALOGUE["image_noise"].apply(world, np.array([g_true]), base.dataset, np.random.default_rng(0))
    assert noisy.extra_noise_px == pytest.approx(image_noise_px(g_true)) and noisy.noise_px == NOISE
    frames = sorted(base.queries)
    covered, fits, clean = 0, [], []
    for seed in (3, 4, 5):
        twin = synthesize_run(base, world, seed=100 + seed)
        twin_rms = np.array([residual_rms(twin, f, "rs_refined") for f in frames])
        fit = fit_image_noise(synthesize_run(base, noisy, seed=seed), frames, twin_rms, NOISE)
        fits.append(fit.magnitude)
        covered += fit.interval[0] <= g_true <= fit.interval[1]
        clean.append(fit_image_noise(synthesize_run(base, world, seed=seed), frames, twin_rms, NOISE).magnitude)
    assert abs(np.median(fits) / g_true - 1.0) < 0.25, fits
    assert covered >= 2, fits
    assert max(clean) < 0.3 * g_true, clean


def test_twin_blur_noise_follows_the_law_along_and_across_the_image_motion(base):
    """The motion_blur twin adds ``k_b max(L - L_0, 0)`` px along the image motion and r_b times that
    across it, L = |image velocity| x exposure; a world without blur adds nothing."""
    from rspose.diagnosis.blur import blur_noise_px
    from rspose.diagnosis.motion import project_exact
    from rspose.diagnosis.twin_noise import noisy_projection

    tau, k, L0, r = 0.06, 0.056, 0.84, 0.49
    world = ins_world(base.dataset, 0.0)
    world.params.update({"blur_noise_slope": k, "blur_noise_onset_px": L0, "blur_across_ratio": r})
    blurred = CATALOGUE["motion_blur"].apply(world, np.array([tau]), base.dataset, np.random.default_rng(0))
    assert (blurred.blur_s, blurred.blur_slope, blurred.blur_onset_px, blurred.blur_across_ratio) == (tau, k, L0, r)
    along, across = [], []
    for f in sorted(base.queries):
        motion = world.true_motion[f]
        X = base.xyz[base.queries[f].point]
        xy, _ = project_exact(world.true_camera, motion, X)
        xy2, _ = project_exact(world.true_camera, motion.shifted(time_shift=motion.time_shift + 1e-3), X)
        flow = (xy2 - xy) / 1e-3
        sigma = blur_noise_px(np.linalg.norm(flow, axis=1) * tau, k, L0)
        assert np.allclose(noisy_projection(world, motion, X, np.random.default_rng(f)), xy, atol=1e-9)
        d = noisy_projection(blurred, motion, X, np.random.default_rng(f)) - xy
        u = flow / np.maximum(np.linalg.norm(flow, axis=1, keepdims=True), 1e-12)
        ok = sigma > 0.05
        assert np.allclose(d[~ok & (sigma == 0)], 0.0, atol=1e-9)
        along.append(np.einsum("ni,ni->n", d, u)[ok] / sigma[ok])
        across.append((u[:, 0] * d[:, 1] - u[:, 1] * d[:, 0])[ok] / sigma[ok])
    along, across = np.concatenate(along), np.concatenate(across)
    assert len(along) > 2000
    assert np.std(along) == pytest.approx(1.0, abs=0.05) and np.std(across) == pytest.approx(r, abs=0.03)


def test_motion_blur_fit_is_calibrated_by_the_twin(base):
    """The fit reads the exposure back from the real residuals' excess along the image motion, matched
    to twin runs with the blur law: within 25 % and inside its interval on two realisations (the
    synthetic drive moves slowly in the image, so the exposure is long); a clean run fits well under
    it; without a twin to calibrate against it says so."""
    from rspose.diagnosis.fitting import blur_twin
    from rspose.diagnosis.fitters.motion_blur import fit_motion_blur

    tau = 0.08
    world = ins_world(base.dataset, NOISE)
    blur = CATALOGUE["motion_blur"]
    twin = blur_twin(base, world, None)   # what diagnose_run hands the fit
    frames = sorted(base.queries)
    blurred = blur.apply(world, np.array([tau]), base.dataset, np.random.default_rng(0))
    for seed in (3, 4):
        fit = fit_motion_blur(synthesize_run(base, blurred, seed=seed), frames, twin)
        assert abs(fit.magnitude / tau - 1.0) < 0.25 and not fit.at_bound, fit
        assert fit.interval[0] <= tau <= fit.interval[1], fit
        clean = fit_motion_blur(synthesize_run(base, world, seed=seed), frames, twin)
        assert clean.magnitude < 0.5 * tau, clean
    assert "no twin" in fit_motion_blur(base, frames).note


def test_detector_noise_response_grows_with_the_sensor_noise(tmp_path):
    """The detector-only measurement (rspose.validation.measurements.detector_noise) on one rendered
    frame: the keypoint excess noise is 0 at level 0 and grows with the grey level; a law fitted to
    exact points is recovered; its CLI writes the same table with the fitted law beside it."""
    from conftest import load_script

    from rspose.validation.measurements import detector_noise as dn

    g = np.array([0.0, 5.0, 10.0, 20.0])
    k, p = dn.fit_power_law(g, 0.3 * (g / 10.0) ** 0.4)
    assert (k, p) == (pytest.approx(0.3), pytest.approx(0.4))
    pts = pd.DataFrame({"grey": g, "excess_px": 0.3 * (g / 10.0) ** 0.4})
    assert dn.calibration_log_sd(pts, k, p) == pytest.approx(0.0, abs=1e-9)
    per = dn.detector_response("diag", 7, [2], [0.0, 8.0, 30.0], realisations=2, radius=2.0)
    assert list(per.grey) == [0.0, 8.0, 30.0] and per.excess_px.iloc[0] == 0.0
    assert 0.05 < per.excess_px.iloc[1] < per.excess_px.iloc[2] < 1.0
    assert per.n_keypoints.is_monotonic_decreasing
    out = tmp_path / "response.csv"
    assert load_script("measure_detector_noise").main(["--frames", "2", "--levels", "0", "8", "30",
                                                       "--csv", str(out)]) == 0
    written = pd.read_csv(out)
    pd.testing.assert_frame_equal(written.drop(columns="power_law_px"), per)
    k, p = dn.fit_power_law(per.grey.to_numpy(float), per.excess_px.to_numpy(float))
    np.testing.assert_allclose(written.power_law_px, k * (per.grey / 10.0) ** p)


@pytest.mark.heavy
def test_detector_noise_response_through_the_pipeline(tmp_path):
    """--through-pipeline renders the tiny drive clean and with 12 and 30 grey levels of extra noise,
    runs the pipeline and reads the real/twin residual ratio: about 1 on the clean render (the twin's
    nominal noise was calibrated on clean renders), clearly above 1 with the noise, and an excess
    keypoint noise of a few tenths of a pixel that grows with the level (0.33 and 0.46 px by the
    law in use)."""
    from conftest import load_script

    mdn = load_script("measure_detector_noise")
    out = tmp_path / "response.csv"
    assert mdn.main(["--through-pipeline", str(tmp_path / "work"), "--preset", "tiny", "--seeds", "7",
                     "--levels", "0", "12", "30", "--csv", str(out)]) == 0
    df = pd.read_csv(out).set_index("grey")
    assert 0.8 < df.loc[0, "rho"] < 1.25
    assert df.loc[12, "rho"] > 1.3 and 0.2 < df.loc[12, "excess_px"] < df.loc[30, "excess_px"] < 0.8
    assert (df.n_frames > 0).all()


def test_consistency_problem_subsamples_maps_with_short_tracks(base):
    """Big maps are subsampled by whole tracks; with a mean track length that is short or not an
    integer the requested number of points can exceed the map's, which must not fail."""
    from rspose.diagnosis.fitters.geometric import ConsistencyProblem

    n_obs, n_pts = len(base.obs_point), len(base.xyz)
    frames = base.query_ids[0::2]
    full = ConsistencyProblem(base, frames)
    assert len(full.map_point) == n_obs and full.n_points == n_pts
    track_length = np.bincount(base.obs_point, minlength=n_pts)
    point_of_obs = {(int(f), float(x), float(y)): int(p)
                    for f, (x, y), p in zip(base.obs_frame, base.obs_xy, base.obs_point)}
    for cap in (n_obs - 1, n_pts + 1, n_obs // 3):
        sub = ConsistencyProblem(base, frames, max_map_obs=cap)
        assert 0 < sub.n_points <= n_pts and len(sub.map_point) <= n_obs
        if cap == n_obs // 3:
            assert len(sub.map_point) < n_obs  # a real subsample
        # Whole tracks: every kept point keeps all of its observations (found back by frame and pixel).
        kept = np.bincount(sub.map_point, minlength=sub.n_points)
        for k in range(sub.n_points):
            i = int(np.flatnonzero(sub.map_point == k)[0])
            original = point_of_obs[(int(sub.map_frame[i]), float(sub.map_xy[i, 0]), float(sub.map_xy[i, 1]))]
            assert kept[k] == track_length[original]


def test_consistency_test_pools_per_frame_gains():
    from rspose.diagnosis.fitters.base import consistency_test

    c0 = np.array([10.0, 20.0, 40.0, 10.0])
    c1 = np.array([9.0, 18.0, 38.0, 9.5])
    g = (c0 - c1) / c0
    gain, t = consistency_test(c0, c1)
    assert gain == pytest.approx((c0 - c1).sum() / c0.sum())
    assert t == pytest.approx(g.mean() / (g.std(ddof=1) / 2.0))
    assert np.isnan(consistency_test(c0[:1], c1[:1])[1])


@pytest.mark.heavy
def test_held_out_evidence_is_cross_fitted_over_both_halves(base):
    """Each half's fit is tested on the other half and the frame costs of both folds are pooled:
    the held-out t of a real effect rests on every query frame, each scored by a fit that did not
    see it; with cross_fit off only the fit half's fit is tested (on the held-out half)."""
    import dataclasses

    from rspose.diagnosis.config import as_config
    from rspose.diagnosis.fitters import geometric as F
    from rspose.diagnosis.fitters.base import TwinCalibration, consistency_test
    from rspose.diagnosis.fitting import fit_all

    world = CATALOGUE["lens_distortion"].apply(ins_world(base.dataset, NOISE), np.array([0.05]), base.dataset,
                                               np.random.default_rng(5))
    run = synthesize_run(base, world, seed=3)
    q = sorted(run.queries)
    a, b = q[0::2], q[1::2]
    cfg = as_config(CFG)
    stats = TwinCalibration(np.full(len(a), NOISE * np.sqrt(2.0)), 0.0)
    eff = CATALOGUE["lens_distortion"]
    bw = ins_world(run.dataset, NOISE, float("inf"))
    pa, pb = F.ConsistencyProblem(run, a), F.ConsistencyProblem(run, b)
    fa, fb = (F.fit_geometric(p, eff, bw, run.dataset, 1.0) for p in (pa, pb))
    ca, cb = F.frame_costs(pb, eff, bw, run.dataset, fa.theta, 1.0), F.frame_costs(pa, eff, bw, run.dataset, fb.theta, 1.0)
    pooled = consistency_test(np.concatenate([ca[0], cb[0]]), np.concatenate([ca[1], cb[1]]))
    one_fold = consistency_test(*ca)

    fits = fit_all(run, a, cfg, stats, b)
    k1 = fits["lens_distortion"]
    assert (k1.held_gain, k1.held_z) == pytest.approx(pooled)
    assert k1.held_folds == pytest.approx((one_fold[1], consistency_test(*cb)[1]))
    assert min(k1.held_folds) >= 3.0 and k1.held_z >= 3.0 and k1.held_gain >= 0.01
    single = fit_all(run, a, dataclasses.replace(cfg, cross_fit=False), stats, b)["lens_distortion"]
    assert (single.held_gain, single.held_z) == pytest.approx(one_fold) and single.held_folds is None


def test_inverse_response_inverts_the_median_curve():
    """``g`` through (0, 0) and the medians of the refits, made non-decreasing, inverted exactly where
    it was evaluated, continued with its last rising segment above, capped at ``upper``."""
    from rspose.diagnosis.bias import inverse_response

    curve = {1.0: np.array([0.40, 0.45, 0.90]), 2.0: np.array([1.0, 1.1, 1.2]), 3.0: np.array([1.0, 1.05, 2.0])}
    # medians 0.45, 1.1, 1.05 -> running maximum 0.45, 1.1, 1.1
    assert inverse_response(curve, 0.45, 10.0) == pytest.approx(1.0, abs=1e-12)
    assert inverse_response(curve, 0.9, 10.0) == pytest.approx(1.0 + 0.45 / 0.65, abs=1e-12)
    assert inverse_response(curve, 0.2, 10.0) == pytest.approx(0.2 / 0.45, abs=1e-12)
    # Above the evaluated range: the last rising segment (1 -> 2) continued from sigma = 3.
    assert inverse_response(curve, 1.75, 10.0) == pytest.approx(3.0 + 0.65 / 0.65, abs=1e-12)
    assert inverse_response(curve, 100.0, 10.0) == 10.0
    assert inverse_response(curve, 0.0, 10.0) == 0.0
    flat = {1.0: np.zeros(3)}
    assert inverse_response(flat, 0.1, 7.0) == 7.0


def test_quadratic_response_recovers_its_model_and_inverts_it():
    """``g^2 = A sigma^2 + C`` through the squared medians: exact on a noise-free curve (A = 0.25,
    C = -1e-4: the keypoint scatter under the twin's), inverted exactly, 0 under sqrt(C) when C > 0, capped;
    one evaluated sigma gives the line through the origin; a falling curve falls back to the
    piecewise inverse; an unknown model name is refused."""
    from rspose.diagnosis.bias import (inverse_quadratic_response, inverse_response, quadratic_response,
                                       bootstrap_ins_noise)

    A, C = 0.25, -1e-4
    g = lambda s: np.sqrt(A * s**2 + C)
    curve = {s: np.array([0.9 * g(s), g(s), 1.3 * g(s)]) for s in (0.05, 0.08, 0.12)}
    a, c = quadratic_response(curve)
    assert a == pytest.approx(A, rel=1e-9) and c == pytest.approx(C, abs=1e-12)
    for s in (0.03, 0.1, 0.3):
        assert inverse_quadratic_response(curve, g(s), 10.0) == pytest.approx(s, rel=1e-9)
    # The refit is 0 up to sqrt(-C / A) = 0.02 (the twin's scatter is subtracted): a small fit maps there.
    assert inverse_quadratic_response(curve, 1e-6, 10.0) == pytest.approx(0.02, rel=1e-6)
    above = {s: np.array([np.sqrt(A * s**2 + 1e-4)]) for s in (0.05, 0.1)}   # C > 0: scatter of its own
    assert inverse_quadratic_response(above, 0.005, 10.0) == 0.0
    assert inverse_quadratic_response(curve, 0.0, 10.0) == 0.0
    assert inverse_quadratic_response(curve, 5.0, 0.4) == 0.4
    one = {0.1: np.array([0.04, 0.05, 0.06])}
    assert quadratic_response(one) == pytest.approx((0.25, 0.0))
    assert inverse_quadratic_response(one, 0.025, 10.0) == pytest.approx(0.05, rel=1e-12)
    falling = {0.05: np.array([0.04]), 0.1: np.array([0.02])}
    assert quadratic_response(falling) is None
    assert inverse_quadratic_response(falling, 0.03, 10.0) == inverse_response(falling, 0.03, 10.0)
    from rspose.diagnosis.fitters.base import Fit

    fit = Fit("ins_noise", np.array([0.05]), 0.05, (0.01, 0.09))
    with pytest.raises(ValueError, match="unknown ins_noise response"):
        bootstrap_ins_noise(fit, None, CATALOGUE["ins_noise"], None, [], 0.01, response="cubic")


def test_extra_rate_turns_the_camera_about_its_rate_centre():
    """``X_cam <- E (X_cam - c) + c`` with ``E = expm([w] (s - s_mid))``: the point at ``c`` stays put,
    every other point turns rigidly about it; without ``c`` the camera turns about its own centre."""
    from rspose.diagnosis.motion import FrameMotion
    from rspose.geometry import so3_exp
    from rspose.model import RSPose

    rng = np.random.default_rng(3)
    base = RSPose(so3_exp(rng.normal(size=3)), rng.normal(size=3))
    w, c, s_mid = np.array([0.3, -0.2, 0.5]), np.array([0.0, 0.47, -0.32]), 0.036
    s = np.array([0.0, 0.02, 0.036, 0.07])
    R0, t0 = base.cam_from_world(s)
    X = rng.normal(size=3) * 5
    Xc_world = np.linalg.solve(R0[0], c - t0[0])  # the world point at c in the (static) base camera
    about_c = FrameMotion(base, s_mid=s_mid, extra_rate=w, rate_centre=c)
    R, t = about_c.cam_from_world(s)
    np.testing.assert_allclose(np.einsum("nij,j->ni", R, Xc_world) + t, np.tile(c, (4, 1)), atol=1e-12)
    for k in range(4):
        E = so3_exp(w * (s[k] - s_mid))
        np.testing.assert_allclose(R[k] @ X + t[k], E @ (R0[k] @ X + t0[k] - c) + c, atol=1e-12)
    own = FrameMotion(base, s_mid=s_mid, extra_rate=w)
    R2, t2 = own.cam_from_world(s)
    centres = -np.einsum("nji,nj->ni", R2, t2)
    np.testing.assert_allclose(centres, -np.einsum("nji,nj->ni", R0, t0), atol=1e-12)


def _effect_entry(name, kind, magnitude, explained_errors, held_gain=None, held_z=None):
    return {"name": name, "kind": kind, "magnitude": magnitude, "interval": [0.5 * magnitude, 1.5 * magnitude],
            "explained_errors": explained_errors, "held_gain": held_gain, "held_z": held_z,
            "identifiable": True, "significant": True, "attenuation": 1.0}


@pytest.mark.parametrize("error_gap", [True, False])
def test_noise_effects_are_scored_on_the_gap_they_can_explain(error_gap):
    """A noise effect has no held-out consistency test: it is scored on the errors alone. GPS/INS noise
    lets a focal-error fit lower the held-out cost (confirmed), and averaging the noise's share with a
    consistency share of 0 would name the focal error; with only a consistency gap the noise explains 0."""
    z = 10.0 if error_gap else 0.5
    report = {
        "effects": [_effect_entry("ins_noise", "noise", 0.09, 0.9),
                    _effect_entry("focal_error", "geometric", 0.04, 0.4, held_gain=0.08, held_z=4.6)],
        "stages": [{"stage": "ground_truth", "gap": {"dt_m": {"z": z, "shift": 0.5}}}],
        "gap": {"before": 0.6 if error_gap else 0.1, "floor": 0.12},
        "fit_correlations": {"ins_noise": {"focal_error": None}, "focal_error": {"ins_noise": None}},
    }
    r = decide(report, {**CFG, "min_magnitude": {}})
    by = {e["name"]: e for e in r["effects"]}
    assert r["gap"]["consistency_real"] and r["gap"]["errors_real"] == error_gap
    if error_gap:
        assert by["ins_noise"]["explained"] == pytest.approx(0.9)
        assert by["focal_error"]["explained"] == pytest.approx(0.7)
        assert r["verdict"] == "ins_noise"
    else:
        assert by["ins_noise"]["explained"] == 0.0
        assert r["verdict"] == "focal_error"


@pytest.mark.parametrize("residual_z", [5.0, 1.5])
def test_residual_gap_component(residual_z):
    """Extra keypoint noise may leave the pose errors of a few held-out frames within their coarse
    floor and show only in the residuals. Residuals worse than the twin's by >= residual_gap_factor x
    their floor are a gap component of their own; each effect's share of it is that of the residual
    distance, averaged with its shares of the other real components (``residual_component: always``)
    or used only when no other component is real (``fallback``). Under the factor, or with residuals
    better than the twin's, there is no residual gap."""
    floor = 0.05
    report = {
        "dataset": "toy",
        "effects": [_effect_entry("image_noise", "noise", 12.0, 0.1), _effect_entry("ins_noise", "noise", 0.03, 0.3),
                    _effect_entry("lens_distortion", "geometric", 0.01, 0.0, held_gain=0.001, held_z=0.4)],
        "stages": [{"stage": "refinement", "gap": {"residual_refined_px": {"z": residual_z, "shift": residual_z * floor}}}],
        "gap": {"before": 0.1, "floor": 0.12,
                "residuals": {"quantity": "residual_refined_px", "before": residual_z * floor,
                              "shift": residual_z * floor, "floor": floor}},
        "fit_correlations": {},
    }
    for e, after in zip(report["effects"], (0.02, 0.15, 0.24)):
        e["residual_after"] = after * residual_z / 5.0
    r = decide(json.loads(json.dumps(report)), {**CFG, "min_magnitude": {}})
    by = {e["name"]: e for e in r["effects"]}
    assert not r["gap"]["errors_real"] and not r["gap"]["consistency_real"]
    if residual_z >= 3.0:
        assert r["gap"]["residuals_real"] and r["verdict"] == "image_noise" and r["where"] == "refinement"
        from rspose.diagnosis.report import verdict_text
        assert "shrinks the residual gap from 0.25 to 0.02" in verdict_text(r)
        assert by["image_noise"]["explained"] == pytest.approx(1 - 0.02 / 0.25)
        assert by["ins_noise"]["explained"] == pytest.approx(1 - 0.15 / 0.25)
        assert not by["lens_distortion"]["confirmed"]
    else:
        assert not r["gap"]["residuals_real"] and r["verdict"] == "none"
    # Residuals *better* than the twin's are no gap.
    better = json.loads(json.dumps(report))
    better["gap"]["residuals"]["shift"] = -better["gap"]["residuals"]["shift"]
    assert decide(better, {**CFG, "min_magnitude": {}})["verdict"] == "none"
    # A real error gap too: averaged with the residual share, or (fallback) scored on the errors alone.
    errs = json.loads(json.dumps(report))
    errs["gap"]["before"] = 0.6
    errs["stages"].append({"stage": "ground_truth", "gap": {"dt_m": {"z": 8.0, "shift": 0.4}}})
    for mode, expect in (("not_with_consistency_alone", 0.5 * (0.3 + 1 - 0.15 / 0.25)),
                         ("always", 0.5 * (0.3 + 1 - 0.15 / 0.25)), ("fallback", 0.3)):
        r = decide(json.loads(json.dumps(errs)), {**CFG, "min_magnitude": {}, "residual_component": mode})
        assert r["gap"]["errors_real"] and r["gap"]["residuals_real"] == (mode != "fallback" and residual_z >= 3.0)
        got = {e["name"]: e["explained"] for e in r["effects"]}["ins_noise"]
        assert got == pytest.approx(expect if residual_z >= 3.0 else 0.3)
    # A gap in consistency alone (a confirmed geometric fit): by default the residuals do not count
    # there, so the noise fit that reproduces them cannot outrank the confirmed fit; 'always' would.
    cons = json.loads(json.dumps(report))
    cons["effects"][2].update(held_gain=0.2, held_z=12.0)
    cons["effects"][2]["residual_after"] = 0.06 * residual_z / 5.0
    r = decide(json.loads(json.dumps(cons)), {**CFG, "min_magnitude": {}})
    assert r["gap"]["consistency_real"] and not r["gap"]["residuals_real"] and r["verdict"] == "lens_distortion"
    r = decide(json.loads(json.dumps(cons)), {**CFG, "min_magnitude": {}, "residual_component": "always"})
    assert r["gap"]["residuals_real"] == (residual_z >= 3.0)
    if residual_z >= 3.0:
        # the noise verdict stays first; the confirmed fit beside it (held-out gain 0.2 >=
        # joint_under_noise_min_gain) is named after it, or only ambiguous without that rule
        assert r["verdict"] == "image_noise" and [x["name"] for x in r["named"]] == ["image_noise", "lens_distortion"]
        r = decide(json.loads(json.dumps(cons)), {**CFG, "min_magnitude": {}, "residual_component": "always",
                                                  "joint_under_noise_min_gain": float("inf")})
        assert r["verdict"] == "image_noise" and "lens_distortion" in r["ambiguous"]
    with pytest.raises(ValueError, match="residual_component"):
        decide(json.loads(json.dumps(report)), {**CFG, "residual_component": "sometimes"})


def test_ambiguous_geometric_fits_are_told_apart_by_held_out_consistency():
    """A lever arm on a straight drive shows only through the turns, and a focal error fitted there
    explains about as much of the error gap (the numbers of a round-8 trial): the two form an
    ambiguous set. Within it the verdict is the confirmed fit with the larger held-out consistency
    gain, unless ``ambiguity_tie_break: explained``; a noise effect on top is never overruled."""
    report = {
        "dataset": "toy",
        "effects": [_effect_entry("focal_error", "geometric", 0.0063, 0.90, held_gain=0.646, held_z=6.4),
                    _effect_entry("lever_arm", "geometric", 0.173, 0.76, held_gain=0.699, held_z=7.2),
                    _effect_entry("lens_distortion", "geometric", -0.015, 0.79, held_gain=0.38, held_z=6.6)],
        "stages": [{"stage": "ground_truth", "gap": {"dt_m": {"z": 10.0, "shift": 0.5}}}],
        "gap": {"before": 0.47, "floor": 0.073},
        "fit_correlations": {"focal_error": {"lever_arm": 0.95, "lens_distortion": 0.79},
                             "lever_arm": {"focal_error": 0.95, "lens_distortion": 0.75}},
    }
    for e, after in zip(report["effects"], (0.047, 0.11, 0.10)):
        e["gap_before"], e["gap_after"] = 0.47, after
    for e in report["effects"]:
        e["median_dtheta_rad"], e["median_dt_m"] = 6e-4, 0.015
    report["prediction"] = {"dt_m": {"real": 0.015, "twin": 0.004, "twin_fitted": None}}
    r = decide(json.loads(json.dumps(report)), {**CFG, "min_magnitude": {}})
    by = {e["name"]: e for e in r["effects"]}
    assert r["effects"][0]["name"] == "focal_error"       # the ranking by explained share is kept
    assert by["focal_error"]["explained"] > by["lever_arm"]["explained"]
    assert r["single_verdict"] == "lever_arm" and r["single_ambiguous"] == ["lever_arm", "focal_error"]
    # Named alone (no joint section here): the focal error, correlated by 0.95 >= the limit, is
    # ambiguous with it; the lens distortion (0.75) is not.
    assert r["verdict"] == "lever_arm" and [x["name"] for x in r["named"]] == ["lever_arm"]
    assert r["ambiguous"] == ["focal_error"] and r["ambiguous_with"]["focal_error"]["with"] == "lever_arm"
    assert r["prediction"]["dt_m"]["twin_fitted"] == 0.015   # the prediction follows the verdict
    from rspose.diagnosis.report import verdict_text
    text = verdict_text(r)
    assert "best explanation is lever_arm = 0.173" in text and "gains more on the held-out" in text
    r = decide(json.loads(json.dumps(report)), {**CFG, "min_magnitude": {}, "ambiguity_tie_break": "explained"})
    assert r["verdict"] == "focal_error" and r["single_ambiguous"] == ["focal_error", "lever_arm"]
    assert r["ambiguous"] == ["lever_arm"]
    assert "gains more" not in verdict_text(r)
    # A noise effect explaining most is not overruled by a geometric member's consistency gain.
    noisy = json.loads(json.dumps(report))
    noisy["effects"].insert(0, _effect_entry("image_noise", "noise", 20.0, 0.0))
    noisy["effects"][0]["residual_after"] = 0.01
    noisy["gap"]["residuals"] = {"quantity": "residual_refined_px", "before": 0.3, "shift": 0.3, "floor": 0.05}
    for e in noisy["effects"][1:]:
        e["residual_after"] = 0.03
    noisy["effects"][0].update(explained_errors=0.95, gap_before=0.47, gap_after=0.02)
    r = decide(json.loads(json.dumps(noisy)), {**CFG, "min_magnitude": {}, "joint_under_noise_min_gain": float("inf")})
    assert r["verdict"] == "image_noise" and "lever_arm" in r["ambiguous"]
    # with a joint model allowed under a noise verdict, the confirmed fit of largest held-out gain
    # (here above joint_under_noise_min_gain) is named after the noise verdict, which stays first
    r = decide(noisy, {**CFG, "min_magnitude": {}})
    best = max((e for e in r["effects"] if e.get("confirmed") and e["kind"] == "geometric"), key=lambda e: e["held_gain"])
    assert best["held_gain"] >= 0.1
    assert r["verdict"] == "image_noise" and [x["name"] for x in r["named"]] == ["image_noise", best["name"]]
    with pytest.raises(ValueError, match="ambiguity_tie_break"):
        decide(json.loads(json.dumps(report)), {**CFG, "ambiguity_tie_break": "coin"})


def test_corrected_rerun_reproduces_the_run_and_removes_a_known_effect(base):
    """The re-run of the real observations under the model as declared reproduces the run's own
    errors (same map triangulation, localisation and evaluation); under the model with the true
    effect corrected it reaches the errors of a run without the effect, ground truth corrected
    too (a lever arm moves the GPS/INS camera centres). A noise effect is no correction."""
    from rspose.diagnosis.correct import corrected_errors, corrected_world, median_errors, rerun

    frames = sorted(base.queries)
    clean_world = ins_world(base.dataset, NOISE)
    theta = np.array([0.05, -0.12, 0.08])
    world = CATALOGUE["lever_arm"].apply(clean_world, theta, base.dataset, np.random.default_rng(5))
    run = synthesize_run(base, world, seed=3)
    clean = median_errors(synthesize_run(base, clean_world, seed=3).errors)
    own = median_errors(run.errors)
    declared = median_errors(rerun(run, corrected_world(run, None, None), frames))
    for q in ("dtheta_rad", "dt_m"):
        assert declared[q] == pytest.approx(own[q], rel=0.15), (q, declared, own)
    fixed = corrected_errors(run, "lever_arm", theta, frames, declared=declared)
    assert fixed["before"] is declared
    assert fixed["after"]["dt_m"] < 0.5 * declared["dt_m"], fixed
    assert fixed["after"]["dt_m"] == pytest.approx(clean["dt_m"], rel=0.5), (fixed, clean)
    with pytest.raises(ValueError, match="not a correction"):
        corrected_world(run, "image_noise", [10.0])


@pytest.fixture(scope="module")
def shaken(tmp_path_factory):
    """The synthetic drive with the renderer's vehicle shake at 0.3 rad/s, recorded by the GPS/INS."""
    return make_synthetic_run(tmp_path_factory.mktemp("shaken"), seed=1, noise_px=NOISE, shake_rad_s=0.3)


def test_recorded_motion_world_reproduces_the_gps_ins_per_scanline(shaken):
    """The hypothesis world of a per-frame motion effect is the twin's constant-velocity motion plus
    the frame's recorded excess rate, about the GPS/INS origin: with a shake that is linear over the
    readout (as rendered), it is the GPS/INS per scanline, orientation and camera centre, up to the
    drive's own curvature (in the turn, the centripetal 0.5 v w tau^2, 2.6 mm at the ends of the
    readout, which the constant-velocity motion lacks too)."""
    from rspose.diagnosis.fitters.recorded_motion import recorded_motion_world
    from rspose.diagnosis.twin import nominal_world

    ds = shaken.dataset
    T = ds.camera.readout_time_s
    rec = recorded_motion_world(ds, "angular_velocity", NOISE, 0.1)
    cv, ins = nominal_world(ds, NOISE, 0.1), ins_world(ds, NOISE)
    s = np.linspace(0.0, T, 7)

    def deviation(world, f):
        R, t = world.true_motion[f].cam_from_world(s)
        Ri, ti = ins.true_motion[f].cam_from_world(s)
        ang = max(np.linalg.norm(so3_log(a @ b.T)) for a, b in zip(R, Ri))
        C, Ci = -np.einsum("nji,nj->ni", R, t), -np.einsum("nji,nj->ni", Ri, ti)
        return ang, float(np.max(np.linalg.norm(C - Ci, axis=1)))

    straight = [f for f in ds.frame_ids if ds.t_first_row(f) + T < 2.8]   # the turn starts at 2.8 s
    kinks = (2.8, 2.8 + np.pi)   # and ends pi s later: a readout across a kink has no constant rate
    smooth = [int(f) for f in ds.frame_ids if not any(0 <= k - ds.t_first_row(f) <= T for k in kinks)]
    assert len(straight) >= 8 and len(smooth) == len(ds.frame_ids) - 1
    for f in smooth:
        (a_rec, c_rec), (a_cv, c_cv) = deviation(rec, f), deviation(cv, f)
        # 0.3 rad/s over +-36 ms: the constant-velocity motion misses up to ~11 mrad, the recording none
        assert a_rec < 1e-4 and a_cv > 1e-3, (f, a_rec, a_cv)
        assert c_rec < c_cv and c_rec < 3e-3, (f, c_rec, c_cv)
        if f in straight:   # the shake moves the centre by w x its 0.58 m offset; recorded, it follows
            assert c_rec < 1e-6 and c_cv > 1e-3, (f, c_rec, c_cv)
    with pytest.raises(ValueError, match="per-frame"):
        recorded_motion_world(ds, "boresight", NOISE, 0.1)


def test_recorded_shake_is_confirmed_by_the_images_and_named(shaken, base):
    """The held-out test of a per-frame motion effect: the query observations' robust cost under the
    recorded motion against the twin's constant velocity, every query frame held out. A recorded
    shake the images saw is confirmed (large gain, t >> 3) and named with its GPS/INS magnitude; the
    clean drive's own departures from constant velocity are below the reporting floor and count for
    nothing, so the control stays ``none`` (test_control_is_none)."""
    r = diagnose_run(synthesize_run(shaken, ins_world(shaken.dataset, NOISE), seed=3), CFG).report
    by = {e["name"]: e for e in r["effects"]}
    av = by["angular_velocity"]
    assert av["held_gain"] > 0.3 and av["held_z"] > 10, (av["held_gain"], av["held_z"])
    assert av["confirmed"] and r["gap"]["consistency_real"]
    assert r["verdict"] == "angular_velocity", (r["verdict"], [(e["name"], e["explained"]) for e in r["effects"][:3]])
    assert abs(av["magnitude"] - 0.3) <= 0.1 * 0.3
    assert not by["acceleration"]["confirmed"]
    # The clean drive: what its GPS/INS records beyond constant velocity (mostly the one readout
    # across the abrupt start of the turn, where the yaw rate jumps by 0.5 rad/s) is under the
    # 0.08 rad/s reporting floor, so it is not confirmed however well the images agree with it.
    clean = {e["name"]: e for e in diagnose_run(synthesize_run(base, ins_world(base.dataset, NOISE), seed=3),
                                                CFG).report["effects"]}
    assert clean["angular_velocity"]["magnitude"] < 0.08 and not clean["angular_velocity"]["confirmed"]


@pytest.mark.parametrize("shake", [0.006, 0.3])
def test_per_frame_gains_count_above_the_floor_and_need_confirmation(shake):
    """A clean drive's GPS/INS records a few mrad/s of its own, and the images agree: below the
    reporting floor that gain neither confirms the shake nor dilutes the geometric fit's consistency
    share. Above it the shake is confirmed and named. A tested per-frame effect the images do not
    confirm (GPS/INS noise read as acceleration) is no candidate, whatever its errors share."""
    report = {
        "effects": [_effect_entry("angular_velocity", "per_frame", shake, 0.3, held_gain=0.06, held_z=7.0),
                    _effect_entry("acceleration", "per_frame", 3.0, 0.95, held_gain=-0.01, held_z=-1.0),
                    _effect_entry("focal_error", "geometric", 0.03, 0.4, held_gain=0.02, held_z=5.0)],
        "stages": [{"stage": "localize", "gap": {"dt_m": {"z": 6.0, "shift": 0.5}}}],
        "gap": {"before": 0.6, "floor": 0.12},
        "fit_correlations": {},
    }
    for e in report["effects"]:
        e["interval"] = [0.8 * e["magnitude"], 1.2 * e["magnitude"]]
    r = decide(report, {**CFG, "min_magnitude": {"angular_velocity": 0.08, "acceleration": 0.5}})
    by = {e["name"]: e for e in r["effects"]}
    assert by["acceleration"]["identifiable"] and by["acceleration"]["above_floor"]
    assert not by["acceleration"]["confirmed"] and r["verdict"] != "acceleration"
    if shake < 0.08:
        assert not by["angular_velocity"]["confirmed"] and by["angular_velocity"]["explained_consistency"] == 0.0
        assert by["focal_error"]["explained_consistency"] == pytest.approx(1.0)
        assert r["verdict"] == "focal_error"
    else:
        assert by["angular_velocity"]["confirmed"]
        assert by["focal_error"]["explained_consistency"] == pytest.approx(0.02 / 0.06)
        assert r["verdict"] == "angular_velocity"


def test_an_unconfirmed_per_frame_effect_is_no_candidate_even_alone():
    """With only an error gap, a tested per-frame effect that the images reject would explain all of
    it (its errors share): it must still not be named. Untested (a global shutter, an older report)
    it is a candidate on its errors share, as before the test existed."""
    def report(held_z):
        e = _effect_entry("acceleration", "per_frame", 3.0, 0.95, held_gain=None if held_z is None else -0.01,
                          held_z=held_z)
        e["interval"] = [2.4, 3.6]
        return {"effects": [e], "stages": [{"stage": "localize", "gap": {"dt_m": {"z": 6.0, "shift": 0.5}}}],
                "gap": {"before": 0.6, "floor": 0.12}, "fit_correlations": {}}

    cfg = {**CFG, "min_magnitude": {"acceleration": 0.5}}
    tested = decide(report(-1.0), cfg)
    assert tested["gap"]["errors_real"] and tested["effects"][0]["explained"] == pytest.approx(0.95)
    assert tested["verdict"] == "unexplained"
    assert decide(report(None), cfg)["verdict"] == "acceleration"


def test_diagnosis_config_is_typed_and_checked(tmp_path):
    """DiagnosisConfig holds every default; configs/diagnosis.yaml only overrides; an unknown key, a
    wrong type or a missing file is a one-line error naming the key and the file; ``--set
    diagnosis.KEY=VALUE`` goes through the same check."""
    from pipeline.diagnose import split_overrides
    from rspose.config import ConfigError
    from rspose.diagnosis.config import DiagnosisConfig, as_config, load_diagnosis_config
    from rspose.validation import REPO_ROOT

    shipped = load_diagnosis_config(REPO_ROOT / "configs" / "diagnosis.yaml")
    assert shipped == DiagnosisConfig()
    assert shipped.systematic_rel == {"geometric": 0.0175, "per_frame": 0.04}
    assert shipped.min_magnitude["ins_noise"] == 0.015
    bad = tmp_path / "d.yaml"
    bad.write_text("z_treshold: 3\n")
    with pytest.raises(ConfigError, match=r"d.yaml: unknown key 'z_treshold'"):
        load_diagnosis_config(bad)
    bad.write_text("n_twin_seeds: three\n")
    with pytest.raises(ConfigError, match=r"d.yaml: n_twin_seeds: expected int"):
        load_diagnosis_config(bad)
    with pytest.raises(ConfigError, match="no such configuration file"):
        load_diagnosis_config(tmp_path / "missing.yaml")
    pipe, diag = split_overrides(["map.x=1", "diagnosis.z_threshold=4"])
    assert pipe == ["map.x=1"] and diag == ["z_threshold=4"]
    assert load_diagnosis_config(None, diag).z_threshold == 4.0
    with pytest.raises(ConfigError, match="min_explained"):
        load_diagnosis_config(None, ["min_explained=lots"])
    with pytest.raises(ConfigError, match="residual_component"):
        as_config({"residual_component": "sometimes"})


def test_registry_names_every_effects_unit_model_and_fitter():
    """One registry: every effect has a unit, a forward model and a fitter; the cross-fitted kinds a
    refit; the renderer knows every effect the diagnosis fits."""
    from rspose.diagnosis.registry import UNITS
    from rspose.render.effects import CATALOGUE as RENDERED

    assert set(UNITS) == set(CATALOGUE)
    for name, e in CATALOGUE.items():
        assert e.unit and callable(e.apply) and callable(e.fitter), name
        assert (e.refit is not None) == (e.kind in ("geometric", "discrete")), name
        assert name in RENDERED, name


def test_diagnosis_scripts_import_no_private_names():
    """The diagnosis's scripts and the measurement modules import the library's public names only and
    never touch sys.path; the measurement scripts are thin CLIs (their one function is ``main``)."""
    import re

    from rspose.validation import REPO_ROOT

    measurements = ("measure_detector_noise", "measure_shake_warp_noise", "measure_blur_response", "ins_noise_response")
    sources = [REPO_ROOT / "scripts" / f"{name}.py" for name in ("validate_diagnosis", "calibrate_intervals",
                                                                   *measurements)]
    sources += sorted((REPO_ROOT / "src" / "rspose" / "validation" / "measurements").glob("*.py"))
    for path in sources:
        src = path.read_text()
        assert "sys.path" not in src, path.name
        assert not re.search(r"import [^\n]*\b_[a-z]\w*", src), path.name
    for name in measurements:
        src = (REPO_ROOT / "scripts" / f"{name}.py").read_text()
        assert re.findall(r"^def (\w+)", src, re.M) == ["main"], name


def test_twin_localises_with_the_real_runs_constraints(base, monkeypatch):
    """The localize stage's vehicle-motion constraint and attitude check (its summary.json) reach
    RunData, and the twin localises every frame with them, as the real run did."""
    import dataclasses

    from rspose.attitude import Attitude
    from rspose.diagnosis import twin_run
    from rspose.diagnosis.rundata import run_constraints

    assert run_constraints({}) == (None, None)
    assert run_constraints({"vehicle_motion": None, "attitude": None}) == (None, None)
    vehicle, attitude = run_constraints({
        "vehicle_motion": {"direction_in_cam": [0.0, 0.0, 2.0], "ins_origin_in_cam": [0.1, 1.2, -0.4],
                           "slip_sigma_mps": 0.1},
        "attitude": {"up_in_world": [0.0, 0.0, 1.0], "up_in_cam": [0.0, -1.0, 0.0], "max_tilt_rad": 0.5}})
    np.testing.assert_allclose(vehicle.direction, [0.0, 0.0, 1.0])
    assert vehicle.slip_sigma_mps == 0.1 and isinstance(attitude, Attitude) and attitude.max_tilt_rad == 0.5
    seen = []
    real = twin_run.localize_frame

    def spy(*args, **kwargs):
        seen.append((kwargs.get("vehicle"), kwargs.get("attitude")))
        return real(*args, **kwargs)

    monkeypatch.setattr(twin_run, "localize_frame", spy)
    run = dataclasses.replace(base, vehicle=vehicle, attitude=Attitude([0.0, 0.0, 1.0], [0.0, -1.0, 0.0], np.pi))
    twin = synthesize_run(run, ins_world(run.dataset, NOISE), seed=3)
    assert len(seen) >= len(run.query_ids) and all(v is vehicle and a is run.attitude for v, a in seen)
    assert twin.vehicle is vehicle and twin.attitude is run.attitude
