"""Week 3 assignment: reading a trained map (section 3.3 of the paper, notebooks 03-05).

Implement every function below with NumPy only (do not import pdmap), then check your
work from the repository root:

    .venv/bin/python course/check.py week3 course/assignments/week3_reading_the_map.py

The checks compare you with ``SOM.complete(..., method="bmu")``, ``SOM.umatrix()``,
``SOM.quantization_error`` and ``SOM.topographic_error`` of a trained pdmap map.
Conventions (pdmap's): the weights are in the map's scaled units, physical =
offset + scale * scaled, either flat ``(n_nodes, d)`` or on the lattice
``(rows, cols, d)``; nodes are numbered row by row; rows to complete are in physical
units with NaN where a value is unknown.
"""

import numpy as np  # noqa: F401 (yours to use)


def complete_bmu(weights, offset, scale, rows):
    """The paper's prediction: fill in each row's NaN entries from its best-matching unit.

    For a row x with known columns K and unknown (NaN) columns U, with s = (x - offset) / scale:

        i = argmin_j ||w^j_K - s_K||           (equation 5 on the known columns only;
                                                a tie goes to the lowest j)
        x̂_U = offset_U + scale_U w^i_U,        x̂_K = x_K (known entries exactly as given).

    ``weights`` ``(n_nodes, d)``, ``offset`` and ``scale`` ``(d,)``, ``rows`` ``(n, d)``;
    return a new ``(n, d)`` array. Rows may differ in which columns are known; a row
    without NaN comes back unchanged. Why must the distance be taken in scaled units?
    """
    raise NotImplementedError


def umatrix(weights, diagonal=False):
    """U-matrix (Ultsch and Siemon 1990) of lattice weights ``(rows, cols, d)``: ``(rows, cols)``.

    U_j = (1 / |N(j)|) Σ_{k ∈ N(j)} ||w^j - w^k||: the mean distance from node j's weights
    to those of its lattice neighbours N(j). N(j) is the 4 edge neighbours (up, down, left,
    right), or all 8 with the diagonals when ``diagonal`` is True. A node on the border
    averages over the neighbours it has.
    """
    raise NotImplementedError


def quantization_error(weights, scaled):
    """QE = (1/n) Σ_k min_j ||x^k - w^j||: the mean distance of the samples to their winners.

    ``weights`` ``(n_nodes, d)`` and ``scaled`` ``(n, d)`` in scaled units; return a float.
    """
    raise NotImplementedError


def topographic_error(weights, scaled, shape):
    """TE: the share of samples whose best and second-best nodes are not lattice neighbours.

    For sample x^k let b1, b2 be its nearest and second-nearest nodes (by ||x^k - w^j||).
    Neighbours include the diagonals: b1 and b2 are neighbours when
    max_a |r^{b1}_a - r^{b2}_a| ≤ 1 on the lattice of ``shape`` (nodes row by row).
    TE = (1/n) Σ_k [b1(k), b2(k) not neighbours]; return a float.
    """
    raise NotImplementedError
