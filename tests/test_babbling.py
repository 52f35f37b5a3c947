"""Babbling schedules: slow ramps with p2 = p3, as in section 3.2."""

import numpy as np
import pytest

from pdmap.acquisition.babbling import piecewise_linear, planar_babbling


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
