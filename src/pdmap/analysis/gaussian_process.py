"""The Gaussian process baseline of notebook 05: scikit-learn's, computed with less work.

The model is scikit-learn's ``GaussianProcessRegressor(ConstantKernel() *
Matern(length_scale=0.3 per input, nu=2.5) + WhiteKernel(1e-3), normalize_y=True)``:
the outputs standardised, then the covariance

    k(x, x') = c (1 + √5 r + 5r²/3) e^(−√5 r) + σ² δ(x, x'),   r² = Σ_a (x_a − x'_a)² / ℓ_a²,

with θ = log(c, ℓ_1 … ℓ_d, σ²) chosen by L-BFGS-B from that start, within [1e-5, 1e5]
each, to maximise the log marginal likelihood summed over the outputs,

    log p(Y | θ) = Σ_o [−½ y_oᵀ K⁻¹ y_o] − o (Σ_i log L_ii + (n/2) log 2π),   K = L Lᵀ,
    ∂/∂θ_k = ½ tr((α αᵀ − o K⁻¹) ∂K/∂θ_k),   α = K⁻¹ Y,

and the mean prediction K(x, X) α, un-standardised. scikit-learn evaluates the same
likelihood and gradient through (n, n, outputs) and (n, n, parameters) arrays and
K⁻¹ by n triangular solves; here K⁻¹ comes from the Cholesky factor by LAPACK's
``dpotri`` and each derivative is one elementwise product, about a third of the
work per step. The search starts where scikit-learn's does and follows its steps to
rounding; the fitted θ and predictions agree with it to about 1e-6 (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import LinAlgError, cho_solve, cholesky
from scipy.linalg.lapack import dpotri
from scipy.optimize import minimize
from scipy.spatial.distance import cdist

#: scikit-learn's defaults for this kernel: the start of θ (before the log) and its bounds.
START_CONSTANT, START_LENGTH_SCALE, START_NOISE = 1.0, 0.3, 1e-3
BOUNDS = (1e-5, 1e5)
#: What scikit-learn adds to K's diagonal (its ``alpha``) for a definite factorisation.
JITTER = 1e-10
SQRT5 = math.sqrt(5.0)


def _matern(distance: NDArray) -> NDArray:
    """The Matérn 5/2 correlation at scaled distances r: (1 + √5 r + 5r²/3) e^(−√5 r)."""
    s = SQRT5 * distance
    return (1.0 + s + s**2 / 3.0) * np.exp(-s)


@dataclass
class MaternProcess:
    """A fitted process: ``predict(x)`` is the mean; ``constant``, ``length_scales`` and
    ``noise`` the chosen hyper-parameters."""

    x: NDArray
    alpha: NDArray
    y_mean: NDArray
    y_scale: NDArray
    constant: float
    length_scales: NDArray
    noise: float

    def predict(self, x: NDArray) -> NDArray:
        """The posterior mean at rows ``x`` ``(m, outputs)``."""
        between = cdist(np.asarray(x, dtype=float) / self.length_scales, self.x / self.length_scales)
        return self.y_scale * (self.constant * _matern(between) @ self.alpha) + self.y_mean


def negative_log_likelihood(
    theta: NDArray, x: NDArray, y: NDArray
) -> tuple[float, NDArray[np.float64]]:
    """−log p(Y | θ) and its gradient with respect to θ (the module's equations), for
    standardised outputs ``y`` ``(n, outputs)``; (inf, 0) where K is not definite."""
    constant, scales, noise = math.exp(theta[0]), np.exp(theta[1:-1]), math.exp(theta[-1])
    scaled = x / scales
    distance = cdist(scaled, scaled)
    correlation = _matern(distance)
    K = constant * correlation
    K.flat[:: len(K) + 1] += noise + JITTER
    try:
        L = cholesky(K, lower=True, check_finite=False)
    except LinAlgError:
        return math.inf, np.zeros_like(theta)
    alpha = cho_solve((L, True), y, check_finite=False)
    n, outputs = y.shape
    log_likelihood = (
        -0.5 * float(np.sum(y * alpha))
        - outputs * float(np.log(np.diag(L)).sum())
        - outputs * n / 2 * math.log(2 * math.pi)
    )
    inverse, info = dpotri(L, lower=1)
    if info != 0:
        return math.inf, np.zeros_like(theta)
    inverse = np.tril(inverse) + np.tril(inverse, -1).T
    weight = alpha @ alpha.T - outputs * inverse  # α αᵀ summed over outputs − o K⁻¹
    gradient = np.empty_like(theta)
    gradient[0] = 0.5 * float(np.sum(weight * (K - (noise + JITTER) * np.eye(n))))
    # ∂K/∂log ℓ_a = c (5/3)(1 + √5 r) e^(−√5 r) (x_a − x'_a)² / ℓ_a²
    radial = constant * (5.0 / 3.0) * (1.0 + SQRT5 * distance) * np.exp(-SQRT5 * distance)
    weighted = weight * radial
    for a in range(len(scales)):
        difference = scaled[:, a, None] - scaled[None, :, a]
        gradient[1 + a] = 0.5 * float(np.sum(weighted * difference**2))
    gradient[-1] = 0.5 * noise * float(np.trace(weight))
    return -log_likelihood, -gradient


def fit(x: NDArray, y: NDArray) -> MaternProcess:
    """The process of the module on rows ``x`` ``(n, d)`` and outputs ``y`` ``(n, outputs)``."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float).reshape(len(x), -1)
    if len(x) < 2 or not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError(f"a Gaussian process needs at least 2 finite rows, got {x.shape}")
    y_mean = y.mean(axis=0)
    y_scale = y.std(axis=0)
    y_scale[y_scale < 10 * np.finfo(float).eps] = 1.0  # a constant output, as scikit-learn
    standard = (y - y_mean) / y_scale
    start = np.log([START_CONSTANT, *[START_LENGTH_SCALE] * x.shape[1], START_NOISE])
    bounds = [tuple(np.log(BOUNDS))] * len(start)
    found = minimize(
        negative_log_likelihood, start, args=(x, standard), method="L-BFGS-B", jac=True, bounds=bounds
    )
    theta = found.x
    constant, scales, noise = math.exp(theta[0]), np.exp(theta[1:-1]), math.exp(theta[-1])
    K = constant * _matern(cdist(x / scales, x / scales))
    K.flat[:: len(K) + 1] += noise + JITTER
    alpha = cho_solve((cholesky(K, lower=True, check_finite=False), True), standard)
    return MaternProcess(x, alpha, y_mean, y_scale, constant, scales, noise)
