"""Thin-plate smoothing of a trained map over its lattice: the read-out's codebook.

Babbling covers the pressure space along a few ramps. The nodes that win
samples sit on the ramps; the nodes between them (about half of a 60x60 map)
hold whatever the neighbourhood left there, close to a straight interpolation
along the lattice, while the robot bends along a curve. Reading a map out
between ramps then inherits that bias; reading it out on the ramps inherits
the measurement noise of the few samples each node won.

The read-out codebook W̃ (n_nodes, d) solves the penalised least squares

    min_W̃  Σ_j h_j ‖w̃_j - w_j‖² + λ E(W̃) + ε ‖W̃ - W‖²,

with h_j the number of training samples node j won, w_j its trained weights
(for a node that won samples, their running mean), and E the thin-plate
energy on the lattice, the discrete form of ∫ Σ_ab (∂²w/∂u_a∂u_b)² du:
squared second differences along each lattice axis plus twice the squared
mixed differences of each pair of axes. E is zero for a map that is affine
over the lattice, so smoothing never pulls the border in (where a Gaussian
neighbourhood does), and nodes between the ramps take the thin-plate
interpolation of the nodes on them. ε (1e-6 of the mean hit count) keeps the
system definite on a map with too few nodes hit; it changes nothing else.

λ is chosen when the map is fitted (:func:`choose_smoothing`) by
cross-validation over contiguous blocks of the training samples: for each
block left out, the map is smoothed from the other blocks' samples, and the
error is how well the local linear read-out of that map predicts each column
of the left-out samples from their other columns (the pattern a query will
have is not known when the map is fitted; every single-column pattern stands
in for it). A block of babbling left out is a stretch of ramp the read-out
has to interpolate, so the error measures exactly what smoothing is for. (The
distance of left-out samples to the nearest smoothed node, tried first, let a
rough map that wanders towards noisy samples win.)

The system is solved by a banded Cholesky factorisation, exact, whose cost grows
with the number of nodes times the square of the bandwidth: twice the product of
the sides after the first. On 1-D and 2-D lattices the nodes keep their order (the
committed maps' read-outs are byte-identical); on lattices of 3 or more dimensions
the longest side is put first (:func:`solve_order`), which gives the narrowest band
of any axis order: a (9, 15, 25) lattice solves with a band of 270 instead of 750,
4-7x faster (benchmarks/bench_for_data.py). A cube gains nothing, and nothing else
tried was faster on the lattices a map uses: on 10³-20³ lattices, SciPy's sparse LU
(``splu``, with its minimum-degree or COLAMD orderings, or with a nested dissection
of the lattice) fills in about as much as the band and took 2-15x as long per solve;
conjugate gradients preconditioned by c I + λ L² (L the lattice Laplacian, which the
discrete cosine transform inverts exactly; it equals Q away from the border),
warm-started from the solution at the nearest λ already tried, took 45-150 iterations
a solve and made the cross-validation 1.6-2.3x slower on 12³-20³ lattices.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg import solveh_banded
from threadpoolctl import ThreadpoolController

from pdmap.acquisition.folds import contiguous_folds
from pdmap.kept import Kept
from pdmap.som.kernels import nearest_nodes
from pdmap.som.local_linear import DEFAULT_RIDGE, local_linear

#: λ :func:`choose_smoothing` starts from: every third decade; it then refines around the best
#: by a decade on each side, then by half a decade (8 settings in all, 1 to 10^9.5).
COARSE = (1.0, 1e3, 1e6, 1e9)
#: Folds of the cross-validation that chooses λ.
N_FOLDS = 5
#: ε, relative to the mean hit count.
DEFINITE = 1e-6


@lru_cache(maxsize=8)
def thin_plate_energy(shape: tuple[int, ...]) -> sp.csr_matrix:
    """The thin-plate energy on a lattice of ``shape`` as a sparse form E = Wᵀ Q W, ``Q``
    (n_nodes, n_nodes): Σ over axes of squared second differences, plus twice the squared
    mixed differences of every pair of axes. Affine functions of the lattice position
    have zero energy."""
    index = np.arange(int(np.prod(shape))).reshape(shape)
    blocks = []
    for a in range(len(shape)):
        if shape[a] >= 3:
            blocks.append(_difference(index, {a: (1.0, -2.0, 1.0)}))
        for b in range(a + 1, len(shape)):
            if shape[a] >= 2 and shape[b] >= 2:
                blocks.append(np.sqrt(2.0) * _difference(index, {a: (-1.0, 1.0), b: (-1.0, 1.0)}))
    n = index.size
    if not blocks:
        return sp.csr_matrix((n, n))
    D = sp.vstack(blocks).tocsr()
    return (D.T @ D).tocsr()


def _difference(index: NDArray, stencils: dict[int, tuple[float, ...]]) -> sp.csr_matrix:
    """Rows of a finite-difference operator: the product of 1-D ``stencils`` along their
    axes, at every lattice position where the whole stencil fits."""
    shape = index.shape
    terms = [((), 1.0)]
    for axis, stencil in stencils.items():
        terms = [
            ((*offset, (axis, k)), c * s) for offset, c in terms for k, s in enumerate(stencil)
        ]
    base = tuple(
        slice(0, shape[a] - len(stencils[a]) + 1) if a in stencils else slice(None)
        for a in range(len(shape))
    )
    anchors = index[base].ravel()
    columns, values = [], []
    for offset, coefficient in terms:
        shift = sum(k * int(np.prod(shape[a + 1 :])) for a, k in offset)
        columns.append(anchors + shift)
        values.append(np.full(anchors.size, coefficient))
    rows = np.tile(np.arange(anchors.size), len(terms))
    return sp.csr_matrix(
        (np.concatenate(values), (rows, np.concatenate(columns))), shape=(anchors.size, index.size)
    )


def smooth(
    weights: NDArray,
    hits: NDArray,
    shape: tuple[int, ...],
    smoothing: float,
    targets: NDArray | None = None,
) -> NDArray[np.float64]:
    """The read-out codebook W̃ ``(n_nodes, d)``: the solution of the module's least squares
    for trained ``weights`` (n_nodes, d) on a lattice of ``shape``, ``hits`` (n_nodes,)
    and λ = ``smoothing``: (H + λ Q + ε I) W̃ = H W + ε W, H = diag(hits).

    ``targets`` (optional, (n_nodes, d)): the sums of the samples each node won, in place
    of H W (the cross-validation smooths from a subset of the samples).
    """
    hits = np.asarray(hits, dtype=float)
    epsilon = DEFINITE * max(hits.mean(), 1e-12)
    rhs = (hits[:, None] * weights if targets is None else targets) + epsilon * weights
    order, nodes = solve_order(tuple(shape))
    if nodes is None:
        return _banded_solve(order, hits + epsilon, smoothing, rhs)
    solved = np.empty_like(rhs)
    solved[nodes] = _banded_solve(order, hits[nodes] + epsilon, smoothing, rhs[nodes])
    return solved


def _banded_solve(
    shape: tuple[int, ...], diagonal: NDArray, smoothing: float, rhs: NDArray
) -> NDArray[np.float64]:
    """(diag(``diagonal``) + λ Q) X = ``rhs`` on a lattice of ``shape`` in its own node order,
    by a banded Cholesky factorisation."""
    system = smoothing * _banded_energy(shape)
    system[-1] += diagonal
    with _blas().limit(limits=1, user_api="blas"):
        return solveh_banded(system, rhs, check_finite=False)


@lru_cache(maxsize=8)
def solve_order(shape: tuple[int, ...]) -> tuple[tuple[int, ...], NDArray[np.int64] | None]:
    """The lattice :func:`smooth` factorises for one of ``shape``, and which node of ``shape``
    each of its nodes is (None: the same order). On 1-D and 2-D lattices, ``shape`` itself;
    on others, its axes longest first (ties in their order), whose band, twice the product
    of the sides after the first, is the narrowest of any axis order. The thin-plate
    energy is the same sum over axes and pairs of axes in any order, so the solution is
    the same, node for node, to rounding."""
    if len(shape) <= 2:
        return shape, None
    axes = sorted(range(len(shape)), key=lambda a: -shape[a])
    if axes == list(range(len(shape))):
        return shape, None
    nodes = np.arange(int(np.prod(shape))).reshape(shape).transpose(axes).ravel()
    nodes.flags.writeable = False
    return tuple(shape[a] for a in axes), nodes


@lru_cache(maxsize=1)
def _blas() -> ThreadpoolController:
    """One BLAS thread for the banded solve: as fast as several at this size, and OpenBLAS
    threads spinning in processes that share the cores (notebook 05's pool) slowed a fit
    thirtyfold."""
    return ThreadpoolController()


@lru_cache(maxsize=8)
def _banded_energy(shape: tuple[int, ...]) -> NDArray[np.float64]:
    """:func:`thin_plate_energy` in the upper banded form of ``scipy.linalg.solveh_banded``
    (returned as a fresh copy's source: callers scale it, which copies)."""
    energy = thin_plate_energy(shape).tocoo()
    upper = energy.col >= energy.row
    rows, cols, values = energy.row[upper], energy.col[upper], energy.data[upper]
    bandwidth = int((cols - rows).max(initial=0))
    banded = np.zeros((bandwidth + 1, energy.shape[0]))
    banded[bandwidth + rows - cols, cols] = values
    banded.flags.writeable = False
    return banded


def node_counts(winners: NDArray, samples: NDArray, n_nodes: int) -> tuple[NDArray, NDArray]:
    """How many samples each node won ``(n_nodes,)`` and their sums ``(n_nodes, d)``."""
    hits = np.bincount(winners, minlength=n_nodes).astype(float)
    sums = np.zeros((n_nodes, samples.shape[1]))
    np.add.at(sums, winners, samples)
    return hits, sums


#: The held-out samples of each fold that :func:`choose_smoothing` scores, at most (evenly
#: spaced in the fold): the fits use every sample; scoring 35,000 held-out rows column by
#: column took minutes and chose the same λ.
MAX_SCORED_PER_FOLD = 200


def _evenly(rows: NDArray) -> NDArray:
    if len(rows) <= MAX_SCORED_PER_FOLD:
        return rows
    return rows[np.linspace(0, len(rows) - 1, MAX_SCORED_PER_FOLD).round().astype(int)]


def choose_smoothing(
    weights: NDArray,
    samples: NDArray,
    shape: tuple[int, ...],
    n_folds: int = N_FOLDS,
    read_as: NDArray | None = None,
    ridge: float = DEFAULT_RIDGE,
) -> tuple[float, dict[float, float]]:
    """λ by cross-validation over ``n_folds`` contiguous blocks of ``samples`` (time order,
    scaled units): the λ whose smoothed map, read out as :meth:`pdmap.SOM.complete`
    reads it, predicts each column of the left-out samples from their other columns
    best, in RMS over samples and columns.

    ``read_as`` (optional, like ``samples``): what each sample is read out as, e.g. with
    the effective pressures of the read-out's memory (:mod:`pdmap.som.memory`): the maps
    are smoothed from it and scored on it; each sample's node is found from ``samples``.
    ``ridge``: the local linear read-out's α for this pattern (:meth:`pdmap.SOM.fit` passes
    the α its ``ridge`` gives a pattern of d − 1 known columns); its neighbourhood is
    :data:`pdmap.som.local_linear.DEFAULT_NEIGHBOURS` nodes on any lattice.

    Returns λ and the RMS error (scaled units) of every λ tried: :data:`COARSE`, then
    a decade on each side of the best, then half a decade on each side of the new best. With fewer
    than two samples per fold there is nothing to validate on: λ = 0 (no smoothing).
    The last few choices are kept (:data:`_CHOSEN`): the same inputs are searched once
    per process.
    """
    if len(samples) < 2 * n_folds:
        return 0.0, {}
    given = (weights, samples) if read_as is None else (weights, samples, read_as)
    chosen, errors = _CHOSEN.get(
        (tuple(shape), n_folds, float(ridge), read_as is None),
        given,
        lambda: _cross_validate(weights, samples, shape, n_folds, read_as, ridge),
    )
    return chosen, dict(errors)


#: The last few choices of :func:`choose_smoothing` in this process, keyed by all it reads:
#: maps that differ only in what the choice does not see (notebook 05's default and its
#: read-out without memory, on a babbling where the memory finds nothing) choose once.
_CHOSEN = Kept(4)


def _cross_validate(
    weights: NDArray,
    samples: NDArray,
    shape: tuple[int, ...],
    n_folds: int,
    read_as: NDArray | None,
    ridge: float,
) -> tuple[float, dict[float, float]]:
    """:func:`choose_smoothing`'s search, computed."""
    winners = nearest_nodes(weights, samples)[1]
    target = samples if read_as is None else read_as
    folds = [
        (node_counts(winners[~test], target[~test], len(weights)), _evenly(target[test]))
        for test in contiguous_folds(len(samples), n_folds)
    ]

    def error(smoothing: float) -> float:
        squared = 0.0
        for (hits, sums), held in folds:
            codebook = smooth(weights, hits, shape, smoothing, targets=sums)
            for column in range(held.shape[1]):  # each column from the others
                query = held.copy()
                query[:, column] = np.nan
                miss = local_linear(codebook, query, ridge=ridge)[:, column] - held[:, column]
                squared += float(miss @ miss) / held.shape[1]
        return float(np.sqrt(squared / sum(len(held) for _, held in folds)))

    errors = {s: error(s) for s in COARSE}
    for step in (10.0, np.sqrt(10.0)):
        best = min(errors, key=errors.get)
        for s in (best / step, best * step):
            if s not in errors:
                errors[s] = error(s)
    return min(errors, key=errors.get), errors
