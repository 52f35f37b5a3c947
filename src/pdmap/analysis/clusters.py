"""What a trained map says about the robot (the paper's section 3.3 and Figure 2).

Functions of a fitted :class:`pdmap.SOM` whose columns are the planar
training vectors x = [p1, p23, λ, κ] (:data:`pdmap.acquisition.schema.PLANAR`, addressed by name):

* deformation clusters L, C, R (Figure 2H) and pressure clusters Π¹, Π², Π³
  (Figure 2I), by thresholds on each node's weights (:func:`deformation_labels`,
  :func:`pressure_labels`; the paper's "arbitrary threshold values", made
  parameters) or without thresholds (:func:`grown_clusters`: agglomerative
  clustering of the codebook restricted to lattice neighbours);
* how the two rules compare (:func:`compare_labels`, :func:`border_contrast`);
* what the U-matrix's ridges are on a given map (:func:`ridge_statistics`):
  beside the nodes that win samples (:func:`steps_to_hits`), or on the borders
  between L, C and R;
* the size of the deformation weights measured from the middle of their
  ranges (Figure 2F, :func:`deformation_size`), and which clusters its largest
  values fall in (:func:`label_shares`);
* deformation trajectories (Figures 2J-L): the sample times of a dataset's
  rows (:func:`sample_times`), the best-matching units of a stretch of samples
  in time order (:func:`trajectory`) and how continuous they are on the
  lattice (:func:`neighbour_share`).

Signs as in :mod:`pdmap.physics.kinematics`: κ > 0 bends right (R, p1 alone), κ < 0
left (L, p23 alone).
"""

from __future__ import annotations

import heapq
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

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
    return som.codebook[..., _planar_column(som, name)]


def _planar_column(som: SOM, name: str) -> int:
    """Where the map keeps the planar column ``name``."""
    names = list(som.feature_names or PLANAR.names)
    if name not in names or len(names) != som.check_fitted().shape[-1]:
        raise ValueError(
            f"the map's columns {names} hold no {name!r}; the clusters of Figure 2 need "
            f"the planar columns {list(PLANAR.names)}"
        )
    return names.index(name)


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


def steps_to_hits(hits: ArrayLike) -> NDArray[np.int64]:
    """Lattice steps from every node to the nearest node that wins a sample, ``hits.shape``.

    ``hits`` is the count of samples each node wins (:meth:`pdmap.SOM.hits`). A step
    goes to any of the 8 neighbours, diagonals included (Chebyshev distance, as in
    :func:`neighbour_share`): 0 on a node that wins samples, 1 beside one, and so on.
    """
    won = np.asarray(hits) > 0
    if not won.any():
        raise ValueError("no node wins a sample: nothing to measure the steps from")
    return ndimage.distance_transform_cdt(~won, metric="chessboard").astype(np.int64)


def top_nodes(values: ArrayLike, share: float = 0.1) -> NDArray[np.bool_]:
    """The nodes whose value is at or above the ``1 - share`` quantile of ``values`` (linear
    interpolation between nodes; nodes tied at that level all count): the brightest
    ``share`` of a U-matrix, about ``share`` of the nodes."""
    if not 0.0 < share < 1.0:
        raise ValueError(f"share must lie in (0, 1), got {share}")
    values = np.asarray(values, dtype=float)
    return values >= np.quantile(values, 1.0 - share)


def ridge_statistics(
    umatrix: ArrayLike, hits: ArrayLike, labels: ArrayLike, top_share: float = 0.1, reach: int = 2
) -> dict[str, Any]:
    """What the ridges of a U-matrix are: beside the babbled samples, or between clusters.

    The ridges are the :func:`top_nodes` of ``umatrix`` (its top ``top_share``). For them
    and, as the reference, for all nodes, the shares that

    * win samples themselves (``top_on_hits``, ``all_on_hits``: 0 :func:`steps_to_hits`),
    * lie beside a node that wins samples (``top_beside_hits``, ``all_beside_hits``:
      1 to ``reach`` steps, diagonals included),
    * lie on a border between two labels of ``labels``, e.g. L, C, R
      (``top_on_border``, ``all_on_border``: :func:`border_mask`).

    Ridges that mark borders between the clusters have ``top_on_border`` well above
    ``all_on_border``; ridges beside the samples, ``top_beside_hits`` well above
    ``all_beside_hits``. Also returned: ``top_nodes`` (how many), ``border_to_inside``
    (the mean U on the borders over the mean inside the clusters, :func:`border_contrast`),
    and the mean U on the nodes that win samples (``u_on_hits``), beside them
    (``u_beside_hits``) and farther (``u_farther``; NaN where no node is that far).
    """
    u = np.asarray(umatrix, dtype=float)
    labels = np.asarray(labels)
    if not (u.shape == np.shape(hits) == labels.shape):
        raise ValueError(
            f"umatrix, hits and labels must have one shape, got {u.shape}, "
            f"{np.shape(hits)} and {labels.shape}"
        )
    if int(reach) != reach or reach < 1:
        raise ValueError(f"reach must be a whole number of steps >= 1, got {reach}")
    steps = steps_to_hits(hits)
    top = top_nodes(u, top_share)
    on_hits, beside = steps == 0, (steps >= 1) & (steps <= reach)
    farther = steps > reach
    border = border_mask(labels)
    on_border, inside = border_contrast(u, labels)
    return {
        "top_nodes": int(top.sum()),
        "top_on_hits": float(on_hits[top].mean()),
        "all_on_hits": float(on_hits.mean()),
        "top_beside_hits": float(beside[top].mean()),
        "all_beside_hits": float(beside.mean()),
        "top_on_border": float(border[top].mean()),
        "all_on_border": float(border.mean()),
        "border_to_inside": on_border / inside,
        "u_on_hits": float(u[on_hits].mean()),
        "u_beside_hits": float(u[beside].mean()) if beside.any() else float("nan"),
        "u_farther": float(u[farther].mean()) if farther.any() else float("nan"),
    }


def deformation_size(som: SOM, centre: float = 0.5) -> NDArray[np.float64]:
    """The size of each node's deformation weights [w³, w⁴] = [λ, κ], ``(rows, cols)``, in
    the map's scaled units, measured from ``centre`` in both columns: ‖[λ, κ] − centre‖.

    The map scales every column to [0, 1] by its training range. Measured from 0, the
    size counts from the shortest length and the most *left* (most negative)
    curvature: left bendings come out small and the largest values go to right
    bendings whatever the map learned. From the default ``centre`` ½, the middle of
    each column's range, both extremes of each column (the shortest and the longest
    shape, the most bent either way) lie at the same distance ½.
    """
    w = som.check_fitted()
    columns = [_planar_column(som, "lambda_mm"), _planar_column(som, "kappa_per_mm")]
    return np.linalg.norm(w[..., columns] - centre, axis=-1)


def label_shares(labels: ArrayLike, mask: ArrayLike, n_labels: int = 3) -> NDArray[np.float64]:
    """The share of each label 0 .. n_labels - 1 among the nodes in ``mask``, ``(n_labels,)``
    (e.g. how many of the largest deformations are L, C and R)."""
    labels, mask = np.asarray(labels), np.asarray(mask, dtype=bool)
    if labels.shape != mask.shape:
        raise ValueError(
            f"labels and mask must have one shape, got {labels.shape} and {mask.shape}"
        )
    if not mask.any():
        raise ValueError("the mask selects no node")
    return np.bincount(labels[mask], minlength=n_labels)[:n_labels] / mask.sum()


def bent_samples(X: ArrayLike, bend_fraction: float = 1 / 3) -> NDArray[np.bool_]:
    """Which planar samples (rows of [p1, p23, λ, κ]) are bent: κ beyond ``bend_fraction`` of
    the most bent sample on its side, the rule of :func:`deformation_labels` applied to the
    samples. The others are the nearly straight shapes, the data of cluster C."""
    if not 0.0 < bend_fraction < 1.0:
        raise ValueError(f"bend_fraction must lie in (0, 1), got {bend_fraction}")
    kappa = PLANAR.take(X, "kappa_per_mm")
    right, left = max(kappa.max(), 0.0), min(kappa.min(), 0.0)
    return ((kappa > 0) & (kappa > bend_fraction * right)) | (
        (kappa < 0) & (kappa < bend_fraction * left)
    )


def sample_times(dataset: Any, recording: Any = None) -> tuple[NDArray[np.float64], str]:
    """The time of each row of a dataset, to cut its ramps by the babbling schedule
    (:func:`pdmap.acquisition.babbling.planar_motion_rows`), and where it came from.

    ``dataset`` is a :class:`pdmap.acquisition.datasets.Dataset`, ``recording`` the
    session it was measured from (:func:`pdmap.acquisition.session.load_recording`) or
    None. In order:

    * ``"recording"``: every row names a camera frame (frame number ≥ 0): the time the
      recording's log gives that frame [s]. A frame the log lacks is a ``ValueError``
      naming it (the dataset comes from another recording);
    * ``"dataset"``: the dataset's own clock [s], where it knows every row's time;
    * ``"rows"``: neither (frame number -1 and no times: a format-1 CSV without its
      frames sidecar, an import without a time column): the row number, in samples,
      which cuts the same ramps when the rows are evenly spaced samples of one run in
      time order.
    """
    frames = np.asarray(dataset.frame_numbers)
    if recording is not None and len(frames) and np.all(frames >= 0):
        try:
            rows = recording.rows_of(frames)
        except KeyError as error:
            raise ValueError(
                f"the dataset's frame {error.args[0]} is not in the recording's log: "
                "give the recording the dataset was measured from"
            ) from None
        return np.asarray(recording.log["time_s"], dtype=float)[rows], "recording"
    times = np.asarray(dataset.time_s, dtype=float)
    if len(times) and np.all(np.isfinite(times)):
        return times.copy(), "dataset"
    return np.arange(len(frames), dtype=float), "rows"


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
    wins samples of the other side (the paper's section 3.2: small maps merge L and R)."""
    X = np.asarray(X, dtype=float)
    winners = som.bmu(X)
    kappa = PLANAR.take(X, "kappa_per_mm")
    left = set(winners[kappa < 0])
    right = set(winners[kappa > 0])
    shared = left & right
    return int(np.isin(winners, list(shared)).sum())
