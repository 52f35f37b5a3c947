"""Compiled and vectorised inner loops of :class:`pdmap.som.SOM`.

Weights are ``(*lattice shape, d)`` float64 arrays in the map's scaled units.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from pdmap.som.grid import Lattice

#: The Gaussian neighbourhood is evaluated out to this many σ; beyond it
#: h < exp(-40.5) ≈ 2.6e-18, below float64 rounding of any weight update.
NEIGHBOURHOOD_CUTOFF_SIGMAS = 9.0


_FAST = {"contract", "nsz", "reassoc"}
#: Nearest candidates inspected for exact ties in :func:`nearest_nodes`.
TIE_PROBE = 4
#: Distances are searched for their minimum block by block (vectorised), then within one block.
_BLOCK = 64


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


@njit(cache=True, fastmath=_FAST)
def _first_minimum(dist: NDArray, block_min: NDArray) -> int:
    """Index of the first smallest entry (equation 5's argmin, ties to the lowest index)."""
    n_nodes = dist.size
    for b in range(block_min.size):
        block = dist[b * _BLOCK : min(n_nodes, (b + 1) * _BLOCK)]
        m = np.inf
        for v in range(block.size):
            m = min(m, block[v])
        block_min[b] = m
    best, first = np.inf, 0
    for b in range(block_min.size):
        if block_min[b] < best:
            best, first = block_min[b], b
    winner = first * _BLOCK
    while dist[winner] != best:
        winner += 1
    return winner


@njit(cache=True, fastmath=_FAST)
def _pull(weights_t, cols, x, h_row, h_span, i0, i1, j0, j1) -> None:
    """w^j ← w^j - γ h^ij (w^j - x) over the lattice rectangle [i0, i1) x [j0, j1).

    ``h_row`` already carries γ; ``h_span`` is the column factor over [j0, j1).
    """
    dim = weights_t.shape[0]
    if dim == 4:
        a0, a1, a2, a3 = x[0], x[1], x[2], x[3]
        for i in range(i0, i1):
            lo, hi = i * cols + j0, i * cols + j1
            s0, s1 = weights_t[0, lo:hi], weights_t[1, lo:hi]
            s2, s3 = weights_t[2, lo:hi], weights_t[3, lo:hi]
            for j in range(s0.size):
                g = h_row[i] * h_span[j]
                s0[j] -= g * (s0[j] - a0)
                s1[j] -= g * (s1[j] - a1)
                s2[j] -= g * (s2[j] - a2)
                s3[j] -= g * (s3[j] - a3)
        return
    for f in range(dim):
        xf = x[f]
        for i in range(i0, i1):
            span = weights_t[f, i * cols + j0 : i * cols + j1]
            for j in range(span.size):
                span[j] -= h_row[i] * h_span[j] * (span[j] - xf)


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
    """
    n_nodes = weights_t.shape[1]
    rows = n_nodes // cols
    dist = np.empty(n_nodes)
    block_min = np.empty((n_nodes + _BLOCK - 1) // _BLOCK)
    h_row = np.empty(rows)
    h_col = np.empty(cols)
    for k in order:
        x = data[k]
        _squared_distances(weights_t, x, dist)
        winner = _first_minimum(dist, block_min)
        bi, bj = winner // cols, winner % cols
        two_sigma_sq = 2.0 * sigma * sigma
        reach = int(NEIGHBOURHOOD_CUTOFF_SIGMAS * sigma) + 1
        i0, i1 = max(0, bi - reach), min(rows, bi + reach + 1)
        j0, j1 = max(0, bj - reach), min(cols, bj + reach + 1)
        for i in range(i0, i1):
            h_row[i] = math.exp(-((i - bi) ** 2) / two_sigma_sq) * gamma
        for j in range(j0, j1):
            h_col[j] = math.exp(-((j - bj) ** 2) / two_sigma_sq)
        _pull(weights_t, cols, x, h_row, h_col[j0:j1], i0, i1, j0, j1)
        sigma = sigma - (sigma - sigma_final) / eta
        gamma = gamma - (gamma - gamma_final) / eta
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
    block_min = np.empty((n_nodes + _BLOCK - 1) // _BLOCK)
    h = np.empty((ndim, shape.max()))
    lo = np.empty(ndim, dtype=np.int64)
    hi = np.empty(ndim, dtype=np.int64)
    at = np.empty(ndim, dtype=np.int64)
    last = ndim - 1
    for k in order:
        x = data[k]
        _squared_distances(weights_t, x, dist)
        rest = _first_minimum(dist, block_min)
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


def nearest_nodes(
    codebook: NDArray, data: NDArray, k: int = 1, chunk: int = 200_000
) -> tuple[NDArray, NDArray]:
    """Exact k nearest codebook rows of each data row (KD-tree), in chunks to bound memory.

    Returns distances and indices, ``(n,)`` for k = 1 or ``(n, k)``. For k = 1,
    exact ties go to the lowest index, as in training (equation 5's argmin,
    :func:`_first_minimum`); the tree alone would break them arbitrarily.
    """
    tree = cKDTree(codebook)
    probe = min(TIE_PROBE, len(codebook)) if k == 1 else k
    dists, idx = [], []
    for start in range(0, len(data), chunk):
        d, i = tree.query(data[start : start + chunk], k=probe)
        if k == 1 and probe > 1:
            tied = d == d[:, :1]  # the nearest and every node exactly as near
            i = np.where(tied, i, np.iinfo(np.int64).max).min(axis=1)
            d = d[:, 0]
        dists.append(d)
        idx.append(i)
    return np.concatenate(dists), np.concatenate(idx)


def batch_epoch(weights: NDArray, data: NDArray, sigma: float) -> NDArray:
    """One epoch of Kohonen's batch map: w^j = Σ_k h^{i(k) j} x^k / Σ_k h^{i(k) j}.

    ``weights`` is ``(*lattice shape, d)``. Winners by a KD-tree, per-node sums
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
