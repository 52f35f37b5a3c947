"""The intrinsic dimension of a data set, and the lattice that fits it (:meth:`pdmap.SOM.for_data`).

A robot's training vectors lie near a manifold of as many dimensions as it has
independent inputs: x = [p1, p23, λ, κ] of the planar robot near a surface,
x = [p1, p2, p3, λ, κx, κy] of a three-chamber robot bending in 3-D near a
volume. A map learns such data best with a lattice of the manifold's dimension.

The dimension is estimated by local principal component analysis
(:func:`intrinsic_dimension`), in the column scaling of :meth:`pdmap.SOM.fit`
(each column's range to [0, 1]). Babbling samples the manifold along slow ramps:
a few nearest neighbours of a sample lie on its own ramp and look 1-D, whatever
the manifold. A patch has to reach across the gaps between ramps to see the
manifold, so the patches are wide (a fifth of the samples each) and the estimate
counts the components that carry at least a tenth of a patch's variance, by
their median share over the patches.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

#: Each patch holds this share of the samples (its centre's nearest neighbours) ...
PATCH_SHARE = 0.2
#: ... and at least this many.
MIN_PATCH = 20
#: Patches whose spectra are pooled, centred on samples drawn with the seed.
N_PATCHES = 200
#: A principal component counts when its median share of a patch's variance is at least this.
SHARE_THRESHOLD = 0.1
#: The fewest samples :func:`intrinsic_dimension` estimates a dimension from.
MIN_SAMPLES = 50


def unit_columns(X: NDArray) -> NDArray[np.float64]:
    """Each column of X mapped to [0, 1] by its range, as :meth:`pdmap.SOM.fit` scales
    its training data (a constant column becomes zeros)."""
    lo, hi = X.min(axis=0), X.max(axis=0)
    return (X - lo) / np.where(hi > lo, hi - lo, 1.0)


def local_spectra(X: NDArray, seed: int = 0) -> NDArray[np.float64]:
    """The share of each principal component in the variance of local patches, largest first,
    ``(patches, d)``: for :data:`N_PATCHES` samples drawn with ``seed`` (all, if fewer), the
    eigenvalues of the covariance of their ``max(MIN_PATCH, PATCH_SHARE · n)`` nearest
    samples in :func:`unit_columns` scaling, divided by their sum. X is checked already."""
    scaled = unit_columns(X)
    n = len(scaled)
    k = min(n, max(MIN_PATCH, round(PATCH_SHARE * n)))
    centres = np.random.default_rng(seed).choice(n, min(N_PATCHES, n), replace=False)
    _, nearest = cKDTree(scaled).query(scaled[np.sort(centres)], k=k)
    patches = scaled[nearest]
    patches -= patches.mean(axis=1, keepdims=True)
    variances = np.linalg.eigvalsh(np.einsum("pki,pkj->pij", patches, patches))[:, ::-1]
    total = variances.sum(axis=1, keepdims=True)
    return np.divide(variances, total, out=np.zeros_like(variances), where=total > 0)


def intrinsic_dimension(X: NDArray, seed: int = 0) -> int:
    """The number of principal components whose median share of local variance
    (:func:`local_spectra`) is at least :data:`SHARE_THRESHOLD`: the dimension of the
    manifold the rows of X (samples x features, physical units, checked already) lie near.

    On a plane and a ball embedded in 6-D with noise it gives 2 and 3
    (tests/test_spatial_maps.py); on the shipped planar babbling the shares are
    0.66 / 0.32 / 0.01 / 0.01 (2), on 2,400 samples of ramps through the pressure cube
    of simulated three-chamber segments about 0.50 / 0.30 / 0.18 / 0.00 / 0.00 / 0.00
    (3). With patches of 1 % of the samples instead of 20 %, the third share of the
    latter is 0.03: the patches lie along single ramps.
    """
    shares = np.median(local_spectra(X, seed), axis=0)
    return int(np.count_nonzero(shares >= SHARE_THRESHOLD))


#: The lattice's dimension: the intrinsic dimension clipped to this range.
LATTICE_NDIM = (2, 3)
#: Nodes per training sample ...
NODES_PER_SAMPLE = 1.0
#: ... and at most this many nodes (the paper's 60x60).
MAX_NODES = 3600


def principal_extents(X: NDArray, ndim: int) -> NDArray[np.float64]:
    """The standard deviations of X (checked, in :func:`unit_columns` scaling) along its
    ``ndim`` leading principal components, largest first."""
    scaled = unit_columns(X)
    variances = np.linalg.eigvalsh(np.atleast_2d(np.cov(scaled, rowvar=False)))[::-1]
    return np.sqrt(np.clip(variances[:ndim], 0.0, None))


def lattice_shape(X: NDArray, seed: int = 0) -> tuple[int, ...]:
    """The lattice :meth:`pdmap.SOM.for_data` gives the rows of X (checked already).

    Its dimension m is :func:`intrinsic_dimension` clipped to :data:`LATTICE_NDIM`; it has
    about N = min(:data:`NODES_PER_SAMPLE` · n, :data:`MAX_NODES`) nodes for n samples,
    its sides proportional to the data's :func:`principal_extents` e_a along the m leading
    components, longest first: side_a = round(e_a (N / Π e)^(1/m)), and at least 2 (an
    axis that would be shorter gets 2 and the others share the remaining nodes).
    """
    low, high = LATTICE_NDIM
    ndim = min(max(intrinsic_dimension(X, seed), low), high)
    extents = np.maximum(principal_extents(X, ndim), 1e-12)
    free, budget = np.ones(ndim, dtype=bool), min(NODES_PER_SAMPLE * len(X), MAX_NODES)
    while True:
        spacing = (np.prod(extents[free]) / budget) ** (1.0 / free.sum())
        short = free & (extents / spacing < 2.0)
        if not short.any() or short.sum() == free.sum():
            break
        free &= ~short
        budget /= 2.0 ** short.sum()
    return tuple(
        max(2, round(float(e / spacing))) if f else 2 for e, f in zip(extents, free, strict=True)
    )
