"""The column schema: one training vector, columns by name, units checks that never skip."""

import numpy as np
import pytest

import pdmap
from pdmap.acquisition.history import with_history
from pdmap.acquisition.schema import PLANAR, SPATIAL, Schema, unit_of
from pdmap.errors import UnitsWarning


def test_the_planar_vector_takes_p23_as_the_mean_of_chambers_2_and_3():
    chambers = np.array([[10.0, 20.0, 30.0], [0.0, 50.0, 50.0]])
    shape = np.array([[125.0, 0.004], [130.0, -0.002]])
    X = PLANAR.vector(chambers, shape)
    np.testing.assert_array_equal(X, [[10.0, 25.0, 125.0, 0.004], [0.0, 50.0, 130.0, -0.002]])
    # and a command for p23 sets both chambers to it
    np.testing.assert_array_equal(PLANAR.chamber_command([[10.0, 25.0]]), [[10.0, 25.0, 25.0]])


def test_the_spatial_vector_keeps_three_chambers_and_the_curvature_vector():
    X = SPATIAL.vector([[1.0, 2.0, 3.0]], [[120.0, 0.001, -0.002]])
    np.testing.assert_array_equal(X, [[1.0, 2.0, 3.0, 120.0, 0.001, -0.002]])
    assert SPATIAL.pressures == ("p1_kpa", "p2_kpa", "p3_kpa")
    assert SPATIAL.shape == ("lambda_mm", "kappa_x_per_mm", "kappa_y_per_mm")
    np.testing.assert_array_equal(SPATIAL.take(X, "kappa_y_per_mm"), [-0.002])
    np.testing.assert_array_equal(SPATIAL.take(X, ["p3_kpa", "p1_kpa"]), [[3.0, 1.0]])


def test_a_query_fills_the_named_columns_and_leaves_the_rest_unknown():
    q = PLANAR.query(lambda_mm=[125.0, 130.0], kappa_per_mm=[0.0, 0.001])
    assert q.shape == (2, 4)
    assert np.isnan(q[:, :2]).all()
    np.testing.assert_array_equal(q[:, 3], [0.0, 0.001])
    with pytest.raises(ValueError, match="has no column 'kappa_mm'; its columns"):
        PLANAR.query(kappa_mm=[0.0])


def test_the_units_check_never_skips_a_table_silently():
    with pytest.raises(ValueError, match=r"planar' has 4 columns .* shape \(3, 6\)"):
        PLANAR.check(np.zeros((3, 6)))
    X = SPATIAL.vector([[10.0, 20.0, 30.0]] * 2, [[120.0, 1.5, 0.0], [125.0, 0.0, 0.0]])
    with pytest.warns(UnitsWarning, match=r"kappa_x_per_mm reaches 1.5: curvature in 1/m"):
        assert len(SPATIAL.check(X, "spatial data")) == 1
    lab = Schema.from_names(["pa_kpa", "angle"])
    with pytest.warns(UnitsWarning, match="angle: no unit pdmap knows"):
        lab.check([[10.0, 1.0], [20.0, 2.0]])


def test_units_from_names_and_a_labs_own_columns():
    assert unit_of("kappa_x_per_mm") == "1/mm"
    assert unit_of("tip_y_mm") == "mm"
    assert unit_of("p1") is None
    lab = Schema.from_names(["pa_kpa", "pb_kpa", "pc_kpa", "tip_x_mm", "tip_y_mm"])
    assert lab.pressures == ("pa_kpa", "pb_kpa", "pc_kpa")
    assert [lab[n].chambers for n in lab.pressures] == [(0,), (1,), (2,)]
    assert lab.shape == ("tip_x_mm", "tip_y_mm")
    with pytest.warns(UnitsWarning, match="tip_x_mm reaches 3000"):
        lab.check([[10, 10, 10, 3000.0, 0.0], [20, 20, 20, 0.0, 50.0]])


def test_history_by_hand_on_a_small_table():
    X = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0], [4.0, 40.0], [5.0, 50.0]])
    series = [7, 7, 7, 8, 8]
    out = with_history(X, lags=[1, 2], columns=[0], series=series)
    # run 7: rows 0-2; run 8: rows 3-4; before a run's start, its first value
    np.testing.assert_array_equal(out[:, 2], [1.0, 1.0, 2.0, 4.0, 4.0])  # t - 1
    np.testing.assert_array_equal(out[:, 3], [1.0, 1.0, 1.0, 4.0, 4.0])  # t - 2
    np.testing.assert_array_equal(out[:, :2], X)
    np.testing.assert_array_equal(pdmap.with_history(X, [1], [1])[:, 2], [10, 10, 20, 30, 40])
    named = PLANAR.with_history([1, 2], ["p1_kpa"])
    assert named.names[4:] == ("lag1_p1_kpa", "lag2_p1_kpa")
    assert named["lag2_p1_kpa"].role == "history"
    assert named["lag2_p1_kpa"].unit == "kPa"
    assert Schema.from_names(named.names)["lag2_p1_kpa"].lag == 2


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"lags": [0], "columns": [0]}, ValueError, "lag must be an integer of at least 1"),
        ({"lags": [1.5], "columns": [0]}, TypeError, "lag must be an integer"),
        ({"lags": [1], "columns": [2]}, ValueError, "column 2 does not exist"),
        ({"lags": [], "columns": [0]}, ValueError, "at least one lag"),
        ({"lags": [1], "columns": [0], "series": [1, 2, 1, 1, 1]}, ValueError, "comes back"),
        ({"lags": [1], "columns": [0], "series": [1, 1]}, ValueError, "2 ids for 5 rows"),
    ],
)
def test_history_refuses_bad_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        with_history(np.zeros((5, 2)), **kwargs)


@pytest.mark.parametrize(
    ("factor", "column", "match"),
    [
        (0.1, 2, r"lambda_mm never exceeds 14: lengths in m, cm or inches"),  # cm
        (1 / 25.4, 2, r"lambda_mm never exceeds 5.51\d*: lengths in m, cm or inches"),  # inches
        (10.0, 3, r"kappa_per_mm reaches 0.08, a bend radius of 12 mm: curvature in 1/cm"),
        (1000.0, 3, r"kappa_per_mm reaches 8: curvature in 1/m"),
    ],
)
def test_lengths_and_curvatures_in_other_units_warn(factor, column, match):
    X = np.array([[10.0, 20.0, 120.0, 0.008], [30.0, 0.0, 140.0, -0.004]])
    X[:, column] *= factor
    with pytest.warns(UnitsWarning, match=match):
        PLANAR.check(X, "data")
    assert PLANAR.check(np.array([[10.0, 20.0, 120.0, 0.008], [30.0, 0.0, 140.0, -0.004]])) == []


def test_shapes_given_transposed_and_a_labs_chambers_are_not_guessed():
    with pytest.raises(ValueError, match=r"shapes \(n, 2\).*got \(2, 3\) and \(2, 3\)"):
        PLANAR.vector(np.zeros((2, 3)), np.zeros((2, 3)))  # (2, n) shapes for n = 3
    with pytest.raises(ValueError, match=r"got .* and \(3, 2\)"):
        PLANAR.vector(np.zeros((2, 3)), np.zeros((3, 2)))  # one row too many
    mixed = Schema.from_names(["p1_kpa", "p23_kpa", "p4_kpa", "lambda_mm"])
    assert mixed["p4_kpa"].chambers == (3,)  # chambers 0-2 are p1's and p23's
    with pytest.raises(ValueError, match="drives 4 chambers, not 3"):
        mixed.chamber_command([[10.0, 20.0, 30.0]])
    assert Schema.from_names(["lagoon_depth_mm"])["lagoon_depth_mm"].role == "shape"
    with pytest.raises(ValueError, match="lag must be an integer of at least 1"):
        PLANAR.with_history([0], ["p1_kpa"])
