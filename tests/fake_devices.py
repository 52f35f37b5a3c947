"""Fakes of the Phidget22 and RealSense APIs, for testing the lab rig without hardware.

They keep the real method names and raise the real ``PhidgetException`` with
the real error codes, and record every call so tests can check the order.
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
from Phidget22.ErrorCode import ErrorCode
from Phidget22.ErrorEventCode import ErrorEventCode
from Phidget22.PhidgetException import PhidgetException

from pdmap.hardware.camera import CameraIntrinsics, Frameset


class Board:
    """What is plugged in: which serial numbers exist and whether they support failsafe."""

    def __init__(self, serials=(527000,), failsafe=True, actual_volts=2.5):
        self.serials, self.failsafe, self.actual_volts = set(serials), failsafe, actual_volts
        self.calls: list[tuple] = []  # (serial, channel, method, args)
        self.channels: list[FakeChannel] = []


class FakeChannel:
    """Common Phidget channel behaviour (Phidget22.Phidget.Phidget)."""

    board: Board

    def __init__(self):
        self.serial, self.channel, self.hub_port = -1, -1, -1
        self.attached = self.is_open = False
        self.detach_handler = self.error_handler = None
        self.board.channels.append(self)

    def _log(self, method, *args):
        self.board.calls.append((self.serial, self.channel, method, args))

    def _require_attached(self):
        if not self.attached:
            raise PhidgetException(ErrorCode.EPHIDGET_NOTATTACHED)

    def setDeviceSerialNumber(self, serial):
        self.serial = serial

    def setHubPort(self, port):
        self.hub_port = port

    def setChannel(self, channel):
        self.channel = channel

    def getDeviceSerialNumber(self):
        return self.serial

    def getChannel(self):
        return self.channel

    def setOnDetachHandler(self, handler):
        self.detach_handler = handler

    def setOnErrorHandler(self, handler):
        self.error_handler = handler

    def openWaitForAttachment(self, timeout_ms):
        self._log("openWaitForAttachment", timeout_ms)
        if self.serial not in self.board.serials:
            raise PhidgetException(ErrorCode.EPHIDGET_TIMEOUT)
        self.attached = self.is_open = True

    def close(self):
        self._log("close")
        self.attached = self.is_open = False

    def trip_failsafe(self):
        """What the library does when the failsafe timer expires: 0 V and an error event."""
        self.voltage = 0.0
        if self.error_handler:
            self.error_handler(self, ErrorEventCode.EEPHIDGET_FAILSAFE, "Failsafe Triggered")

    def unplug(self):
        """Simulate a USB detach: the library calls the detach handler."""
        self.attached = False
        if self.detach_handler:
            self.detach_handler(self)


class FakeVoltageOutput(FakeChannel):
    def __init__(self):
        super().__init__()
        self.voltage, self.enabled, self.failsafe_ms = 0.0, False, None

    def setVoltage(self, volts):
        self._require_attached()
        if not -10.0 <= volts <= 10.0:
            raise PhidgetException(ErrorCode.EPHIDGET_INVALIDARG)
        self._log("setVoltage", volts)
        self.voltage = volts

    def getVoltage(self):
        self._require_attached()
        return self.voltage

    def setEnabled(self, enabled):
        self._require_attached()
        self._log("setEnabled", enabled)
        self.enabled = enabled

    def getMinFailsafeTime(self):
        self._require_attached()
        if not self.board.failsafe:
            raise PhidgetException(ErrorCode.EPHIDGET_UNSUPPORTED)
        return 500

    def getMaxFailsafeTime(self):
        self._require_attached()
        if not self.board.failsafe:
            raise PhidgetException(ErrorCode.EPHIDGET_UNSUPPORTED)
        return 30000

    def enableFailsafe(self, ms):
        self._require_attached()
        if not self.board.failsafe:
            raise PhidgetException(ErrorCode.EPHIDGET_UNSUPPORTED)
        self._log("enableFailsafe", ms)
        self.failsafe_ms = ms

    def resetFailsafe(self):
        self._require_attached()
        self._log("resetFailsafe")


class FakeVoltageInput(FakeChannel):
    def getVoltage(self):
        self._require_attached()
        return self.board.actual_volts


def phidget_api(board: Board) -> tuple:
    """The (VoltageOutput, VoltageInput, PhidgetException, ErrorCode) tuple ValveBank takes."""
    out = type("VoltageOutput", (FakeVoltageOutput,), {"board": board})
    inp = type("VoltageInput", (FakeVoltageInput,), {"board": board})
    return out, inp, PhidgetException, ErrorCode


class FakeCamera:
    """Stands in for LiveCamera: grab() returns framesets with the real attributes."""

    def __init__(self):
        self.intrinsics = CameraIntrinsics.d435_color()
        self.frame_number = 0
        self.closed = False

    def grab(self, timeout_ms=5000):  # noqa: ARG002 (the real signature)
        self.frame_number += 1
        k = self.intrinsics
        return Frameset(
            self.frame_number,
            33.3 * self.frame_number,
            np.zeros((k.height, k.width, 3), np.uint8),
            np.zeros((k.height, k.width), np.uint16),
            k,
        )

    def close(self):
        self.closed = True


class RenderingCamera(FakeCamera):
    """A camera that films a simulated segment at the pressures the fake valves hold.

    The lab rig's whole path without hardware: the voltages the valve bank set on
    the board's outputs become pressures (VPPE: p = V / 10 V · full scale), the
    segment settles at its steady state, and the frame is rendered as the
    simulated rig renders it, so vision measures it.
    """

    def __init__(self, board, segment, full_scale_kpa=200.0):
        super().__init__()
        from pdmap.hardware import render

        self.board, self.segment, self.full_scale_kpa = board, segment, full_scale_kpa
        self.scene = render.Scene()
        self.intrinsics = self.scene.intrinsics

    def grab(self, timeout_ms=5000):  # noqa: ARG002 (the real signature)
        from pdmap.hardware import render
        from pdmap.physics import kinematics

        outputs = [ch for ch in self.board.channels if hasattr(ch, "enabled")][:3]
        pressures = [ch.voltage / 10.0 * self.full_scale_kpa for ch in outputs]
        lam, kx, ky = self.segment.equilibrium(pressures)
        backbone = kinematics.backbone(lam, np.hypot(kx, ky), np.arctan2(ky, kx), n_points=80)
        color, depth = render.render(self.scene, backbone)
        self.frame_number += 1
        return Frameset(self.frame_number, 33.3 * self.frame_number, color, depth, self.intrinsics)


class StreamingRealSense:
    """Stands in for the pyrealsense2 module that :class:`LiveCamera` drives: a camera that
    streams ``fps`` framesets a second on the wall clock, whether anyone reads them or not.

    ``wait_for_frames`` returns the newest frameset (the ones a slow reader missed are
    dropped, as a pipeline drops them), and ``streamed`` counts every frame the camera
    produced: what librealsense's own recorder (``config.enable_record_to_file``) would
    have written to the file. ``images(k)`` gives frame k's colour (bgr8) and depth (z16).
    """

    class stream:
        color, depth = "color", "depth"

    class format:
        bgr8, z16 = "bgr8", "z16"

    def __init__(self, images, intrinsics: CameraIntrinsics, fps: float = 30.0):
        self.images, self.intrinsics, self.fps = images, intrinsics, fps
        self.streamed = 0
        self.recorded_to: str | None = None

    def config(self):
        return _Config(self)

    def pipeline(self):
        return _Pipeline(self)

    def align(self, _to):
        return SimpleNamespace(process=lambda frames: frames)


class _Config:
    def __init__(self, api):
        self.api = api

    def enable_device(self, _serial):
        pass

    def enable_stream(self, *_args):
        pass

    def enable_record_to_file(self, path):
        self.api.recorded_to = str(path)


class _Frame:
    def __init__(self, number, timestamp_ms, data):
        self.number, self.timestamp_ms, self.data = number, timestamp_ms, data

    def get_frame_number(self):
        return self.number

    def get_timestamp(self):
        return self.timestamp_ms

    def as_video_frame(self):
        return self

    def get_data(self):
        return self.data


class _Pipeline:
    def __init__(self, api):
        self.api = api

    def start(self, _config):
        self.t0 = time.monotonic()
        self.last = 0
        k = self.api.intrinsics
        intrinsics = SimpleNamespace(
            width=k.width, height=k.height, fx=k.fx, fy=k.fy, ppx=k.ppx, ppy=k.ppy
        )
        stream = SimpleNamespace(
            as_video_stream_profile=lambda: SimpleNamespace(get_intrinsics=lambda: intrinsics)
        )
        sensor = SimpleNamespace(get_depth_scale=lambda: 0.001)
        device = SimpleNamespace(first_depth_sensor=lambda: sensor)
        return SimpleNamespace(get_device=lambda: device, get_stream=lambda _kind: stream)

    def wait_for_frames(self, _timeout_ms):
        """The newest frame, after waiting for the next one if it has not come yet."""
        while (number := int((time.monotonic() - self.t0) * self.api.fps) + 1) <= self.last:
            time.sleep(0.2 / self.api.fps)
        self.api.streamed = number
        self.last = number
        color, depth = self.api.images(number)
        stamp = 1e3 * number / self.api.fps
        color_frame, depth_frame = _Frame(number, stamp, color), _Frame(number, stamp, depth)
        return SimpleNamespace(
            get_color_frame=lambda: color_frame, get_depth_frame=lambda: depth_frame
        )

    def stop(self):
        pass
