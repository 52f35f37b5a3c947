"""Week 3, worked solution: reading a trained map (sections 3.3 of the paper, notebooks 03-05).

Conventions, as in pdmap.SOM: the weights are in the map's scaled units
(physical = offset + scale * scaled), either flat ``(n_nodes, d)`` or on the
lattice ``(rows, cols, d)``; nodes are numbered row by row; rows to complete are
in physical units with NaN where a value is unknown.
"""

import numpy as np


def complete_bmu(weights, offset, scale, rows):
    """The paper's prediction: fill in each row's NaN entries from its best-matching unit.

    For a row x with known columns K and unknown columns U, in scaled units
    s = (x - offset) / scale:

        i = argmin_j ||w^j_K - s_K||   (equation 5 on the known columns, ties to the lowest j)
        x̂_U = offset_U + scale_U w^i_U,   x̂_K = x_K (the known entries as given).

    A row without NaN comes back unchanged. ``weights`` ``(n_nodes, d)``.
    """
    rows = np.asarray(rows, dtype=float)
    out = rows.copy()
    for n, row in enumerate(rows):
        unknown = np.isnan(row)
        if not unknown.any():
            continue
        known = ~unknown
        s_known = (row[known] - offset[known]) / scale[known]
        i = int(np.argmin(np.sum((weights[:, known] - s_known) ** 2, axis=1)))
        out[n, unknown] = offset[unknown] + scale[unknown] * weights[i, unknown]
    return out


def neighbours(r, c, rows, cols, diagonal=False):
    """Lattice neighbours (r', c') of node (r, c): the 4 edge ones, or all 8 with diagonals."""
    steps = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    if diagonal:
        steps += [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    return [(r + a, c + b) for a, b in steps if 0 <= r + a < rows and 0 <= c + b < cols]


def umatrix(weights, diagonal=False):
    """U-matrix (Ultsch and Siemon 1990) of weights ``(rows, cols, d)``, shape ``(rows, cols)``.

    U_j = (1 / |N(j)|) Σ_{k ∈ N(j)} ||w^j - w^k||: the mean distance from node j's
    weights to those of its lattice neighbours N(j), the 4 edge neighbours (or all 8
    with ``diagonal``); border nodes average over the neighbours they have.
    """
    n_rows, n_cols, _ = weights.shape
    u = np.zeros((n_rows, n_cols))
    for r in range(n_rows):
        for c in range(n_cols):
            near = neighbours(r, c, n_rows, n_cols, diagonal)
            u[r, c] = np.mean([np.linalg.norm(weights[r, c] - weights[a, b]) for a, b in near])
    return u


def quantization_error(weights, scaled):
    """QE = (1/n) Σ_k min_j ||x^k - w^j||, samples and weights ``(n_nodes, d)`` in scaled units."""
    distances = np.linalg.norm(scaled[:, np.newaxis, :] - weights[np.newaxis, :, :], axis=2)
    return float(distances.min(axis=1).mean())


def topographic_error(weights, scaled, shape):
    """TE: the share of samples whose best and second-best nodes are not lattice neighbours.

    Neighbours include the diagonals (Chebyshev distance 1 on the lattice ``shape``,
    nodes numbered row by row): TE = (1/n) Σ_k [max_a |r^{b1(k)}_a - r^{b2(k)}_a| > 1].
    """
    distances = np.linalg.norm(scaled[:, np.newaxis, :] - weights[np.newaxis, :, :], axis=2)
    best_two = np.argsort(distances, axis=1)[:, :2]
    first = np.array(np.unravel_index(best_two[:, 0], shape)).T
    second = np.array(np.unravel_index(best_two[:, 1], shape)).T
    apart = np.abs(first - second).max(axis=1) > 1
    return float(apart.mean())
