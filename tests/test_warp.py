"""The shake-warp keypoint-noise model of the angular_velocity effect (rspose.diagnosis.warp) and its
measurement (rspose.validation.measurements.shake_warp, scripts/measure_shake_warp_noise.py)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rspose.camera import RollingShutterCamera
from rspose.diagnosis.warp import rotational_flow, shake_shear, warp_noise_px
from rspose.geometry import so3_exp


def _camera(readout=0.072, direction="top_to_bottom"):
    return RollingShutterCamera.create("SIMPLE_RADIAL", 480, 640, [460.0, 240.0, 320.0, 0.0], readout, direction)


def test_rotational_flow_is_the_image_velocity_of_a_turning_camera():
    """d/dtau of the normalised projection of expm([w] tau) X at tau = 0, by central differences."""
    rng = np.random.default_rng(0)
    w = np.array([0.4, -0.7, 0.3])
    X = np.c_[rng.uniform(-3, 3, (50, 2)), rng.uniform(4, 30, 50)]
    h = 1e-6

    def proj(tau):
        Y = X @ so3_exp(w * tau).T
        return Y[:, :2] / Y[:, 2:3]

    numeric = (proj(h) - proj(-h)) / (2 * h)
    np.testing.assert_allclose(rotational_flow(X[:, :2] / X[:, 2:3], w), numeric, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("direction", ["top_to_bottom", "left_to_right"])
def test_shake_shear_is_the_displacement_between_adjacent_scanlines(direction):
    """Through the exact rolling-shutter projection of a camera turning at w during the readout, two
    points one scanline apart at the middle of the readout are displaced against each other by
    shake_shear px per px (both readout directions; 0 for a global shutter). The law is first order
    in the shear (a displaced point also changes scanline), so a small rate is tested tightly."""
    from rspose.diagnosis.motion import FrameMotion, project_exact
    from rspose.model import RSPose

    cam = _camera(direction=direction)
    w = np.array([0.12, -0.15, 0.05])
    T = cam.readout_time_s
    still = FrameMotion(RSPose(np.eye(3), np.zeros(3)), s_mid=0.5 * T)
    shaken = still.shifted(extra_rate=w)
    mid = 0.5 * cam.n_scanlines
    along = np.array([0.0, 1.0]) if direction == "top_to_bottom" else np.array([1.0, 0.0])
    rows = []
    for u in (60.0, 200.0, 390.0):
        xy0 = mid * along + u * (1 - along)
        pair = np.array([xy0, xy0 + along])
        xn = cam.undistort(pair)
        X = np.c_[xn, np.ones(2)] * 12.0
        d_still, _ = project_exact(cam, still, X)
        d_shaken, _ = project_exact(cam, shaken, X)
        disp = d_shaken - d_still
        rows.append((np.linalg.norm(disp[1] - disp[0]), shake_shear(cam, w, xy0[None])[0]))
    measured, model = np.array(rows).T
    np.testing.assert_allclose(measured, model, rtol=0.015)
    assert np.all(model > 0.01)
    gs = RollingShutterCamera.create("SIMPLE_RADIAL", 480, 640, [460.0, 240.0, 320.0, 0.0], 0.0, direction)
    assert np.all(shake_shear(gs, w, np.array([[10.0, 10.0]])) == 0.0)
    assert shake_shear(cam, w, np.array([[np.nan, 1.0]]))[0] == 0.0


def test_warp_noise_law_is_linear_then_saturates():
    s = np.array([0.0, 1e-4, 0.01, 0.05, 10.0])
    sigma = warp_noise_px(s, 0.1, 0.01)
    np.testing.assert_allclose(sigma, 0.1 * s / (s + 0.01))
    assert sigma[0] == 0.0 and sigma[1] == pytest.approx(1e-3, rel=0.02) and sigma[2] == pytest.approx(0.05)
    assert sigma[-1] == pytest.approx(0.1, rel=1e-3)
    assert np.all(warp_noise_px(s, 0.0, 0.01) == 0.0)
    with pytest.raises(ValueError):
        warp_noise_px(s, 0.1, 0.0)


def test_twin_adds_the_warp_noise_only_to_shaken_frames(tmp_path):
    """With warp_noise_px k and half shear s, a frame whose true motion has an extra rate gets extra
    isotropic noise of k shear / (shear + s) per axis on top of the same draws as without it, and the
    stream goes on as without it (common random numbers); a frame without a rate is unchanged; the
    angular_velocity forward model takes k and s from the twin's params."""
    from rspose.diagnosis.registry import CATALOGUE
    from rspose.diagnosis.motion import project_exact
    from rspose.diagnosis.synthetic import make_synthetic_run
    from rspose.diagnosis.twin import nominal_world
    from rspose.diagnosis.twin_noise import noisy_projection

    run = make_synthetic_run(tmp_path / "ds", seed=6)
    plain = nominal_world(run.dataset, 0.2)
    f = run.query_ids[0]
    X = run.xyz
    w = np.array([0.3, -0.5, 0.2])
    shaken = plain.true_motion[f].shifted(extra_rate=w)
    on = plain.with_changes(warp_noise_px=0.3, warp_half_shear=0.01)
    exact, _ = project_exact(plain.true_camera, shaken, X)
    r_on, r_off = np.random.default_rng(1), np.random.default_rng(1)
    e_on = noisy_projection(on, shaken, X, r_on) - exact
    e_off = noisy_projection(plain, shaken, X, r_off) - exact
    assert r_on.normal() == r_off.normal()
    ok = np.isfinite(e_on).all(axis=1)
    sigma = warp_noise_px(shake_shear(plain.true_camera, w, exact[ok]), 0.3, 0.01)
    z = (e_on[ok] - e_off[ok]) / sigma[:, None]
    assert ok.sum() > 500 and abs(np.std(z) - 1.0) < 0.05 and abs(np.mean(z)) < 0.05
    still = plain.true_motion[f]
    np.testing.assert_array_equal(noisy_projection(on, still, X, np.random.default_rng(1)),
                                  noisy_projection(plain, still, X, np.random.default_rng(1)))
    plain.params.update(shake_warp_px=0.07, shake_warp_half_shear=0.02)
    av = CATALOGUE["angular_velocity"].apply(plain, np.array([0.5]), run.dataset, np.random.default_rng(0))
    assert (av.warp_noise_px, av.warp_half_shear) == (0.07, 0.02)
    assert all(m.extra_rate is not None for m in av.true_motion.values())


def test_shake_warp_fit_and_pairing():
    """fit_saturating_law recovers an exact law; pair_keypoints pairs each keypoint with the nearest
    same-scale keypoint of the closest descriptor within the radius, and drops the rest."""
    from rspose.diagnosis.paired_renders import pair_keypoints
    from rspose.validation.measurements.shake_warp import fit_saturating_law

    s = np.array([0.004, 0.01, 0.02, 0.05, 0.08])
    k, half = fit_saturating_law(s, warp_noise_px(s, 0.09, 0.007), np.full(5, 1000))
    assert (k, half) == (pytest.approx(0.09, rel=1e-4), pytest.approx(0.007, rel=1e-3))
    rng = np.random.default_rng(2)
    kA = np.c_[rng.uniform(0, 400, (30, 2)), np.full(30, 2.0), np.zeros(30)]
    dA = rng.integers(0, 60, (30, 128)).astype(np.uint8)
    kB = kA.copy()
    kB[:, :2] += 0.3
    kB[5, 2] = 3.0          # another scale: not paired
    pred = kA[:, :2].copy()
    pred[7] = np.nan         # no prediction: not paired
    m = pair_keypoints(kA, dA, kB, dA.copy(), pred, 2.0)
    assert sorted(m[:, 0]) == [i for i in range(30) if i not in (5, 7)]
    assert np.array_equal(m[:, 0], m[:, 1])


def test_shake_warp_measurement_on_paired_renders(tmp_path):
    """One rendered frame at 0.9 rad/s: the shaken keypoints scatter about their points' exact
    projections more than those of a turned but unsheared frame, by a fraction of a pixel. The binned
    table is the one the CLI writes."""
    from conftest import load_script

    from rspose.validation.measurements import shake_warp as sw

    pairs = sw.paired_shake_differences("diag", [9301], [0.9], [1], radius=4.0, baseline_turn=0.003)
    assert set(pairs.kind) == {"shake", "moved"} and (pairs.shear >= 0).all()
    t = sw.binned_shear_table(pairs, tail_px=1.0)
    assert len(t) == len(sw.SHEAR_BINS) - 1 and t.n_shake.sum() == (pairs.kind == "shake").sum()
    used = t[t.n_shake >= 300]
    assert len(used) >= 2 and used.n_moved.min() >= 300
    assert used.sigma_moved_px.between(0.04, 0.2).all()
    assert (used.excess_px > 0.03).all() and (used.excess_px < 0.3).all()
    out = tmp_path / "warp.csv"
    assert load_script("measure_shake_warp_noise").main(["--seeds", "9301", "--frames", "1", "--magnitudes", "0.9",
                                                         "--csv", str(out)]) == 0
    pd.testing.assert_frame_equal(pd.read_csv(out), t)
