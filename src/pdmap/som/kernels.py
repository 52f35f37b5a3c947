"""Compiled and vectorised inner loops of :class:`pdmap.som.SOM`.

Weights are ``(*lattice shape, d)`` float64 arrays in the map's scaled units.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from numpy.typing import NDArray

from pdmap.som.grid import Lattice

#: The Gaussian neighbourhood is evaluated out to this many σ; beyond it
#: h < exp(-40.5) ≈ 2.6e-18, below float64 rounding of any weight update.
NEIGHBOURHOOD_CUTOFF_SIGMAS = 9.0


_FAST = {"contract", "nsz", "reassoc"}
#: Codebook nodes per grid cell in :func:`nearest_nodes` (about a k-d tree's leaf).
NODES_PER_CELL = 2.0
#: Share of the codebook beyond which :func:`_grid_query` leaves a query to the tiles.
GRID_SHARE = 0.25
#: Columns from which scipy's k-d tree, which searched the queries the grid leaves before
#: the tiles did, summed squared differences in four running sums (:func:`_four_sums_distance`),
#: not in feature order: the tiles sum as it did there, so that distances kept their bits.
FOUR_SUMS = 8
#: Grid cells along each side of a tile of :func:`_tile_query`.
TILE_CELLS = 4
#: Distances are searched for their minimum block by block (vectorised), then within one block.
_BLOCK = 64
#: The largest int64: no float64's bits exceed it, so a row's minimum is one of its distances.
_MAX_BITS = 0x7FFFFFFFFFFFFFFF


@njit(cache=True, fastmath=_FAST)
def _squared_distances(weights_t: NDArray, x: NDArray, dist: NDArray) -> None:
    """dist[n] = Σ_f (w_f[n] - x_f)², summed in feature order (one fused pass when d = 4)."""
    dim, n_nodes = weights_t.shape
    if dim == 4:  # the paper's x^k = [p1, p23, λ, κ]
        a0, a1, a2, a3 = x[0], x[1], x[2], x[3]
        w0, w1, w2, w3 = weights_t[0], weights_t[1], weights_t[2], weights_t[3]
        for n in range(n_nodes):
            t0, t1, t2, t3 = w0[n] - a0, w1[n] - a1, w2[n] - a2, w3[n] - a3
            dist[n] = ((t0 * t0 + t1 * t1) + t2 * t2) + t3 * t3
        return
    w0 = weights_t[0]
    for n in range(n_nodes):
        t = w0[n] - x[0]
        dist[n] = t * t
    for f in range(1, dim):
        wf, xf = weights_t[f], x[f]
        for n in range(n_nodes):
            t = wf[n] - xf
            dist[n] += t * t


@njit(cache=True)
def _first_minimum(bits: NDArray, block_min: NDArray) -> int:
    """Index of the first smallest entry (equation 5's argmin, ties to the lowest index).

    ``bits`` are squared distances viewed as int64: for non-negative float64
    the bit patterns order as the values, and integer minima run in vector
    registers (a float minimum would not, for its NaN rules).
    """
    n_nodes = bits.size
    for b in range(block_min.size):
        block = bits[b * _BLOCK : min(n_nodes, (b + 1) * _BLOCK)]
        m = block[0]
        for v in range(block.size):
            m = min(m, block[v])
        block_min[b] = m
    best, first = block_min[0], 0
    for b in range(1, block_min.size):
        if block_min[b] < best:
            best, first = block_min[b], b
    winner = first * _BLOCK
    while bits[winner] != best:
        winner += 1
    return winner


@intrinsic
def _bits(_typingctx, value):
    """The int64 bit pattern of a float64 (for non-negative values, ordered as the values)."""
    if value != types.float64:
        return None

    def codegen(_context, builder, _signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@njit(cache=True, fastmath=_FAST, inline="always")
def _first_of_rows(weights_t, cols, y, row_min, row_dist) -> int:
    """Equation 5's argmin from the lattice rows' smallest distances to y (ties to the lowest index).

    ``row_min`` holds them as int64 bits (:func:`_bits`). The first row of the
    smallest, whose distances are computed again as :func:`online_epoch`
    computes them (so to the same bits), then that row's first smallest.
    """
    dim = weights_t.shape[0]
    best = row_min[0]
    for i in range(1, row_min.size):
        best = min(best, row_min[i])
    first = 0
    while row_min[first] != best:
        first += 1
    lo = max(0, first * cols)
    if dim == 4:
        b0, b1, b2, b3 = y[0], y[1], y[2], y[3]
        for j in range(cols):
            t0, t1 = weights_t[0, lo + j] - b0, weights_t[1, lo + j] - b1
            t2, t3 = weights_t[2, lo + j] - b2, weights_t[3, lo + j] - b3
            row_dist[j] = ((t0 * t0 + t1 * t1) + t2 * t2) + t3 * t3
    else:
        for f in range(dim):
            wf, yf = weights_t[f, lo : lo + cols], y[f]
            for j in range(cols):
                t = wf[j] - yf
                row_dist[j] = t * t if f == 0 else row_dist[j] + t * t
    bits = row_dist.view(np.int64)
    smallest = bits[0]
    for j in range(1, cols):
        smallest = min(smallest, bits[j])
    j = 0
    while bits[j] != smallest:
        j += 1
    return lo + j


@njit(cache=True, fastmath=_FAST)
def online_epoch(
    weights_t: NDArray,
    cols: int,
    data: NDArray,
    order: NDArray,
    sigma: float,
    gamma: float,
    sigma_final: float,
    gamma_final: float,
    eta: float,
) -> tuple[float, float]:
    """Present ``data[order]`` one sample at a time (equations 5-8); weights change in place.

    ``weights_t`` is ``(d, rows * cols)``: one contiguous row per feature, so
    that distances and updates run over nodes in vector registers.
    For each sample x^k: the winner i = argmin_j ||w^j - x^k|| (eq. 5, the
    first on ties); the Gaussian h^ij = exp(-||r^i - r^j||² / 2σ_t²) on
    lattice positions (eq. 6), separable in rows and columns and evaluated
    out to NEIGHBOURHOOD_CUTOFF_SIGMAS; w^j ← w^j - γ_t h^ij (w^j - x^k)
    (eq. 7); then σ_{t+1} = σ_t - (σ_t - σ̃)/η and γ_{t+1} = γ_t - (γ_t - γ̃)/η
    (eq. 8). Returns (σ, γ) after the last update.

    Each update is one sweep over the codebook, lattice row after row: the row
    is pulled towards x^k (eq. 7) and, while in cache, measured against the
    next sample, keeping its smallest distance for the next winner
    (:func:`_first_of_rows`). Outside the rectangle's columns h is zero, and
    w - 0 (w - x) = w leaves the weights exactly as they are, so that each row
    is one loop. The epoch runs on a copy aligned for vector loads and stores.
    """
    dim, n_nodes = weights_t.shape
    rows = n_nodes // cols
    if order.size == 0:
        return sigma, gamma
    codebook = weights_t
    weights_t = np.empty((dim, n_nodes))
    weights_t[:] = codebook
    row_min = np.empty(rows, dtype=np.int64)
    row_dist = np.empty(cols)
    bits = row_dist.view(np.int64)
    h_row = np.empty(rows)
    h_col = np.empty(cols)
    h_offset = np.empty(max(rows, cols))
    i0 = i1 = 0  # no pull before the first sample's distances
    x = data[order[0]]
    for step in range(order.size + 1):
        # the pull of x on rows [i0, i1) and the distances to the next sample y (after the
        # last sample, to itself), as each row's smallest: eq. 7, then eq. 5
        y = data[order[min(step, order.size - 1)]]
        if dim == 4:  # the paper's x^k = [p1, p23, λ, κ]
            a0, a1, a2, a3 = x[0], x[1], x[2], x[3]
            b0, b1, b2, b3 = y[0], y[1], y[2], y[3]
            for i in range(rows):
                lo = max(0, i * cols)  # known non-negative: node indices need no wraparound
                m = _MAX_BITS
                if i0 <= i < i1:
                    g_row = h_row[i]
                    for j in range(cols):
                        n = lo + j
                        g = g_row * h_col[j]
                        v0 = weights_t[0, n] - g * (weights_t[0, n] - a0)
                        v1 = weights_t[1, n] - g * (weights_t[1, n] - a1)
                        v2 = weights_t[2, n] - g * (weights_t[2, n] - a2)
                        v3 = weights_t[3, n] - g * (weights_t[3, n] - a3)
                        weights_t[0, n], weights_t[1, n] = v0, v1
                        weights_t[2, n], weights_t[3, n] = v2, v3
                        t0, t1, t2, t3 = v0 - b0, v1 - b1, v2 - b2, v3 - b3
                        m = min(m, _bits(((t0 * t0 + t1 * t1) + t2 * t2) + t3 * t3))
                else:
                    for j in range(cols):
                        n = lo + j
                        t0, t1 = weights_t[0, n] - b0, weights_t[1, n] - b1
                        t2, t3 = weights_t[2, n] - b2, weights_t[3, n] - b3
                        m = min(m, _bits(((t0 * t0 + t1 * t1) + t2 * t2) + t3 * t3))
                row_min[i] = m
        else:
            for i in range(rows):
                lo = max(0, i * cols)
                pulled = i0 <= i < i1
                for f in range(dim):
                    wf, xf, yf = weights_t[f, lo : lo + cols], x[f], y[f]
                    for j in range(cols):
                        if pulled:  # (h_row h_col) (w - x), the order of d ≠ 4's pull
                            wf[j] -= h_row[i] * h_col[j] * (wf[j] - xf)
                        t = wf[j] - yf
                        row_dist[j] = t * t if f == 0 else row_dist[j] + t * t
                m = _MAX_BITS
                for j in range(cols):
                    m = min(m, bits[j])
                row_min[i] = m
        if step == order.size:
            break
        x = y
        winner = _first_of_rows(weights_t, cols, x, row_min, row_dist)
        bi, bj = winner // cols, winner % cols
        two_sigma_sq = 2.0 * sigma * sigma
        reach = int(NEIGHBOURHOOD_CUTOFF_SIGMAS * sigma) + 1
        i0, i1 = max(0, bi - reach), min(rows, bi + reach + 1)
        j0, j1 = max(0, bj - reach), min(cols, bj + reach + 1)
        farthest = max(bi - i0, i1 - 1 - bi, bj - j0, j1 - 1 - bj)
        for offset in range(farthest + 1):  # one exp per lattice offset, rows and columns alike
            h_offset[offset] = math.exp(-(offset**2) / two_sigma_sq)
        for i in range(i0, i1):
            h_row[i] = h_offset[abs(i - bi)] * gamma
        h_col[:] = 0.0  # outside [j0, j1): no pull
        for j in range(j0, j1):
            h_col[j] = h_offset[abs(j - bj)]
        sigma = sigma - (sigma - sigma_final) / eta
        gamma = gamma - (gamma - gamma_final) / eta
    codebook[:] = weights_t
    return sigma, gamma


@njit(cache=True, fastmath=_FAST)
def online_epoch_nd(
    weights_t: NDArray,
    shape: NDArray,
    data: NDArray,
    order: NDArray,
    sigma: float,
    gamma: float,
    sigma_final: float,
    gamma_final: float,
    eta: float,
) -> tuple[float, float]:
    """:func:`online_epoch` on a lattice of any dimension ``shape`` (row-major nodes).

    The same equations 5-8: h^ij is the product of one Gaussian per axis
    (γ carried by the first), evaluated over the box of NEIGHBOURHOOD_CUTOFF_SIGMAS
    around the winner, whose last axis is contiguous in memory.
    """
    ndim = shape.size
    n_nodes, dim = weights_t.shape[1], weights_t.shape[0]
    strides = np.ones(ndim, dtype=np.int64)
    for a in range(ndim - 2, -1, -1):
        strides[a] = strides[a + 1] * shape[a + 1]
    dist = np.empty(n_nodes)
    bits = dist.view(np.int64)
    block_min = np.empty((n_nodes + _BLOCK - 1) // _BLOCK, dtype=np.int64)
    h = np.empty((ndim, shape.max()))
    lo = np.empty(ndim, dtype=np.int64)
    hi = np.empty(ndim, dtype=np.int64)
    at = np.empty(ndim, dtype=np.int64)
    last = ndim - 1
    for k in order:
        x = data[k]
        _squared_distances(weights_t, x, dist)
        rest = _first_minimum(bits, block_min)
        two_sigma_sq = 2.0 * sigma * sigma
        reach = int(NEIGHBOURHOOD_CUTOFF_SIGMAS * sigma) + 1
        for a in range(ndim - 1, -1, -1):
            centre = rest % shape[a]
            rest //= shape[a]
            lo[a], hi[a] = max(0, centre - reach), min(shape[a], centre + reach + 1)
            for i in range(lo[a], hi[a]):
                h[a, i] = math.exp(-((i - centre) ** 2) / two_sigma_sq)
        for i in range(lo[0], hi[0]):
            h[0, i] *= gamma
        at[:] = lo
        while True:
            outer, base = 1.0, 0
            for a in range(last):
                outer *= h[a, at[a]]
                base += at[a] * strides[a]
            for j in range(lo[last], hi[last]):
                g = outer * h[last, j] if last > 0 else h[last, j]
                node = base + j
                for f in range(dim):
                    weights_t[f, node] -= g * (weights_t[f, node] - x[f])
            a = last - 1
            while a >= 0:
                at[a] += 1
                if at[a] < hi[a]:
                    break
                at[a] = lo[a]
                a -= 1
            if a < 0:
                break
        sigma = sigma - (sigma - sigma_final) / eta
        gamma = gamma - (gamma - gamma_final) / eta
    return sigma, gamma


@njit(cache=True)
def _cell(value: float, low: float, width: float, size: int) -> int:
    """The grid cell, along one axis, of a projected coordinate (clipped to the grid, in
    floating point: a coordinate far beyond it, or NaN, would overflow an integer)."""
    position = (value - low) / width
    if not position >= 0.0:
        return 0
    if position >= size - 1:
        return size - 1
    return math.floor(position)


@njit(cache=True)
def _kth_smallest(values: NDArray, m: int, kth: int) -> float:
    """The kth smallest (from 0) of values[:m], which it reorders (Hoare's selection)."""
    if kth == 0:
        best = values[0]
        for j in range(1, m):
            best = min(best, values[j])
        return best
    lo, hi = 0, m - 1
    while lo < hi:
        pivot = values[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while values[i] < pivot:
                i += 1
            while values[j] > pivot:
                j -= 1
            if i <= j:
                values[i], values[j] = values[j], values[i]
                i += 1
                j -= 1
        if kth <= j:
            hi = j
        elif kth >= i:
            lo = i
        else:
            break
    return values[kth]


@njit(cache=True)
def _sort_pairs(dist: NDArray, node: NDArray, m: int) -> None:
    """Sort the first m (distance, node) pairs by distance, then node (insertion sort)."""
    for a in range(1, m):
        dv, nv = dist[a], node[a]
        b = a
        while b > 0 and (dv < dist[b - 1] or (dv == dist[b - 1] and nv < node[b - 1])):
            dist[b], node[b] = dist[b - 1], node[b - 1]
            b -= 1
        dist[b], node[b] = dv, nv


@njit(cache=True)
def _squared_distance(points: NDArray, p: int, x: NDArray) -> float:
    """Σ_f (points[p, f] - x_f)², summed in feature order."""
    s = 0.0
    for f in range(points.shape[1]):
        t = points[p, f] - x[f]
        s += t * t
    return s


@njit(cache=True)
def _grid_query(
    points, node_of, starts, table, centre, axes, low, width, shape, data, k, dist, idx
):
    """The k nearest of ``points`` to each row of ``data``, into ``dist`` and ``idx`` ``(n, k)``.

    Points are sorted by their cell on a grid over their projection on two
    orthonormal ``axes`` (``starts`` the CSR offsets, ``table`` the cells'
    summed-area counts). A projection never lengthens a distance, so: the
    k-th nearest of the points in the smallest box of cells around the query
    holding k of them bounds the k-th distance, and every point within that
    bound lies in the cells the bound's square reaches; those are measured
    exactly (full dimension) and the k nearest kept, by distance, then index.
    A query whose square holds more than GRID_SHARE of the points (one far
    off the codebook's principal plane, where the projection prunes little)
    is left with ``idx[q, 0] = -1``.
    """
    n = points.shape[0]
    rows, cols = shape[0], shape[1]
    cand_d = np.empty(n)
    cand_i = np.empty(n, dtype=np.int64)
    projected = np.empty(2)
    for q in range(data.shape[0]):
        x = data[q]
        for a in range(2):
            s = 0.0
            for f in range(x.size):
                s += (x[f] - centre[f]) * axes[a, f]
            projected[a] = s
        c0 = _cell(projected[0], low[0], width, rows)
        c1 = _cell(projected[1], low[1], width, cols)
        r = 0
        while True:
            a0, b0 = max(c0 - r, 0), min(c0 + r, rows - 1)
            a1, b1 = max(c1 - r, 0), min(c1 + r, cols - 1)
            count = table[b0 + 1, b1 + 1] - table[a0, b1 + 1] - table[b0 + 1, a1] + table[a0, a1]
            if count >= k:
                break
            r += 1
        m = 0
        for i in range(a0, b0 + 1):
            for p in range(starts[i * cols + a1], starts[i * cols + b1 + 1]):
                cand_d[m] = _squared_distance(points, p, x)
                m += 1
        bound = _kth_smallest(cand_d, m, k - 1)
        reach = math.sqrt(bound) * (1.0 + 1e-9) + 1e-12  # margin for the projection's rounding
        a0 = _cell(projected[0] - reach, low[0], width, rows)
        b0 = _cell(projected[0] + reach, low[0], width, rows)
        a1 = _cell(projected[1] - reach, low[1], width, cols)
        b1 = _cell(projected[1] + reach, low[1], width, cols)
        count = table[b0 + 1, b1 + 1] - table[a0, b1 + 1] - table[b0 + 1, a1] + table[a0, a1]
        if count > GRID_SHARE * n:  # far from the codebook's plane: left to the tiles
            idx[q, 0] = -1
            continue
        m = 0
        for i in range(a0, b0 + 1):
            for p in range(starts[i * cols + a1], starts[i * cols + b1 + 1]):
                s = _squared_distance(points, p, x)
                if s <= bound:
                    cand_d[m], cand_i[m] = s, node_of[p]
                    m += 1
        _sort_pairs(cand_d, cand_i, m)
        for j in range(k):
            dist[q, j] = math.sqrt(cand_d[j])
            idx[q, j] = cand_i[j]


@njit(cache=True)
def _grid(projected: NDArray, points: NDArray) -> tuple:
    """The grid :func:`_grid_query` searches, over ``points`` projected to ``projected``
    (n, 2): the points sorted by cell (row-major, in their order within a cell), their
    indices, each cell's offset into them (CSR, from 0), the cells' summed-area counts
    ``(rows + 1, cols + 1)``, the grid's lower corner, its cells' width and its shape.
    Square cells of about NODES_PER_CELL points each over the projection's bounding box,
    at most 4 n / NODES_PER_CELL + 1 along an axis."""
    n = projected.shape[0]
    low = np.empty(2)
    extent = np.empty(2)
    for a in range(2):
        lo = hi = projected[0, a]
        for p in range(1, n):
            lo = min(lo, projected[p, a])
            hi = max(hi, projected[p, a])
        low[a], extent[a] = lo, hi - lo
    cells = n / NODES_PER_CELL
    if extent[1] > 0:
        width = math.sqrt(extent[0] * extent[1] / cells)
    else:
        width = extent[0] / cells if extent[0] > 0 else 1.0
    if not width > 0.0:  # the extents' product underflowed (subnormal spreads): one cell
        width = 1.0
    shape = np.empty(2, dtype=np.int64)
    for a in range(2):
        shape[a] = min(math.floor(extent[a] / width) + 1, 4 * int(cells) + 1)
    flat = np.empty(n, dtype=np.int64)
    counts = np.zeros(shape[0] * shape[1], dtype=np.int64)
    for p in range(n):
        c0 = min(math.floor((projected[p, 0] - low[0]) / width), shape[0] - 1)
        c1 = min(math.floor((projected[p, 1] - low[1]) / width), shape[1] - 1)
        flat[p] = c0 * shape[1] + c1
        counts[flat[p]] += 1
    starts = np.zeros(counts.size + 1, dtype=np.int64)
    for c in range(counts.size):
        starts[c + 1] = starts[c] + counts[c]
    order = np.empty(n, dtype=np.int64)
    filled = starts[:-1].copy()
    for p in range(n):  # a counting sort: stable
        order[filled[flat[p]]] = p
        filled[flat[p]] += 1
    table = np.zeros((shape[0] + 1, shape[1] + 1), dtype=np.int64)
    for i in range(shape[0]):
        for j in range(shape[1]):
            table[i + 1, j + 1] = (
                counts[i * shape[1] + j] + table[i, j + 1] + table[i + 1, j] - table[i, j]
            )
    return points[order], order, starts, table, low, width, shape


@njit(cache=True)
def _four_sums_distance(points: NDArray, p: int, x: NDArray) -> float:
    """Σ_f (points[p, f] - x_f)² as scipy's k-d tree sums it, which the tiles' queries had
    before they replaced it (their bits kept): columns in fours into four running sums,
    added in order, then the columns after the last four one by one. Below 8 columns each
    running sum holds one square, and this is :func:`_squared_distance`'s sum in feature
    order, to the bit."""
    dim = points.shape[1]
    blocks = dim - dim % 4
    s0 = s1 = s2 = s3 = 0.0
    for f in range(0, blocks, 4):
        t0, t1 = points[p, f] - x[f], points[p, f + 1] - x[f + 1]
        t2, t3 = points[p, f + 2] - x[f + 2], points[p, f + 3] - x[f + 3]
        s0 += t0 * t0
        s1 += t1 * t1
        s2 += t2 * t2
        s3 += t3 * t3
    s = ((s0 + s1) + s2) + s3 if blocks else 0.0
    for f in range(blocks, dim):
        t = points[p, f] - x[f]
        s += t * t
    return s


@njit(cache=True)
def _four_sums_gap(low: NDArray, high: NDArray, t: int, x: NDArray) -> float:
    """The squared distance from x to box ``t`` (``low[t]`` to ``high[t]``), summed in the
    order of :func:`_four_sums_distance`, which it never exceeds for a point of the box."""
    dim = low.shape[1]
    blocks = dim - dim % 4
    s0 = s1 = s2 = s3 = 0.0
    for f in range(0, blocks, 4):
        g0 = max(low[t, f] - x[f], x[f] - high[t, f], 0.0)
        g1 = max(low[t, f + 1] - x[f + 1], x[f + 1] - high[t, f + 1], 0.0)
        g2 = max(low[t, f + 2] - x[f + 2], x[f + 2] - high[t, f + 2], 0.0)
        g3 = max(low[t, f + 3] - x[f + 3], x[f + 3] - high[t, f + 3], 0.0)
        s0 += g0 * g0
        s1 += g1 * g1
        s2 += g2 * g2
        s3 += g3 * g3
    s = ((s0 + s1) + s2) + s3 if blocks else 0.0
    for f in range(blocks, dim):
        g = max(low[t, f] - x[f], x[f] - high[t, f], 0.0)
        s += g * g
    return s


@njit(cache=True)
def _tiles(points: NDArray, starts: NDArray, shape: NDArray) -> tuple:
    """The grid's points regrouped by tiles of TILE_CELLS x TILE_CELLS cells (their order
    within a tile kept): the permutation into the grid's order, each tile's offset into it
    (CSR), and each tile's bounding box (lowest and highest value of each column)."""
    n, dim = points.shape
    rows, cols = shape[0], shape[1]
    tile_cols = (cols + TILE_CELLS - 1) // TILE_CELLS
    n_tiles = ((rows + TILE_CELLS - 1) // TILE_CELLS) * tile_cols
    tile_of = np.empty(n, dtype=np.int64)
    counts = np.zeros(n_tiles, dtype=np.int64)
    for c in range(rows * cols):
        t = (c // cols // TILE_CELLS) * tile_cols + (c % cols) // TILE_CELLS
        for p in range(starts[c], starts[c + 1]):
            tile_of[p] = t
            counts[t] += 1
    offsets = np.zeros(n_tiles + 1, dtype=np.int64)
    for t in range(n_tiles):
        offsets[t + 1] = offsets[t] + counts[t]
    order = np.empty(n, dtype=np.int64)
    filled = offsets[:-1].copy()
    for p in range(n):
        order[filled[tile_of[p]]] = p
        filled[tile_of[p]] += 1
    low = np.full((n_tiles, dim), np.inf)
    high = np.full((n_tiles, dim), -np.inf)
    for p in range(n):
        t = tile_of[p]
        for f in range(dim):
            low[t, f] = min(low[t, f], points[p, f])
            high[t, f] = max(high[t, f], points[p, f])
    return order, offsets, low, high


@njit(cache=True)
def _tile_query(points, node_of, order, offsets, low, high, data, left, k, dist, idx):
    """The k nearest of ``points`` to each row ``left`` of ``data`` (those the grid left),
    into ``dist`` and ``idx``: exact, ordered by distance (the square root of squared
    differences summed as :func:`_four_sums_distance` sums them, in feature order below
    FOUR_SUMS columns, where that is the same sum), then by index, as the k-d tree's
    answers were ordered. A tile's box bounds the distance of each of its points from
    below, in floating point too (rounding is monotone, a point's differences are at least
    the box's in each column, and the bound is summed in the same order and rooted): the
    tile of the lowest bound is measured first, then every tile whose bound does not
    exceed the k-th distance found so far (an overflowed bound, inf, included)."""
    n_tiles = len(offsets) - 1
    four_sums = points.shape[1] >= FOUR_SUMS  # below, the same sums in feature order
    bound = np.empty(n_tiles)
    best_d = np.empty(k)
    best_i = np.empty(k, dtype=np.int64)
    for q in left:
        x = data[q]
        lowest = -1
        for t in range(n_tiles):
            if offsets[t + 1] == offsets[t]:  # an empty tile
                continue
            bound[t] = math.sqrt(_four_sums_gap(low, high, t, x))
            if lowest < 0 or bound[t] < bound[lowest]:
                lowest = t
        filled = 0
        for step in range(n_tiles + 1):
            t = lowest if step == 0 else step - 1
            if offsets[t + 1] == offsets[t] or (step > 0 and t == lowest):
                continue
            if filled == k and bound[t] > best_d[k - 1]:
                continue
            for j in range(offsets[t], offsets[t + 1]):
                p = order[j]
                if four_sums:
                    r = math.sqrt(_four_sums_distance(points, p, x))
                else:
                    r = math.sqrt(_squared_distance(points, p, x))
                node = node_of[p]
                if filled == k and (
                    r > best_d[k - 1] or (r == best_d[k - 1] and node > best_i[k - 1])
                ):
                    continue
                b = filled if filled < k else k - 1  # insert, keeping (distance, node) order
                while b > 0 and (
                    r < best_d[b - 1] or (r == best_d[b - 1] and node < best_i[b - 1])
                ):
                    best_d[b], best_i[b] = best_d[b - 1], best_i[b - 1]
                    b -= 1
                best_d[b], best_i[b] = r, node
                filled = min(filled + 1, k)
        for j in range(k):
            dist[q, j] = best_d[j]
            idx[q, j] = best_i[j]


def nearest_nodes(codebook: NDArray, data: NDArray, k: int = 1) -> tuple[NDArray, NDArray]:
    """Exact k nearest codebook rows of each data row, by Euclidean distance.

    Returns distances and indices, ``(n,)`` for k = 1 or ``(n, k)`` nearest
    first; exact ties go to the lowest index, as in training (equation 5's
    argmin, :func:`_first_minimum`). Beyond the codebook's size, distances are
    inf and indices ``len(codebook)`` (as scipy's k-d tree reports them). The
    search (:func:`_grid_query`) runs over a grid of cells of about
    NODES_PER_CELL nodes on the codebook's two principal axes; the queries it
    leaves, where the projection prunes little, are searched tile by tile
    (:func:`_tile_query`). Below FOUR_SUMS columns both sum squared differences in
    feature order; from it, the tiles sum them as scipy's k-d tree, which searched
    those queries before, did (:func:`_four_sums_distance`), so that every query's
    distances kept their bits.
    """
    codebook = np.ascontiguousarray(codebook, dtype=float)
    data = np.ascontiguousarray(data, dtype=float)
    n_nodes, dim = codebook.shape
    found = min(k, n_nodes)
    dist = np.full((len(data), k), np.inf)
    idx = np.full((len(data), k), n_nodes, dtype=np.int64)
    if len(data) and found:
        if not np.isfinite(codebook).all():
            raise ValueError("nearest_nodes: the codebook holds values that are not finite")
        centre = codebook.mean(axis=0)
        axes = np.zeros((2, dim))
        principal = np.linalg.svd(codebook - centre, full_matrices=False)[2][:2]
        axes[: len(principal)] = principal
        grid = _grid((codebook - centre) @ axes.T, codebook)
        found_d, found_i = dist[:, :found], idx[:, :found]
        _grid_query(*grid[:4], centre, axes, *grid[4:], data, found, found_d, found_i)
        left = np.flatnonzero(found_i[:, 0] < 0)
        if len(left):  # tile by tile
            tiles = _tiles(grid[0], grid[2], grid[6])
            _tile_query(grid[0], grid[1], *tiles, data, left, found, found_d, found_i)
        dist[:, :found], idx[:, :found] = found_d, found_i
    return (dist[:, 0], idx[:, 0]) if k == 1 else (dist, idx)


def batch_epoch(weights: NDArray, data: NDArray, sigma: float) -> NDArray:
    """One epoch of Kohonen's batch map: w^j = Σ_k h^{i(k) j} x^k / Σ_k h^{i(k) j}.

    ``weights`` is ``(*lattice shape, d)``. Winners by :func:`nearest_nodes`, per-node sums
    of the samples each node wins (Voronoi sums), then the same separable
    Gaussian of equation 6 applied to sums and counts, one lattice axis after
    another. Nodes that no sample reaches keep their weights.
    """
    shape, dim = weights.shape[:-1], weights.shape[-1]
    lattice = Lattice(shape)
    n_nodes = lattice.n_nodes
    _, winners = nearest_nodes(weights.reshape(-1, dim), data)
    counts = np.bincount(winners, minlength=n_nodes).reshape(shape).astype(float)
    sums = np.stack(
        [np.bincount(winners, weights=data[:, f], minlength=n_nodes) for f in range(dim)],
        axis=-1,
    ).reshape(*shape, dim)
    if len(shape) == 2:
        # the 2-D products as pdmap has always computed them (committed results are
        # byte-identical); Lattice.smooth gives the same sums in another order
        rows, cols = shape
        h_row, h_col = lattice.gaussian(0, sigma), lattice.gaussian(1, sigma)
        numerator = np.matmul(h_col, (h_row @ sums.reshape(rows, -1)).reshape(rows, cols, dim))
        denominator = h_row @ counts @ h_col.T
    else:
        numerator, denominator = lattice.smooth(sums, sigma), lattice.smooth(counts, sigma)
    reached = denominator > 1e-300
    out = weights.copy()
    out[reached] = numerator[reached] / denominator[reached][:, None]
    return out
