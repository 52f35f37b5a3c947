"""RealSense recordings: a virtual camera records a real .db3 that plays back loss-free."""

import numpy as np
import pytest

from pdmap import vision
from pdmap.hardware.camera import (
    CameraIntrinsics,
    LiveCamera,
    VirtualCamera,
    play_recording,
    recorded_frame_counts,
)

INTRINSICS = CameraIntrinsics(320, 240, 300.0, 301.0, 161.0, 119.0)


def images(k):
    color = np.zeros((240, 320, 3), np.uint8)
    color[20 + k : 60 + k, 30:90] = (10 * k % 256, 200, 30)
    depth = np.full((240, 320), 900, np.uint16)
    depth[20 + k : 60 + k, 30:90] = 500 + k
    return color, depth


def test_record_then_play_back_every_frame_exactly_once(tmp_path):
    path = tmp_path / "camera.db3"
    with VirtualCamera(INTRINSICS, record_to=path) as camera:
        live = [camera.push(*images(k), timestamp_ms=100.0 * k) for k in range(25)]
    assert [f.frame_number for f in live] == list(range(1, 26))
    assert recorded_frame_counts(path) == {"color": 25, "depth": 25}
    played = list(play_recording(path))  # the iterator ends at the end of the file
    assert [f.frame_number for f in played] == list(range(1, 26))
    for k, frames in enumerate(played):
        color, depth = images(k)
        np.testing.assert_array_equal(frames.color_bgr, color)  # lossless
        np.testing.assert_array_equal(frames.depth_raw, depth)
        assert frames.timestamp_ms == pytest.approx(100.0 * k)
    assert played[0].intrinsics == INTRINSICS
    assert played[0].depth_scale_m == pytest.approx(0.001)
    assert played[3].depth_mm[30, 40] == pytest.approx(503.0)


def test_playback_is_the_same_every_time(tmp_path):
    path = tmp_path / "camera.db3"
    with VirtualCamera(INTRINSICS, record_to=path) as camera:
        for k in range(10):
            camera.push(*images(k), timestamp_ms=10.0 * k)
    runs = [[int(f.color_bgr.sum()) for f in play_recording(path)] for _ in range(3)]
    assert runs[0] == runs[1] == runs[2]
    assert len(runs[0]) == 10


def test_recordings_must_be_db3_and_missing_files_are_named(tmp_path):
    with pytest.raises(ValueError, match=r"\.db3"):
        VirtualCamera(INTRINSICS, record_to=tmp_path / "camera.bag")
    with pytest.raises(FileNotFoundError, match=r"missing\.db3"):
        list(play_recording(tmp_path / "missing.db3"))
    with pytest.raises(FileNotFoundError, match=r"missing\.db3"):
        recorded_frame_counts(tmp_path / "missing.db3")


def test_the_live_camera_pipeline_aligns_depth_to_colour(small_recording):
    # a recording streamed through rs.pipeline, exactly as the lab rig streams its camera
    camera = LiveCamera(from_file=small_recording / "camera.db3")
    try:
        frames = [camera.grab(timeout_ms=5000) for _ in range(3)]
    finally:
        camera.close()
    assert camera.intrinsics == CameraIntrinsics.d435_color()
    assert camera.depth_scale_m == pytest.approx(0.001)
    for f in frames:
        assert f.color_bgr.shape == (480, 640, 3)
        assert f.depth_raw.shape == (480, 640)
        body = vision.body_mask(f.color_bgr)
        # aligned: the robot's depth (500 mm) lies under its colour pixels
        assert np.median(f.depth_mm[body]) == pytest.approx(500.0, abs=1.0)
        assert np.median(f.depth_mm[~body]) == pytest.approx(900.0, abs=1.0)
    assert [f.frame_number for f in frames] == sorted(f.frame_number for f in frames)


def test_a_live_recording_keeps_one_pair_per_grab_however_many_the_camera_streams(tmp_path):
    """A pipeline streams a 60-frame file at 30 fps while we grab three framesets:
    librealsense's own recorder would keep every streamed frame (the pipeline drops
    the ones we are too slow for); pdmap's keeps the three grabbed, under the frame
    numbers grab returned, so that a session log matches its camera file."""
    streamed = tmp_path / "streamed.db3"
    with VirtualCamera(INTRINSICS, record_to=streamed) as source:
        for k in range(60):
            source.push(*images(k % 40), timestamp_ms=33.3 * k)
    path = tmp_path / "camera.db3"
    camera = LiveCamera(from_file=streamed, width=320, height=240, record_to=path)
    try:
        grabbed = [camera.grab(timeout_ms=5000) for _ in range(3)]
    finally:
        camera.close()
    camera.close()  # twice is harmless
    assert recorded_frame_counts(streamed) == {"color": 60, "depth": 60}
    assert recorded_frame_counts(path) == {"color": 3, "depth": 3}
    played = list(play_recording(path))
    assert [f.frame_number for f in played] == [f.frame_number for f in grabbed] == [1, 2, 3]
    for live, replay in zip(grabbed, played, strict=True):
        np.testing.assert_array_equal(replay.color_bgr, live.color_bgr)
        np.testing.assert_array_equal(replay.depth_raw, live.depth_raw)
        assert replay.timestamp_ms == pytest.approx(live.timestamp_ms)
        assert replay.intrinsics == live.intrinsics


def test_a_live_recording_must_be_a_db3(small_recording, tmp_path):
    with pytest.raises(ValueError, match=r"\.db3"):
        LiveCamera(from_file=small_recording / "camera.db3", record_to=tmp_path / "camera.bag")
