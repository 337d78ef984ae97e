"""The motion-blur keypoint-noise law of the motion_blur effect (rspose.diagnosis.blur) and its
measurement on paired renders (scripts/measure_blur_response.py)."""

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
    fraction of a pixel, more than across it, and far less than a box of that length would."""
    from conftest import load_script

    mb = load_script("measure_blur_response")
    out = tmp_path / "blur.csv"
    assert mb.main(["--seeds", "9401", "--frames", "5", "--exposures", "0.01", "--min-pairs", "50",
                    "--csv", str(out)]) == 0
    t = pd.read_csv(out)
    short, long_ = t[t.L_hi <= 1.0], t[(t.L_lo >= 3.0) & (t.n_blur >= 50)]
    assert len(short) == 2 and len(long_) >= 2
    assert ((short.yield_blur / short.yield_base).between(0.9, 1.1)).all()
    assert (long_.yield_blur < 0.5 * long_.yield_base).all()
    assert (short.excess_along_px < 0.03).all()
    assert (long_.excess_along_px > 0.05).all() and (long_.excess_along_px < 0.5 * long_.box_model_px).all()
    assert long_.excess_along_px.mean() > long_.excess_across_px.mean()
    # The table refits without rendering.
    assert mb.main(["--from-csv", str(out), "--min-pairs", "50"]) == 0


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
