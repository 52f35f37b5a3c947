"""Recordings are written as they are taken, validated when read, and give datasets."""

import csv
import json

import numpy as np
import pytest

from pdmap._repo import paths
from pdmap.acquisition import babbling, session
from pdmap.acquisition.session import RecordingError
from pdmap.hardware.rig import SimulatedRig
from pdmap.physics.robot import SimulatedSegment


def test_a_recording_reads_back_complete_with_its_provenance(small_recording):
    rec = session.load_recording(small_recording)
    assert rec.complete
    assert len(rec) == 12
    assert rec.meta["rig"]["kind"] == "simulated"
    assert rec.meta["seed"] == 1
    assert rec.meta["protocol"]["name"] == "planar_babbling"
    assert set(rec.meta["files"]) == {"camera.db3", "pressures.csv"}
    assert rec.meta["pdmap_version"]
    np.testing.assert_array_equal(rec.log["frame_number"], np.arange(1, 13))
    np.testing.assert_allclose(rec.log["p2_cmd_kpa"], rec.log["p3_cmd_kpa"])
    _times, commands = babbling.planar_babbling(12, 2.0, 100.0)
    np.testing.assert_allclose(rec.log["p1_cmd_kpa"], commands[:, 0], atol=1e-6)
    assert len(list(rec.framesets())) == 12


def test_an_interrupted_recording_keeps_every_sample_taken(tmp_path):
    times, commands = babbling.planar_babbling(20, 4.0, 100.0)

    def interrupt(k, _capture):
        if k == 6:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        session.record(
            lambda cam: SimulatedRig(SimulatedSegment(), record_to=cam),
            tmp_path / "cut",
            times,
            commands,
            {"name": "t"},
            on_sample=interrupt,
        )
    rec = session.load_recording(tmp_path / "cut")
    assert not rec.complete
    assert len(rec) == 7  # samples 0..6 were taken and flushed
    assert len(list(rec.framesets())) == 7
    dataset, flagged = session.extract_dataset(rec, session.noisy_measure(rec.calibration, 0))
    assert len(dataset.X) == 7
    assert not flagged


def test_recording_into_an_existing_folder_is_refused(small_recording):
    with pytest.raises(FileExistsError):
        session.record(
            lambda cam: SimulatedRig(record_to=cam),
            small_recording,
            [0.0, 1.0],
            np.zeros((2, 3)),
            {"name": "t"},
        )


def test_dataset_extraction_measures_every_frame_close_to_the_truth(small_recording):
    rec = session.load_recording(small_recording)
    dataset, flagged = session.extract_dataset(rec, session.noisy_measure(rec.calibration, 0))
    assert flagged == []
    assert dataset.X.shape == (12, 4)
    np.testing.assert_array_equal(dataset.frame_numbers, np.arange(1, 13))
    np.testing.assert_allclose(dataset.X[:, 2], rec.log["true_lambda_mm"], atol=1.0)
    np.testing.assert_allclose(dataset.X[:, 3], rec.log["true_kappa_per_mm"], atol=3e-4)
    p = rec.pressures_kpa
    np.testing.assert_allclose(dataset.X[:, 1], 0.5 * (p[:, 1] + p[:, 2]))


def test_only_simulated_frames_get_camera_noise(small_recording):
    rec = session.load_recording(small_recording)
    frames = next(iter(rec.framesets()))
    clean = frames.color_bgr.copy()
    rec.frame_measurer(0)(frames)
    assert (frames.color_bgr.astype(int) - clean).std() == pytest.approx(4.0, rel=0.05)
    rec.meta["rig"]["kind"] = "lab"
    frames = next(iter(rec.framesets()))
    assert rec.frame_measurer(0)(frames).found
    np.testing.assert_array_equal(frames.color_bgr, clean)


def test_the_shipped_recording_is_complete_and_intact():
    # replaying it into the committed dataset is checked by the notebook 02 test
    rec = session.load_recording(paths.RAW / "babbling_planar")  # verifies the checksums
    assert rec.complete
    assert len(rec) == 734
    assert rec.meta["rig"]["kind"] == "simulated"
    assert (paths.RAW / "babbling_planar" / "camera.db3").stat().st_size < 8e6
    assert len(session.load_dataset(paths.PROCESSED / "babbling_planar.csv").X) == 734


# -- validation: each problem named with its file and row ------------------------------------
def rewrite_log(folder, edit):
    path = folder / session.LOG_FILE
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    edit(rows)
    with path.open("w", newline="") as handle:
        csv.writer(handle).writerows(rows)


def test_missing_files_are_named(recording_copy):
    (recording_copy / "camera.db3").unlink()
    with pytest.raises(RecordingError, match=r"camera\.db3: missing"):
        session.load_recording(recording_copy)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda rows: rows[5].__delitem__(slice(4, None)), r"row 6: 4 fields, expected 11"),
        (lambda rows: rows[3].__setitem__(3, "12,5kPa"), r"row 4: could not convert"),
        (lambda rows: rows[2].__setitem__(4, "nan"), r"row 3: p2_cmd_kpa is NaN"),
        (lambda rows: rows[8].__setitem__(1, "0.1"), r"row 9: time 0\.1 s does not increase"),
        (
            lambda rows: rows[4].__setitem__(3, "250.0"),
            r"row 5: p1_cmd_kpa = 250\.0 kPa is outside",
        ),
        (lambda rows: rows[7].__setitem__(2, "3"), r"row 8: frame number 3 does not increase"),
    ],
    ids=["truncated", "malformed", "nan", "time-backwards", "pressure-range", "frame-order"],
)
def test_a_bad_log_row_is_named_with_its_file_and_row(recording_copy, edit, message):
    rewrite_log(recording_copy, edit)
    with pytest.raises(RecordingError, match=r"pressures\.csv, " + message):
        session.load_recording(recording_copy, verify_checksums=False)


def test_frame_counts_that_disagree_with_the_log_are_named(recording_copy):
    rewrite_log(recording_copy, lambda rows: rows.pop())
    meta = json.loads((recording_copy / session.META_FILE).read_text())
    meta["n_samples"] = 11
    (recording_copy / session.META_FILE).write_text(json.dumps(meta))
    with pytest.raises(
        RecordingError, match=r"camera\.db3: 12 \w+ frames, but .*pressures\.csv has 11 rows"
    ):
        session.load_recording(recording_copy, verify_checksums=False)


def test_an_unknown_format_version_is_named(recording_copy):
    meta = json.loads((recording_copy / session.META_FILE).read_text())
    meta["format_version"] = 7
    (recording_copy / session.META_FILE).write_text(json.dumps(meta))
    with pytest.raises(RecordingError, match=r"recording\.json: unknown format version 7"):
        session.load_recording(recording_copy)


def test_a_changed_file_fails_its_checksum(recording_copy):
    rewrite_log(recording_copy, lambda rows: rows[2].__setitem__(3, "1.000001"))
    with pytest.raises(RecordingError, match=r"pressures\.csv: sha256 differs"):
        session.load_recording(recording_copy)


def test_a_replay_that_misses_logged_frames_fails(small_recording):
    rec = session.load_recording(small_recording)
    rec.log["frame_number"] = rec.log["frame_number"].copy()
    rec.log["frame_number"][4] = 99  # a logged frame that the camera file does not hold
    with pytest.raises(RecordingError, match=r"camera\.db3: playback delivered 11 of the 12"):
        session.extract_dataset(rec, session.noisy_measure(rec.calibration, 0))


def test_rows_of_maps_frame_numbers_to_log_rows(small_recording):
    rec = session.load_recording(small_recording)
    np.testing.assert_array_equal(rec.rows_of([12, 1, 5]), [11, 0, 4])
    with pytest.raises(KeyError):
        rec.rows_of([99])


def test_a_schedule_above_the_rigs_maximum_is_recorded_as_clamped(tmp_path):
    from pdmap.hardware.rig import SimulatedRig

    times = np.arange(3) * 0.25
    commands = np.full((3, 3), 1000.0)  # "max_pressure_kpa 1000" asked of a 120 kPa rig
    with pytest.warns(
        UserWarning, match="asks up to 1000 kPa; the rig clamps every command at 120"
    ):
        folder = session.record(
            lambda camera: SimulatedRig(record_to=camera), tmp_path / "s", times, commands, {}
        )
    rec = session.load_recording(folder)
    assert rec.meta["max_commanded_kpa"] == 120.0
    assert rec.log["p1_cmd_kpa"].max() == 120.0


def test_a_failed_start_leaves_nothing_and_the_retry_works(tmp_path):
    """The rig fails to start (no camera): nothing was recorded, so the folder goes, and
    the same command run again records."""
    times, commands = babbling.planar_babbling(3, 2.0, 100.0)

    def no_camera(_camera_file):
        raise RuntimeError("No device connected")

    with pytest.raises(RuntimeError, match="No device connected"):
        session.record(no_camera, tmp_path / "s", times, commands, {"name": "t"})
    assert not (tmp_path / "s").exists()
    session.record(lambda cam: SimulatedRig(record_to=cam), tmp_path / "s", times, commands, {})
    assert len(session.load_recording(tmp_path / "s")) == len(times)


def test_an_existing_session_is_refused_saying_what_it_holds(small_recording, tmp_path):
    times, commands = babbling.planar_babbling(3, 2.0, 100.0)
    with pytest.raises(FileExistsError, match=r"exists \(complete, 12 samples\); record under"):
        session.record(
            lambda cam: SimulatedRig(record_to=cam), small_recording, times, commands, {}
        )
    (tmp_path / "junk").mkdir()
    with pytest.raises(FileExistsError, match="not a readable pdmap recording"):
        session.record(
            lambda cam: SimulatedRig(record_to=cam), tmp_path / "junk", times, commands, {}
        )
    assert list((tmp_path / "junk").iterdir()) == []
