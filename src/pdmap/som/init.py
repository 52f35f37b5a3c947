"""Where training starts: the initial weights of a map (principal components, samples, or given).

The paper does not say how its map was initialised. pdmap's default spans the
lattice over the data's extent along its leading principal components, one
per lattice axis, so the map is ordered before the first update.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pdmap.som.grid import Lattice

INITS = ("pca", "random")


def initial_weights(
    init: str | NDArray,
    lattice: Lattice,
    scaled: NDArray,
    offset: NDArray,
    scale: NDArray,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Initial weights ``(*lattice.shape, d)`` in scaled units for samples ``scaled`` ``(n, d)``.

    ``init``: ``"pca"``, ``"random"`` (samples drawn with ``rng``), or an array
    ``(*lattice.shape, d)`` in physical units (``offset``/``scale``: the column scaling).
    """
    n, dim = scaled.shape
    if not isinstance(init, str):
        if init.shape[-1] != dim:
            raise ValueError(f"initial weights have {init.shape[-1]} columns, data {dim}")
        return (init - offset) / scale
    if init == "random":
        picks = rng.choice(n, size=lattice.n_nodes, replace=n < lattice.n_nodes)
        return scaled[picks].reshape(*lattice.shape, dim).copy()
    if init != "pca":
        raise ValueError(f"init must be one of {INITS} or an array, got {init!r}")
    return principal_plane(lattice, scaled)


def principal_plane(lattice: Lattice, scaled: NDArray) -> NDArray[np.float64]:
    """The lattice laid over the data's extent along its principal components.

    The k-th longest lattice axis runs along the k-th principal component, from
    the smallest to the largest projection of the data on it (not ±2 sd, which
    overshoots and leaves nodes that never win a sample outside the data for
    good). Axes beyond the data's dimension stay at the mean.
    """
    dim = scaled.shape[1]
    mean = scaled.mean(axis=0)
    values, vectors = np.linalg.eigh(np.cov(scaled, rowvar=False).reshape(dim, dim))
    order = np.argsort(values)[::-1]
    vectors = vectors[:, order]
    # a sign convention, so that the same data always give the same map
    vectors *= np.where(vectors[np.abs(vectors).argmax(axis=0), range(dim)] < 0, -1.0, 1.0)
    # longest side first; equal sides keep their order
    axes = sorted(range(lattice.ndim), key=lambda a: -lattice.shape[a])
    projections = (scaled - mean) @ vectors[:, : lattice.ndim]
    lo, hi = projections.min(axis=0), projections.max(axis=0)
    plane = np.broadcast_to(mean, (*lattice.shape, dim)).copy()
    for pc, axis in enumerate(axes):
        if pc >= projections.shape[1]:
            continue
        along = np.linspace(lo[pc], hi[pc], lattice.shape[axis])
        shape = [1] * (lattice.ndim + 1)
        shape[axis] = lattice.shape[axis]
        plane = plane + along.reshape(shape) * vectors[:, pc].reshape(*[1] * lattice.ndim, dim)
    return plane
