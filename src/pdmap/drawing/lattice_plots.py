"""Drawing the lattice: the panels of the paper's Figure 2, each drawn once into a given ``ax``.

Every function takes a Matplotlib ``ax`` and draws one panel, so the composite
figure and the single-panel files share the same code. Lattices are drawn with
row 0 at the bottom (``image.origin: lower`` of the package style).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap
from numpy.typing import NDArray

from pdmap.analysis.clusters import DEFORMATION_NAMES, PRESSURE_NAMES

#: L, C, R colours (blue left, grey centre, red right) and Π¹, Π², Π³ colours.
DEFORMATION_COLOURS = ("#3b6fb6", "#c9c9c9", "#c8453b")
PRESSURE_COLOURS = ("#e08a2c", "#5a9e4b", "#8d6bb8")
#: Symbols of the dominant deformation (Figure 2G): left arc, bar, right arc.
DEFORMATION_SYMBOLS = ("(", "|", ")")


def _bare(ax, title: str) -> None:
    ax.set(xticks=[], yticks=[])
    ax.set_title(title, fontsize=7)
    ax.grid(False)


def image(
    ax, values: NDArray, title: str, label: str = "", cmap: str = "viridis", colorbar: bool = True
):
    """A lattice image with a colour bar labelled ``label``."""
    im = ax.imshow(values, cmap=cmap, interpolation="nearest")
    _bare(ax, title)
    if colorbar:
        ax.figure.colorbar(im, ax=ax, shrink=0.8, label=label)
    return im


def umatrix(ax, u: NDArray, title: str, colorbar: bool = True):
    """A U-matrix: dark valleys are groups of similar nodes, bright ridges the borders between them."""
    return image(ax, u, title, "U (scaled units)", cmap="magma", colorbar=colorbar)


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
    _bare(ax, title)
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


def symbols(ax, u: NDArray, dominant: NDArray, title: str, every: int = 3) -> None:
    """The U-matrix with each ``every``-th node marked by its dominant deformation:
    "(" left bending (L), "|" centre (C), ")" right bending (R)."""
    umatrix(ax, u, title)
    for r in range(0, u.shape[0], every):
        for c in range(0, u.shape[1], every):
            k = int(dominant[r, c])
            ax.text(
                c,
                r,
                DEFORMATION_SYMBOLS[k],
                ha="center",
                va="center",
                fontsize=4.5,
                color=("#9cc3ff", "white", "#ffb0a8")[k],
            )


def magnitude(ax, values: NDArray, title: str, top_share: float = 0.1) -> None:
    """A magnitude plane with the nodes in its top ``top_share`` outlined (the largest deformations)."""
    image(ax, values, title, "‖[w³, w⁴]‖ (scaled units)", cmap="cividis")
    level = np.quantile(values, 1.0 - top_share)
    ax.contour(values >= level, levels=[0.5], colors="white", linewidths=1.0)
    ax.text(
        0.02,
        0.02,
        f"outlined: top {top_share:.0%}",
        transform=ax.transAxes,
        color="white",
        fontsize=6,
    )


def path(ax, u: NDArray, positions: NDArray, title: str, colour: str = "#35d0ff") -> None:
    """A trajectory of best-matching units over the U-matrix, start (circle) and end (square)."""
    umatrix(ax, u, title, colorbar=False)
    rows, cols = positions[:, 0], positions[:, 1]
    ax.plot(cols, rows, "-", color=colour, lw=1.2)
    ax.plot(cols[0], rows[0], "o", color=colour, ms=5, mec="black", label="start")
    ax.plot(cols[-1], rows[-1], "s", color=colour, ms=5, mec="black", label="end")
    ax.legend(loc="upper right", fontsize=5, framealpha=0.6)


def single(draw, *args, size=(3.0, 2.8), **kwargs) -> plt.Figure:
    """A figure holding one panel: ``draw(ax, *args, **kwargs)``."""
    fig, ax = plt.subplots(figsize=size)
    draw(ax, *args, **kwargs)
    return fig
