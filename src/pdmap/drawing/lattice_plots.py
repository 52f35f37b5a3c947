"""Drawing the lattice: the panels of the paper's Figure 2, each drawn once into a given ``ax``.

Every function takes a Matplotlib ``ax`` and draws one panel, so the composite
figure and the single-panel files share the same code. Lattices are drawn with
row 0 at the bottom (``image.origin: lower`` of the package style), their axes
labelled "lattice column" and "lattice row".
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import patheffects
from matplotlib.colors import ListedColormap, LogNorm
from matplotlib.lines import Line2D
from matplotlib.ticker import FormatStrFormatter, MaxNLocator
from numpy.typing import ArrayLike, NDArray

from pdmap.analysis.clusters import DEFORMATION_NAMES, PRESSURE_NAMES

#: L, C, R colours (blue left, grey centre, red right) and Π¹, Π², Π³ colours.
DEFORMATION_COLOURS = ("#3b6fb6", "#c9c9c9", "#c8453b")
PRESSURE_COLOURS = ("#e08a2c", "#5a9e4b", "#8d6bb8")
#: Symbols of the dominant deformation (Figure 2G): "(" left (L, κ < 0), "|" centre (C),
#: ")" right (R, κ > 0). The paper's footnote 2 defines its arc symbols the other way
#: round, "(" for a right and ")" for a left bending.
DEFORMATION_SYMBOLS = ("(", "|", ")")
#: What each symbol of Figure 2G stands for, in the order of DEFORMATION_SYMBOLS.
DEFORMATION_MEANINGS = ("L, left", "C, straight", "R, right")
#: Glyph colours of the symbols over the dark U-matrix.
SYMBOL_COLOURS = ("#9cc3ff", "white", "#ffb0a8")
#: The colour of the nodes that win samples and of the cluster borders drawn over a U-matrix.
HIT_COLOUR, BORDER_COLOUR = "#35d0ff", "white"
#: Candidate colour-bar ticks of a logarithmic U-matrix scale.
_LOG_TICKS = (0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0)
#: Corners a legend may take, in order of preference (Matplotlib's ``loc`` names).
CORNERS = ("upper right", "upper left", "lower left", "lower right")


def _lattice_axes(ax, title: str) -> None:
    """Title, and the lattice's column and row as labelled integer axes."""
    ax.set_title(title, fontsize=7)
    ax.set_xlabel("lattice column", fontsize=6, labelpad=1)
    ax.set_ylabel("lattice row", fontsize=6, labelpad=1)
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(MaxNLocator(nbins=3, integer=True))
    ax.tick_params(labelsize=5, length=2, pad=1)
    ax.grid(False)


def umatrix_norm(*umatrices: ArrayLike) -> LogNorm:
    """One logarithmic colour scale for several U-matrices: from the smallest positive value
    of any of them (at least a thousandth of the largest) to the largest."""
    if not umatrices:
        raise ValueError("give at least one U-matrix")
    values = np.concatenate([np.ravel(np.asarray(u, dtype=float)) for u in umatrices])
    top = float(values.max())
    if not top > 0:
        raise ValueError("the U-matrices hold no positive value to scale")
    positive = values[values > 0]
    return LogNorm(vmin=max(float(positive.min()), top / 1e3), vmax=top, clip=True)


def image(
    ax,
    values: NDArray,
    title: str,
    label: str = "",
    cmap: str = "viridis",
    colorbar: bool = True,
    norm=None,
):
    """A lattice image with a colour bar labelled ``label`` (on ``norm`` where given)."""
    im = ax.imshow(values, cmap=cmap, norm=norm, interpolation="nearest")
    _lattice_axes(ax, title)
    if colorbar:
        bar = ax.figure.colorbar(im, ax=ax, shrink=0.8, label=label)
        bar.ax.tick_params(labelsize=6)
        bar.ax.yaxis.label.set_size(7)
        if isinstance(norm, LogNorm):
            bar.set_ticks([t for t in _LOG_TICKS if norm.vmin <= t <= norm.vmax])
            bar.ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
            bar.ax.minorticks_off()
    return im


def umatrix(ax, u: NDArray, title: str, colorbar: bool = True, norm=None):
    """A U-matrix: each node's mean distance to its lattice neighbours; bright where
    neighbouring nodes' weights lie far apart (ridges), dark where they are alike."""
    return image(ax, u, title, "U (scaled units)", cmap="magma", colorbar=colorbar, norm=norm)


def labels(
    ax, values: NDArray, names: tuple[str, ...], colours: tuple[str, ...], title: str
) -> None:
    """Categorical labels of every node, each cluster named at its largest part's centre."""
    ax.imshow(
        values,
        cmap=ListedColormap(colours),
        vmin=-0.5,
        vmax=len(names) - 0.5,
        interpolation="nearest",
    )
    _lattice_axes(ax, title)
    for k, name in enumerate(names):
        rows, cols = np.nonzero(values == k)
        if len(rows):
            centre = np.argmin((rows - np.median(rows)) ** 2 + (cols - np.median(cols)) ** 2)
            ax.text(
                cols[centre],
                rows[centre],
                name,
                ha="center",
                va="center",
                fontsize=9,
                weight="bold",
            )


def deformation_clusters(ax, values: NDArray, title: str) -> None:
    labels(ax, values, DEFORMATION_NAMES, DEFORMATION_COLOURS, title)


def pressure_clusters(ax, values: NDArray, title: str) -> None:
    labels(ax, values, PRESSURE_NAMES, PRESSURE_COLOURS, title)


def symbols(ax, u: NDArray, dominant: NDArray, title: str, every: int = 6, norm=None) -> None:
    """The U-matrix with every ``every``-th node (in both directions) marked by its dominant
    deformation, "(" left bending (L), "|" centre (C), ")" right bending (R), and a
    legend of the symbols under the panel."""
    umatrix(ax, u, title, norm=norm)
    outline = [patheffects.withStroke(linewidth=1.6, foreground="black")]
    for r in range(every // 2, u.shape[0], every):
        for c in range(every // 2, u.shape[1], every):
            k = int(dominant[r, c])
            ax.text(
                c,
                r,
                DEFORMATION_SYMBOLS[k],
                ha="center",
                va="center",
                fontsize=8,
                weight="bold",
                color=SYMBOL_COLOURS[k],
                path_effects=outline,
            )
    handles = [
        Line2D([], [], ls="", marker=f"${s}$", ms=6, color=colour, label=meaning)
        for s, colour, meaning in zip(
            DEFORMATION_SYMBOLS, SYMBOL_COLOURS, DEFORMATION_MEANINGS, strict=True
        )
    ]
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.17),
        ncol=3,
        fontsize=5.5,
        facecolor="#2b2b2b",
        framealpha=1.0,
        labelcolor="white",
        handletextpad=0.2,
        columnspacing=0.8,
        borderpad=0.3,
    )


def magnitude(
    ax,
    values: NDArray,
    title: str,
    top_share: float = 0.1,
    label: str = "‖[w³, w⁴] − ½‖ (scaled units)",
) -> None:
    """A magnitude plane with the nodes in its top ``top_share`` outlined (the largest
    deformations), the colour bar saying so."""
    image(ax, values, title, f"{label}\noutlined: top {top_share:.0%}", cmap="cividis")
    level = np.quantile(values, 1.0 - top_share)
    ax.contour(values >= level, levels=[0.5], colors="white", linewidths=1.0)


def legend_corner(positions: ArrayLike, shape: tuple[int, int], reach: float = 0.3) -> str:
    """The corner of a lattice drawing where a legend hides the least of a path: the one
    (Matplotlib ``loc`` name, of :data:`CORNERS`) whose box of ``reach`` of each side
    holds the fewest of the path's (row, column) ``positions``; the start and the end
    count ten times each. Ties go to the earlier corner of :data:`CORNERS`."""
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 2 or not len(positions):
        raise ValueError(f"positions must be (n, 2) rows and columns, got {positions.shape}")
    rows, cols = (positions[:, i] / max(shape[i] - 1, 1) for i in (0, 1))
    weight = np.ones(len(positions))
    weight[[0, -1]] = 10.0
    top, right = rows >= 1 - reach, cols >= 1 - reach
    bottom, left = rows <= reach, cols <= reach
    boxes = {
        "upper right": top & right,
        "upper left": top & left,
        "lower left": bottom & left,
        "lower right": bottom & right,
    }
    cost = [float(weight[boxes[corner]].sum()) for corner in CORNERS]
    return CORNERS[int(np.argmin(cost))]


def path(
    ax, u: NDArray, positions: NDArray, title: str, colour: str = "#35d0ff", norm=None
) -> None:
    """A trajectory of best-matching units over the U-matrix, start (circle) and end (square),
    the markers drawn whole at the lattice's edges and the legend in the corner the path
    leaves free (:func:`legend_corner`)."""
    umatrix(ax, u, title, colorbar=False, norm=norm)
    rows, cols = positions[:, 0], positions[:, 1]
    ax.plot(cols, rows, "-", color=colour, lw=1.2)
    marker = {"color": colour, "ms": 5, "mec": "black", "clip_on": False, "zorder": 5}
    ax.plot(cols[0], rows[0], "o", label="start", **marker)
    ax.plot(cols[-1], rows[-1], "s", label="end", **marker)
    ax.legend(loc=legend_corner(positions, u.shape), fontsize=5, framealpha=0.8)


def overlay(
    ax,
    u: NDArray,
    hits: NDArray,
    clusters: NDArray,
    title: str,
    norm=None,
    colorbar: bool = True,
    legend: bool = True,
) -> None:
    """The U-matrix with the nodes that win samples (dots: the babbled ramps) and the
    borders between the deformation clusters L, C, R (white lines) drawn over it."""
    umatrix(ax, u, title, colorbar=colorbar, norm=norm)
    rows, cols = np.nonzero(np.asarray(hits) > 0)
    ax.plot(cols, rows, "o", color=HIT_COLOUR, ms=1.6, mew=0)
    ax.contour(
        np.asarray(clusters, dtype=float),
        levels=[0.5, 1.5],
        colors=BORDER_COLOUR,
        linewidths=1.0,
    )
    if not legend:
        return
    handles = [
        Line2D([], [], ls="", marker="o", ms=3, color=HIT_COLOUR, label="node that wins samples"),
        Line2D([], [], color=BORDER_COLOUR, lw=1.0, label="L / C / R border"),
    ]
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.17),
        ncol=2,
        fontsize=5.5,
        facecolor="#2b2b2b",
        framealpha=1.0,
        labelcolor="white",
    )


def single(draw, *args, size=(3.0, 2.8), **kwargs) -> plt.Figure:
    """A figure holding one panel: ``draw(ax, *args, **kwargs)``."""
    fig, ax = plt.subplots(figsize=size)
    draw(ax, *args, **kwargs)
    return fig
