"""The faster fits the tuned baselines' cross-validation makes predict what the plain fits predict:
the RBF system reduced once for every smoothing, the neighbours searched once for every k."""

import numpy as np
import pytest
from scipy.interpolate import RBFInterpolator

from pdmap.analysis import evaluation
from pdmap.analysis.rbf_validation import RbfSystem, monomial_powers

SETTINGS = [
    ("thin_plate_spline", None),
    ("cubic", None),
    ("quintic", None),
    ("multiquadric", 1.0),
    ("multiquadric", 3.0),
    ("gaussian", 1.0),
    ("gaussian", 3.0),
]


def noisy_surface(n, ndim, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(size=(n, ndim))
    y = np.column_stack([np.sin(3 * x.sum(axis=1)), x[:, 0] ** 2])
    return x, y + 0.01 * rng.standard_normal(y.shape), rng.uniform(size=(40, ndim))


@pytest.mark.parametrize("ndim", [1, 2, 3])
@pytest.mark.parametrize(("kernel", "epsilon"), SETTINGS)
def test_every_smoothing_predicts_what_scipy_predicts(ndim, kernel, epsilon):
    x, y, query = noisy_surface(120, ndim)
    system = RbfSystem(x, y, kernel, epsilon)
    shape = {} if epsilon is None else {"epsilon": epsilon}
    for smoothing in (1e-3, 1e-1, 10.0):
        expected = RBFInterpolator(x, y, kernel=kernel, smoothing=smoothing, **shape)(query)
        np.testing.assert_allclose(system.predictor(smoothing)(query), expected, atol=1e-9)


def test_the_monomials_are_those_of_each_degree():
    assert monomial_powers(2, 0).tolist() == [[0, 0]]
    assert sorted(map(tuple, monomial_powers(2, 2))) == [
        (0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (2, 0)
    ]
    assert len(monomial_powers(3, 2)) == 10  # C(3 + 2, 2)


def test_bad_settings_are_refused_by_name():
    x, y, _ = noisy_surface(20, 2)
    with pytest.raises(ValueError, match="kernel must be one of"):
        RbfSystem(x, y, "linear_spline")
    with pytest.raises(ValueError, match="needs an epsilon"):
        RbfSystem(x, y, "gaussian")
    with pytest.raises(ValueError, match="at least 6 points"):
        RbfSystem(x[:4], y[:4], "quintic")
    y[3, 1] = np.nan
    with pytest.raises(ValueError, match="row 3 is not finite"):
        RbfSystem(x, y, "cubic")


@pytest.mark.parametrize("baseline", [evaluation.RBF, evaluation.KNN], ids=["RBF", "KNN"])
def test_the_cross_validation_chooses_as_the_plain_fits_would(baseline):
    """The same cross-validated error for every setting of the grid, and the same choice."""
    from pdmap.analysis.tuning import cross_validate

    x, y, _ = noisy_surface(150, 2, seed=3)
    scaled = np.column_stack([y[:, 0], x])
    scaled = (scaled - scaled.min(axis=0)) / np.ptp(scaled, axis=0)
    known = np.array([False, True, True])
    fast = cross_validate(baseline.validation_fit, scaled, known, baseline.grid)
    plain = cross_validate(baseline.fit, scaled, known, baseline.grid)
    assert fast.params == plain.params
    np.testing.assert_allclose(fast.errors_pct, plain.errors_pct, rtol=1e-8)


@pytest.mark.parametrize("weights", ["uniform", "distance"])
def test_the_shared_neighbour_search_predicts_what_scikit_learn_predicts(weights):
    from sklearn.neighbors import KNeighborsRegressor

    from pdmap.analysis.baselines import KNN_COUNTS, _knn_for_validation

    x, y, query = noisy_surface(150, 2)
    query = np.vstack([query, x[:3]])  # queries on training rows: their own value
    for k in (*KNN_COUNTS, 400):  # 400: more than the rows, all of them
        model = KNeighborsRegressor(n_neighbors=min(k, len(x)), weights=weights).fit(x, y)
        predicted = _knn_for_validation(x, y, 0, k, weights)[0](query)
        np.testing.assert_allclose(predicted, model.predict(query), atol=1e-12)
    assert _knn_for_validation(x, y, 0, 5, "distance")[0](x[:3]) == pytest.approx(y[:3])
