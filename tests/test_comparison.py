"""Two runs of one dataset compared frame by frame (rspose.comparison)."""

import numpy as np
import pandas as pd
import pytest

from rspose.comparison import compare_runs


def _frames(rot_mrad, ctr_cm, speed_err, status=None):
    n = len(rot_mrad)
    return pd.DataFrame({"frame_id": np.arange(1, 2 * n, 2), "method": "rs_refined",
                         "status": status if status is not None else ["ok"] * n,
                         "dtheta_rad": np.asarray(rot_mrad) / 1e3, "dt_m": np.asarray(ctr_cm) / 100,
                         "speed_est_kmh": 40.0 + np.asarray(speed_err), "speed_gt_kmh": 40.0})


def test_a_shift_of_every_frame_is_a_change_and_identical_runs_are_not():
    rng = np.random.default_rng(0)
    rot, ctr, spd = rng.lognormal(-1.5, 0.5, 60), rng.lognormal(-1, 0.5, 60), rng.normal(0, 0.3, 60)
    a = _frames(rot, ctr, spd)
    same = {r["quantity"]: r for r in compare_runs(a, a, "rs_refined")}
    for q in ("rotation_mrad", "centre_cm", "speed_kmh"):
        assert same[q]["median_diff"] == 0 and same[q]["ci_low"] == 0 == same[q]["ci_high"] and same[q]["sign_test_p"] == 1
    worse = {r["quantity"]: r for r in compare_runs(a, _frames(rot + 0.05, ctr, spd), "rs_refined")}
    w = worse["rotation_mrad"]
    assert w["median_diff"] == pytest.approx(0.05) and w["ci_low"] > 0 and w["B_worse_frames"] == 60
    assert w["sign_test_p"] < 1e-15 and worse["centre_cm"]["median_diff"] == 0


def test_only_frames_both_runs_estimated_and_finite_quantities_count():
    a = _frames([0.1, 0.2, 0.3, 0.4], [1, 1, 1, 1], [np.nan] * 4, status=["ok", "ok", "not_converged", "ransac_failed"])
    b = _frames([0.2, 0.3, 0.4, 9.0], [1, 1, 1, 1], [np.nan] * 4, status=["ok", "implausible", "ok", "ok"])
    rows = {r["quantity"]: r for r in compare_runs(a, b, "rs_refined")}
    assert rows["rotation_mrad"]["n_frames"] == 3                     # the failed frame of A is left out
    assert rows["rotation_mrad"]["median_diff"] == pytest.approx(0.1)
    assert "speed_kmh" not in rows                                    # a global shutter: no speed
    assert compare_runs(a, b, "gs_refined") == []
