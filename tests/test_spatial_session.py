"""Spatial session recordings (format 2): the simulated rig seen in 3-D, recorded, replayed
loss-free and measured by vision3d into the SPATIAL schema; format-1 (planar) recordings
read and extract as before; a recording measured into the wrong schema is refused."""

import json
import shutil

import numpy as np
import pytest

from pdmap._repo import paths
from pdmap.acquisition import session
from pdmap.acquisition.datasets import load_dataset
from pdmap.acquisition.schema import PLANAR, SPATIAL
from pdmap.errors import RecordingError
from pdmap.hardware import render
from pdmap.hardware.camera import recorded_frame_counts
from pdmap.hardware.rig import SpatialSimulatedRig
from pdmap.physics.robot import SimulatedSegment
from pdmap.vision3d import SpatialMeasurement

N_SAMPLES = 30
SCENE = render.SpatialScene(intrinsics=session.SPATIAL_BABBLING_INTRINSICS)


@pytest.fixture(scope="module")
def spatial_recording(tmp_path_factory):
    """30 samples at 4 Hz, seeded random pressures in [0, 100 kPa]³, each held 0.25 s."""
    folder = tmp_path_factory.mktemp("spatial") / "session"
    times = np.arange(N_SAMPLES) / 4.0
    commands = np.random.default_rng(3).uniform(0.0, 100.0, (N_SAMPLES, 3))
    segment = SimulatedSegment.with_fabrication_errors(1)
    session.record(
        lambda camera: SpatialSimulatedRig(segment, scene=SCENE, record_to=camera),
        folder,
        times,
        commands,
        {"name": "random holds"},
        seed=3,
    )
    return folder


def shape_errors(recording, dataset):
    """RMS errors of the measured λ [mm], |κ| [1/m] and ψ [°] (where |κ| ≥ 2 1/m) against
    the log's truth, and how many rows are bent that much."""
    rows = recording.rows_of(dataset.frame_numbers)
    true = np.column_stack(
        [recording.log[f"true_{name}"][rows] for name in ("lambda_mm", *SPATIAL.names[4:])]
    )
    seen = dataset.X[:, 3:]
    kappa_true, kappa_seen = np.hypot(*true[:, 1:].T), np.hypot(*seen[:, 1:].T)
    psi = np.angle(
        np.exp(1j * (np.arctan2(seen[:, 2], seen[:, 1]) - np.arctan2(true[:, 2], true[:, 1])))
    )
    bent = kappa_true >= 2e-3
    return (
        np.sqrt(np.mean((seen[:, 0] - true[:, 0]) ** 2)),
        1e3 * np.sqrt(np.mean((kappa_seen - kappa_true) ** 2)),
        np.rad2deg(np.sqrt(np.mean(psi[bent] ** 2))),
        int(bent.sum()),
    )


def test_a_spatial_session_records_reloads_and_meets_the_vision3d_targets(spatial_recording):
    rec = session.load_recording(spatial_recording)
    assert rec.complete
    assert len(rec) == N_SAMPLES
    assert rec.meta["format_version"] == session.SPATIAL_FORMAT_VERSION
    assert rec.spatial
    assert rec.schema is SPATIAL
    assert recorded_frame_counts(spatial_recording / session.CAMERA_FILE) == {
        "color": N_SAMPLES,
        "depth": N_SAMPLES,
    }
    header = (spatial_recording / session.LOG_FILE).read_text().splitlines()[0]
    assert tuple(header.split(",")) == session.SPATIAL_LOG_COLUMNS
    assert rec.calibration == SCENE.calibration()  # the vision3d calibration, through JSON
    assert rec.meta["rig"]["scene"]["intrinsics"]["width"] == SCENE.intrinsics.width
    assert rec.meta["rig"]["vision"] == "pdmap.vision3d"
    dataset, flagged = session.extract_dataset(rec, rec.frame_measurer(0), schema=SPATIAL)
    assert dataset.schema is SPATIAL
    assert len(dataset) + len(flagged) == N_SAMPLES
    assert len(dataset) >= 0.9 * N_SAMPLES
    lam, kappa, psi, bent = shape_errors(rec, dataset)
    assert bent >= 10
    assert lam <= 1.0  # mm RMS
    assert kappa <= 0.3  # 1/m RMS
    assert psi <= 3.0  # degrees RMS
    np.testing.assert_array_equal(  # the pressures the valves measured, chamber by chamber
        dataset.X[:, :3], rec.pressures_kpa[rec.rows_of(dataset.frame_numbers)]
    )


def test_the_shipped_spatial_recording_replays_into_its_dataset():
    folder = paths.RAW / "babbling_spatial"
    rec = session.load_recording(folder)
    assert rec.complete
    assert len(rec) == rec.meta["protocol"]["n_samples"]
    assert (folder / session.CAMERA_FILE).stat().st_size <= 8e6  # small enough to ship
    dataset, flagged = session.extract_dataset(rec, rec.frame_measurer(0))
    shipped = load_dataset(paths.PROCESSED / "babbling_spatial.csv")
    assert shipped.schema.names == SPATIAL.names
    # the few frames left out are tips hidden behind the body, said so, never guessed
    assert len(flagged) + len(dataset) == len(rec)
    assert len(flagged) <= 0.01 * len(rec)
    assert {reason for _, reason in flagged} <= {
        "tip marker not found (hidden behind the body, or out of view)"
    }
    np.testing.assert_array_equal(shipped.frame_numbers, dataset.frame_numbers)
    np.testing.assert_allclose(shipped.X, dataset.X, rtol=0, atol=1e-4)
    lam, kappa, psi, _ = shape_errors(rec, shipped)
    assert lam <= 1.0
    assert kappa <= 0.3
    assert psi <= 3.0


def test_a_planar_recording_still_loads_and_extracts_as_before():
    folder = paths.RAW / "babbling_planar"
    rec = session.load_recording(folder)
    assert rec.meta["format_version"] == session.FORMAT_VERSION
    assert not rec.spatial
    assert rec.schema is PLANAR
    assert tuple(rec.log) == session.LOG_COLUMNS
    # the first 20 samples only (the rest of the frames are played but not measured)
    first = session.Recording(folder, rec.meta, {k: v[:20] for k, v in rec.log.items()})
    dataset, flagged = session.extract_dataset(first, first.frame_measurer(0), schema=PLANAR)
    shipped = load_dataset(paths.PROCESSED / "babbling_planar.csv")
    assert not flagged
    assert dataset.schema is PLANAR
    np.testing.assert_array_equal(dataset.frame_numbers, shipped.frame_numbers[:20])
    np.testing.assert_allclose(dataset.X, shipped.X[:20], rtol=0, atol=1e-4)


def test_a_recording_asked_for_the_other_schema_is_refused(spatial_recording):
    spatial = session.load_recording(spatial_recording)
    with pytest.raises(RecordingError, match=r"spatial .* gives a spatial dataset.*not the planar"):
        session.extract_dataset(spatial, spatial.frame_measurer(0), schema=PLANAR)
    planar_measure = session.noisy_measure(
        session.load_recording(paths.RAW / "babbling_planar").calibration, 0
    )
    with pytest.raises(RecordingError, match="measured as a Measurement, not a SpatialMeasurement"):
        session.extract_dataset(spatial, planar_measure)
    planar = session.load_recording(paths.RAW / "babbling_planar")
    with pytest.raises(RecordingError, match=r"planar .* gives a planar dataset.*not the spatial"):
        session.extract_dataset(planar, planar.frame_measurer(0), schema=SPATIAL)
    with pytest.raises(RecordingError, match="measured as a SpatialMeasurement, not a Measurement"):
        session.extract_dataset(planar, lambda _frames: SpatialMeasurement(False, reason="x"))


def test_a_spatial_recording_with_a_wrong_format_or_log_names_the_file(spatial_recording, tmp_path):
    folder = shutil.copytree(spatial_recording, tmp_path / "copy")
    meta_path = folder / session.META_FILE
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "format_version": 3}))
    with pytest.raises(RecordingError, match=r"recording\.json: unknown format version 3"):
        session.load_recording(folder)
    # a spatial rig's calibration is no planar one
    meta_path.write_text(json.dumps({**meta, "format_version": 1}))
    with pytest.raises(RecordingError, match=r"recording\.json: rig: unusable calibration"):
        session.load_recording(folder)
    # a format-2 log must have the spatial truth columns
    meta_path.write_text(json.dumps(meta))
    log = folder / session.LOG_FILE
    log.write_text(log.read_text().replace("true_kappa_y_per_mm", "true_kappa_per_mm", 1))
    with pytest.raises(RecordingError, match=r"pressures\.csv"):
        session.load_recording(folder, verify_checksums=False)
