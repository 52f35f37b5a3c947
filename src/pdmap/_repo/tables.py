"""The one way a notebook writes a table: CSV for machines, Markdown for the README, atomically;
and shows one, as a table."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

from pdmap import atomic


def _cell(value: object, digits: int) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.{digits}f}"
    return str(value)


def _columns_and_cells(rows: Sequence[dict], path: str | Path, digits: int) -> tuple[list, list]:
    if not rows:
        raise ValueError(f"{path}: no rows to write")
    columns = list(rows[0])
    for i, row in enumerate(rows):
        if list(row) != columns:
            raise ValueError(f"{path}: row {i} has columns {list(row)}, expected {columns}")
    return columns, [[_cell(row[c], digits) for c in columns] for row in rows]


def write(rows: Sequence[dict], path: str | Path, digits: int = 2) -> Path:
    """Write ``rows`` (dicts with the same keys, in column order) as CSV at ``path`` (.csv).

    Floats get ``digits`` decimals (NaN: empty), so the same numbers give the
    same bytes; a cell holding a comma or a quote is quoted (RFC 4180).
    """
    path = Path(path).with_suffix(".csv")
    columns, body = _columns_and_cells(rows, path, digits)
    text = io.StringIO()
    csv.writer(text, lineterminator="\n").writerows([columns, *body])
    atomic.write_text(path, text.getvalue())
    return path


def write_markdown(rows: Sequence[dict], path: str | Path, digits: int = 2) -> Path:
    """Write ``rows`` as a Markdown table at ``path`` (.md), for the README and for reading."""
    path = Path(path).with_suffix(".md")
    atomic.write_text(path, _markdown(*_columns_and_cells(rows, path, digits)))
    return path


def show(rows: Sequence[dict], digits: int = 3) -> None:
    """Display ``rows`` as a table in the notebook (Markdown; plain text elsewhere)."""
    from IPython.display import Markdown, display

    display(Markdown(_markdown(*_columns_and_cells(rows, "the table shown", digits))))


def _markdown(columns: list, body: list) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in r) + " |" for r in body]
    return "\n".join(lines) + "\n"
