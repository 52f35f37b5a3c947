"""The project's figure style and the one function that saves a figure."""

from __future__ import annotations

from pathlib import Path

import matplotlib as mpl
import matplotlib.pyplot as plt

from pdmap import atomic

STYLE = "pdmap.paper"


def use_style() -> None:
    """Apply the package style (``src/pdmap/paper.mplstyle``) to every later figure."""
    plt.style.use(STYLE)


class SavedFigure(type(Path())):
    """The path of a saved figure that a notebook shows as the figure itself (its PNG)."""

    def _repr_png_(self) -> bytes:
        return self.read_bytes()


def save(fig: mpl.figure.Figure, path: str | Path) -> SavedFigure:
    """Write ``fig`` as a PNG at ``path`` and close it.

    The PNG carries no software or date metadata, so the same run writes the
    same bytes; the parent folder is created. The file is written beside its
    target and renamed over it, so two runs writing the same figure at once,
    or an interrupted run, never leave a half-written PNG. The path returned is shown
    as the figure when it ends a notebook cell.
    """
    path = Path(path).with_suffix(".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic.replacing(path, "wb") as stream:
            fig.savefig(stream, format="png", metadata={"Software": None})
    finally:
        plt.close(fig)
    return SavedFigure(path)


def axis_label(column) -> tuple[str, float]:
    """How figures show a schema column (:class:`pdmap.acquisition.schema.Column`): its
    label and the factor its values are multiplied by. Curvatures stored in 1/mm are
    drawn in 1/m (factor 1000), which reads as whole numbers for a soft segment."""
    if column.unit == "1/mm":
        return column.label.replace("[1/mm]", "[1/m]"), 1e3
    return column.label, 1.0

