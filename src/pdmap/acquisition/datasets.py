"""Datasets: training vectors x^k (equation 4) with their schema, time, run ids and frames.

On disk (format 2) a dataset is one CSV, written atomically::

    # pdmap dataset, format 2, schema planar
    time_s,run_id,frame_number,p1_kpa,p23_kpa,lambda_mm,kappa_per_mm
    0.250000,0,1,0.0000,0.0000,120.4984,-0.00017184

``time_s`` is the recording's clock (NaN where a source had none), ``run_id``
changes at every gap (a frame vision flagged, a frame missing from the camera
file, a new run), so that history columns (:mod:`pdmap.acquisition.history`) never join
samples across one; ``frame_number`` is the camera frame the row was measured
on (-1 for data without frames). The columns after them are the schema's
(:mod:`pdmap.acquisition.schema`).

Format 1 (header ``p1_kpa,p23_kpa,lambda_mm,kappa_per_mm``, frame numbers in a
``<name>.frames.csv`` sidecar) still loads, with the planar schema, unknown
times and a new run wherever the frame numbers jump; writing it back with
:func:`write_dataset` converts it to format 2 (re-running notebook 02 on its
recording recovers the times too).
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import atomic
from pdmap.acquisition.history import series_starts, with_history_s
from pdmap.acquisition.schema import KNOWN, PLANAR, SPATIAL, Schema
from pdmap.acquisition.tabular import numeric_rows
from pdmap.errors import RecordingError

FORMAT_VERSION = 2
#: The columns every format-2 dataset starts with, before its schema's.
INDEX_COLUMNS = ("time_s", "run_id", "frame_number")
_MAGIC = re.compile(r"^# pdmap dataset, format (?P<version>\d+)(, schema (?P<schema>[\w+-]+))?\s*$")
_SCHEMAS = {s.name: s for s in (PLANAR, SPATIAL)}
#: How each unit's values are written (enough digits for the measurement, no more).
_FORMATS = {"kPa": "{:.4f}", "mm": "{:.4f}", "1/mm": "{:.8f}"}


@dataclass
class Dataset:
    """Training vectors ``X`` ``(n, d)`` in the columns of ``schema``, and where each came from.

    ``frame_numbers`` (-1: none), ``time_s`` (NaN: unknown) and ``run_id`` are ``(n,)``;
    by default every row is one run with unknown times.
    """

    X: NDArray[np.float64]
    frame_numbers: NDArray[np.int64] | None = None
    time_s: NDArray[np.float64] | None = None
    run_id: NDArray[np.int64] | None = None
    schema: Schema = field(default=PLANAR)

    def __post_init__(self) -> None:
        self.X = np.asarray(self.X, dtype=float)
        n = len(self.X)
        if self.X.ndim != 2 or self.X.shape[1] != len(self.schema):
            raise ValueError(
                f"X must be (n, {len(self.schema)}) for the {self.schema.name} schema "
                f"{list(self.schema.names)}, got {self.X.shape}"
            )
        defaults = {"frame_numbers": -1, "time_s": math.nan, "run_id": 0}
        dtypes = {"frame_numbers": np.int64, "time_s": float, "run_id": np.int64}
        for name, default in defaults.items():
            value = getattr(self, name)
            value = np.full(n, default, dtypes[name]) if value is None else np.asarray(value)
            if value.shape != (n,):
                raise ValueError(f"{name} must be ({n},) like X's rows, got {value.shape}")
            if dtypes[name] is np.int64 and not _whole(value):
                raise ValueError(f"{name} must hold whole numbers below 2**53, got {value[:5]}...")
            setattr(self, name, value.astype(dtypes[name]))

    def __len__(self) -> int:
        return len(self.X)

    def column(self, name: str) -> NDArray[np.float64]:
        """One column by name, ``(n,)``."""
        return self.schema.take(self.X, name)


def _whole(values: NDArray) -> bool:
    """Whether every value is a whole number small enough to be exact in a float."""
    numbers = np.asarray(values, dtype=float)
    return bool(
        np.all(np.isfinite(numbers) & (numbers == np.round(numbers)) & (np.abs(numbers) < 2**53))
    )


def run_ids_at_gaps(positions: ArrayLike) -> NDArray[np.int64]:
    """Run ids that change wherever consecutive kept positions are not consecutive.

    ``positions`` are the kept rows' places in the sequence they were taken from
    (log rows, frame numbers): [0, 1, 2, 5, 6] → [0, 0, 0, 1, 1].
    """
    index = np.asarray(positions, dtype=np.int64)
    if index.size == 0:
        return index
    return np.concatenate([[0], np.cumsum(np.diff(index) != 1)]).astype(np.int64)


def write_dataset(path: str | Path, dataset: Dataset) -> Path:
    """Write a dataset in format 2, atomically: one file, the old one or the whole new one."""
    path = Path(path)
    bad = np.argwhere(~np.isfinite(dataset.X))
    if bad.size:
        row, col = bad[0]
        raise ValueError(
            f"{path}: row {row}, column {dataset.schema.names[col]}: {dataset.X[row, col]} "
            "(a dataset holds measured values only)"
        )
    series_starts(dataset.run_id)  # each run one block of rows, as history needs
    body = io.StringIO()
    # the schema by name only where the name means one schema to a reader (planar, spatial)
    named = f", schema {dataset.schema.name}" if dataset.schema in _SCHEMAS.values() else ""
    body.write(f"# pdmap dataset, format {FORMAT_VERSION}{named}\r\n")
    writer = csv.writer(body, lineterminator="\r\n")
    writer.writerow(INDEX_COLUMNS + dataset.schema.names)
    formats = [_FORMATS.get(c.unit, "{:.9g}") for c in dataset.schema.columns]
    for t, run, frame, row in zip(
        dataset.time_s, dataset.run_id, dataset.frame_numbers, dataset.X, strict=True
    ):
        values = [f.format(v) for f, v in zip(formats, row, strict=True)]
        writer.writerow([f"{t:.6f}", int(run), int(frame), *values])
    atomic.write_text(path, body.getvalue())
    return path


def load_dataset(path: str | Path) -> Dataset:
    """Read a dataset (format 2, or format 1 with its frames sidecar); errors name the file,
    the row and the problem, and the values are checked for their units."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: dataset not found")
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            first = handle.readline()
    except UnicodeDecodeError as error:
        raise RecordingError(f"{path}: not a text (UTF-8) file ({error})") from None
    dataset = _load_v2(path, first) if first.startswith("#") else _load_v1(path)
    dataset.schema.check(dataset.X, str(path))
    return dataset


def _load_v2(path: Path, first: str) -> Dataset:
    match = _MAGIC.match(first)
    if not match:
        raise RecordingError(f"{path}, row 1: {first.strip()!r} is not a pdmap dataset header")
    if int(match["version"]) != FORMAT_VERSION:
        raise RecordingError(
            f"{path}, row 1: dataset format {match['version']} is not supported "
            f"(this pdmap reads formats 1 and {FORMAT_VERSION})"
        )
    with path.open(newline="", encoding="utf-8") as handle:
        handle.readline()
        header = next(csv.reader([handle.readline()]), [])
    if tuple(header[:3]) != INDEX_COLUMNS or len(header) < 4:
        raise RecordingError(
            f"{path}, row 2: header {header} must start with {list(INDEX_COLUMNS)} "
            "and name at least one data column"
        )
    schema = _schema_for(path, match["schema"], header[3:])
    rows = []
    for line, values in numeric_rows(path, tuple(header), skip_lines=1):
        if not all(map(math.isfinite, values[3:])):
            raise RecordingError(f"{path}, row {line}: values must be finite, got {values[3:]}")
        for name, value in zip(INDEX_COLUMNS[1:], values[1:3], strict=True):
            if not (value.is_integer() and abs(value) < 2**53):
                raise RecordingError(f"{path}, row {line}: {name} must be an integer, got {value}")
        if rows and values[1] == rows[-1][1] and values[0] < rows[-1][0]:
            raise RecordingError(
                f"{path}, row {line}: time {values[0]} s runs backwards within run {values[1]:.0f}"
            )
        rows.append(values)
    if not rows:
        raise RecordingError(f"{path}: no samples")
    table = np.array(rows)
    try:
        series_starts(table[:, 1])
    except ValueError as error:
        raise RecordingError(f"{path}: run_id: {error}") from None
    return Dataset(table[:, 3:], table[:, 2], table[:, 0], table[:, 1], schema)


def _schema_for(path: Path, declared: str | None, names: list[str]) -> Schema:
    if declared in _SCHEMAS and tuple(names) == _SCHEMAS[declared].names:
        return _SCHEMAS[declared]
    if declared in _SCHEMAS:
        raise RecordingError(
            f"{path}, row 2: the {declared} schema's columns are {list(_SCHEMAS[declared].names)}, "
            f"the file has {names}"
        )
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise RecordingError(f"{path}, row 2: column names repeat: {repeated}")
    known = [n for n in names if n in KNOWN]
    return Schema.from_names(names, declared or ("custom" if len(known) < len(names) else "known"))


def _load_v1(path: Path) -> Dataset:
    rows = []
    for line, values in numeric_rows(path, PLANAR.names):
        if not all(map(math.isfinite, values)):
            raise RecordingError(f"{path}, row {line}: values must be finite, got {values}")
        rows.append(values)
    if not rows:
        raise RecordingError(f"{path}: no samples")
    sidecar = frames_sidecar(path)
    if sidecar.is_file():
        frames = np.array(
            [int(v[1]) for _, v in numeric_rows(sidecar, ("row", "frame_number"))], dtype=np.int64
        )
        if len(frames) != len(rows):
            raise RecordingError(f"{sidecar}: {len(frames)} rows, but {path} has {len(rows)}")
        runs = run_ids_at_gaps(frames)
    else:
        frames, runs = None, None
    return Dataset(np.array(rows), frames, None, runs, PLANAR)


def frames_sidecar(path: Path) -> Path:
    """The frame numbers of a format-1 dataset: ``<name>.frames.csv`` beside it."""
    return path.with_name(path.stem + ".frames.csv")


def history_on_clock(
    dataset: Dataset, lags_s: Sequence[float], columns: str | Sequence[str]
) -> NDArray[np.float64]:
    """The dataset's rows with history columns taken on its own clock, run by run: for each
    lag [s] and named column, the value that long before (:func:`pdmap.with_history_s`)."""
    if not isinstance(dataset, Dataset):
        raise TypeError(
            f"history_on_clock needs a Dataset (load_dataset, import_csv), got {type(dataset).__name__}"
        )
    if np.isnan(dataset.time_s).all():
        raise ValueError(
            "this dataset has no times (time_s is empty): give lags in samples to "
            "pdmap.with_history, or import the data with its clock (import_csv(..., time=...))"
        )
    names = [columns] if isinstance(columns, str) else list(columns)
    return with_history_s(
        dataset.X, dataset.time_s, lags_s, dataset.schema.index(names), dataset.run_id
    )
