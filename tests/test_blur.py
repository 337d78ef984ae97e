"""The motion-blur keypoint-noise law of the motion_blur effect (rspose.diagnosis.blur) and its
measurement on paired renders (rspose.validation.measurements.blur_response, scripts/measure_blur_response.py)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rspose.diagnosis.blur import blur_noise_px, fit_blur_law
from rspose.diagnosis.fitters.motion_blur import blur_chi_square_fit


def test_blur_law_fit_recovers_its_parameters():
    """``fit_blur_law`` reads (k_b, L_0, r_b) back from binned excesses: exactly when they follow the
    law, and the bins it is given no weight do not count."""
    L = np.array([0.2, 0.7, 1.5, 2.4, 3.5, 4.8, 6.9, 8.5])
    along = blur_noise_px(L, 0.06, 0.9)
    k, L0, r = fit_blur_law(L, along, 0.45 * along, np.full(len(L), 1000.0))
    assert (k, L0, r) == pytest.approx((0.06, 0.9, 0.45), abs=1e-6)
    spoiled = along.copy()
    spoiled[-1] = 5.0
    w = np.full(len(L), 1000.0)
    w[-1] = 0.0
    assert fit_blur_law(L, spoiled, 0.45 * along, w) == pytest.approx((0.06, 0.9, 0.45), abs=1e-6)
    assert blur_noise_px(0.5, 0.06, 0.9) == 0.0 and blur_noise_px(2.9, 0.06, 0.9) == pytest.approx(0.12)


def test_blur_response_measurement_on_paired_renders(tmp_path):
    """One rendered frame at a 10 ms exposure: features smeared over a few pixels are lost far more
    often than in the turned unblurred frame, and the survivors stray along the image motion by a
    fraction of a pixel, more than across it, and far less than a box of that length would. The CLI
    refits the written table without rendering, to the same law."""
    from conftest import load_script

    from rspose.validation.measurements import blur_response as br

    t = br.binned_table(br.render_pairs("diag", [9401], [5], [0.01], radius=4.0, baseline_turn=0.003))
    short, long_ = t[t.L_hi <= 1.0], t[(t.L_lo >= 3.0) & (t.n_blur >= 50)]
    assert len(short) == 2 and len(long_) >= 2
    assert ((short.yield_blur / short.yield_base).between(0.9, 1.1)).all()
    assert (long_.yield_blur < 0.5 * long_.yield_base).all()
    assert (short.excess_along_px < 0.03).all()
    assert (long_.excess_along_px > 0.05).all() and (long_.excess_along_px < 0.5 * long_.box_model_px).all()
    assert long_.excess_along_px.mean() > long_.excess_across_px.mean()
    law = br.fit_law(t, 50)
    np.testing.assert_allclose(t.law_along_px, blur_noise_px(t.median_L_px.to_numpy(float), *law[:2]))
    out = tmp_path / "blur.csv"
    t.to_csv(out, index=False)
    refit = tmp_path / "refit.csv"
    assert load_script("measure_blur_response").main(["--from-csv", str(out), "--min-pairs", "50",
                                                      "--csv", str(refit)]) == 0
    pd.testing.assert_frame_equal(pd.read_csv(refit), pd.read_csv(out))


def test_blur_response_helpers():
    """Components along and across the image motion, the clipped excess and the 1-D MAD sigma."""
    from rspose.validation.measurements.blur_response import along_across, excess, mad_sigma

    al, ac = along_across(np.array([[1.0, 2.0], [3.0, 0.0]]), np.array([[2.0, 0.0], [0.0, -5.0]]))
    np.testing.assert_allclose(al, [1.0, 0.0])
    np.testing.assert_allclose(ac, [2.0, 3.0])
    assert excess(0.5, 0.3) == pytest.approx(0.4) and excess(0.2, 0.3) == 0.0 and np.isnan(excess(np.nan, 0.1))
    assert mad_sigma(np.array([0.0, 1.0, 2.0])) == pytest.approx(1.4826) and np.isnan(mad_sigma(np.array([1.0])))


def test_blur_chi_square_fit_inverts_the_twin_curve_and_ignores_empty_bins():
    """Twin runs whose statistic grows as tau^2 per bin: a real statistic on that curve gives its
    exposure back; a bin some twin run left empty (NaN) is ignored, not fatal; a misfit widens the
    interval; no usable bin gives 0."""
    grid = np.array([0.0, 0.01, 0.02, 0.04, 0.08])
    gain = np.array([0.5, 1.0, 2.0, 4.0])                        # per-bin growth, stat = gain * (tau/0.01)^2
    twin = 0.01 + gain[None, :] * (grid[:, None] / 0.01) ** 2
    s_real = 0.01 + gain * (0.03 / 0.01) ** 2
    var, n = np.full(4, 0.25), np.full(4, 500)
    tau, (lo, hi), used = blur_chi_square_fit(grid, twin, s_real, var, n)
    assert used == 4 and tau == pytest.approx(0.03, abs=1e-4) and lo < 0.03 < hi and hi - lo < 1e-3
    holed = twin.copy()
    holed[3:, 3] = np.nan                                        # the fastest bin, empty at long exposures
    tau2, _, used2 = blur_chi_square_fit(grid, holed, s_real, var, n)
    assert used2 == 3 and tau2 == pytest.approx(0.03, abs=1e-4)
    bent = s_real + np.array([2.0, -2.0, 2.0, -2.0])             # off the curve by four times its noise
    _, (lo3, hi3), _ = blur_chi_square_fit(grid, twin, bent, var, n)
    assert hi3 - lo3 > 3 * (hi - lo)
    assert blur_chi_square_fit(grid, twin, s_real, var, np.zeros(4)) == (0.0, (0.0, 0.0), 0)
