"""How good a trained map is, and what its lattice shows: U-matrix, hits, QE and TE.

Functions of the weights in the map's scaled units and of its lattice
(:class:`pdmap.som.grid.Lattice`), for lattices of any dimension.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pdmap.som.grid import Lattice

#: Which lattice neighbours a U-matrix averages over: the edge neighbours (4 on a
#: 2-D lattice, 6 on a 3-D one) or every node at most one step away on each axis
#: (8 on a 2-D lattice, as MiniSom and somoclu; 26 on a 3-D one).
NEIGHBOURHOODS = {"edges": False, "all": True, 4: False, 8: True}


def umatrix(
    weights: NDArray, neighbourhood: str | int = "edges", normalise: bool = False
) -> NDArray[np.float64]:
    """U-matrix (Ultsch & Siemon 1990), ``weights.shape[:-1]``: each node's mean weight
    distance to its lattice neighbours.

    ``neighbourhood``: ``"edges"`` (or 4 on a 2-D lattice), or ``"all"`` (or 8)
    with the diagonal neighbours too; ``normalise`` divides by the maximum, as
    MiniSom's ``distance_map`` does (MiniSom sums the distances where pdmap
    averages them; after the normalisation the two differ only on the border,
    where a node has fewer neighbours).
    """
    if neighbourhood not in NEIGHBOURHOODS:
        raise ValueError(
            f"neighbourhood must be one of {list(NEIGHBOURHOODS)}, got {neighbourhood!r}"
        )
    shape = weights.shape[:-1]
    lattice = Lattice(shape)
    if isinstance(neighbourhood, int) and lattice.ndim != 2:
        raise ValueError(f"neighbourhood={neighbourhood} is for 2-D lattices; use 'edges' or 'all'")
    total, count = np.zeros(shape), np.zeros(shape)
    for step in lattice.offsets(diagonal=NEIGHBOURHOODS[neighbourhood]):
        here, there = Lattice.pair_slices(shape, step)
        dist = np.linalg.norm(weights[here] - weights[there], axis=-1)
        total[here] += dist
        total[there] += dist
        count[here] += 1
        count[there] += 1
    u = total / np.maximum(count, 1)
    if normalise:
        top = u.max()
        u = u / top if top > 0 else u
    return u


def topographic_error(lattice: Lattice, first: NDArray, second: NDArray) -> float:
    """Share of rows whose first and second best-matching units (flat indices) are not
    lattice neighbours, diagonals included."""
    return float(np.mean(~lattice.adjacent(first, second)))
