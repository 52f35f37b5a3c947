"""Drawing a 3-D lattice as a row of slices: one image per position along one axis.

A field over an (a, b, c) lattice (the U-matrix, a component plane, the hits) is
drawn as c panels, slice k the (a, b) image at position k of the last axis (or of
the axis chosen), all on one colour scale with one colour bar. Lattice axes are
counted from 1 in the labels, as in the rest of the figures; row 0 of a slice is at
the bottom (``image.origin: lower`` of the package style).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

#: Width of one slice's panel, inches (the height follows the slice's aspect).
PANEL_INCHES = 1.6


def slices(
    values: ArrayLike,
    axis: int = -1,
    title: str = "",
    label: str = "",
    cmap: str = "viridis",
) -> Figure:
    """A figure of the 3-D field ``values`` ``(a, b, c)`` cut along ``axis`` (default the
    last): one panel per position k along it, titled "lattice axis n = k" (n and k from 1),
    each showing the remaining two lattice axes (the first of them as rows, labelled
    "lattice axis i", the second as columns, "lattice axis j"), on one colour scale from
    the field's smallest to its largest finite value, with one colour bar labelled
    ``label``. ``title`` heads the figure. Save it with :func:`pdmap.drawing.figures.save`.
    """
    field = np.asarray(values, dtype=float)
    if field.ndim != 3:
        raise ValueError(f"expected a field over a 3-D lattice (a, b, c), got shape {field.shape}")
    if not -3 <= axis < 3:
        raise ValueError(f"axis must be one of the lattice's axes 0, 1, 2 (or -1..-3), got {axis}")
    axis %= 3
    finite = field[np.isfinite(field)]
    if not finite.size:
        raise ValueError("the field has no finite value to draw")
    low, high = float(finite.min()), float(finite.max())
    rows, cols = (a for a in range(3) if a != axis)
    n_slices = field.shape[axis]
    aspect = field.shape[rows] / field.shape[cols]
    fig, axes = plt.subplots(
        1,
        n_slices,
        figsize=(PANEL_INCHES * n_slices + 1.0, PANEL_INCHES * aspect + 0.8),
        squeeze=False,
        sharey=True,
    )
    for k, ax in enumerate(axes[0]):
        image = ax.imshow(
            np.take(field, k, axis=axis),
            cmap=cmap,
            vmin=low,
            vmax=high,
            interpolation="nearest",
            origin="lower",
        )
        ax.set_title(f"lattice axis {axis + 1} = {k + 1}", fontsize=7)
        ax.set_xlabel(f"lattice axis {cols + 1}")
        ax.grid(False)
    axes[0, 0].set_ylabel(f"lattice axis {rows + 1}")
    fig.colorbar(image, ax=list(axes[0]), shrink=0.8, label=label)
    if title:
        fig.suptitle(title)
    return fig
