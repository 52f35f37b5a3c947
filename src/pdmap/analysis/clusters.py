"""What a trained map says about the robot (the paper's section 3.3 and Figure 2).

Functions of a fitted :class:`pdmap.SOM` whose columns are the planar
training vectors x = [p1, p23, λ, κ] (:data:`pdmap.acquisition.schema.PLANAR`, addressed by name):

* deformation clusters L, C, R (Figure 2H) and pressure clusters Π¹, Π², Π³
  (Figure 2I), by thresholds on each node's weights (:func:`deformation_labels`,
  :func:`pressure_labels`; the paper's "arbitrary threshold values", made
  parameters) or without thresholds (:func:`grown_clusters`: agglomerative
  clustering of the codebook restricted to lattice neighbours);
* how the two rules compare (:func:`compare_labels`, :func:`border_contrast`);
* deformation trajectories (Figures 2J-L): the best-matching units of a
  stretch of samples in time order (:func:`trajectory`) and how continuous
  they are on the lattice (:func:`neighbour_share`).

Signs as in :mod:`pdmap.physics.kinematics`: κ > 0 bends right (R, p1 alone), κ < 0
left (L, p23 alone).
"""

from __future__ import annotations

import heapq

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap.acquisition.schema import PLANAR
from pdmap.som import SOM

#: Label values of :func:`deformation_labels` and their names, in figure order.
DEFORMATION_NAMES = ("L", "C", "R")
#: Label values of :func:`pressure_labels`: Π¹ mostly p1, Π² mostly p23, Π³ combined.
PRESSURE_NAMES = ("Π¹", "Π²", "Π³")


def planar_weight(som: SOM, name: str) -> NDArray[np.float64]:
    """One planar column of the map's codebook by name (``"kappa_per_mm"``), ``shape``, in
    physical units. The map's feature names say where the column is; an unnamed map
    must hold the four planar columns, in their order."""
    names = list(som.feature_names or PLANAR.names)
    if name not in names or len(names) != som.codebook.shape[-1]:
        raise ValueError(
            f"the map's columns {names} hold no {name!r}; the clusters of Figure 2 need "
            f"the planar columns {list(PLANAR.names)}"
        )
    return som.codebook[..., names.index(name)]


def deformation_labels(som: SOM, bend_fraction: float = 1 / 3) -> NDArray[np.int64]:
    """Each node's dominant deformation, ``(rows, cols)``: 0 = L, 1 = C, 2 = R.

    A node is R when its curvature weight κ exceeds ``bend_fraction`` times the
    largest positive κ on the map, L when it is below ``bend_fraction`` times
    the most negative one, C otherwise (default 1/3: the outer two thirds of
    each side's bending count as a bend). Raising ``bend_fraction`` moves nodes
    from L and R into C; it never moves a node between L and R.
    """
    if not 0.0 < bend_fraction < 1.0:
        raise ValueError(f"bend_fraction must lie in (0, 1), got {bend_fraction}")
    kappa = planar_weight(som, "kappa_per_mm")
    right, left = max(kappa.max(), 0.0), min(kappa.min(), 0.0)
    labels = np.ones(kappa.shape, dtype=np.int64)
    labels[(kappa > bend_fraction * right) & (kappa > 0)] = 2
    labels[(kappa < bend_fraction * left) & (kappa < 0)] = 0
    return labels


def pressure_labels(som: SOM, dominance: float = 2 / 3) -> NDArray[np.int64]:
    """Each node's pressure cluster, ``(rows, cols)``: 0 = Π¹, 1 = Π², 2 = Π³.

    With the share s = p1 / (p1 + p23) of the node's pressure weights, Π¹
    ("mostly p1") is s ≥ ``dominance``, Π² ("mostly p23") is s ≤ 1 - dominance,
    and Π³ (combined action) is everything between, nodes at rest included
    (both pressures below 2 % of the map's largest). Default 2/3: one pressure
    at least twice the other. Raising ``dominance`` moves nodes into Π³ only.
    """
    if not 0.5 < dominance < 1.0:
        raise ValueError(f"dominance must lie in (0.5, 1), got {dominance}")
    p1 = np.clip(planar_weight(som, "p1_kpa"), 0.0, None)
    p23 = np.clip(planar_weight(som, "p23_kpa"), 0.0, None)
    total = p1 + p23
    at_rest = total <= 0.02 * max(total.max(), 1e-12)
    share = np.divide(p1, total, out=np.full_like(total, 0.5), where=total > 0)
    labels = np.full(share.shape, 2, dtype=np.int64)
    labels[(share >= dominance) & ~at_rest] = 0
    labels[(share <= 1.0 - dominance) & ~at_rest] = 1
    return labels


def grown_clusters(som: SOM, columns: ArrayLike, n_clusters: int = 3) -> NDArray[np.int64]:
    """Clusters without thresholds: Ward agglomeration of the nodes' weights on ``columns``
    (scaled units), merging only clusters that touch on the lattice (edge neighbours).

    Every node starts as its own cluster; the pair of adjacent clusters a, b
    whose merge least increases the within-cluster sum of squares,
    Δ = n_a n_b / (n_a + n_b) · ‖c_a − c_b‖², is merged until ``n_clusters``
    remain. Clusters are therefore connected regions of the lattice. Labels
    0 .. n_clusters - 1 are returned in order of the clusters' mean of the
    first of ``columns``.
    """
    columns = list(np.atleast_1d(columns))
    lattice = som.lattice
    w = som.check_fitted()[..., columns].reshape(lattice.n_nodes, -1)
    n_nodes = len(w)
    if not 1 <= n_clusters <= n_nodes:
        raise ValueError(f"n_clusters must lie in 1 .. {n_nodes}, got {n_clusters}")
    parent = np.arange(n_nodes)
    size = np.ones(n_nodes)
    centre = w.copy()
    # (the heap orders entries fully, by cost and then by node: no set order matters)
    neighbours = [set(lattice.neighbours(node)) for node in range(n_nodes)]

    def cost(a: int, b: int) -> float:
        return size[a] * size[b] / (size[a] + size[b]) * float(np.sum((centre[a] - centre[b]) ** 2))

    heap = [(cost(a, b), a, b) for a in range(n_nodes) for b in neighbours[a] if a < b]
    heapq.heapify(heap)
    alive, remaining = np.ones(n_nodes, dtype=bool), n_nodes
    while remaining > n_clusters and heap:
        delta, a, b = heapq.heappop(heap)
        if not (alive[a] and alive[b]) or delta != cost(a, b):
            continue  # stale entry: a or b changed since it was pushed
        centre[a] = (size[a] * centre[a] + size[b] * centre[b]) / (size[a] + size[b])
        size[a] += size[b]
        alive[b] = False
        parent[parent == b] = a
        neighbours[a] = (neighbours[a] | neighbours[b]) - {a, b}
        for other in neighbours[b] - {a}:
            neighbours[other].discard(b)
            neighbours[other].add(a)
        neighbours[b] = set()
        for other in neighbours[a]:
            heapq.heappush(heap, (cost(a, other), min(a, other), max(a, other)))
        remaining -= 1
    roots = np.unique(parent)
    ranked = roots[np.argsort(centre[roots, 0], kind="stable")]
    rank_of = np.empty(n_nodes, dtype=np.int64)
    rank_of[ranked] = np.arange(len(ranked))
    return rank_of[parent].reshape(lattice.shape)


def name_pressure_clusters(som: SOM, labels: NDArray) -> NDArray[np.int64]:
    """Relabel three clusters as Π¹, Π², Π³ (0, 1, 2): Π¹ has the highest mean share
    p1 / (p1 + p23) of its nodes, Π² the lowest, Π³ the one between."""
    p1 = np.clip(planar_weight(som, "p1_kpa"), 0, None)
    p23 = np.clip(planar_weight(som, "p23_kpa"), 0, None)
    share = np.divide(p1, p1 + p23, out=np.full_like(p1, 0.5), where=(p1 + p23) > 0)
    found = np.unique(labels)
    if len(found) != 3:
        raise ValueError(f"expected 3 clusters, got {len(found)}")
    means = [share[labels == k].mean() for k in found]
    high, low = found[int(np.argmax(means))], found[int(np.argmin(means))]
    named = np.full(labels.shape, 2, dtype=np.int64)
    named[labels == high] = 0
    named[labels == low] = 1
    return named


def compare_labels(a: NDArray, b: NDArray) -> int:
    """How many nodes two labelings of the same lattice (same label meanings) disagree on."""
    if a.shape != b.shape:
        raise ValueError(f"labelings have different shapes: {a.shape} and {b.shape}")
    return int(np.count_nonzero(a != b))


def border_mask(labels: NDArray) -> NDArray[np.bool_]:
    """Nodes with at least one 4-neighbour of another label, ``(rows, cols)``."""
    border = np.zeros(labels.shape, dtype=bool)
    vertical = labels[1:] != labels[:-1]
    horizontal = labels[:, 1:] != labels[:, :-1]
    border[1:] |= vertical
    border[:-1] |= vertical
    border[:, 1:] |= horizontal
    border[:, :-1] |= horizontal
    return border


def border_contrast(umatrix: NDArray, labels: NDArray) -> tuple[float, float]:
    """Mean U-matrix value on the cluster borders and inside the clusters: a clustering that
    follows the map's structure draws its borders along the U-matrix's ridges."""
    border = border_mask(labels)
    inside = float(umatrix[~border].mean()) if (~border).any() else float("nan")
    on_border = float(umatrix[border].mean()) if border.any() else float("nan")
    return on_border, inside


def trajectory(som: SOM, X: ArrayLike) -> NDArray[np.int64]:
    """The lattice positions (row, column) ``(n, 2)`` of the best-matching units of X, in order."""
    return som.lattice_position(som.bmu(X))


def neighbour_share(positions: ArrayLike, reach: int = 1) -> float:
    """Share of consecutive positions that are the same node or lattice neighbours
    (Chebyshev distance ≤ ``reach``; 1: the 8-neighbourhood)."""
    positions = np.asarray(positions)
    if len(positions) < 2:
        raise ValueError("a trajectory needs at least 2 positions")
    steps = np.abs(np.diff(positions, axis=0)).max(axis=1)
    return float(np.mean(steps <= reach))


def samples_per_shared_node(som: SOM, X: ArrayLike) -> int:
    """How many samples of left (κ < 0) and right (κ > 0) bending win a node that also
    wins samples of the other side (footnote 2: small maps merge L and R)."""
    X = np.asarray(X, dtype=float)
    winners = som.bmu(X)
    kappa = PLANAR.take(X, "kappa_per_mm")
    left = set(winners[kappa < 0])
    right = set(winners[kappa > 0])
    shared = left & right
    return int(np.isin(winners, list(shared)).sum())
