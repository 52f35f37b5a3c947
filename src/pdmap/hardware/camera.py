"""RealSense framesets from three sources: a live camera, a recording, a virtual camera.

Every source yields :class:`Frameset` (colour, depth aligned to colour,
intrinsics, depth scale, frame number, timestamp), so everything after the
camera is the same whichever produced the frames.

* :class:`LiveCamera`: a pyrealsense2 pipeline, colour + depth aligned to colour,
  optionally recording each frameset it returns (one per sample) to ``.db3``.
* :class:`VirtualCamera`: a pyrealsense2 ``software_device`` with a depth and a
  colour sensor, fed with rendered images and read back from frame queues;
  with ``record_to`` it writes a genuine RealSense recording.
* :func:`play_recording`: loss-free playback of a ``.db3`` (every frame, once,
  then stop): the playback is paused before any sensor starts and read
  frame by frame with ``set_real_time(False)``, so none is dropped.
"""

from __future__ import annotations

import math
import sqlite3
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

import numpy as np
from numpy.typing import NDArray

from pdmap import checks, optional

DEPTH_UNITS_M = 0.001


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the colour stream [px]."""

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            checks.integer(name, getattr(self, name), least=1)
        for name in ("fx", "fy"):
            checks.positive(name, getattr(self, name))  # a focal length of 0 has no image
        for name in ("ppx", "ppy"):
            if not math.isfinite(checks.number(name, getattr(self, name))):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")

    @classmethod
    def d435_color(cls) -> CameraIntrinsics:
        """D435-like colour intrinsics at 640x480 (fx ≈ 615 px)."""
        return cls(640, 480, 615.0, 615.0, 320.0, 240.0)

    def to_rs(self):
        rs = optional.require("pyrealsense2", "the RealSense camera")

        intr = rs.intrinsics()
        intr.width, intr.height = self.width, self.height
        intr.fx, intr.fy, intr.ppx, intr.ppy = self.fx, self.fy, self.ppx, self.ppy
        intr.model = rs.distortion.none
        intr.coeffs = [0.0] * 5
        return intr

    @classmethod
    def from_rs(cls, intr) -> CameraIntrinsics:
        return cls(intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy)


@dataclass
class Frameset:
    """One synchronised colour + depth capture, depth aligned to colour."""

    frame_number: int
    timestamp_ms: float
    color_bgr: NDArray[np.uint8]
    depth_raw: NDArray[np.uint16]
    intrinsics: CameraIntrinsics
    depth_scale_m: float = DEPTH_UNITS_M

    @property
    def depth_mm(self) -> NDArray[np.float64]:
        return self.depth_raw * (self.depth_scale_m * 1e3)


def _frameset(color, depth, intrinsics: CameraIntrinsics, depth_scale_m: float) -> Frameset:
    """Copy a pyrealsense2 colour and depth frame pair into a Frameset."""
    return Frameset(
        frame_number=int(color.get_frame_number()),
        timestamp_ms=float(color.get_timestamp()),
        color_bgr=np.asanyarray(color.as_video_frame().get_data()).copy(),
        depth_raw=np.asanyarray(depth.as_video_frame().get_data()).copy(),
        intrinsics=intrinsics,
        depth_scale_m=depth_scale_m,
    )


class VirtualCamera:
    """A pyrealsense2 software device fed with images; optionally records to ``.db3``."""

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        record_to: str | Path | None = None,
        serial: str = "pdmap-virtual",
    ) -> None:
        rs = optional.require("pyrealsense2", "the RealSense camera")
        self._rs = rs
        self.intrinsics = intrinsics
        self._device = rs.software_device()
        self._device.register_info(rs.camera_info.name, "pdmap virtual D435")
        self._device.register_info(rs.camera_info.serial_number, serial)
        self._depth = self._device.add_sensor("Depth")
        self._color = self._device.add_sensor("Color")
        self._depth_profile = self._depth.add_video_stream(
            self._stream(rs.stream.depth, 0, 2, rs.format.z16)
        )
        self._color_profile = self._color.add_video_stream(
            self._stream(rs.stream.color, 1, 3, rs.format.bgr8)
        )
        self._depth.add_read_only_option(rs.option.depth_units, DEPTH_UNITS_M)
        identity = rs.extrinsics()
        identity.rotation = [
            1,
            0,
            0,
            0,
            1,
            0,
            0,
            0,
            1,
        ]  # librealsense's default extrinsics are all zeros, not the identity
        identity.translation = [0, 0, 0]
        self._depth_profile.register_extrinsics_to(self._color_profile, identity)
        if record_to is not None:
            record_to = Path(record_to)
            if record_to.suffix != ".db3":
                raise ValueError(f"{record_to}: RealSense recordings must end in .db3")
            self._recorder = rs.recorder(str(record_to), self._device, True)
        else:
            self._recorder = None
        # one queue per sensor: each pushed frame is read back by its frame number
        self._queues = {
            "depth": rs.frame_queue(8, keep_frames=True),
            "color": rs.frame_queue(8, keep_frames=True),
        }
        self._depth.open(self._depth_profile)
        self._color.open(self._color_profile)
        self._depth.start(self._queues["depth"])
        self._color.start(self._queues["color"])
        self._frame_number = 0
        self._open = True

    def _stream(self, kind, uid: int, bpp: int, fmt):
        vs = self._rs.video_stream()
        vs.type, vs.index, vs.uid = kind, 0, uid
        vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = (
            self.intrinsics.width,
            self.intrinsics.height,
            30,
            bpp,
            fmt,
        )
        vs.intrinsics = self.intrinsics.to_rs()
        return vs

    def push(
        self, color_bgr: NDArray[np.uint8], depth_mm: NDArray[np.uint16], timestamp_ms: float
    ) -> Frameset:
        """Send one colour + depth pair through the device; returns what the syncer delivers."""
        rs = self._rs
        self._frame_number += 1
        for sensor, profile, pixels, bpp in (
            (self._depth, self._depth_profile, np.ascontiguousarray(depth_mm, np.uint16), 2),
            (self._color, self._color_profile, np.ascontiguousarray(color_bgr, np.uint8), 3),
        ):
            frame = rs.software_video_frame()
            frame.pixels = pixels
            frame.bpp, frame.stride = bpp, bpp * self.intrinsics.width
            frame.timestamp, frame.domain = timestamp_ms, rs.timestamp_domain.hardware_clock
            frame.frame_number = self._frame_number
            frame.profile = profile.as_video_stream_profile()
            if bpp == 2:
                frame.depth_units = DEPTH_UNITS_M
            sensor.on_video_frame(frame)
        got = {}
        for kind, queue in self._queues.items():
            frame = queue.wait_for_frame(5000)
            while frame.get_frame_number() != self._frame_number:
                frame = queue.wait_for_frame(5000)
            got[kind] = frame
        return _frameset(got["color"], got["depth"], self.intrinsics, DEPTH_UNITS_M)

    def close(self) -> None:
        """Stop the sensors and finish the recording file."""
        if not self._open:
            return
        self._open = False
        for sensor in (self._depth, self._color):
            sensor.stop()
            sensor.close()
        self._recorder = None  # the recorder writes its index when released

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


class LiveCamera:
    """A RealSense pipeline: colour bgr8 + depth z16, depth aligned to colour.

    Streams from the camera with ``serial`` (any camera if None), or from a
    ``.db3`` file as if it were live (``from_file``, played once at the
    recorded rate: frames the consumer is too slow for are dropped, as with a
    camera; use :func:`play_recording` to get every frame).

    ``record_to`` (a ``.db3``) keeps exactly the framesets :meth:`grab` returns,
    one colour + aligned depth pair each, written through a
    :class:`VirtualCamera`: the frame numbers ``grab`` returns are the file's.
    librealsense's own recorder (``enable_record_to_file``) keeps every frame the
    camera streams, about 8 pairs (12 MB) a sample at 30 fps for a babbling
    sample every 0.25 s, none of which a logged sample could be matched to.
    Depth is stored in millimetres (the D400 cameras' own unit; a camera with
    finer depth units is rounded to 1 mm).
    """

    def __init__(
        self,
        serial: str | None = None,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        record_to: str | Path | None = None,
        from_file: str | Path | None = None,
        api: Any = None,
    ) -> None:
        # ``api``: a stand-in for the pyrealsense2 module, for tests
        rs = api or optional.require("pyrealsense2", "the RealSense camera")

        config = rs.config()
        if from_file is not None:
            if not Path(from_file).is_file():
                raise FileNotFoundError(f"{from_file}: RealSense recording not found")
            config.enable_device_from_file(str(from_file), repeat_playback=False)
        elif serial:
            config.enable_device(serial)
        config.enable_stream(rs.stream.color, width, height, rs.format.bgr8, fps)
        config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        if record_to is not None and Path(record_to).suffix != ".db3":
            raise ValueError(f"{record_to}: RealSense recordings must end in .db3")
        self._pipeline = rs.pipeline()
        profile = self._pipeline.start(config)
        self._open = True
        self._recorder: VirtualCamera | None = None
        try:
            self.depth_scale_m = profile.get_device().first_depth_sensor().get_depth_scale()
            color = profile.get_stream(rs.stream.color).as_video_stream_profile()
            self.intrinsics = CameraIntrinsics.from_rs(color.get_intrinsics())
            self._align = rs.align(rs.stream.color)
            if record_to is not None:
                self._recorder = VirtualCamera(self.intrinsics, record_to, "pdmap-lab-recording")
        except BaseException:
            self.close()
            raise

    def grab(self, timeout_ms: int = 5000) -> Frameset:
        """The next colour + aligned depth pair; recorded first when ``record_to`` was given."""
        frames = self._align.process(self._pipeline.wait_for_frames(timeout_ms))
        got = _frameset(
            frames.get_color_frame(), frames.get_depth_frame(), self.intrinsics, self.depth_scale_m
        )
        if self._recorder is None:
            return got
        if got.depth_scale_m == DEPTH_UNITS_M:
            depth_mm = got.depth_raw
        else:
            depth_mm = np.clip(np.rint(got.depth_mm), 0, np.iinfo(np.uint16).max).astype(np.uint16)
        return self._recorder.push(got.color_bgr, depth_mm, got.timestamp_ms)

    def close(self) -> None:
        """Stop streaming and finish the recording; safe to call twice."""
        if not self._open:
            return
        self._open = False
        try:
            if self._recorder is not None:
                self._recorder.close()
        finally:
            self._pipeline.stop()


def recorded_frame_counts(path: str | Path) -> dict[str, int]:
    """Frames per stream in a ``.db3`` recording (rosbag2 sqlite), read without pyrealsense2."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: RealSense recording not found")
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        try:
            rows = db.execute(
                "SELECT t.name, COUNT(*) FROM messages m JOIN topics t ON m.topic_id = t.id "
                "WHERE t.name LIKE '%/image/data%' GROUP BY t.name"
            ).fetchall()
        except sqlite3.DatabaseError as error:
            raise ValueError(f"{path}: not a readable RealSense recording ({error})") from error
    return {("depth" if "Depth" in name else "color"): count for name, count in rows}


def play_recording(path: str | Path, timeout_s: float = 20.0) -> Iterator[Frameset]:
    """Every colour + depth pair of a ``.db3`` recording, in order, once; then stops.

    Loss-free: sensors are opened on the playback device directly, into large
    frame queues, with playback paused before the first starts and resumed
    after all have, and ``real_time`` off; pairs are matched by frame number.
    """
    rs = optional.require("pyrealsense2", "RealSense playback")
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: RealSense recording not found")
    device = rs.context().load_device(str(path))
    playback = device.as_playback()
    playback.set_real_time(False)
    sensors = list(device.query_sensors())
    queues = {}
    # paused before the first sensor starts: pausing only after it (a common
    # recipe) lost the first frame of the other stream in 4 of 32 playbacks under load
    playback.pause()
    for sensor in sensors:
        kind = "depth" if sensor.is_depth_sensor() else "color"
        queues[kind] = rs.frame_queue(4096, keep_frames=True)
        sensor.open(sensor.get_stream_profiles())
        sensor.start(queues[kind])
    playback.resume()
    color_profile = next(
        p for s in sensors for p in s.get_stream_profiles() if p.stream_type() == rs.stream.color
    )
    intrinsics = CameraIntrinsics.from_rs(color_profile.as_video_stream_profile().get_intrinsics())
    depth_scale = (
        next(s for s in sensors if s.is_depth_sensor()).as_depth_sensor().get_depth_scale()
    )
    pending: dict[str, dict[int, object]] = {"color": {}, "depth": {}}
    deadline = time.monotonic() + timeout_s
    try:
        while True:
            stopped = playback.current_status() == rs.playback_status.stopped
            drained = True
            for kind, queue in queues.items():
                ok, frame = queue.try_wait_for_frame(5)
                while ok:
                    drained = False
                    pending[kind][frame.get_frame_number()] = frame
                    ok, frame = queue.try_wait_for_frame(0)
            for number in sorted(set(pending["color"]) & set(pending["depth"])):
                color, depth = pending["color"].pop(number), pending["depth"].pop(number)
                yield _frameset(color, depth, intrinsics, float(depth_scale))
            if stopped and drained:
                break
            if not drained:
                deadline = time.monotonic() + timeout_s
            elif time.monotonic() > deadline:
                raise TimeoutError(f"{path}: no frame for {timeout_s} s before the end of playback")
    finally:
        for sensor in sensors:
            sensor.stop()
            sensor.close()
