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
#: Beyond this ridge (relative to the neighbourhood's radius squared) every local slope is 0.
MAX_RIDGE = 1e6


def check_options(method: str, on_outside: str, neighbours: int, ridge: float) -> None:
    """Refuse an unknown method or policy, a neighbourhood below 1 node, a ridge not above 0."""
    if method not in COMPLETION_METHODS:
        raise ValueError(f"unknown completion method {method!r}; available: {COMPLETION_METHODS}")
    if on_outside not in ON_OUTSIDE:
        raise ValueError(f"on_outside must be one of {ON_OUTSIDE}, got {on_outside!r}")
    checks.integer("neighbours", neighbours, 1)
    if checks.positive("ridge", ridge) > MAX_RIDGE:
        raise ValueError(
            f"ridge must be at most {MAX_RIDGE:g} (every slope is 0 by then), got {ridge}"
        )


def complete(
    flat: NDArray,
    offset: NDArray,
    scale: NDArray,
    support: NDArray | None,
    data: NDArray,
    method: str,
    neighbours: int,
    ridge: float,
    on_outside: str,
) -> NDArray[np.float64]:
    """Rows ``data`` (physical units, NaN where unknown) filled in: see :meth:`pdmap.SOM.complete`."""
    scaled = (data - offset) / scale
    if method == "bmu":
        filled = local_linear.nearest_node(flat, scaled)
    else:
        filled = local_linear.local_linear(flat, scaled, neighbours, ridge)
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
    flat: NDArray, offset: NDArray, scale: NDArray, data: NDArray, neighbours: int, ridge: float
) -> NDArray[np.float64]:
    """∂x_U/∂x_K at each row of ``data`` in physical units, ``(n, |U|, |K|)``: see
    :meth:`pdmap.SOM.jacobian`."""
    missing = np.isnan(data)
    if not missing.any() or np.any(missing != missing[0]):
        raise ValueError("every row needs the same unknown (NaN) columns, at least one")
    known = ~missing[0]
    scaled = (data[:, known] - offset[known]) / scale[known]
    _, slope = local_linear.local_affine(flat, scaled, known, neighbours, ridge)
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
