"""The calibration-grade catalogue of the diagnosis: principal point, k2, tangential distortion,
aspect, INS clock drift (geometric), timestamp jitter and mount vibration (noise kinds).

Their forward models follow the renderer's definitions (:mod:`rspose.render.effects`): applied to
the declared camera at the vector the validation rebuilds from the renderer's seeded axes
(``true_theta``), they give the renderer's true camera. On render-free synthetic runs
(:mod:`rspose.diagnosis.synthetic`) an effect injected at a clearly detectable magnitude is named
with its magnitude inside its interval, and a clean run names none of them
(``test_diagnosis.py::test_control_is_none``).
"""

import numpy as np
import pytest

from rspose.diagnosis.corrected import corrected_calibration
from rspose.diagnosis.diagnose import diagnose_run
from rspose.diagnosis.effects import clock_reference, vibration_modes
from rspose.diagnosis.fitters.frame_motion import jitter_sigma, vibration_rate_kept
from rspose.diagnosis.registry import CATALOGUE
from rspose.diagnosis.synthetic import make_synthetic_run
from rspose.diagnosis.twin import TwinWorld, ins_world
from rspose.diagnosis.twin_run import synthesize_run
from rspose.render.effects import OUT_OF_CATALOGUE, VIBRATION_BAND_HZ
from rspose.render.generate import CameraSpec, calibration_axes, true_camera
from rspose.validation import protocol as P

NOISE = 0.23
CFG = {"nominal_noise_px": NOISE, "nominal_noise_dof": float("inf"), "n_twin_seeds": 3}
NEW = ("principal_point", "k2", "tangential", "aspect", "ins_clock_drift", "timestamp_jitter", "mount_vibration")
CAMERA = ("principal_point", "k2", "tangential", "aspect")


def test_registry_holds_the_new_effects_with_unit_range_and_fitter_and_no_out_of_catalogue_one():
    for name in NEW:
        e = CATALOGUE[name]
        assert e.unit and callable(e.apply) and callable(e.fitter), name
        lo, hi = e.realistic_range
        assert 0 < lo < hi, name
    assert [CATALOGUE[n].n_params for n in NEW] == [2, 1, 2, 1, 1, 1, 1]
    assert {CATALOGUE[n].kind for n in NEW[:5]} == {"geometric"}
    assert {CATALOGUE[n].kind for n in NEW[5:]} == {"noise"}
    assert not set(OUT_OF_CATALOGUE) & set(CATALOGUE)


@pytest.mark.parametrize("seed", [3, 11])
def test_camera_forward_models_give_the_renderers_true_camera(seed):
    """Declared SIMPLE_RADIAL camera + the effects at ``true_theta`` (the renderer's seeded
    directions) = the renderer's true camera, alone and all at once with a focal error and k1."""
    spec = CameraSpec(width=640, height=480, hfov_deg=55.0, k1=-0.02)
    f = 0.5 * spec.width / np.tan(np.radians(27.5))
    declared = true_camera(spec, f, {}, seed)
    mags = {"principal_point": 7.0, "k2": -0.04, "tangential": 0.0015, "aspect": 0.004}
    world0 = TwinWorld(declared, declared, {}, {}, 0.0)

    def through_models(effects):
        w = world0
        for n in CATALOGUE:   # registry order, as the joint model and the corrected calibration apply them
            if n in effects:
                w = CATALOGUE[n].apply(w, P.true_theta(n, effects[n], seed), None, np.random.default_rng(0))
        return w.true_camera

    for effects in [*({n: m} for n, m in mags.items()), {**mags, "focal_error": 0.02, "lens_distortion": 0.03}]:
        rendered, modelled = true_camera(spec, f, effects, seed), through_models(effects)
        assert modelled.model == rendered.model, effects
        np.testing.assert_allclose(modelled.camera.params, rendered.camera.params, rtol=1e-12, atol=1e-12,
                                   err_msg=str(effects))
    pp_dir, tan_dir = calibration_axes(seed)
    np.testing.assert_allclose(P.true_theta("principal_point", [3.0, 4.0], seed), 5.0 * pp_dir)
    np.testing.assert_allclose(P.true_theta("tangential", 0.002, seed), 0.002 * tan_dir)
    assert len(P.draw_magnitude("tangential", np.random.default_rng(0))) == 2


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return make_synthetic_run(tmp_path_factory.mktemp("catalogue"), seed=1, noise_px=NOISE)


def test_clock_drift_shifts_each_frame_by_its_distance_from_the_middle(base):
    ds = base.dataset
    w = CATALOGUE["ins_clock_drift"].apply(ins_world(ds, NOISE), np.array([0.004]), ds, np.random.default_rng(0))
    times = np.array([ds.t_first_row(int(f)) for f in ds.frame_ids])
    t_ref = clock_reference(ds)
    assert t_ref == pytest.approx(0.5 * (times.min() + times.max()))
    s_mid = 0.5 * ds.camera.readout_time_s
    shifts = np.array([w.true_motion[int(f)].time_shift for f in ds.frame_ids])
    np.testing.assert_allclose(shifts, 0.004 * (times + s_mid - t_ref), atol=1e-15)
    # Not one declared field: the corrected calibration lists it as not applied, with the reason.
    corr = corrected_calibration(ds, [("ins_clock_drift", np.array([0.004]))])
    assert not corr.applied and "differs from frame to frame" in corr.not_applied[0][1]


def test_corrected_calibration_writes_the_camera_grade_fields(base):
    """k2, tangential and aspect make the declared SIMPLE_RADIAL an OPENCV camera with them; a
    principal point alone keeps SIMPLE_RADIAL with the centre moved back."""
    ds = base.dataset
    fx, cx, cy, k1 = ds.camera.camera.params
    corr = corrected_calibration(ds, [("principal_point", np.array([2.0, -3.0])), ("k2", np.array([0.03])),
                                      ("tangential", np.array([1e-3, -2e-3])), ("aspect", np.array([0.005]))])
    cam = corr.corrected.camera
    assert cam.model == "OPENCV" and [n for n, _, _ in corr.applied] == ["principal_point", "k2", "tangential",
                                                                          "aspect"]
    np.testing.assert_allclose(cam.camera.params, [fx, fx * 1.005, cx - 2.0, cy + 3.0, k1, 0.03, 1e-3, -2e-3],
                               rtol=1e-12)
    pp = corrected_calibration(ds, [("principal_point", np.array([2.0, -3.0]))]).corrected.camera
    assert pp.model == "SIMPLE_RADIAL"
    np.testing.assert_allclose(pp.camera.params, [fx, cx - 2.0, cy + 3.0, k1], rtol=1e-12)


def test_vibration_forward_model_has_the_rms_rate_and_the_fit_keeps_its_share():
    """The modes' time-rms rate is M (``sum A_j^2 (2 pi f_j)^2 / 2``); the share ``kappa`` of its
    mean square that a constant rate fitted over observation times keeps matches a brute-force
    least-squares fit of random modes, and tends to 1 for a short readout."""
    rng = np.random.default_rng(4)
    axes, freqs, phases, amps = vibration_modes(0.15, rng)
    assert np.sqrt(np.sum((amps * 2 * np.pi * freqs) ** 2) / 2) == pytest.approx(0.15, rel=1e-12)
    assert np.all((freqs >= VIBRATION_BAND_HZ[0]) & (freqs <= VIBRATION_BAND_HZ[1]))
    for s in (np.linspace(0.0, 0.072, 201), rng.normal(0.03, 0.01, 300)):
        A = np.c_[np.ones_like(s), s - s.mean()]
        kept = []
        for _ in range(3000):
            f = np.exp(rng.uniform(*np.log(VIBRATION_BAND_HZ)))
            psi, t0 = rng.uniform(0, 2 * np.pi), rng.uniform(0, 10)
            phi = np.sin(2 * np.pi * f * (t0 + s) + psi) / (2 * np.pi * f)   # rate amplitude 1, mean square 1/2
            kept.append(np.linalg.lstsq(A, phi, rcond=None)[0][1] ** 2 / 0.5)
        assert vibration_rate_kept(s) == pytest.approx(np.mean(kept), rel=0.06)
    assert vibration_rate_kept(np.linspace(0, 1e-4, 50)) == pytest.approx(1.0, abs=1e-4)


def test_jitter_statistic_removes_offset_drift_and_fit_noise():
    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0, 60, 4000))
    fit_sd = 0.0015
    d = 0.02 + 3e-4 * t + rng.normal(scale=0.004, size=len(t)) + rng.normal(scale=fit_sd, size=len(t))
    assert jitter_sigma(t, d, np.full(len(t), fit_sd**2)) == pytest.approx(0.004, rel=0.05)
    assert jitter_sigma(t, 0.01 + 1e-3 * t, np.full(len(t), 1e-8)) == 0.0


def _diagnose(base, effect=None, theta=None):
    world = ins_world(base.dataset, NOISE)
    if effect:
        world = CATALOGUE[effect].apply(world, np.asarray(theta, float), base.dataset, np.random.default_rng(5))
    return diagnose_run(synthesize_run(base, world, seed=3), CFG).report


GEOMETRIC_CASES = [("principal_point", [6.0, -8.0]), ("k2", [0.06]), ("tangential", [0.0012, -0.0016]),
                   ("ins_clock_drift", [0.006])]


def test_aspect_is_absorbed_by_the_map_on_a_level_drive(base):
    """An aspect error scales the camera's y (vertical) coordinate: on a flat drive with a level
    camera turning about the vertical only, that is the map stretched vertically about the camera
    height, the same for every view, so the images cannot see it: the consistency fit gains
    nothing measurable (cost ratio 1 within 1e-3; a k2 of the same pixel size gains percent)."""
    from rspose.diagnosis.fitters.geometric import ConsistencyProblem, fit_geometric

    ds = base.dataset
    w = CATALOGUE["aspect"].apply(ins_world(ds, NOISE), np.array([0.006]), ds, None)
    run = synthesize_run(base, w, seed=3)
    prob = ConsistencyProblem(run, sorted(run.queries)[::2])
    fit = fit_geometric(prob, CATALOGUE["aspect"], ins_world(ds, NOISE), ds, 1.0)
    assert fit.cost_ratio > 0.999, fit.cost_ratio
    w2 = CATALOGUE["k2"].apply(ins_world(ds, NOISE), np.array([0.06]), ds, None)
    prob2 = ConsistencyProblem(synthesize_run(base, w2, seed=3), sorted(run.queries)[::2])
    assert fit_geometric(prob2, CATALOGUE["k2"], ins_world(ds, NOISE), ds, 1.0).cost_ratio < 0.98


@pytest.mark.heavy   # a full diagnosis of the synthetic run each: 2-5 min on the shared 2 cores
@pytest.mark.parametrize("effect,theta", GEOMETRIC_CASES)
def test_new_geometric_effect_is_named_with_its_magnitude_in_its_interval(base, effect, theta):
    """Named (maybe beside an effect it is ambiguous with: a principal point with a boresight, k2
    with k1), its magnitude (a vector's norm) within 25 % and inside its 90 % interval. The control
    run names none of the new effects: ``test_diagnosis.py::test_control_is_none`` (``named == []``)."""
    r = _diagnose(base, effect, theta)
    named = {e["name"]: e for e in r["named"]}
    assert effect in named, (r["verdict"], list(named), r["ambiguous"])
    e = named[effect]
    m = float(np.linalg.norm(theta)) if len(theta) > 1 else theta[0]   # a vector's norm, a scalar's signed value
    lo, hi = e["interval"]
    assert lo <= m <= hi, (e["magnitude"], e["interval"], m)
    assert abs(e["magnitude"] - m) <= 0.25 * abs(m), (e["magnitude"], m)


def _fit(run, name):
    """The registry's fitter of ``name`` on the even query frames, as :func:`.fitting.fit_all` runs it."""
    from rspose.diagnosis.config import as_config
    from rspose.diagnosis.fitters.base import FitContext
    from rspose.diagnosis.fitters.geometric import ConsistencyProblem

    c = as_config(CFG)
    frames = sorted(run.queries)[::2]
    ctx = FitContext(run, frames, c, ins_world(run.dataset, c.nominal_noise_px, c.nominal_noise_dof),
                     ConsistencyProblem(run, frames, seed=c.seed), None)
    return CATALOGUE[name].fitter(ctx, CATALOGUE[name])


@pytest.mark.parametrize("effect,magnitude", [("timestamp_jitter", 0.005), ("mount_vibration", 0.12)])
def test_random_per_frame_effect_is_fitted_within_its_interval_and_a_clean_run_fits_none(base, effect, magnitude):
    """The per-frame image fits recover a jitter's sigma and a vibration's rms rate (a draw of 12
    frames: the interval is the bootstrap over them); on the clean run the fit is under a fifth of
    the injected magnitude."""
    world = CATALOGUE[effect].apply(ins_world(base.dataset, NOISE), np.array([magnitude]), base.dataset,
                                    np.random.default_rng(5))
    fit = _fit(synthesize_run(base, world, seed=3), effect)
    lo, hi = fit.interval
    assert lo <= magnitude <= hi and lo > 0, (fit.magnitude, fit.interval, fit.note)
    # A jitter's sigma from 6 fit frames: ~30 % sd; a vibration's rate also varies with its one draw of modes.
    assert abs(np.log(fit.magnitude / magnitude)) <= np.log(1.5 if effect == "timestamp_jitter" else 2.0), (
        fit.magnitude, fit.note)
    clean = _fit(synthesize_run(base, ins_world(base.dataset, NOISE), seed=3), effect)
    assert clean.magnitude < 0.2 * magnitude, (clean.magnitude, clean.note)


def test_jitter_and_vibration_forward_models_follow_the_renderers_definitions(base):
    """Jitter: declared time = true + e_f, so the true motion is the reported one at ``s - e_f``.
    Vibration: ``cam_from_world = exp(-[phi(t)]) * reported`` about the camera centre."""
    from rspose.geometry import so3_log

    ds = base.dataset
    w0 = ins_world(ds, NOISE)
    frames = sorted(w0.true_motion)
    e = 0.004 * np.random.default_rng(9).normal(size=len(frames))
    w = CATALOGUE["timestamp_jitter"].apply(w0, np.array([0.004]), ds, np.random.default_rng(9))
    np.testing.assert_allclose([w.true_motion[f].time_shift for f in frames], -e, atol=1e-15)
    assert all(w.reported_motion[f] is w0.reported_motion[f] for f in frames)
    v = CATALOGUE["mount_vibration"].apply(w0, np.array([0.1]), ds, np.random.default_rng(9))
    axes, freqs, phases, amps = vibration_modes(0.1, np.random.default_rng(9))
    f = frames[3]
    s = np.linspace(0.0, ds.camera.readout_time_s, 5)
    R, t = v.true_motion[f].cam_from_world(s)
    R0, t0 = w0.true_motion[f].cam_from_world(s)
    phi = (amps * np.sin(2 * np.pi * freqs * (ds.t_first_row(f) + s[:, None]) + phases)) @ axes
    np.testing.assert_allclose(so3_log(np.einsum("nij,nkj->nik", R, R0)), -phi, atol=1e-12)
    C, C0 = -np.einsum("nji,nj->ni", R, t), -np.einsum("nji,nj->ni", R0, t0)
    np.testing.assert_allclose(C, C0, atol=1e-12)   # about the camera centre
