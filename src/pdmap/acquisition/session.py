"""Session recordings and the datasets derived from them.

A recording is a folder ``data/raw/<name>/``:

* ``camera.db3``: the RealSense recording (colour + depth);
* ``pressures.csv``: one row per sample, written and flushed as it is taken:
  sample, time, frame number, commanded and (where measured) actual
  pressures, and for simulated rigs the true λ, κ;
* ``recording.json``: provenance (rig, protocol, seed, package version, git
  commit), ``complete`` (false until the recording ended normally) and the
  sha256 of each file.

An interrupted recording keeps every sample already taken and stays marked
incomplete; :func:`load_recording` reads it as it is. :func:`extract_dataset`
measures its frames into a dataset (:mod:`pdmap.acquisition.datasets`).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import subprocess
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm.auto import tqdm

import pdmap
from pdmap import atomic, vision
from pdmap._repo import paths
from pdmap.acquisition import babbling
from pdmap.acquisition.datasets import (
    Dataset,
    frames_sidecar,
    load_dataset,
    run_ids_at_gaps,
    write_dataset,
)
from pdmap.acquisition.measuring import ExampleFrames, noisy_measure
from pdmap.acquisition.schema import PLANAR
from pdmap.acquisition.tabular import numeric_rows
from pdmap.errors import RecordingError, RecordingWarning
from pdmap.hardware.camera import Frameset, play_recording, recorded_frame_counts
from pdmap.hardware.rig import Capture, Rig
from pdmap.vision import Calibration, Measurement

FORMAT_VERSION = 1
CAMERA_FILE, LOG_FILE, META_FILE = "camera.db3", "pressures.csv", "recording.json"
LOG_COLUMNS = (
    "sample",
    "time_s",
    "frame_number",
    "p1_cmd_kpa",
    "p2_cmd_kpa",
    "p3_cmd_kpa",
    "p1_actual_kpa",
    "p2_actual_kpa",
    "p3_actual_kpa",
    "true_lambda_mm",
    "true_kappa_per_mm",
)
DATASET_COLUMNS = PLANAR.names
__all__ = [  # names that moved out, kept here for scripts written against earlier releases
    "Dataset",
    "ExampleFrames",
    "RecordingError",
    "RecordingWarning",
    "frames_sidecar",
    "load_dataset",
    "noisy_measure",
    "write_dataset",
]


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=paths.ROOT,
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip()


# -- recording ----------------------------------------------------------------------------
def record(
    rig_factory: Callable[[Path], Rig],
    folder: str | Path,
    times_s: ArrayLike,
    commands_kpa: ArrayLike,
    protocol: dict[str, Any],
    seed: int | None = None,
    progress: bool = False,
    on_sample: Callable[[int, Capture], None] | None = None,
) -> Path:
    """Run a pressure schedule on a rig and record it into ``folder`` (which must not exist).

    ``rig_factory(camera_path)`` builds the rig, recording its camera to
    ``camera_path``. For each sample k: command p_k, let the rig advance to
    t_{k+1}, capture, append and flush the log row. The rig vents on every
    exit path; on an exception or Ctrl-C the folder keeps what was taken and
    ``recording.json`` says ``complete: false``.
    """
    folder = Path(folder)
    times, commands = babbling.checked_schedule(times_s, commands_kpa)  # before the rig moves
    if folder.exists():
        raise FileExistsError(
            f"{folder}: a recording of this name exists ({_state_of(folder)}); record under "
            f"another name or move it away (pdmap never writes over a recording)"
        )
    folder.mkdir(parents=True)
    try:
        return _record_into(
            folder, rig_factory, times, commands, protocol, seed, progress, on_sample
        )
    except BaseException:
        _remove_if_nothing_taken(folder)
        raise


def _state_of(folder: Path) -> str:
    """What a session folder holds, in words, for the error that refuses to record into it."""
    try:
        meta = json.loads((folder / META_FILE).read_text(encoding="utf-8"))
        rows = (folder / LOG_FILE).read_text(encoding="utf-8").count("\n") - 1
    except (OSError, ValueError):
        return "not a readable pdmap recording"
    if not isinstance(meta, dict):
        return "not a readable pdmap recording"
    if meta.get("complete"):
        return f"complete, {meta.get('n_samples')} samples"
    return f"incomplete, {max(rows, 0)} samples taken"


def _remove_if_nothing_taken(folder: Path) -> None:
    """After a failed start (the rig never delivered a sample), remove what :func:`record`
    wrote, so that a retry under the same name works; a folder with any sample logged, or
    with files pdmap did not write, is kept as it is."""
    try:
        lines = (folder / LOG_FILE).read_text(encoding="utf-8").count("\n")
    except FileNotFoundError:
        lines = 0
    except OSError:
        return
    ours = {META_FILE, LOG_FILE, CAMERA_FILE}
    if lines > 1 or any(p.name not in ours for p in folder.iterdir()):
        return
    for name in ours:
        (folder / name).unlink(missing_ok=True)
    folder.rmdir()


def _record_into(folder, rig_factory, times, commands, protocol, seed, progress, on_sample) -> Path:
    """:func:`record` into the new, empty ``folder``."""
    meta: dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "name": folder.name,
        "complete": False,
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "pdmap_version": pdmap.__version__,
        "git_commit": git_commit(),
        "seed": seed,
        "protocol": protocol,
        "n_samples_planned": len(times),
    }
    atomic.write_json(folder / META_FILE, meta)
    taken = 0
    with (folder / LOG_FILE).open("w", newline="") as log, rig_factory(folder / CAMERA_FILE) as rig:
        meta["rig"] = rig.describe()
        # what the rig will really apply: the schedule's peak, clamped to the rig's maximum
        meta["max_commanded_kpa"] = float(min(commands.max(), rig.max_pressure_kpa))
        if commands.max() > rig.max_pressure_kpa:
            warnings.warn(
                f"the schedule asks up to {commands.max():g} kPa; the rig clamps every command "
                f"at {rig.max_pressure_kpa:g} kPa (recorded as max_commanded_kpa)",
                UserWarning,
                stacklevel=2,
            )
        atomic.write_json(folder / META_FILE, meta)
        writer = csv.writer(log)
        writer.writerow(LOG_COLUMNS)
        log.flush()
        steps = np.diff(times, append=times[-1] + (times[-1] - times[0]) / max(1, len(times) - 1))
        for k in tqdm(range(len(times)), desc="recording", disable=not progress):
            sent = rig.command(commands[k])
            rig.advance(float(steps[k]))
            capture = rig.capture()
            actual = capture.actual_kpa if capture.actual_kpa is not None else [math.nan] * 3
            truth = capture.truth or {}
            writer.writerow(
                [
                    k,
                    f"{times[k] + steps[k]:.6f}",
                    capture.frames.frame_number,
                    *(f"{v:.6f}" for v in sent),
                    *(f"{v:.6f}" for v in actual),
                    f"{truth.get('lambda_mm', math.nan):.9g}",
                    f"{truth.get('kappa_per_mm', math.nan):.9g}",
                ]
            )
            log.flush()
            os.fsync(log.fileno())  # a power cut now loses at most the sample being written
            taken = k + 1
            if on_sample is not None:
                on_sample(k, capture)
    meta.update(
        complete=True,
        n_samples=taken,
        finished=datetime.now(UTC).isoformat(timespec="seconds"),
        files={name: sha256(folder / name) for name in (CAMERA_FILE, LOG_FILE)},
    )
    atomic.write_json(folder / META_FILE, meta)
    return folder


# -- loading and validation -----------------------------------------------------------------
@dataclass
class Recording:
    folder: Path
    meta: dict[str, Any]
    log: dict[str, NDArray[np.float64]]

    @property
    def complete(self) -> bool:
        return bool(self.meta.get("complete"))

    @property
    def calibration(self) -> Calibration:
        return calibration_from(self.meta["rig"]["calibration"])

    def __len__(self) -> int:
        return len(self.log["sample"])

    @cached_property
    def pressures_kpa(self) -> NDArray[np.float64]:
        """Actual pressures where the rig measured them, else the commanded ones, ``(n, 3)``."""
        actual = np.column_stack([self.log[f"p{i}_actual_kpa"] for i in (1, 2, 3)])
        commanded = np.column_stack([self.log[f"p{i}_cmd_kpa"] for i in (1, 2, 3)])
        return np.where(np.isnan(actual), commanded, actual)

    @cached_property
    def row_by_frame(self) -> dict[int, int]:
        """Log row of each recorded frame number."""
        return {int(f): i for i, f in enumerate(self.log["frame_number"])}

    def rows_of(self, frame_numbers: ArrayLike) -> NDArray[np.int64]:
        """The log row of each frame number (a KeyError names a frame the log lacks)."""
        return np.array(
            [self.row_by_frame[int(f)] for f in np.ravel(frame_numbers)], dtype=np.int64
        )

    def framesets(self) -> Iterator[Frameset]:
        """The recorded frames, loss-free, in order."""
        return play_recording(self.folder / CAMERA_FILE)

    def frame_measurer(self, noise_seed: int) -> Callable[[Frameset], Measurement]:
        """How to measure this recording's frames: a simulated rig's are noise-free, so
        seeded camera noise is added first; a real camera's are measured as they are.
        """
        if self.meta["rig"].get("kind") == "simulated":
            return noisy_measure(self.calibration, noise_seed)
        return lambda frames: vision.measure(frames, self.calibration)


def calibration_from(cal: dict[str, Any]) -> Calibration:
    """The camera calibration a recording's ``rig.calibration`` describes."""
    optional: dict[str, Any] = {}
    if "lambda_range_mm" in cal:
        optional["lambda_range_mm"] = tuple(cal["lambda_range_mm"])
    if "max_abs_kappa_per_mm" in cal:
        optional["max_abs_kappa_per_mm"] = cal["max_abs_kappa_per_mm"]
    for name in ("body_diameter_mm", "marker_diameter_mm"):
        if cal.get(name) is not None:
            optional[name] = cal[name]
    if "segmentation" in cal:
        rules = {k: tuple(v) if isinstance(v, list) else v for k, v in cal["segmentation"].items()}
        optional["segmentation"] = vision.Segmentation(**rules)
    return Calibration(
        tuple(cal["base_px"]),
        tuple(cal["tangent"]),
        tuple(cal["normal"]),
        cal.get("mm_per_px"),
        **optional,
    )


def load_recording(folder: str | Path, verify_checksums: bool = True) -> Recording:
    """Read and validate a recording folder; errors name the file, the row and the problem."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RecordingError(f"{folder}: recording folder not found")
    for name in (META_FILE, LOG_FILE, CAMERA_FILE):
        if not (folder / name).is_file():
            raise RecordingError(f"{folder / name}: missing")
    meta_path = folder / META_FILE
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as error:
        raise RecordingError(f"{meta_path}: not a text (UTF-8) file ({error})") from None
    except json.JSONDecodeError as error:
        raise RecordingError(f"{meta_path}: not valid JSON ({error})") from error
    if not isinstance(meta, dict):
        raise RecordingError(f"{meta_path}: must hold a JSON object, got {type(meta).__name__}")
    if meta.get("format_version") != FORMAT_VERSION:
        raise RecordingError(
            f"{meta_path}: unknown format version {meta.get('format_version')!r} "
            f"(this pdmap reads version {FORMAT_VERSION})"
        )
    if "rig" not in meta:
        raise RecordingError(f"{meta_path}: no rig description (the recording never started)")
    if not isinstance(meta["rig"], dict) or not isinstance(meta["rig"].get("calibration"), dict):
        raise RecordingError(f"{meta_path}: rig: must be an object with a calibration object")
    try:
        full_scale = float(meta["rig"].get("valve_full_scale_kpa", math.inf))
        calibration_from(meta["rig"]["calibration"])  # a clear error now, not at replay
    except (KeyError, TypeError, ValueError) as error:
        raise RecordingError(
            f"{meta_path}: rig: unusable calibration or valve range ({type(error).__name__}: {error})"
        ) from None
    log = _read_log(folder / LOG_FILE, full_scale, complete=bool(meta.get("complete")))
    frames = recorded_frame_counts(folder / CAMERA_FILE)
    n = len(log["sample"])
    if meta.get("complete"):
        if meta.get("n_samples") != n:
            raise RecordingError(
                f"{folder / LOG_FILE}: {n} rows, but {meta_path} records "
                f"{meta.get('n_samples')} samples"
            )
        # an imported session may hold frames its pressure log does not cover, listed
        unlogged = meta.get("frames_without_log", [])
        for stream, count in frames.items():
            if count != n + len(unlogged):
                raise RecordingError(
                    f"{folder / CAMERA_FILE}: {count} {stream} frames, but "
                    f"{folder / LOG_FILE} has {n} rows"
                    + (
                        f" and {meta_path} lists {len(unlogged)} frames without one"
                        if unlogged
                        else ""
                    )
                )
        if verify_checksums:
            for name, expected in meta.get("files", {}).items():
                if sha256(folder / name) != expected:
                    raise RecordingError(f"{folder / name}: sha256 differs from {meta_path}")
    return Recording(folder, meta, log)


def _read_log(
    path: Path, full_scale_kpa: float, complete: bool = True
) -> dict[str, NDArray[np.float64]]:
    rows: list[list[float]] = []
    for line, values in numeric_rows(path, LOG_COLUMNS, torn_tail_ok=not complete, logged=True):
        for name, value in zip(LOG_COLUMNS, values, strict=True):
            if math.isnan(value) and not name.startswith(
                ("p1_actual", "p2_actual", "p3_actual", "true_")
            ):
                raise RecordingError(f"{path}, row {line}: {name} is NaN")
            if "kpa" in name and not math.isnan(value) and not 0 <= value <= full_scale_kpa:
                raise RecordingError(
                    f"{path}, row {line}: {name} = {value} kPa is outside "
                    f"the valve's range 0-{full_scale_kpa:g} kPa"
                )
        if rows and values[1] <= rows[-1][1]:
            raise RecordingError(f"{path}, row {line}: time {values[1]} s does not increase")
        if rows and values[2] <= rows[-1][2]:
            raise RecordingError(
                f"{path}, row {line}: frame number {values[2]:.0f} does not increase"
            )
        rows.append(values)
    if not rows:
        raise RecordingError(f"{path}: no samples")
    table = np.array(rows)
    return {name: table[:, i] for i, name in enumerate(LOG_COLUMNS)}


# -- datasets --------------------------------------------------------------------------------
def extract_dataset(
    recording: Recording,
    measure: Callable[[Frameset], Measurement],
    progress: bool = False,
    on_frame: Callable[[int, Frameset, Measurement], None] | None = None,
) -> tuple[Dataset, list[tuple[int, str]]]:
    """Measure every recorded frame and pair it with its pressures, in the planar schema
    (:data:`pdmap.acquisition.schema.PLANAR`: p23 is the mean of p2 and p3).

    Returns the dataset, with each row's time and a run id that changes at every
    frame left out, and the frames that were flagged (frame number, reason),
    which are left out, never silently measured.
    """
    rows, shapes, frames, flagged = [], [], [], []
    seen = 0
    bar = tqdm(recording.framesets(), total=len(recording), desc="replay", disable=not progress)
    for frameset in bar:
        i = recording.row_by_frame.get(frameset.frame_number)
        if i is None:
            continue
        seen += 1
        m = measure(frameset)
        if on_frame is not None:
            on_frame(i, frameset, m)
        if not m.found:
            flagged.append((frameset.frame_number, m.reason))
            continue
        rows.append(i)
        shapes.append((m.lambda_mm, m.kappa_per_mm))
        frames.append(frameset.frame_number)
    if recording.complete and seen != len(recording):
        raise RecordingError(
            f"{recording.folder / CAMERA_FILE}: playback delivered {seen} of the "
            f"{len(recording)} logged frames"
        )
    if seen < len(recording):  # an interrupted recording: the last frames never reached the file
        missing = sorted(set(recording.row_by_frame) - set(frames) - {f for f, _ in flagged})
        warnings.warn(
            f"{recording.folder / CAMERA_FILE}: {len(recording) - seen} logged samples have no "
            f"frame in the camera file (the recording stopped before they were written), "
            f"frames {missing[:10]}: left out",
            RecordingWarning,
            stacklevel=2,
        )
    if not rows:
        raise RecordingError(
            f"{recording.folder}: no frame could be measured ({len(flagged)} flagged, first: "
            f"{flagged[0][1] if flagged else 'none delivered'}): no dataset to write"
        )
    X = PLANAR.vector(recording.pressures_kpa[rows], np.array(shapes))
    dataset = Dataset(
        X,
        np.array(frames, dtype=np.int64),
        recording.log["time_s"][rows],
        run_ids_at_gaps(rows),
        PLANAR,
    )
    return dataset, flagged


def dataset_file_name(recording: str, noise_seed: int = 0) -> str:
    """The dataset a replay writes: ``<recording>.csv`` for the default camera noise,
    ``<recording>_noise<k>.csv`` otherwise, so that a replay with other settings never
    replaces the shipped dataset by accident."""
    return f"{recording}.csv" if noise_seed == 0 else f"{recording}_noise{noise_seed}.csv"
