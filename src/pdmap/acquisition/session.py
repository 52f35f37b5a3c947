"""Session recordings and the datasets derived from them.

A recording is a folder ``data/raw/<name>/``:

* ``camera.db3``: the RealSense recording (colour + depth);
* ``pressures.csv``: one row per sample, written and flushed as it is taken:
  sample, time, frame number, commanded and (where measured) actual
  pressures, and for simulated rigs the true shape (:data:`LOG_COLUMNS`);
* ``recording.json``: provenance (rig, protocol, seed, package version, git
  commit), ``complete`` (false until the recording ended normally) and the
  sha256 of each file.

An interrupted recording keeps every sample already taken and stays marked
incomplete; :func:`load_recording` reads it as it is. :func:`extract_dataset`
measures its frames into a dataset (:mod:`pdmap.acquisition.datasets`).

Two formats, named by ``format_version`` in ``recording.json``:

* 1, planar: a camera facing the bending plane, measured by :mod:`pdmap.vision`
  into the :data:`~pdmap.acquisition.schema.PLANAR` schema; the log's truth is λ
  and the planar κ (``true_lambda_mm``, ``true_kappa_per_mm``);
* 2, spatial: a depth camera anywhere around the segment
  (:class:`pdmap.hardware.rig.SpatialSimulatedRig`, or a
  :class:`pdmap.hardware.rig.LabRig` whose configuration has a ``[spatial]`` section:
  :func:`record_spatial_babbling_on`), measured by
  :mod:`pdmap.vision3d` into the :data:`~pdmap.acquisition.schema.SPATIAL` schema;
  the log's truth is λ, κx and κy (``true_lambda_mm``, ``true_kappa_x_per_mm``,
  ``true_kappa_y_per_mm``) and the rig's calibration a
  :class:`pdmap.vision3d.SpatialCalibration`.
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
from pdmap import atomic, vision, vision3d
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
from pdmap.acquisition.schema import PLANAR, SPATIAL, Schema
from pdmap.acquisition.tabular import numeric_rows
from pdmap.errors import RecordingError, RecordingWarning
from pdmap.hardware import render
from pdmap.hardware.camera import (
    CameraIntrinsics,
    Frameset,
    play_recording,
    recorded_frame_counts,
)
from pdmap.hardware.lab_config import LabConfig, load_lab_config
from pdmap.hardware.rig import Capture, LabRig, Rig, SpatialSimulatedRig
from pdmap.physics.robot import SimulatedSegment
from pdmap.vision import Calibration, Measurement
from pdmap.vision3d import CameraPose, SpatialCalibration, SpatialMeasurement

#: The planar format (the one every recording had before spatial ones); planar rigs write it.
FORMAT_VERSION = 1
#: The spatial format: spatial rigs (``rig.spatial``) write it.
SPATIAL_FORMAT_VERSION = 2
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
#: The log of a spatial recording: the planar truth κ gives way to κx and κy.
SPATIAL_LOG_COLUMNS = (
    *LOG_COLUMNS[:-1],
    "true_kappa_x_per_mm",
    "true_kappa_y_per_mm",
)
#: Each format's log columns and dataset schema.
FORMATS: dict[int, tuple[tuple[str, ...], Schema]] = {
    FORMAT_VERSION: (LOG_COLUMNS, PLANAR),
    SPATIAL_FORMAT_VERSION: (SPATIAL_LOG_COLUMNS, SPATIAL),
}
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
    ``camera_path``. For each sample k: command p_k [kPa], let the rig advance to
    t_{k+1} [s], capture, append and flush the log row. A rig that does not drive the
    schedule's three chambers (:meth:`pdmap.hardware.rig.Rig.require_chambers`) is
    refused before the first command, and the folder removed. A spatial rig
    (``rig.spatial``) gives a format-2 recording, any other a format-1 one. The rig
    vents on every exit path; on an exception or Ctrl-C the folder keeps what was
    taken and ``recording.json`` says ``complete: false``.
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
        # a rig of another number of chambers (a lab's 2- or 4-chamber robot) is refused
        # before the first command, naming its configuration file; nothing is kept
        rig.require_chambers(commands.shape[1], babbling.why_three_chambers(protocol.get("name")))
        meta["format_version"] = SPATIAL_FORMAT_VERSION if rig.spatial else FORMAT_VERSION
        columns = FORMATS[meta["format_version"]][0]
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
        writer.writerow(columns)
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
                    # true_<name> holds the truth's <name> (NaN where the rig has none)
                    *(f"{truth.get(name[5:], math.nan):.9g}" for name in columns[9:]),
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
    def spatial(self) -> bool:
        """A spatial (format 2) recording: measured in 3-D, λ, κx, κy."""
        return self.meta.get("format_version") == SPATIAL_FORMAT_VERSION

    @property
    def schema(self) -> Schema:
        """The schema of the dataset the recording gives (PLANAR or SPATIAL)."""
        return SPATIAL if self.spatial else PLANAR

    @property
    def calibration(self) -> Calibration | SpatialCalibration:
        """The camera's calibration: planar (:mod:`pdmap.vision`) or, for a spatial
        recording, 3-D (:mod:`pdmap.vision3d`)."""
        cal = self.meta["rig"]["calibration"]
        return spatial_calibration_from(cal) if self.spatial else calibration_from(cal)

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

    def frame_measurer(
        self, noise_seed: int
    ) -> Callable[[Frameset], Measurement | SpatialMeasurement]:
        """How to measure this recording's frames (with :mod:`pdmap.vision`, or
        :mod:`pdmap.vision3d` for a spatial recording): a simulated rig's are noise-free,
        so seeded camera noise is added first; a real camera's are measured as they are.
        """
        if self.meta["rig"].get("kind") == "simulated":
            return noisy_measure(self.calibration, noise_seed)
        measured = vision3d.measure if self.spatial else vision.measure
        return lambda frames: measured(frames, self.calibration)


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


def spatial_calibration_from(cal: dict[str, Any]) -> SpatialCalibration:
    """The 3-D camera calibration a spatial recording's ``rig.calibration`` describes (the
    pose's rotation and translation [mm], radii [mm], workspace and segmentation)."""
    optional: dict[str, Any] = {}
    for name in ("body_radius_mm", "marker_radius_mm", "max_abs_kappa_per_mm"):
        if name in cal:
            optional[name] = cal[name]
    if "lambda_range_mm" in cal:
        optional["lambda_range_mm"] = tuple(cal["lambda_range_mm"])
    if "segmentation" in cal:
        rules = {k: tuple(v) if isinstance(v, list) else v for k, v in cal["segmentation"].items()}
        optional["segmentation"] = vision.Segmentation(**rules)
    pose = CameraPose(cal["pose"]["rotation"], cal["pose"]["translation_mm"])
    return SpatialCalibration(pose, **optional)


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
    version = meta.get("format_version")
    if type(version) is not int or version not in FORMATS:
        raise RecordingError(
            f"{meta_path}: unknown format version {version!r} "
            f"(this pdmap reads versions {', '.join(map(str, FORMATS))})"
        )
    if "rig" not in meta:
        raise RecordingError(f"{meta_path}: no rig description (the recording never started)")
    if not isinstance(meta["rig"], dict) or not isinstance(meta["rig"].get("calibration"), dict):
        raise RecordingError(f"{meta_path}: rig: must be an object with a calibration object")
    try:
        full_scale = float(meta["rig"].get("valve_full_scale_kpa", math.inf))
        # a clear error now, not at replay
        read = spatial_calibration_from if version == SPATIAL_FORMAT_VERSION else calibration_from
        read(meta["rig"]["calibration"])
    except (KeyError, TypeError, ValueError) as error:
        raise RecordingError(
            f"{meta_path}: rig: unusable calibration or valve range ({type(error).__name__}: {error})"
        ) from None
    log = _read_log(
        folder / LOG_FILE,
        full_scale,
        complete=bool(meta.get("complete")),
        columns=FORMATS[version][0],
    )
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
    path: Path,
    full_scale_kpa: float,
    complete: bool = True,
    columns: tuple[str, ...] = LOG_COLUMNS,
) -> dict[str, NDArray[np.float64]]:
    """The pressure log's ``columns`` by name, checked row by row (times [s] and frame
    numbers increase, pressures [kPa] inside the valve's range; only the actual pressures
    and the truth may be NaN); a torn last row is dropped from an incomplete recording."""
    rows: list[list[float]] = []
    for line, values in numeric_rows(path, columns, torn_tail_ok=not complete, logged=True):
        for name, value in zip(columns, values, strict=True):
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
    return {name: table[:, i] for i, name in enumerate(columns)}


# -- datasets --------------------------------------------------------------------------------
def extract_dataset(
    recording: Recording,
    measure: Callable[[Frameset], Measurement | SpatialMeasurement],
    progress: bool = False,
    on_frame: Callable[[int, Frameset, Measurement | SpatialMeasurement], None] | None = None,
    schema: Schema | None = None,
) -> tuple[Dataset, list[tuple[int, str]]]:
    """Measure every recorded frame and pair it with its pressures [kPa], in the recording's
    schema (:attr:`Recording.schema`): a planar recording's measured (λ [mm], κ [1/mm]) in
    :data:`pdmap.acquisition.schema.PLANAR` (p23 is the mean of p2 and p3), a spatial one's
    (λ [mm], κx, κy [1/mm]) in :data:`pdmap.acquisition.schema.SPATIAL` (the three pressures
    as the valves measured them, else as commanded).

    ``measure`` must give :class:`pdmap.vision.Measurement` for a planar recording and
    :class:`pdmap.vision3d.SpatialMeasurement` for a spatial one
    (:meth:`Recording.frame_measurer` gives the right one); ``schema``, if given, is the
    schema the caller expects, and must be the recording's. Returns the dataset, with each
    row's time [s] and a run id that changes at every frame left out, and the frames that
    were flagged (frame number, reason), which are left out, never silently measured.
    """
    target = recording.schema
    kind = "spatial (format 2)" if recording.spatial else "planar (format 1)"
    if schema is not None and schema.names != target.names:
        raise RecordingError(
            f"{recording.folder}: a {kind} recording gives a {target.name} dataset "
            f"({', '.join(target.names)}), not the {schema.name} one asked for "
            f"({', '.join(schema.names)})"
        )
    expected = SpatialMeasurement if recording.spatial else Measurement
    rows, shapes, frames, flagged = [], [], [], []
    seen = 0
    bar = tqdm(recording.framesets(), total=len(recording), desc="replay", disable=not progress)
    for frameset in bar:
        i = recording.row_by_frame.get(frameset.frame_number)
        if i is None:
            continue
        seen += 1
        m = measure(frameset)
        if not isinstance(m, expected):
            raise RecordingError(
                f"{recording.folder}: frame {frameset.frame_number} of a {kind} recording was "
                f"measured as a {type(m).__name__}, not a {expected.__name__} (measure a planar "
                "recording with pdmap.vision, a spatial one with pdmap.vision3d: "
                "Recording.frame_measurer gives the right one)"
            )
        if on_frame is not None:
            on_frame(i, frameset, m)
        if not m.found:
            flagged.append((frameset.frame_number, m.reason))
            continue
        rows.append(i)
        if recording.spatial:
            shapes.append((m.lambda_mm, m.kappa_x_per_mm, m.kappa_y_per_mm))
        else:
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
    X = target.vector(recording.pressures_kpa[rows], np.array(shapes))
    dataset = Dataset(
        X,
        np.array(frames, dtype=np.int64),
        recording.log["time_s"][rows],
        run_ids_at_gaps(rows),
        target,
    )
    return dataset, flagged


def dataset_file_name(recording: str, noise_seed: int = 0) -> str:
    """The dataset a replay writes: ``<recording>.csv`` for the default camera noise,
    ``<recording>_noise<k>.csv`` otherwise, so that a replay with other settings never
    replaces the shipped dataset by accident."""
    return f"{recording}.csv" if noise_seed == 0 else f"{recording}_noise{noise_seed}.csv"


# -- the shipped spatial babbling -------------------------------------------------------------
#: The shipped spatial recording's camera: 368x208 at fx = fy = 266.9 px (the field of view of
#: a D435's 424x240 colour stream at 307.5 px, with fewer pixels), so that its camera.db3 stays
#: small while vision3d meets its targets.
SPATIAL_BABBLING_INTRINSICS = CameraIntrinsics(368, 208, 266.9, 266.9, 184.0, 104.0)
#: Samples of the shipped spatial babbling (at 4 Hz: 5 min; the schedule's fixed part needs
#: 1,125). 1,200 pairs at 368x208 make a 6.8 MB camera file (1,800 at 424x240 made 15 MB,
#: most of it per-frame overhead of the recording format), and vision3d keeps its targets.
SPATIAL_BABBLING_SAMPLES = 1200


def record_spatial_babbling(
    folder: str | Path,
    n_samples: int = SPATIAL_BABBLING_SAMPLES,
    seed: int = 0,
    intrinsics: CameraIntrinsics = SPATIAL_BABBLING_INTRINSICS,
    progress: bool = False,
) -> Path:
    """Record :func:`pdmap.acquisition.babbling.spatial_babbling` (``n_samples`` at 4 Hz, up to
    100 kPa, ramps at the paper's slow rate, waypoints seeded by ``seed``) on a
    :class:`SpatialSimulatedRig` whose segment has the fabrication errors of ``seed``,
    filmed by the default :class:`render.SpatialScene` camera pose at ``intrinsics`` [px],
    into the new folder ``folder`` (a format-2 recording); returns the folder.
    ``data/raw/babbling_spatial`` is ``record_spatial_babbling(folder)``.
    """
    segment = SimulatedSegment.with_fabrication_errors(seed)
    scene = render.SpatialScene(intrinsics=intrinsics)
    return _record_spatial_schedule(
        lambda camera: SpatialSimulatedRig(segment, scene=scene, record_to=camera),
        folder,
        n_samples,
        seed,
        progress,
        sample_rate_hz=4.0,
        max_pressure_kpa=100.0,
    )


def _record_spatial_schedule(
    rig_factory: Callable[[Path], Rig],
    folder: str | Path,
    n_samples: int,
    seed: int,
    progress: bool,
    sample_rate_hz: float,
    max_pressure_kpa: float,
    rate_kpa_per_s: float = babbling.SLOW_RATE_KPA_PER_S,
    hold_s: float = 1.0,
    ring_points: int = 24,
    provenance: dict[str, Any] | None = None,
) -> Path:
    """:func:`record` of :func:`pdmap.acquisition.babbling.spatial_babbling` with these
    arguments (waypoints seeded by ``seed``) on the rig ``rig_factory`` builds; the protocol
    logged names the schedule, its arguments and ``provenance``."""
    times, commands = babbling.spatial_babbling(
        n_samples, sample_rate_hz, max_pressure_kpa, rate_kpa_per_s, hold_s, ring_points, seed=seed
    )
    protocol = {
        "name": "spatial_babbling",
        "n_samples": n_samples,
        "sample_rate_hz": sample_rate_hz,
        "max_pressure_kpa": max_pressure_kpa,
        "rate_kpa_per_s": rate_kpa_per_s,
        "hold_s": hold_s,
        "ring_points": ring_points,
    }
    return record(
        rig_factory,
        folder,
        times,
        commands,
        protocol | (provenance or {}),
        seed=seed,
        progress=progress,
    )


def record_spatial_babbling_on(
    config: LabConfig | str | Path,
    folder: str | Path,
    n_samples: int,
    seed: int = 0,
    sample_rate_hz: float = 4.0,
    max_pressure_kpa: float | None = None,
    rate_kpa_per_s: float = babbling.SLOW_RATE_KPA_PER_S,
    hold_s: float = 1.0,
    ring_points: int = 24,
    progress: bool = False,
    rig_factory: Callable[[LabConfig, Path], Rig] = LabRig,
) -> Path:
    """Record :func:`pdmap.acquisition.babbling.spatial_babbling` on a lab's 3-D rig into the
    new folder ``folder`` (a format-2 recording that :func:`load_recording` and
    :func:`extract_dataset` replay through :mod:`pdmap.vision3d`); returns the folder.

    ``config``: the lab configuration, or the path of its file (:func:`load_lab_config`);
    it must drive three chambers and have a ``[spatial]`` section (the depth camera's pose),
    else a ValueError naming the file is raised before anything moves. The schedule:
    ``n_samples`` (at least its fixed part, which grows with the maximum pressure: 1,309 at
    120 kPa with the defaults; fewer is refused before anything moves) at
    ``sample_rate_hz`` [Hz] over [0, ``max_pressure_kpa``]³ [kPa] (None:
    the configuration's ``max_pressure_kpa``; a higher value is clamped by the rig, with a
    warning), ramps of ``rate_kpa_per_s``, holds of ``hold_s`` [s], a ring of
    ``ring_points`` bending directions, waypoints seeded by ``seed``.
    ``rig_factory(config, camera_file)`` builds the rig (:class:`LabRig`, recording its
    camera to ``camera_file``); :func:`record` vents it on every exit path and keeps every
    sample taken.
    """
    if not isinstance(config, LabConfig):
        config = load_lab_config(config)
    config.require_chambers(
        babbling.SCHEDULE_CHAMBERS, babbling.why_three_chambers("spatial_babbling")
    )
    if config.spatial is None:
        where = f"{config.source}: " if config.source is not None else ""
        raise ValueError(
            f"{where}spatial: missing: the spatial babbling is measured in 3-D by a depth "
            f"camera whose pose in the robot's base frame the [spatial] section gives "
            f"(rotation, translation_mm, body_radius_mm, marker_radius_mm: docs/lab.md); "
            f"this configuration describes a planar camera, which records the planar "
            f"babbling (notebook 02, -p mode lab)"
        )
    return _record_spatial_schedule(
        lambda camera_file: rig_factory(config, camera_file),
        folder,
        n_samples,
        seed,
        progress,
        provenance={"lab_config": None if config.source is None else str(config.source)},
        sample_rate_hz=sample_rate_hz,
        max_pressure_kpa=config.max_pressure_kpa if max_pressure_kpa is None else max_pressure_kpa,
        rate_kpa_per_s=rate_kpa_per_s,
        hold_s=hold_s,
        ring_points=ring_points,
    )


def write_recording_dataset(
    folder: str | Path, path: str | Path, noise_seed: int = 0, progress: bool = False
) -> tuple[Dataset, list[tuple[int, str]]]:
    """Replay a recording loss-free (:func:`load_recording`), measure it
    (:meth:`Recording.frame_measurer`, camera noise from ``noise_seed`` on simulated frames)
    and write its dataset to ``path`` (:func:`write_dataset`); returns the dataset and the
    flagged frames (frame number, reason). ``data/processed/babbling_spatial.csv`` is
    ``write_recording_dataset("data/raw/babbling_spatial", ...)``.
    """
    recording = load_recording(folder)
    dataset, flagged = extract_dataset(
        recording, recording.frame_measurer(noise_seed), progress=progress
    )
    write_dataset(path, dataset)
    return dataset, flagged
