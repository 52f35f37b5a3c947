"""The Gaussian process baseline: scikit-learn's model and search, computed with less work."""

import numpy as np
import pytest
from scipy.optimize import approx_fprime
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

from pdmap.analysis import gaussian_process


def surface(n, ndim, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(size=(n, ndim))
    y = np.column_stack([np.sin(3 * x.sum(axis=1)), x[:, 0] ** 2])
    return x, y + 0.02 * rng.standard_normal(y.shape), rng.uniform(size=(30, ndim))


def scikit_learn(x, y):
    kernel = ConstantKernel() * Matern(
        length_scale=np.full(x.shape[1], 0.3), nu=2.5
    ) + WhiteKernel(1e-3)
    return GaussianProcessRegressor(kernel, normalize_y=True, random_state=0).fit(x, y)


@pytest.mark.parametrize("ndim", [1, 2, 3])
def test_the_fit_is_scikit_learns(ndim):
    x, y, query = surface(120, ndim)
    mine, theirs = gaussian_process.fit(x, y), scikit_learn(x, y)
    theta = np.log([mine.constant, *mine.length_scales, mine.noise])
    np.testing.assert_allclose(theta, theirs.kernel_.theta, atol=1e-6)
    np.testing.assert_allclose(mine.predict(query), theirs.predict(query), atol=1e-8)


def test_the_gradient_is_the_likelihoods():
    x, y, _ = surface(60, 2, seed=1)
    standard = (y - y.mean(axis=0)) / y.std(axis=0)
    theta = np.log([2.0, 0.4, 0.7, 1e-2])
    value, gradient = gaussian_process.negative_log_likelihood(theta, x, standard)
    numeric = approx_fprime(
        theta, lambda t: gaussian_process.negative_log_likelihood(t, x, standard)[0], 1e-6
    )
    np.testing.assert_allclose(gradient, numeric, rtol=1e-4, atol=1e-4)
    theirs = scikit_learn(x, y)
    lml, lml_gradient = theirs.log_marginal_likelihood(theta, eval_gradient=True)
    assert value == pytest.approx(-lml, rel=1e-10)
    np.testing.assert_allclose(gradient, -lml_gradient, rtol=1e-8)


def test_a_constant_output_is_predicted_as_that_constant():
    x, y, query = surface(40, 2)
    y[:, 1] = 7.0
    np.testing.assert_allclose(gaussian_process.fit(x, y).predict(query)[:, 1], 7.0, atol=1e-9)


@pytest.mark.parametrize(
    "rows", [np.zeros((1, 2)), np.array([[0.0, np.nan], [1.0, 2.0], [2.0, 3.0]])]
)
def test_too_few_or_missing_rows_are_refused(rows):
    with pytest.raises(ValueError, match="at least 2 finite rows"):
        gaussian_process.fit(rows, np.ones(len(rows)))
