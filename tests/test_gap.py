"""The gap's distances, its noise floor and the perfect-twin gap (rspose.diagnosis.gap)."""

import numpy as np
import pytest

from rspose.diagnosis import gap as G


def _run(rng, n, scale=1.0):
    """One run's per-frame samples: the norm of a 3-D Gaussian error and the size of a 1-D one."""
    return {"dtheta_rad": scale * 1e-4 * np.linalg.norm(rng.normal(size=(n, 3)), axis=1),
            "speed_err_kmh": scale * np.abs(rng.normal(size=n))}


def test_perfect_twin_gap_of_known_shifts():
    base = np.array([1e-4, 2e-4, 4e-4])
    runs = [{"dtheta_rad": base * 10**k} for k in (0.0, 0.1, 0.3)]
    # Pairwise distances 0.1, 0.3 and 0.2 decades: their mean.
    assert G.perfect_twin_gap(["dtheta_rad"], runs) == pytest.approx(0.2)
    assert np.isnan(G.perfect_twin_gap(["dtheta_rad"], runs[:1]))   # one run: no pair
    same = [{"dtheta_rad": base}] * 3
    assert G.perfect_twin_gap(["dtheta_rad"], same) == 0.0


def test_perfect_twin_gap_is_the_expected_gap_of_a_run_drawn_like_the_twin():
    """A real run drawn from the twin's own distribution has, on average, the perfect-twin gap."""
    rng = np.random.default_rng(7)
    names = ["dtheta_rad", "speed_err_kmh"]
    real_gaps, perfect = [], []
    for _ in range(400):
        real, *twins = [_run(rng, 6) for _ in range(4)]
        real_gaps.append(G.rms([G.distance(n, real[n], twins[0][n]) for n in names]))
        perfect.append(G.perfect_twin_gap(names, twins))
    assert np.mean(real_gaps) == pytest.approx(np.mean(perfect), rel=0.08)
    # A real run 2x the twin's errors is clearly above it (log10 2 = 0.30 decades in each quantity).
    shifted = []
    for _ in range(100):
        real, twin = _run(rng, 6, scale=2.0), _run(rng, 6)
        shifted.append(G.rms([G.distance(n, real[n], twin[n]) for n in names]))
    assert np.mean(shifted) > 1.5 * np.mean(perfect)


def test_pool_concatenates_every_run_per_quantity():
    runs = [{"dtheta_rad": np.array([1.0, 2.0])}, {"dtheta_rad": np.array([3.0])}]
    np.testing.assert_array_equal(G.pool(runs)["dtheta_rad"], [1.0, 2.0, 3.0])


def test_pooled_perfect_twin_gap_is_the_expected_gap_against_the_pooled_twin():
    """A real run drawn like the twin, compared with the pool of K = 3 twin runs, has on average the
    pooled perfect-twin gap (leave-one-out, scaled); and that gap is about sqrt((1 + 1/3) / 2) = 0.82
    of the gap against a single run."""
    rng = np.random.default_rng(11)
    names = ["dtheta_rad", "speed_err_kmh"]
    real_gaps, single_gaps, perfect = [], [], []
    for _ in range(600):
        real, *twins = [_run(rng, 12) for _ in range(4)]
        pooled = G.pool(twins)
        real_gaps.append(G.rms([G.distance(n, real[n], pooled[n]) for n in names]))
        single_gaps.append(G.rms([G.distance(n, real[n], twins[0][n]) for n in names]))
        perfect.append(G.pooled_perfect_twin_gap(names, twins))
    assert np.mean(real_gaps) == pytest.approx(np.mean(perfect), rel=0.08)
    assert np.mean(real_gaps) / np.mean(single_gaps) == pytest.approx(np.sqrt((1 + 1 / 3) / 2), rel=0.08)
    assert np.isnan(G.pooled_perfect_twin_gap(names, twins[:1]))


def test_pooled_floor_leaves_one_run_out():
    base = np.array([1e-4, 2e-4, 4e-4])
    runs = [base * 10**k for k in (0.0, 0.0, 0.6)]
    # Leaving out the shifted run: 0.6 decades from the median of the other two (identical) runs.
    scale = np.sqrt((1 + 1 / 3) / (1 + 1 / 2))
    assert G.pooled_floor("dtheta_rad", runs) == pytest.approx(0.6 * scale)
    assert G.pooled_floor("dtheta_rad", runs[:1]) == G.DEFAULT_MIN_FLOOR
