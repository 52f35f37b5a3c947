"""Bring your own robot: a lab's existing data into pdmap, without hand editing.

Three ways in, one per kind of data a lab already has:

* a CSV in pdmap's format (header ``p1_kpa,p23_kpa,lambda_mm,kappa_per_mm``,
  template in ``data/templates/dataset_template.csv``): :func:`pdmap.acquisition.session.load_dataset`;
* a CSV with other column names or units: :func:`import_csv`, given which of
  its columns is which and in what unit;
* a RealSense recording (``.db3``) and a pressure log written by other
  software: :func:`import_session` turns them into a pdmap session folder
  (camera file, pressure log on the frames' times, ``recording.json`` with
  the provenance and checksums) that notebook 02 replays like any other.
  Command line: ``python -m pdmap.acquisition.importers --help``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import shutil
import sys
import tempfile
import warnings
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import pdmap
from pdmap import atomic
from pdmap.acquisition import session
from pdmap.acquisition.schema import PLANAR, Schema
from pdmap.acquisition.session import Dataset, RecordingError
from pdmap.errors import UnitsWarning
from pdmap.hardware.camera import play_recording, recorded_frame_counts

#: Units a source column may be in, and the factor to pdmap's unit.
UNIT_FACTORS = {
    "kpa": {
        "kPa": 1.0,
        "Pa": 1e-3,
        "hPa": 0.1,
        "bar": 100.0,
        "mbar": 0.1,
        "MPa": 1e3,
        "psi": 6.894757,
    },
    "mm": {"mm": 1.0, "cm": 10.0, "m": 1e3, "um": 1e-3, "in": 25.4},
    "per_mm": {"1/mm": 1.0, "1/cm": 0.1, "1/m": 1e-3},
    "rad": {"rad": 1.0, "deg": np.pi / 180.0},
    "s": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9},
}


def unit_factor(quantity: str, unit: str) -> float:
    """The factor from ``unit`` to pdmap's unit of ``quantity`` ('kpa', 'mm', 'per_mm', 's')."""
    table = UNIT_FACTORS[quantity]
    if unit not in table:
        raise ValueError(f"unknown unit {unit!r} for {quantity}; known: {sorted(table)}")
    return table[unit]


def _quantity(column: str) -> str:
    return "per_mm" if column.endswith("per_mm") else column.rsplit("_", 1)[-1]


def _read_table(path: Path) -> tuple[list[str], list[list[str]]]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found")
    with path.open(newline="", encoding="utf-8-sig") as handle:  # a spreadsheet's BOM too
        rows = list(csv.reader(handle))
    if not rows:
        raise ValueError(f"{path}: empty file")
    return [h.strip() for h in rows[0]], rows[1:]


def _column(path: Path, header: list[str], rows: list[list[str]], name: str) -> NDArray[np.float64]:
    if name not in header:
        raise ValueError(f"{path}: no column {name!r}; the file has {header}")
    k = header.index(name)
    values = np.empty(len(rows))
    for i, row in enumerate(rows):
        try:
            values[i] = float(row[k])
        except (ValueError, IndexError):
            cell = row[k] if k < len(row) else "(missing)"
            raise ValueError(
                f"{path}, row {i + 2}, column {name!r}: {cell!r} is not a number"
            ) from None
        if not np.isfinite(values[i]):
            raise ValueError(f"{path}, row {i + 2}, column {name!r}: value is not finite")
    return values


def import_csv(
    path: str | Path,
    columns: dict[str, str | Sequence[str]],
    units_of: dict[str, str] | None = None,
    time: str | None = None,
    time_unit: str = "s",
    run: str | None = None,
) -> Dataset:
    """A dataset from a CSV with other column names or units, for any robot.

    ``columns`` maps each column of the dataset to make to the source's column
    name, or to a list of names to average (``"p23_kpa": ["p2", "p3"]``). The
    dataset's names say what each column is and its unit, by their suffix
    (:meth:`pdmap.acquisition.schema.Schema.from_names`): ``_kpa`` a pressure (one
    chamber each, in the order given), ``_mm``, ``_per_mm``, ``_rad`` a shape
    coordinate. pdmap's planar columns (``p1_kpa``, ``p23_kpa``, ``lambda_mm``,
    ``kappa_per_mm``) give the planar dataset every notebook reads; any other
    set (three chambers and a tip position: ``p1_kpa, p2_kpa, p3_kpa, tip_x_mm,
    tip_y_mm``) gives a dataset of its own schema, for :class:`pdmap.SOM`.
    ``units_of`` gives the source unit of a column where it is not pdmap's
    (``{"p1_kpa": "bar", "tip_x_mm": "m"}``; see :data:`UNIT_FACTORS`). Values
    are converted, checked for plausibility (:meth:`~pdmap.acquisition.schema.Schema.check`)
    and returned; errors name the file, the row and the column.

    ``time`` names the source's clock column (in ``time_unit``: s, ms, us or ns),
    kept as the dataset's ``time_s`` (from 0 at the first row); ``run`` names a
    column of run labels (any text or numbers), kept as ``run_id`` 0, 1, ... in
    the order the runs first appear. Within a run the clock must increase; a run
    label that comes back after another one is an error (two runs would be
    joined). Without ``run``, the rows are one run.
    """
    path = Path(path)
    units_of = units_of or {}
    schema = _schema_of(list(columns), units_of)
    factors = {name: _factor(name, units_of) for name in schema.names}
    header, rows = _read_table(path)
    if not rows:
        raise ValueError(f"{path}: no samples")
    out = np.empty((len(rows), len(schema)))
    for j, name in enumerate(schema.names):
        sources = [columns[name]] if isinstance(columns[name], str) else list(columns[name])
        if not sources:
            raise ValueError(f"columns[{name!r}] names no source column")
        values = np.mean([_column(path, header, rows, s) for s in sources], axis=0)
        out[:, j] = values * factors[name]
    schema.check(out, str(path))
    if time is None and time_unit != "s":
        raise ValueError(f"time_unit {time_unit!r} is given but no time column: name it, time=...")
    run_id = (
        _run_ids(path, header, rows, run)
        if run is not None
        else np.zeros(len(rows), dtype=np.int64)
    )
    time_s = None
    if time is not None:
        time_s = _column(path, header, rows, time) * unit_factor("s", time_unit)
        same_run = np.diff(run_id) == 0
        back = np.flatnonzero(same_run & (np.diff(time_s) <= 0))
        if len(back):
            i = int(back[0]) + 1
            raise ValueError(
                f"{path}, row {i + 2}, column {time!r}: time {time_s[i]:g} s does not come "
                f"after the row before ({time_s[i - 1]:g} s) in the same run"
            )
        time_s = time_s - time_s[0]
        steps = np.diff(time_s)[np.diff(run_id) == 0]
        if len(steps) and not 1e-3 <= np.median(steps) <= 10.0:
            warnings.warn(
                f"{path}, column {time!r}: the median step between rows is "
                f"{np.median(steps):g} s, outside 1 ms .. 10 s: is time_unit "
                f"{time_unit!r} right?",
                UnitsWarning,
                stacklevel=2,
            )
    return Dataset(out, time_s=time_s, run_id=run_id, schema=schema)


def _run_ids(path: Path, header: list[str], rows: list[list[str]], name: str) -> NDArray[np.int64]:
    """Run labels of column ``name`` as ids 0, 1, ... in order of appearance."""
    if name not in header:
        raise ValueError(f"{path}: no column {name!r}; the file has {header}")
    k = header.index(name)
    labels = [row[k].strip() if k < len(row) else "" for row in rows]
    ids: dict[str, int] = {}
    out = np.empty(len(labels), dtype=np.int64)
    for i, label in enumerate(labels):
        if not label:
            raise ValueError(f"{path}, row {i + 2}, column {name!r}: the run label is empty")
        if label not in ids:
            ids[label] = len(ids)
        elif i and labels[i - 1] != label:
            raise ValueError(
                f"{path}, row {i + 2}, column {name!r}: run {label!r} comes back after "
                f"run {labels[i - 1]!r}; give each run its own label"
            )
        out[i] = ids[label]
    return out


def _default_unit(column: str) -> str:
    return {"kpa": "kPa", "mm": "mm", "per_mm": "1/mm", "rad": "rad", "s": "s"}[_quantity(column)]


def _schema_of(names: list[str], units_of: dict[str, str]) -> Schema:
    """The schema of the dataset :func:`import_csv` makes from these names: the planar one
    for pdmap's planar columns (in its order), else the names' own."""
    unknown = [c for c in units_of if c not in names]
    if unknown:
        raise ValueError(f"units_of names columns that columns does not map: {unknown}")
    if set(names) == set(PLANAR.names) and len(names) == len(PLANAR.names):
        return PLANAR
    schema = Schema.from_names(names, "imported")
    if not schema.pressures or not schema.shape:
        raise ValueError(
            f"columns {names} need at least one pressure (a name ending in _kpa) and one "
            "shape coordinate (_mm, _per_mm, _rad), or pdmap's planar columns "
            f"{list(PLANAR.names)}"
        )
    return schema


def _factor(name: str, units_of: dict[str, str]) -> float:
    """The factor from the source unit of column ``name`` to pdmap's unit."""
    quantity = _quantity(name)
    if quantity not in UNIT_FACTORS:
        if name in units_of:
            raise ValueError(
                f"column {name!r} has no pdmap unit to convert {units_of[name]!r} to: end its "
                "name in _kpa, _mm, _per_mm or _rad"
            )
        return 1.0
    return unit_factor(quantity, units_of.get(name, _default_unit(name)))


def import_session(
    recording: str | Path,
    pressure_log: str | Path,
    folder: str | Path,
    *,
    time_column: str,
    pressure_columns: Sequence[str],
    calibration: dict[str, Any],
    time_unit: str = "s",
    pressure_unit: str = "kPa",
    time_offset_s: float = 0.0,
    valve_full_scale_kpa: float = 200.0,
    description: str = "",
) -> Path:
    """A pdmap session folder from a RealSense recording and another program's pressure log.

    ``recording`` is a RealSense ``.db3``; ``pressure_log`` a CSV with a time
    column and one pressure column per chamber (``pressure_columns``: three
    names, chambers 1, 2, 3, in ``pressure_unit``). Each frame's pressures are
    the log interpolated linearly at the frame's timestamp, after adding
    ``time_offset_s`` to the log's times (0 when both clocks start together);
    frames outside the log's time span are left out with a warning. The log
    gives one pressure per chamber, written as both the commanded and the
    measured pressure. ``calibration`` is the camera calibration of
    :class:`pdmap.vision.Calibration` as a mapping (``base_px`` at least).
    ``folder`` must not exist; ``recording.json`` records the sources, their
    sha256, the importer's settings and ``description``.
    """
    from pdmap.vision import Calibration

    recording, pressure_log, folder = Path(recording), Path(pressure_log), Path(folder)
    if recording.suffix != ".db3":
        raise ValueError(
            f"{recording}: pdmap reads RealSense .db3 recordings; convert .bag files with the RealSense tools first"
        )
    if len(pressure_columns) != 3:
        raise ValueError(
            f"pressure_columns must name 3 columns (chambers 1, 2, 3), got {list(pressure_columns)}"
        )
    recorded_frame_counts(recording)  # a readable recording, or a clear error now
    cal = Calibration(**{k: tuple(v) if isinstance(v, list) else v for k, v in calibration.items()})
    header, rows = _read_table(pressure_log)
    if len(rows) < 2:
        raise ValueError(f"{pressure_log}: needs at least 2 rows to interpolate, got {len(rows)}")
    times = (
        _column(pressure_log, header, rows, time_column) * unit_factor("s", time_unit)
        + time_offset_s
    )
    if np.any(np.diff(times) <= 0):
        bad = int(np.flatnonzero(np.diff(times) <= 0)[0]) + 3
        raise ValueError(
            f"{pressure_log}, row {bad}, column {time_column!r}: time does not increase"
        )
    factor = unit_factor("kpa", pressure_unit)
    pressures = np.column_stack(
        [_column(pressure_log, header, rows, c) * factor for c in pressure_columns]
    )
    pressures = _checked_pressures(pressure_log, pressures, pressure_unit, valve_full_scale_kpa)
    frames = [(f.frame_number, f.timestamp_ms / 1e3) for f in play_recording(recording)]
    _check_clocks(recording, pressure_log, np.array([t for _, t in frames]), times, time_unit)
    if folder.exists():
        raise FileExistsError(f"{folder}: already exists; import into a new folder")
    # built aside and renamed into place: the folder appears whole, or not at all
    folder.parent.mkdir(parents=True, exist_ok=True)
    final, folder = (
        folder,
        Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.importing-")),
    )
    try:
        gap_s = max(0.5, 3.0 * float(np.median(np.diff(times))))
        stamps = [t for _, t in frames]
        repeated = [n for k, (n, t) in enumerate(frames) if k and t <= stamps[k - 1]]
        if repeated:
            warnings.warn(
                f"{recording}: {len(repeated)} frames repeat an earlier time stamp (frames "
                f"{repeated[:10]}): left out, one pressure sample per instant",
                session.RecordingWarning,
                stacklevel=2,
            )
        dropped = set(repeated)
        kept = [(n, t) for n, t in frames if n not in dropped and _covered(times, t, gap_s)]
        if len(kept) < len(frames) - len(repeated):
            warnings.warn(
                f"{recording}: {len(frames) - len(repeated) - len(kept)} of {len(frames)} frames "
                "lie outside the "
                f"pressure log's time span {times[0]:.3f}-{times[-1]:.3f} s or in a gap of the log "
                f"longer than {gap_s:.2f} s: left out (never interpolated across)",
                session.RecordingWarning,
                stacklevel=2,
            )
        if not kept:
            raise ValueError(
                f"{recording} and {pressure_log}: no frame lies within the log's times (check time_offset_s)"
            )
        shutil.copyfile(recording, folder / session.CAMERA_FILE)
        with (folder / session.LOG_FILE).open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(session.LOG_COLUMNS)
            for k, (number, t) in enumerate(kept):
                p = [float(np.interp(t, times, pressures[:, c])) for c in range(3)]
                writer.writerow(
                    [
                        k,
                        f"{t:.6f}",
                        number,
                        *(f"{v:.6f}" for v in p),
                        *(f"{v:.6f}" for v in p),
                        "nan",
                        "nan",
                    ]
                )
        meta = {
            "format_version": session.FORMAT_VERSION,
            "name": final.name,
            "complete": True,
            "started": datetime.now(UTC).isoformat(timespec="seconds"),
            "pdmap_version": pdmap.__version__,
            "git_commit": session.git_commit(),
            "seed": None,
            "protocol": {"name": "imported", "description": description},
            "n_samples_planned": len(kept),
            "rig": {
                "kind": "imported",
                "calibration": json.loads(json.dumps(dataclasses.asdict(cal), default=_plain)),
                "valve_full_scale_kpa": valve_full_scale_kpa,
            },
            "source": {
                "recording": str(recording),
                "recording_sha256": session.sha256(recording),
                "pressure_log": str(pressure_log),
                "pressure_log_sha256": session.sha256(pressure_log),
                "time_column": time_column,
                "time_unit": time_unit,
                "time_offset_s": time_offset_s,
                "pressure_columns": list(pressure_columns),
                "pressure_unit": pressure_unit,
            },
            "n_samples": len(kept),
            "frames_without_log": sorted({n for n, _ in frames} - {n for n, _ in kept}),
            "finished": datetime.now(UTC).isoformat(timespec="seconds"),
            "files": {
                name: session.sha256(folder / name)
                for name in (session.CAMERA_FILE, session.LOG_FILE)
            },
        }
        atomic.write_json(folder / session.META_FILE, meta)
        session.load_recording(folder)  # what the import wrote, its own loader reads
        os.rename(folder, final)  # fails, leaving nothing, if the target appeared meanwhile
    except BaseException:
        shutil.rmtree(
            folder, ignore_errors=True
        )  # a half-imported folder would look like a session
        raise
    return final


def _checked_pressures(
    path: Path, pressures: NDArray, unit: str, full_scale_kpa: float
) -> NDArray[np.float64]:
    """The log's pressures in kPa, checked: implausible for kPa (a unit given wrong) warns,
    sensor noise just below 0 (down to -1 kPa) becomes 0, anything else outside the valve's
    range is an error naming the row."""
    names = ("p1_kpa", "p2_kpa", "p3_kpa")
    Schema.from_names(names).check(pressures, f"{path} (read as {unit})")
    bad = np.argwhere((pressures < -1.0) | (pressures > full_scale_kpa))
    if bad.size:
        row, c = bad[0]
        raise ValueError(
            f"{path}, row {row + 2}: chamber {c + 1} at {pressures[row, c]:.4g} kPa is outside the "
            f"valve's 0-{full_scale_kpa:g} kPa (is the pressure unit {unit!r} right?)"
        )
    return np.clip(pressures, 0.0, None)


def _check_clocks(
    recording: Path, log: Path, frame_times_s: NDArray, log_times_s: NDArray, unit: str
) -> None:
    """Refuse a log whose clock cannot be the camera's: spans a factor of 3 apart (a time
    unit given wrong: ms read as s spans 1000 times longer)."""
    frame_span = float(np.ptp(frame_times_s)) if len(frame_times_s) > 1 else 0.0
    log_span = float(np.ptp(log_times_s))
    if frame_span > 0 and not 1 / 3 <= log_span / frame_span <= 3:
        raise ValueError(
            f"{log}: the log spans {log_span:.4g} s, the camera's frames in {recording} "
            f"{frame_span:.4g} s: the clocks disagree {log_span / frame_span:.3g}-fold "
            f"(is the time unit {unit!r} right?)"
        )


def _covered(times: NDArray, t: float, gap_s: float) -> bool:
    """Whether the log has samples around t no more than ``gap_s`` apart (no interpolation
    across a gap or beyond the log's ends)."""
    if not times[0] <= t <= times[-1]:
        return False
    k = int(np.searchsorted(times, t))
    return k == 0 or times[min(k, len(times) - 1)] - times[k - 1] <= gap_s


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else str(value)


def main(argv: list[str] | None = None, prog: str = "python -m pdmap.acquisition.importers") -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Turn a RealSense recording and a pressure log into a pdmap session folder.",
    )
    parser.add_argument("recording", type=Path, help="RealSense .db3 recording")
    parser.add_argument("pressure_log", type=Path, help="CSV written by the pressure software")
    parser.add_argument(
        "folder", type=Path, help="the session folder to create, e.g. data/raw/my_robot"
    )
    parser.add_argument("--time-column", required=True)
    parser.add_argument(
        "--pressure-columns", required=True, help="three names, chambers 1,2,3, comma separated"
    )
    parser.add_argument("--time-unit", default="s", choices=sorted(UNIT_FACTORS["s"]))
    parser.add_argument("--pressure-unit", default="kPa", choices=sorted(UNIT_FACTORS["kpa"]))
    parser.add_argument("--time-offset-s", type=float, default=0.0)
    parser.add_argument("--base-px", required=True, help="x,y of the robot's base in the image")
    parser.add_argument(
        "--tangent", default="0,1", help="image direction from the base into the robot"
    )
    parser.add_argument(
        "--normal", default="-1,0", help="image direction the tip moves under p1 alone"
    )
    parser.add_argument("--description", default="")
    args = parser.parse_args(argv)

    def pair(text: str, name: str) -> list[float]:
        try:
            x, y = (float(v) for v in text.split(","))
        except ValueError:
            parser.error(f"--{name} must be two numbers x,y, got {text!r}")
        return [x, y]

    folder = import_session(
        args.recording,
        args.pressure_log,
        args.folder,
        time_column=args.time_column,
        pressure_columns=[c.strip() for c in args.pressure_columns.split(",")],
        calibration={
            "base_px": pair(args.base_px, "base-px"),
            "tangent": pair(args.tangent, "tangent"),
            "normal": pair(args.normal, "normal"),
        },
        time_unit=args.time_unit,
        pressure_unit=args.pressure_unit,
        time_offset_s=args.time_offset_s,
        description=args.description,
    )
    rec = session.load_recording(folder)
    print(
        f"{folder}: {len(rec)} samples; replay it with notebook 02: -p recording {folder.name} -p raw_dir {folder.parent}"
    )
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (ValueError, FileNotFoundError, FileExistsError, RecordingError) as error:
        sys.exit(f"error: {error}")
