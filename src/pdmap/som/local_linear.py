"""Partial-vector prediction from a map's codebook: the nearest node, or a local linear model.

Both take the codebook in the map's scaled units, ``(n_nodes, d)``, the rows
to complete ``(n, d)`` with NaN in the unknown columns, and return the rows
filled in. Rows are grouped by their pattern of known columns, so any number
of columns and any mix of patterns (inverse, forward, mixed) works in one call.

* :func:`nearest_node`: the paper's prediction (section 3.3): the best-matching
  unit on the known columns K, i = argmin_j ‖w^j_K - x_K‖ (equation 5 restricted
  to K), and the unknown columns U read off its weights, x̂_U = w^i_U.
* :func:`local_linear`: the "local Jacobian-like transformations" the paper
  announces as its next step. Around the query, the k nodes nearest on K
  are fitted by weighted least squares with an affine model
  w^j_U ≈ a + J (w^j_K - x_K), and the prediction is its value at the query,
  x̂_U = a. Weights are LOESS's tricube of the distance on K,
  ω_j = (1 - (d_j / d_max)³)³ with d_max just beyond the k-th distance, and
  the Jacobian J is ridge-regularised,

      min_{a,J}  Σ_j ω_j ‖w^j_U - a - J (w^j_K - x_K)‖² + α d_max² Σ_j ω_j ‖J‖²_F,

  so that a neighbourhood that is nearly collinear on K (a thin fold of the
  map, a single column known) gives a flat, bounded slope along its thin
  direction instead of an explosive one: a direction whose spread is below
  about √α of the neighbourhood's radius carries no slope.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from pdmap.som.kernels import nearest_nodes

#: Nodes in each local fit (a 7x7 patch's worth), capped at a quarter of the map.
DEFAULT_NEIGHBOURS = 49
#: α of the ridge on the local Jacobian, relative to the neighbourhood's radius squared.
DEFAULT_RIDGE = 1e-2


def patterns_of(rows: NDArray) -> list[tuple[NDArray[np.bool_], NDArray[np.int64]]]:
    """Group rows by which columns are NaN: [(missing mask (d,), row indices), ...]."""
    missing = np.isnan(rows)
    if len(missing) == 0:
        return []
    if missing.shape[1] > 62:  # too wide for one integer code per row
        patterns, inverse = np.unique(missing, axis=0, return_inverse=True)
        return [
            (pattern, np.flatnonzero(inverse.ravel() == p)) for p, pattern in enumerate(patterns)
        ]
    # each row's pattern as one integer, column 0 the most significant bit: the same
    # groups, in the same order, as np.unique over rows, without sorting rows of bools
    codes = missing @ (1 << np.arange(missing.shape[1] - 1, -1, -1, dtype=np.int64))
    order = np.argsort(codes, kind="stable")
    _, starts = np.unique(codes[order], return_index=True)
    return [(missing[group[0]].copy(), group) for group in np.split(order, starts[1:])]


def nearest_node(codebook: NDArray, rows: NDArray) -> NDArray[np.float64]:
    """Fill NaNs with the best-matching unit's weights on the known columns (the paper)."""
    out = rows.copy()
    for missing, index in patterns_of(rows):
        if not missing.any():
            continue
        known = ~missing
        _, winner = nearest_nodes(  # ties to the lowest index, as in training and SOM.bmu
            np.ascontiguousarray(codebook[:, known]),
            np.ascontiguousarray(rows[np.ix_(index, known)]),
        )
        out[np.ix_(index, missing)] = codebook[np.ix_(np.atleast_1d(winner), missing)]
    return out


@njit(cache=True)
def _solve(a: NDArray, b: NDArray) -> None:
    """b ← a⁻¹ b for one small system (Gaussian elimination, partial pivoting; a is overwritten)."""
    m = a.shape[0]
    for c in range(m):
        pivot = c
        for r in range(c + 1, m):
            if abs(a[r, c]) > abs(a[pivot, c]):
                pivot = r
        if pivot != c:
            for j in range(m):
                a[c, j], a[pivot, j] = a[pivot, j], a[c, j]
            for j in range(b.shape[1]):
                b[c, j], b[pivot, j] = b[pivot, j], b[c, j]
        for r in range(c + 1, m):
            factor = a[r, c] / a[c, c]
            for j in range(c, m):
                a[r, j] -= factor * a[c, j]
            for j in range(b.shape[1]):
                b[r, j] -= factor * b[c, j]
    for c in range(m - 1, -1, -1):
        for j in range(b.shape[1]):
            t = b[c, j]
            for r in range(c + 1, m):
                t -= a[c, r] * b[r, j]
            b[c, j] = t / a[c, c]


@njit(cache=True)
def _affine_fits(nodes_known, nodes_unknown, x_known, distance, nearest, ridge, values, slopes):
    """Each query's ridge-regularised tricube-weighted affine fit (the module's formula) over
    its ``nearest`` nodes: the value a into ``values`` (n, |U|), J into ``slopes`` (n, |U|, |K|)."""
    n, k = nearest.shape
    n_known, n_unknown = nodes_known.shape[1], nodes_unknown.shape[1]
    m = n_known + 1
    z = np.empty(m)
    gram = np.empty((m, m))
    rhs = np.empty((m, n_unknown))
    for q in range(n):
        radius = max(distance[q, k - 1] * (1.0 + 1e-6), 1e-9)
        gram[:] = 0.0
        rhs[:] = 0.0
        total = 0.0
        for j in range(k):
            node = nearest[q, j]
            weight = (1.0 - (distance[q, j] / radius) ** 3) ** 3  # tricube
            total += weight
            z[0] = 1.0
            for f in range(n_known):
                z[f + 1] = nodes_known[node, f] - x_known[q, f]
            for r in range(m):
                wz = weight * z[r]
                for c in range(m):
                    gram[r, c] += wz * z[c]
                for u in range(n_unknown):
                    rhs[r, u] += wz * nodes_unknown[node, u]
        for f in range(1, m):  # the intercept is not shrunk
            gram[f, f] += ridge * total * radius**2
        _solve(gram, rhs)
        for u in range(n_unknown):
            values[q, u] = rhs[0, u]
            for f in range(n_known):
                slopes[q, u, f] = rhs[f + 1, u]


def local_affine(
    codebook: NDArray,
    x_known: NDArray,
    known: NDArray[np.bool_],
    neighbours: int = DEFAULT_NEIGHBOURS,
    ridge: float = DEFAULT_RIDGE,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The local affine model at each query: values a ``(n, |U|)`` and Jacobians J ``(n, |U|, |K|)``
    of the unknown columns U with respect to the known ones K (scaled units)."""
    n_nodes = len(codebook)
    n_known = int(known.sum())
    k = min(n_nodes, max(n_known + 2, min(int(neighbours), n_nodes // 4)))
    nodes_known = np.ascontiguousarray(codebook[:, known])
    x_known = np.ascontiguousarray(x_known, dtype=float)
    distance, nearest = nearest_nodes(nodes_known, x_known, k)
    distance, nearest = distance.reshape(len(x_known), k), nearest.reshape(len(x_known), k)
    values = np.empty((len(x_known), codebook.shape[1] - n_known))
    slopes = np.empty((len(x_known), values.shape[1], n_known))
    _affine_fits(
        nodes_known,
        np.ascontiguousarray(codebook[:, ~known]),
        x_known,
        distance,
        nearest,
        float(ridge),
        values,
        slopes,
    )
    return values, slopes


def local_linear(
    codebook: NDArray,
    rows: NDArray,
    neighbours: int = DEFAULT_NEIGHBOURS,
    ridge: float = DEFAULT_RIDGE,
) -> NDArray[np.float64]:
    """Fill NaNs with a ridge-regularised local affine fit over the nearest nodes on the known columns."""
    out = rows.copy()
    for missing, index in patterns_of(rows):
        if not missing.any():
            continue
        known = ~missing
        values, _ = local_affine(codebook, rows[np.ix_(index, known)], known, neighbours, ridge)
        out[np.ix_(index, missing)] = values
    return out
