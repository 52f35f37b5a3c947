"""The Rerun log is read back with rerun.chunk.RrdReader: counts and values, not hashes."""

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

from pdmap.drawing.rerun_log import SessionLog


def read(path):
    rows, tables = {}, {}
    for chunk in RrdReader(str(path)).store().stream().to_chunks():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
        table = pa.Table.from_batches([chunk.to_record_batch()])
        if "frame" in table.column_names:
            tables.setdefault(chunk.entity_path, []).append(table)
    return rows, {k: pa.concat_tables(v) for k, v in tables.items()}


def test_logged_samples_read_back(tmp_path):
    path = tmp_path / "s.rrd"
    log = SessionLog(path, recording_id="test-run", provenance={"rig": "simulated"})
    for k in range(6):
        image = np.full((48, 64, 3), 10 * k, np.uint8)
        log.log_sample(
            k + 1,
            0.25 * k,
            image,
            [k, 2.0 * k, 2.0 * k],
            120.0 + k,
            1e-3 * k,
            arc_px=np.array([[32.0, 5.0], [30.0, 40.0]]),
        )
    log.close()
    reader = RrdReader(str(path))
    assert reader.recordings()[0].recording_id == "test-run"
    assert len(reader.blueprints()) == 1
    rows, tables = read(path)
    assert rows["/camera/image"] == 6
    assert rows["/camera/arc"] == 6
    assert rows["/robot/backbone"] == 6
    lam = tables["/q/lambda_mm"].sort_by("frame")
    assert lam.column("frame").to_pylist() == [1, 2, 3, 4, 5, 6]
    assert [v[0] for v in lam.column("Scalars:scalars").to_pylist()] == [
        120,
        121,
        122,
        123,
        124,
        125,
    ]
    kappa = tables["/q/kappa_per_m"].sort_by("frame").column("Scalars:scalars").to_pylist()
    np.testing.assert_allclose([v[0] for v in kappa], np.arange(6))  # logged in 1/m
    pressure = tables["/pressure"].sort_by("frame").column("Scalars:scalars").to_pylist()
    assert pressure[3] == [3.0, 6.0, 6.0]


def test_a_log_left_unfinished_leaves_no_temporary_and_keeps_the_previous_file(tmp_path):
    path = tmp_path / "s.rrd"
    path.write_bytes(b"the previous log")
    try:
        with SessionLog(path, recording_id="interrupted") as log:
            log.log_sample(1, 0.0, np.zeros((8, 8, 3), np.uint8), [0, 0, 0], 120.0, 0.0)
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        pass
    assert path.read_bytes() == b"the previous log"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.rrd"]
    forgotten = SessionLog(tmp_path / "t.rrd", recording_id="forgotten")
    del forgotten  # never closed: collected, and its temporary with it
    import gc

    gc.collect()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.rrd"]


def test_logged_frames_are_jpegs_that_decode_to_the_frame(tmp_path):
    import cv2

    path = tmp_path / "s.rrd"
    log = SessionLog(path, recording_id="test-run", provenance={})
    frame = np.zeros((48, 64, 3), np.uint8)
    frame[:, 32:] = (40, 120, 240)  # BGR orange on the right half
    log.log_sample(1, 0.0, frame, [0.0, 0.0, 0.0], np.nan, np.nan)
    log.close()
    _, tables = read(path)
    image = tables["/camera/image"]
    blob = next(c for c in image.column_names if c.endswith(":blob"))
    media = next(c for c in image.column_names if c.endswith(":media_type"))
    assert image.column(media).to_pylist()[0] == ["image/jpeg"]
    encoded = np.frombuffer(bytes(image.column(blob).to_pylist()[0][0]), np.uint8)
    decoded = cv2.imdecode(encoded, cv2.IMREAD_COLOR)
    assert decoded.shape == frame.shape
    assert (
        np.abs(decoded.astype(int) - frame).mean() < 3
    )  # JPEG at quality 85, channels not swapped


def test_a_live_view_shows_every_recorded_sample_as_it_comes(tmp_path):
    """A session recorded on the simulated rig with a live view; the view's stream is
    saved to a file here (a viewer in the lab) and read back: one camera frame, one
    measured arc and one backbone per sample, the pressures the valves reported."""
    import rerun as rr

    from pdmap.acquisition import babbling, session
    from pdmap.drawing.rerun_log import LiveView
    from pdmap.hardware.rig import SimulatedRig
    from pdmap.vision import Calibration

    path = tmp_path / "live.rrd"
    stream = rr.RecordingStream("pdmap", recording_id="live-test")
    stream.save(path)
    view = LiveView(Calibration(base_px=(320.0, 60.0)), "live-test", stream=stream)
    times, commands = babbling.planar_babbling(5, 2.0, 80.0)
    session.record(
        lambda camera: SimulatedRig(record_to=camera),
        tmp_path / "s",
        times,
        commands,
        {"name": "live"},
        on_sample=view.on_sample,
    )
    view.close()
    rows, tables = read(path)
    assert rows["/camera/image"] == rows["/robot/backbone"] == rows["/camera/arc"] == 5
    logged = tables["/pressure"].sort_by("frame").column("Scalars:scalars").to_pylist()
    recorded = session.load_recording(tmp_path / "s").log
    np.testing.assert_allclose([p[0] for p in logged], recorded["p1_actual_kpa"], atol=1e-6)


def test_a_live_view_refuses_an_address_it_cannot_use():
    import pytest

    from pdmap.drawing.rerun_log import LiveView
    from pdmap.vision import Calibration

    with pytest.raises(ValueError, match="'spawn' or a viewer's address"):
        LiveView(Calibration(base_px=(320.0, 60.0)), "x", where="localhost:9876")
