"""Babbling schedules: slow ramps with p2 = p3, as in section 3.2."""

import numpy as np
import pytest

from pdmap.acquisition import babbling
from pdmap.acquisition.babbling import piecewise_linear, planar_babbling
from pdmap.errors import UnitsWarning


def test_planar_babbling_has_the_paper_size_and_covers_the_protocol():
    times, p = planar_babbling()
    assert p.shape == (734, 3)
    np.testing.assert_allclose(np.diff(times), 0.25)
    np.testing.assert_array_equal(p[:, 1], p[:, 2])
    assert p.min() == 0.0
    assert p.max() == pytest.approx(100.0, abs=2.0)
    p1, p23 = p[:, 0], p[:, 1]
    assert np.any((p1 > 90) & (p23 == 0))  # p1 alone
    assert np.any((p23 > 90) & (p1 == 0))  # p23 alone
    assert np.any((p1 > 90) & (p23 > 90))  # both
    assert np.any(
        (np.abs(p1 - p23) < 5)
        & (p1 > 40)
        & (p1 < 60)
        & (np.diff(p1, prepend=0) > 0)
        & (np.diff(p23, prepend=0) < 0)
    )  # crossing
    assert np.abs(np.diff(p, axis=0)).max() < 3.0  # slow: < 3 kPa per sample


def test_sizes_and_rates_are_parameters():
    times, p = planar_babbling(100, 10.0, 50.0)
    assert len(times) == 100
    assert times[-1] == pytest.approx(9.9)
    assert p.max() <= 50.0
    with pytest.raises(ValueError, match="at least 2 samples"):
        planar_babbling(1)


def test_piecewise_linear_ramps():
    t, p = piecewise_linear([0, 1, 3], [0, 10, 0], 0.5)
    np.testing.assert_allclose(t, [0, 0.5, 1, 1.5, 2, 2.5, 3])
    np.testing.assert_allclose(p[:, 0], [0, 5, 10, 7.5, 5, 2.5, 0])
    with pytest.raises(ValueError, match="knot"):
        piecewise_linear([0, 2, 1], [0, 1, 2], 0.1)


def test_spatial_babbling_covers_the_cube_not_only_its_edges():
    """The default run (2,400 samples, 10 min at 4 Hz) visits 104 of the 125 cells of a 5x5x5
    grid over the cube (83 %; seeds 1-4: 82-89 %, 4,800 samples: 97 %); the planar protocol,
    on the plane p2 = p3, visits 21 (17 %)."""
    times, p = babbling.spatial_babbling()
    assert p.shape == (2400, 3)
    np.testing.assert_allclose(np.diff(times), 0.25)
    assert babbling.cube_coverage(p, 100.0) >= 0.8
    assert babbling.cube_coverage(planar_babbling(2400)[1], 100.0) <= 0.2
    assert babbling.cube_coverage(babbling.spatial_babbling(4800)[1], 100.0) >= 0.95
    high, low = p > 99.0, p < 1.0
    for chambers in ([0], [1], [2], [0, 1], [1, 2], [0, 2], [0, 1, 2]):
        others = [c for c in range(3) if c not in chambers]
        assert np.any(high[:, chambers].all(axis=1) & low[:, others].all(axis=1)), chambers
    for level in babbling.SPATIAL_RING_LEVELS:  # every direction at both ring levels
        on_ring = np.abs(p.sum(axis=1) - 150.0 * level) < 1e-9
        theta = np.arctan2(
            np.sqrt(3) * (p[on_ring, 1] - p[on_ring, 2]),
            2 * p[on_ring, 0] - p[on_ring, 1] - p[on_ring, 2],
        )
        assert np.histogram(theta, bins=12, range=(-np.pi, np.pi))[0].min() > 0, level


def test_spatial_babbling_is_slow_bounded_and_seeded():
    def run(seed, **kwargs):
        return babbling.spatial_babbling(
            2400, sample_rate_hz=5.0, max_pressure_kpa=120.0, seed=seed, **kwargs
        )[1]

    p = run(3)
    assert p.min() >= 0.0
    assert p.max() <= 120.0
    assert np.abs(np.diff(p, axis=0)).max() <= babbling.SLOW_RATE_KPA_PER_S / 5.0 + 1e-9
    np.testing.assert_array_equal(p[0], 0.0)  # from the vented robot
    np.testing.assert_array_equal(p, run(3))
    # the seed moves only the waypoints, after the fixed part (1637 samples here)
    first_difference = np.flatnonzero(np.any(p != run(4), axis=1))[0]
    assert 1637 <= first_difference < 1700
    assert np.abs(np.diff(run(3, rate_kpa_per_s=16.0), axis=0)).max() == pytest.approx(3.2)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"n_samples": 500}, ValueError, "fixed part"),
        ({"n_samples": 2400.0}, TypeError, "n_samples"),
        ({"sample_rate_hz": 0.0}, ValueError, "sample_rate_hz"),
        ({"max_pressure_kpa": -100.0}, ValueError, "max_pressure_kpa"),
        ({"rate_kpa_per_s": float("nan")}, ValueError, "rate_kpa_per_s"),
        ({"hold_s": -1.0}, ValueError, "hold_s"),
        ({"ring_points": 2}, ValueError, "ring_points"),
        ({"seed": -1}, ValueError, "seed"),
    ],
)
def test_spatial_babbling_refuses_bad_inputs(kwargs, error, match):
    with pytest.raises(error, match=match):
        babbling.spatial_babbling(**kwargs)


def test_spatial_babbling_warns_of_a_maximum_in_bar():
    with pytest.warns(UnitsWarning, match="bar or Pa"):
        babbling.spatial_babbling(600, max_pressure_kpa=1.2)


def test_pressure_rings_and_cube_coverage():
    ring = babbling.pressure_ring(0.5, 6)
    assert ring.shape == (7, 3)
    np.testing.assert_allclose(ring[0], [0.5, 0.125, 0.125])
    np.testing.assert_allclose(ring[-1], ring[0])  # closed
    np.testing.assert_allclose(ring.sum(axis=1), 0.75)
    with pytest.raises(ValueError, match="level"):
        babbling.pressure_ring(1.5, 6)
    assert babbling.cube_coverage([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]], 100.0) == 1 / 125
    corners = [[0.0, 0.0, 0.0], [100.0, 100.0, 100.0]]
    assert babbling.cube_coverage(corners, 100.0, cells_per_axis=1) == 1.0
    assert babbling.cube_coverage(corners, 100.0, cells_per_axis=2) == 2 / 8
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        babbling.cube_coverage([[0.0, 0.0]], 100.0)
