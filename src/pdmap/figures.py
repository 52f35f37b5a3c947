"""The project's figure style and the one function that saves a figure."""

from __future__ import annotations

from pathlib import Path

import matplotlib as mpl
import matplotlib.pyplot as plt

STYLE = "pdmap.paper"


def use_style() -> None:
    """Apply the package style (``src/pdmap/paper.mplstyle``) to every later figure."""
    plt.style.use(STYLE)


def save(fig: mpl.figure.Figure, path: str | Path) -> Path:
    """Write ``fig`` as a PNG at ``path`` and close it.

    The PNG carries no software or date metadata, so the same run writes the
    same bytes; the parent folder is created.
    """
    path = Path(path).with_suffix(".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", metadata={"Software": None})
    plt.close(fig)
    return path
