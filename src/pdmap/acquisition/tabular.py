"""Reading numeric CSV tables so that every problem names the file and the row."""

from __future__ import annotations

import csv
import warnings
from collections.abc import Iterator
from pathlib import Path

from pdmap.errors import RecordingError, RecordingWarning


def numeric_rows(
    path: Path,
    columns: tuple[str, ...],
    torn_tail_ok: bool = False,
    logged: bool = False,
    skip_lines: int = 0,
) -> Iterator[tuple[int, list[float]]]:
    """(line number, values) of a CSV with exactly this header and only numbers.

    A last line without its line ending was being written when the recording
    stopped (a power cut, a killed process). With ``torn_tail_ok`` (an
    incomplete recording) it is dropped with a :class:`RecordingWarning` naming
    the file and the row; otherwise, and anywhere else in the file, a bad row
    is an error. ``logged`` files (written row by row, as a recording's log) must end
    every row with a line ending; a hand-made dataset may omit the last one.
    ``skip_lines`` lines before the header (a format line) are passed over; row
    numbers count them.
    """
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            text = handle.read()
    except UnicodeDecodeError as error:
        raise RecordingError(f"{path}: not a text (UTF-8) file ({error})") from None
    lines = text.splitlines(keepends=True)[skip_lines:]
    torn = bool(lines) and not lines[-1].endswith(("\n", "\r"))
    if torn and torn_tail_ok and len(lines) > 1:
        warnings.warn(
            f"{path}, row {skip_lines + len(lines)}: torn last row {lines[-1]!r} (the recording was "
            "interrupted while writing it): dropped, every whole row kept",
            RecordingWarning,
            stacklevel=3,
        )
        lines = lines[:-1]
    elif torn and logged and len(lines) > 1:
        raise RecordingError(
            f"{path}, row {len(lines)}: the last row has no line ending: it was cut while "
            "being written, in a recording that says it is complete"
        )
    reader = csv.reader(lines)
    header = next(reader, None)
    if header is None or tuple(header) != columns:
        raise RecordingError(
            f"{path}, row {skip_lines + 1}: header {header} is not {list(columns)}"
        )
    for line, row in enumerate(reader, start=skip_lines + 2):
        if len(row) != len(columns):
            raise RecordingError(
                f"{path}, row {line}: {len(row)} fields, expected "
                f"{len(columns)} (truncated or malformed)"
            )
        try:
            yield line, [float(v) for v in row]
        except ValueError as error:
            raise RecordingError(f"{path}, row {line}: {error}") from None
