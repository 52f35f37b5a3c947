"""The simulated segment: equation 3 solved forwards and backwards."""

import numpy as np
import pytest

from pdmap.physics.robot import SegmentParameters, SimulatedSegment, arc_shape_functions

WEIGHTLESS = SegmentParameters(mount="none")


@pytest.fixture(scope="module")
def built():
    """A segment with fabrication errors (seeded)."""
    return SimulatedSegment.with_fabrication_errors(seed=3)


def test_gradient_matches_finite_differences_of_the_energy(built):
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = np.array([rng.uniform(110, 170), *rng.uniform(-0.01, 0.01, 2)])
        p = rng.uniform(0, 120, 3)
        h = np.array([1e-4, 1e-8, 1e-8])
        fd = [(built.energy(q + e, p) - built.energy(q - e, p)) / (2 * e.sum()) for e in np.diag(h)]
        np.testing.assert_allclose(built.gradient(q, p), fd, rtol=1e-5, atol=1e-2)


def test_arc_shape_functions_are_continuous_where_series_meet_closed_forms():
    below, above = arc_shape_functions(0.25 - 1e-12), arc_shape_functions(0.25 + 1e-12)
    np.testing.assert_allclose(np.array(below), np.array(above), rtol=1e-10)
    # G0(c²) = sin c / c at c = 1
    assert arc_shape_functions(1.0)[0][0] == pytest.approx(np.sin(1.0))


def test_forward_then_inverse_returns_the_pressures(built):
    rng = np.random.default_rng(7)
    for p in rng.uniform(0, 120, (8, 3)):
        q = built.equilibrium(p)
        np.testing.assert_allclose(built.pressures(q), p, rtol=1e-6, atol=1e-6)


def test_planar_forward_then_inverse_returns_the_pressures(built):
    for p1, p23 in [(0.0, 0.0), (100.0, 0.0), (0.0, 100.0), (40.0, 90.0), (120.0, 120.0)]:
        back = built.planar_pressures(*built.planar_equilibrium(p1, p23))
        np.testing.assert_allclose(back, [p1, p23], rtol=1e-6, atol=1e-6)


def test_zero_pressure_gives_the_rest_shape():
    seg = SimulatedSegment.with_fabrication_errors(seed=5, params=WEIGHTLESS)
    q = seg.equilibrium(np.zeros(3))
    np.testing.assert_allclose(q[0], WEIGHTLESS.rest_length_mm, rtol=1e-12)
    np.testing.assert_allclose(q[1:], seg.fabrication.rest_curvature_per_mm, atol=1e-14)


def test_hanging_weight_stretches_by_the_gent_law():
    # straight and hanging: the body's mean point moves by dλ/2, so A_m W'(s) = w/2
    seg = SimulatedSegment()
    q = seg.equilibrium(np.zeros(3))
    assert q[1:] == pytest.approx([0.0, 0.0], abs=1e-15)
    p = seg.params
    force = p.body_area_mm2 * seg._gent_slope(q[0] / p.rest_length_mm)
    assert force == pytest.approx(p.weight_mn / 2, rel=1e-9)
    assert 0.2 < q[0] - p.rest_length_mm < 0.6  # mm, for a 67 g body


def test_symmetric_chambers_with_equal_pressures_do_not_bend():
    seg = SimulatedSegment()
    for p in [30.0, 80.0, 120.0]:
        lam, kappa = seg.planar_equilibrium(p, p)
        assert kappa == pytest.approx(0.0, abs=1e-12)
        assert lam > seg.params.rest_length_mm


def test_pure_extension_bends_slightly_when_fabrication_is_imperfect(built):
    _, kappa = built.planar_equilibrium(100.0, 100.0)
    _, bend_p1 = built.planar_equilibrium(100.0, 0.0)
    assert 1e-5 < abs(kappa) < 0.1 * abs(bend_p1)


def test_raising_p1_alone_raises_curvature_monotonically(built):
    kappas = [built.planar_equilibrium(p1, 0.0)[1] for p1 in np.linspace(0, 120, 13)]
    assert np.all(np.diff(kappas) > 0)
    assert kappas[-1] > 0.005  # 1/mm: a bend of tens of degrees, away from chamber 1


def test_raising_p23_alone_bends_the_other_way_and_elongates_more():
    seg = SimulatedSegment()
    lam1, k1 = seg.planar_equilibrium(100.0, 0.0)
    lam23, k23 = seg.planar_equilibrium(0.0, 100.0)
    assert k1 > 0 > k23
    # two chambers push: the same |κ| comes with a longer backbone
    assert lam23 > lam1


def test_the_braid_locks():
    seg = SimulatedSegment(SegmentParameters(youngs_modulus_kpa=50.0, mount="none"))
    stretch = [seg.planar_equilibrium(p, p)[0] / 120.0 for p in (100.0, 400.0, 1600.0, 6400.0)]
    assert np.all(np.diff(stretch) > 0)
    assert stretch[-1] < seg.params.stretch_limit
    # each quadrupling of pressure buys less stretch
    assert np.all(np.diff(stretch, 2) < 0)


def test_invalid_parameters_are_rejected():
    with pytest.raises(ValueError, match="mount"):
        SegmentParameters(mount="sideways")
    with pytest.raises(ValueError, match="inside the body"):
        SegmentParameters(chamber_offset_mm=12.0)


@pytest.mark.parametrize("bad", [[50.0, 20.0], [[1.0, 2.0, 3.0, 4.0]], np.zeros((2, 3, 3)), 5.0])
def test_points_of_the_wrong_shape_are_refused_not_read_past(built, bad):
    with pytest.raises(ValueError, match=r"expected one point \(3,\) or points \(n, 3\)"):
        built.equilibrium(bad)
    with pytest.raises(ValueError, match="expected one point"):
        built.gradient(bad, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="expected one point"):
        built.pressures(bad)


def test_many_points_at_once_equal_one_at_a_time(built):
    pressures = np.random.default_rng(2).uniform(0, 120, (6, 3))
    together = built.equilibrium(pressures)
    np.testing.assert_allclose(
        together, [built.equilibrium(p) for p in pressures], rtol=0, atol=1e-12
    )
    lam, kappa = built.planar_equilibrium(pressures[:, 0], pressures[:, 1])
    back = built.planar_pressures(lam, kappa)
    np.testing.assert_allclose(np.column_stack(back), pressures[:, :2], atol=1e-6)
