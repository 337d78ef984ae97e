"""The nominal twin's motion: the constant-velocity model of the paper, and its optional curvature.

A drive's suspension bends the camera's rotation over a readout; the GPS/INS records it and the
estimator's constant angular velocity cannot follow it, so the real rotation errors carry a term the
constant-velocity twin lacks. ``twin.angular_accel_of`` reads the curvature from the GPS/INS and
``FrameMotion.angular_accel`` adds it to the twin (``nominal_curvature_window_s``).
"""

from __future__ import annotations

import numpy as np
import pytest

from rspose.diagnosis.motion import FrameMotion
from rspose.diagnosis.stats import frame_table_real, frame_table_twin
from rspose.diagnosis.synthetic import make_synthetic_run
from rspose.diagnosis.twin import angular_accel_of, ins_world, nominal_twin_world, nominal_world
from rspose.diagnosis.twin_run import run_twin, synthesize_run
from rspose.geometry import so3_exp
from rspose.model import RSPose


def test_angular_accel_bends_the_rotation_about_the_camera_centre():
    """``R(s) = expm([alpha] (s - s_mid)^2 / 2) R_base(s)``; the camera centre does not move."""
    rng = np.random.default_rng(5)
    base = RSPose(so3_exp(rng.normal(size=3)), rng.normal(size=3), rng.normal(size=3), rng.normal(size=3) * 0.1)
    alpha, s_mid = np.array([0.4, -0.3, 0.2]), 0.036
    s = np.array([0.0, 0.01, 0.036, 0.072])
    R0, t0 = base.cam_from_world(s)
    R, t = FrameMotion(base, s_mid=s_mid, angular_accel=alpha).cam_from_world(s)
    for k in range(len(s)):
        np.testing.assert_allclose(R[k], so3_exp(0.5 * alpha * (s[k] - s_mid) ** 2) @ R0[k], atol=1e-14)
    np.testing.assert_allclose(-np.einsum("nji,nj->ni", R, t), -np.einsum("nji,nj->ni", R0, t0), atol=1e-12)
    shifted = FrameMotion(base, s_mid=s_mid, angular_accel=alpha).shifted(time_shift=0.0)
    np.testing.assert_allclose(shifted.cam_from_world(s)[0], R, atol=1e-15)


@pytest.fixture(scope="module")
def slow_wobble(tmp_path_factory):
    """Body pitch 0.05 sin(2 pi 0.3 t): a quadratic over +-0.1 s is near exact."""
    return make_synthetic_run(tmp_path_factory.mktemp("slow_wobble"), seed=2, pitch_wobble=(0.05, 0.3))


def test_angular_accel_of_reads_the_recorded_curvature(slow_wobble):
    """On the straight before the turn, ``alpha_cam = -pitch''(t_m) R_ci e_y`` (the rotation
    ``cam_from_world`` turns opposite to the body): within 1 % of the exact value."""
    ds = slow_wobble.dataset
    R_ci = ds.cam_from_ins[0]
    w = 2 * np.pi * 0.3
    checked = 0
    for f in ds.frame_ids:
        t_m = ds.t_first_row(int(f)) + 0.5 * ds.camera.readout_time_s
        if t_m + 0.1 >= 2.8:   # the turn starts at 40 % of the 7 s drive
            continue
        expected = 0.05 * w * w * np.sin(w * t_m) * (R_ci @ np.array([0.0, 1.0, 0.0]))
        got = angular_accel_of(ds, int(f), 0.1)
        assert np.linalg.norm(got - expected) <= 0.01 * 0.05 * w * w, (f, got, expected)
        checked += 1
    assert checked >= 8


def test_curvature_follows_the_config(slow_wobble):
    """The diagnosis bends its nominal twin by default (+-0.1 s); a config without the key, or 0, does not."""
    from rspose.diagnosis.config import DiagnosisConfig

    assert DiagnosisConfig().nominal_curvature_window_s == 0.1
    ds = slow_wobble.dataset
    cfg = {"nominal_noise_px": 0.23, "motion_window_s": 0.1}
    off = nominal_twin_world(ds, {**cfg, "nominal_curvature_window_s": 0.0})
    assert nominal_twin_world(ds, cfg).true_motion[int(ds.frame_ids[1])].angular_accel is None
    on = nominal_twin_world(ds, {**cfg, "nominal_curvature_window_s": 0.1})
    f = int(ds.frame_ids[1])
    assert off.true_motion[f].angular_accel is None
    np.testing.assert_allclose(on.true_motion[f].angular_accel, angular_accel_of(ds, f, 0.1))
    assert on.reported_motion[f] is on.true_motion[f]


def _median_log_rotation_error(table) -> float:
    return float(np.nanmedian(np.log10(table.dtheta_rad.to_numpy(float))))


def test_curvature_twin_removes_the_rotation_deficit_of_a_bending_drive(tmp_path):
    """A suspension of 1.6 rad/s^2 at 2 Hz, recorded by the GPS/INS; the 'real' runs are made through
    the GPS/INS per scanline (0.1 px Gaussian noise). The constant-velocity twin under-predicts their
    median rotation error by more than 0.15 decades (mean of 3 seeds); the curvature twin leaves under
    a third of that."""
    run = make_synthetic_run(tmp_path / "wobble", seed=2, pitch_wobble=(0.01, 2.0), noise_px=0.1)
    ds = run.dataset
    truth = ins_world(ds, 0.1)
    deficits = {0.0: [], 0.1: []}
    for seed in (11, 12, 13):
        real = synthesize_run(run, truth, seed=seed)
        r = _median_log_rotation_error(frame_table_real(real))
        for window in deficits:
            twin = run_twin(real, nominal_world(ds, 0.1, 0.1, float("inf"), window), seed=1000 + seed)
            deficits[window].append(r - _median_log_rotation_error(frame_table_twin(twin.frames)))
    constant_velocity, curved = np.mean(deficits[0.0]), np.mean(deficits[0.1])
    assert constant_velocity > 0.15, deficits
    assert abs(curved) < constant_velocity / 3, deficits


def test_curvature_of_a_shake_alone_is_small(tmp_path):
    """The renderer's shake is an odd ramp in time: a quadratic fit sees none of it. At 0.3 rad/s over
    the readout, the curvature read on the straight is under 0.02 rad/s^2 (a bend of under 13 urad over
    a 72 ms readout), while the rate excess is 0.3 rad/s."""
    run = make_synthetic_run(tmp_path / "shake", seed=1, shake_rad_s=0.3)
    ds = run.dataset
    alphas = []
    for f in ds.frame_ids:
        t_m = ds.t_first_row(int(f)) + 0.5 * ds.camera.readout_time_s
        if t_m + 0.1 < 2.8:
            alphas.append(np.linalg.norm(angular_accel_of(ds, int(f), 0.1)))
    assert len(alphas) >= 8
    assert max(alphas) < 0.02, alphas
