"""Partial-vector prediction with a trained map: completing rows, slopes, and what lies outside.

Functions of the codebook in the map's scaled units ``(n_nodes, d)``, the
column scaling (physical = offset + scale · scaled) and the training support;
:class:`pdmap.SOM` validates its input and calls them.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import NDArray

from pdmap import checks
from pdmap.errors import OutsideMapWarning
from pdmap.som import kernels, local_linear

COMPLETION_METHODS = ("local", "bmu")
ON_OUTSIDE = ("warn", "nan", "raise", "ignore")
#: α of the local fit in pdmap before map format 6 (its 0.x read-out and the smoothed one
#: without a ridge parameter): maps saved then read out with it, as they did.
PREVIOUS_RIDGE = 1e-2
#: α of ``ridge="auto"`` (:func:`resolve_ridge`) where no more columns are known than the
#: lattice has dimensions (inverse and forward queries), and where more are (the smoothing's
#: each-column-from-the-others, a map with history columns). Chosen on robots drawn with
#: seed 1 (8 planar, 60x60 maps; 4 spatial, for_data's 3-D lattices): with as many known
#: columns as lattice dimensions the neighbourhood spreads in every known direction and 1e-2
#: only shrank its slopes, the median robot's maximum inverse error 12.6 % in 3-D (5.4 % at
#: 1e-3, 4.9 % at 1e-4) and 1.8 % planar (1.1 % at 1e-3, 1.2 % at 1e-4, where the forward
#: error rose); with more, the neighbourhood is a thin sheet across the extra directions and
#: 1e-2 predicted better (the smoothing's cross-validation error, a history map's inverse).
RIDGE_AS_MANY_KNOWN = 1e-3
RIDGE_MORE_KNOWN = 1e-2
#: Nodes along each lattice axis of the default read-out's neighbourhood: 7x7 = 49 nodes on
#: a 2-D lattice, 7³ = 343 on a 3-D one (the same reach in lattice units). Chosen on robots
#: drawn with seed 1 (4 spatial, for_data's 3-D lattices, α 1e-3): the median robot's maximum
#: inverse error was 5.4 % with 49 nodes, 5.0 with 125, 4.6 with 216 and 4.2 % with 343,
#: the shape reached under its pressures 3.6, 2.9, 2.7 and 2.5 %.
NEIGHBOURS_PER_AXIS = 7
#: Beyond this ridge (relative to the neighbourhood's radius squared) every local slope is 0.
MAX_RIDGE = 1e6


def check_options(method: str, on_outside: str, neighbours: int, ridge: float) -> None:
    """Refuse an unknown method or policy, a neighbourhood below 1 node, a ridge not above 0."""
    if method not in COMPLETION_METHODS:
        raise ValueError(f"unknown completion method {method!r}; available: {COMPLETION_METHODS}")
    if on_outside not in ON_OUTSIDE:
        raise ValueError(f"on_outside must be one of {ON_OUTSIDE}, got {on_outside!r}")
    checks.integer("neighbours", neighbours, 1)
    check_ridge(ridge)


def default_neighbours(lattice_ndim: int) -> int:
    """The default read-out's neighbourhood on a lattice of ``lattice_ndim`` dimensions:
    :data:`NEIGHBOURS_PER_AXIS` to the power of the dimension."""
    return NEIGHBOURS_PER_AXIS ** int(lattice_ndim)


def resolve_ridge(ridge: float | str, n_known: int, lattice_ndim: int) -> float:
    """α of the local fit for a pattern of ``n_known`` known columns on a lattice of
    ``lattice_ndim`` dimensions: ``ridge`` itself, or for ``"auto"``
    :data:`RIDGE_AS_MANY_KNOWN` when ``n_known <= lattice_ndim`` and
    :data:`RIDGE_MORE_KNOWN` otherwise."""
    if isinstance(ridge, str):
        return RIDGE_AS_MANY_KNOWN if n_known <= lattice_ndim else RIDGE_MORE_KNOWN
    return float(ridge)


def check_ridge(ridge: object) -> float | str:
    """α of the local fit: ``"auto"`` (:func:`resolve_ridge`), or a number above 0 and at
    most :data:`MAX_RIDGE`."""
    if isinstance(ridge, str):
        if ridge != "auto":
            raise ValueError(f"ridge must be 'auto' or a number above 0, got {ridge!r}")
        return ridge
    value = checks.positive("ridge", ridge)
    if value > MAX_RIDGE:
        raise ValueError(
            f"ridge must be at most {MAX_RIDGE:g} (every slope is 0 by then), got {ridge}"
        )
    return value


def complete(
    flat: NDArray,
    offset: NDArray,
    scale: NDArray,
    support: NDArray | None,
    data: NDArray,
    method: str,
    neighbours: int,
    ridge: float | str,
    on_outside: str,
    lattice_ndim: int,
) -> NDArray[np.float64]:
    """Rows ``data`` (physical units, NaN where unknown) filled in: see :meth:`pdmap.SOM.complete`
    (``ridge`` resolved per pattern of known columns on a lattice of ``lattice_ndim``
    dimensions, :func:`resolve_ridge`)."""
    scaled = (data - offset) / scale
    if method == "bmu":
        filled = local_linear.nearest_node(flat, scaled)
    else:
        filled = scaled.copy()
        for missing, index in local_linear.patterns_of(scaled):
            alpha = resolve_ridge(ridge, int((~missing).sum()), lattice_ndim)
            filled[index] = local_linear.local_linear(flat, scaled[index], neighbours, alpha)
    out = offset + scale * filled
    out[~np.isnan(data)] = data[~np.isnan(data)]  # known entries exactly as given
    flags = outside(flat, offset, scale, support, data)
    if flags.any() and on_outside != "ignore":
        rows = np.flatnonzero(flags)
        listed = ", ".join(map(str, rows[:10])) + (", ..." if len(rows) > 10 else "")
        message = (
            f"{len(rows)} of {len(data)} rows lie outside what the map learned "
            f"(farther from it on their known columns than any training sample): rows {listed}"
        )
        if on_outside == "raise":
            raise ValueError(message)
        if on_outside == "nan":
            out[np.ix_(rows, np.arange(out.shape[1]))] = np.where(
                np.isnan(data[rows]), np.nan, data[rows]
            )
        else:
            warnings.warn(message, OutsideMapWarning, stacklevel=3)
    return out


def jacobian(
    flat: NDArray,
    offset: NDArray,
    scale: NDArray,
    data: NDArray,
    neighbours: int,
    ridge: float | str,
    lattice_ndim: int,
) -> NDArray[np.float64]:
    """∂x_U/∂x_K at each row of ``data`` in physical units, ``(n, |U|, |K|)``: see
    :meth:`pdmap.SOM.jacobian`."""
    missing = np.isnan(data)
    if not missing.any() or np.any(missing != missing[0]):
        raise ValueError("every row needs the same unknown (NaN) columns, at least one")
    known = ~missing[0]
    scaled = (data[:, known] - offset[known]) / scale[known]
    alpha = resolve_ridge(ridge, int(known.sum()), lattice_ndim)
    _, slope = local_linear.local_affine(flat, scaled, known, neighbours, alpha)
    return slope * scale[~known][None, :, None] / scale[known][None, None, :]


def outside(
    flat: NDArray, offset: NDArray, scale: NDArray, support: NDArray | None, data: NDArray
) -> NDArray[np.bool_]:
    """Whether each row's known part lies outside what the map learned: see
    :meth:`pdmap.SOM.outside`."""
    flags = np.zeros(len(data), dtype=bool)
    if support is None or not len(support):
        return flags
    scaled = (data - offset) / scale
    for missing, index in local_linear.patterns_of(scaled):
        if not missing.any():  # nothing to predict: a complete row is never flagged
            continue
        known = ~missing
        reach = np.linalg.norm(support[:, known], axis=1).max()
        gap = kernels.nearest_nodes(
            np.ascontiguousarray(flat[:, known]),
            np.ascontiguousarray(scaled[np.ix_(index, known)]),
        )[0]
        flags[index] = gap > reach * (1.0 + 1e-9) + 1e-12
    return flags
