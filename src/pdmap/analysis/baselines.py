"""The predictors notebook 05 compares: pdmap's map, MiniSom, a lookup table, RBF interpolation.

Each is a function ``(X, seed) -> complete``, where ``complete(rows)`` fills the
NaN entries of rows in physical units, as :meth:`pdmap.SOM.complete` does.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import RBFInterpolator
from scipy.spatial import cKDTree

from pdmap.analysis.metrics import training_span
from pdmap.som import SOM, local_linear

#: A predictor is trained on X (n, 4) and returns complete(rows with NaN) -> filled rows.
Predictor = Callable[[NDArray, int], Callable[[NDArray], NDArray]]


def _som_predictor(method: str, rows: int = 60, epochs: int = 100) -> Predictor:
    def train(X: NDArray, seed: int) -> Callable[[NDArray], NDArray]:
        som = SOM(rows, rows, seed=seed).fit(X, epochs=epochs)
        return lambda query: som.complete(query, method=method, on_outside="ignore")

    return train


def _scaled_columns(X: NDArray) -> tuple[NDArray, NDArray]:
    return X.min(axis=0), training_span(X)


def lookup_table(X: NDArray, seed: int = 0) -> Callable[[NDArray], NDArray]:  # noqa: ARG001
    """The nearest training sample on the known columns (scaled to [0, 1]); ``seed`` is unused."""
    offset, span = _scaled_columns(X)

    def complete(query: NDArray) -> NDArray:
        return offset + span * _fill_by(query, X, offset, span, _nearest)

    return complete


def _nearest(known: NDArray, unknown_cols: NDArray, data: NDArray) -> Callable[[NDArray], NDArray]:
    tree = cKDTree(data[:, known])
    return lambda q: data[np.ix_(tree.query(q)[1], unknown_cols)]


def rbf_interpolation(
    X: NDArray,
    seed: int = 0,  # noqa: ARG001 (deterministic; the common signature)
    smoothing: float = 1e-3,
) -> Callable[[NDArray], NDArray]:
    """Thin-plate-spline smoothing interpolation of the raw data (scipy's RBFInterpolator), scaled units."""
    offset, span = _scaled_columns(X)

    def fit(known: NDArray, unknown: NDArray, data: NDArray) -> Callable[[NDArray], NDArray]:
        return RBFInterpolator(
            data[:, known], data[:, unknown], smoothing=smoothing, kernel="thin_plate_spline"
        )

    def complete(query: NDArray) -> NDArray:
        return offset + span * _fill_by(query, X, offset, span, fit)

    return complete


def minisom_nearest_node(
    X: NDArray, seed: int = 0, rows: int = 60, epochs: int = 20
) -> Callable[[NDArray], NDArray]:
    """MiniSom with its own defaults (σ = 1, learning rate 0.5, asymptotic decay), PCA start,
    ``epochs`` passes in random order, and the paper's nearest-node prediction."""
    from minisom import MiniSom

    offset, span = _scaled_columns(X)
    scaled = (X - offset) / span
    som = MiniSom(rows, rows, X.shape[1], random_seed=seed)
    som.pca_weights_init(scaled)
    som.train(scaled, epochs * len(X), random_order=True)
    codebook = som.get_weights().reshape(-1, X.shape[1])

    def complete(query: NDArray) -> NDArray:
        return offset + span * _fill_by(query, codebook, offset, span, _nearest, scaled_data=True)

    return complete


def _fill_by(query, data, offset, span, fit, scaled_data: bool = False) -> NDArray:
    """Scaled query rows with NaN filled by ``fit(known, unknown, scaled data)(scaled known part)``."""
    scaled_query = (np.asarray(query, dtype=float) - offset) / span
    scaled = data if scaled_data else (data - offset) / span
    out = scaled_query.copy()
    for pattern, index in local_linear.patterns_of(scaled_query):
        if not pattern.any():
            continue
        known, unknown = np.flatnonzero(~pattern), np.flatnonzero(pattern)
        out[np.ix_(index, unknown)] = fit(known, unknown, scaled)(
            scaled_query[np.ix_(index, known)]
        )
    return out


#: The methods compared in notebook 05.
METHOD_NAMES = (
    "pdmap local linear (default)",
    "pdmap nearest node (paper)",
    "MiniSom nearest node",
    "lookup table",
    "RBF interpolation",
)


def predictor_for(method: str, lattice: int = 60, minisom_epochs: int = 20) -> Predictor:
    """The predictor called ``method`` (one of :data:`METHOD_NAMES`); maps are lattice x lattice."""
    if method == METHOD_NAMES[0]:
        return _som_predictor("local", rows=lattice)
    if method == METHOD_NAMES[1]:
        return _som_predictor("bmu", rows=lattice)
    if method == METHOD_NAMES[2]:
        return lambda X, seed: minisom_nearest_node(X, seed, rows=lattice, epochs=minisom_epochs)
    if method == METHOD_NAMES[3]:
        return lookup_table
    if method == METHOD_NAMES[4]:
        return rbf_interpolation
    raise ValueError(f"unknown method {method!r}; available: {METHOD_NAMES}")
