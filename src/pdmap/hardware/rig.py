"""The rig: applies pressures and returns camera framesets. Two of them, one interface.

A rig is a context manager that vents every chamber on every exit path
(normal end, exception, KeyboardInterrupt)::

    with SimulatedRig(record_to=folder / "camera.db3") as rig:
        rig.command([60, 20, 20]); rig.advance(0.25); capture = rig.capture()

* :class:`SimulatedRig`: the simulated segment behind the valve model,
  seen by a virtual RealSense (a pyrealsense2 software device).
* :class:`LabRig`: Festo VPPE valves on Phidget22 outputs and a live RealSense.
"""

from __future__ import annotations

import atexit
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.hardware import render
from pdmap.hardware.camera import Frameset, LiveCamera, VirtualCamera
from pdmap.hardware.valves import (
    FAILSAFE_RANGE_MS,
    Channel,
    ValveBank,
    clamp_pressure,
    full_scale_kpa,
)
from pdmap.physics import kinematics
from pdmap.physics.dynamics import Dynamics, SegmentSimulation
from pdmap.physics.robot import SimulatedSegment
from pdmap.vision import Calibration, Segmentation


@dataclass
class Capture:
    """What one sample of a rig gives: frames, and pressures measured at the valves."""

    frames: Frameset
    actual_kpa: NDArray[np.float64] | None
    truth: dict[str, float] | None = None  # simulator only: the true λ, κ


class Rig:
    """Common behaviour: clamped commands and venting on every exit path."""

    max_pressure_kpa: float
    calibration: Calibration
    #: True where frames come without sensor noise (rendered): measurers then add seeded noise.
    noise_free_frames: bool = False

    def command(self, pressures_kpa: ArrayLike) -> NDArray[np.float64]:
        raise NotImplementedError

    def advance(self, dt_s: float) -> None:
        raise NotImplementedError

    def capture(self) -> Capture:
        raise NotImplementedError

    def vent(self) -> None:
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """Provenance of the rig for recording.json."""
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.vent()


class SimulatedRig(Rig):
    """The simulated segment, driven through the valve model and filmed by a virtual D435."""

    noise_free_frames = True

    def __init__(
        self,
        segment: SimulatedSegment | None = None,
        dynamics: Dynamics | None = None,
        scene: render.Scene | None = None,
        record_to: str | Path | None = None,
        substep_s: float = 0.05,
    ) -> None:
        self.segment = segment or SimulatedSegment()
        self.dynamics = dynamics or Dynamics()
        self.scene = scene or render.Scene()
        self.max_pressure_kpa = self.segment.params.max_pressure_kpa
        self.calibration = Calibration(base_px=self.scene.base_pixel)
        self.substep_s = substep_s
        self._sim = SegmentSimulation(self.segment, self.dynamics)
        self._command = np.zeros(3)
        self._p_valve, _, self._q = self._sim.step(self._command, substep_s)
        self._time_s = 0.0
        self._camera = VirtualCamera(self.scene.intrinsics, record_to=record_to)
        self._vented = False

    def command(self, pressures_kpa: ArrayLike) -> NDArray[np.float64]:
        self._command = clamp_pressure(pressures_kpa, self.max_pressure_kpa)
        return self._command.copy()

    def advance(self, dt_s: float) -> None:
        steps = max(1, round(dt_s / self.substep_s))
        for _ in range(steps):
            self._p_valve, _, self._q = self._sim.step(self._command, dt_s / steps)
        self._time_s += dt_s

    def capture(self) -> Capture:
        lam, kx, ky = self._q
        backbone = kinematics.backbone(lam, np.hypot(kx, ky), np.arctan2(ky, kx), n_points=80)
        color, depth = render.render(self.scene, backbone)
        frames = self._camera.push(color, depth, timestamp_ms=1e3 * self._time_s)
        length, kappa = kinematics.planar_state(self._q)
        truth = {"lambda_mm": float(length), "kappa_per_mm": float(kappa)}
        return Capture(frames, self._p_valve.copy(), truth)

    def vent(self) -> None:
        if self._vented:
            return
        self._vented = True
        self._command = np.zeros(3)
        self._camera.close()

    def describe(self) -> dict[str, Any]:
        f = self.segment.fabrication
        return {
            "kind": "simulated",
            "segment": asdict(self.segment.params),
            "fabrication": {k: np.asarray(v).tolist() for k, v in asdict(f).items()},
            "dynamics": asdict(self.dynamics),
            "scene": {**asdict(self.scene), "intrinsics": asdict(self.scene.intrinsics)},
            "substep_s": self.substep_s,
            "valve_full_scale_kpa": 200.0,  # the simulated valves are the 2-bar VPPE
            "calibration": asdict(self.calibration),
        }


# -- the lab ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class LabConfig:
    """What the lab rig needs to know, read from a JSON file by :func:`load_lab_config`."""

    valve_part_number: str
    outputs: tuple[Channel, ...]
    max_pressure_kpa: float
    calibration: Calibration
    inputs: tuple[Channel, ...] = ()
    input_gain: float = 1.0  # valve volts per volt read on the inputs (2.0 behind a 2:1 divider)
    camera_serial: str | None = None
    failsafe_ms: int = 1000
    full_scale_kpa: float = field(init=False)

    def __post_init__(self) -> None:
        """The checks of the configuration file, for a configuration built in code too."""
        object.__setattr__(self, "full_scale_kpa", full_scale_kpa(self.valve_part_number))
        checks.positive("max_pressure_kpa", self.max_pressure_kpa)
        if self.max_pressure_kpa > self.full_scale_kpa:
            raise ValueError(
                f"max_pressure_kpa = {self.max_pressure_kpa} exceeds the "
                f"{self.valve_part_number}'s full scale of {self.full_scale_kpa} kPa"
            )
        low, high = FAILSAFE_RANGE_MS
        if not low <= checks.integer("failsafe_ms", self.failsafe_ms, least=None) <= high:
            raise ValueError(f"failsafe_ms must lie in {low}-{high} ms, got {self.failsafe_ms}")
        checks.positive("input_gain", self.input_gain)
        if len(self.outputs) != 3 or len(self.inputs) not in (0, 3):
            raise ValueError(
                f"need 3 output channels and 3 or no input channels, got "
                f"{len(self.outputs)} and {len(self.inputs)}"
            )


#: Every key the lab configuration may hold, by section ("" is the top level).
LAB_CONFIG_KEYS = {
    "": {"valves", "robot", "camera", "calibration", "vision", "failsafe_ms"},
    "valves": {"part_number", "outputs", "inputs", "input_gain"},
    "valves.outputs[]": {"serial", "channel", "hub_port"},
    "valves.inputs[]": {"serial", "channel", "hub_port"},
    "robot": {"max_pressure_kpa"},
    "camera": {"serial"},
    "calibration": {
        "base_px",
        "tangent",
        "normal",
        "mm_per_px",
        "lambda_range_mm",
        "max_abs_kappa_per_mm",
    },
    "vision": {
        "body_red_minus_blue",
        "body_red_min",
        "marker_green_margin",
        "marker_green_min",
        "body_channels",
        "marker_channels",
    },
}


def load_lab_config(path: str | Path) -> LabConfig:
    """Read and validate a lab configuration; every error names the file and the key.

    Example::

        {"valves": {"part_number": "VPPE-3-1-1/8-2-010-E1",
                    "outputs": [{"serial": 527000, "channel": 0}, ... three ...],
                    "inputs":  [{"serial": 527100, "channel": 0}, ...]},
         "robot": {"max_pressure_kpa": 120},
         "camera": {"serial": "843112070000"},
         "calibration": {"base_px": [320, 60], "tangent": [0, 1], "normal": [-1, 0]},
         "vision": {"marker_green_margin": 60},
         "failsafe_ms": 1000}

    Unknown or misplaced keys are rejected with the closest known key
    (:data:`LAB_CONFIG_KEYS`); numbers are checked for type and range: serials,
    channels and hub ports are integers, no channel is used twice, the
    failsafe time lies within the board's limits, calibration values are finite.
    """
    import difflib

    path = Path(path)

    def fail(key: str, problem: str) -> ValueError:
        return ValueError(f"{path}: {key}: {problem}")

    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: lab configuration not found") from None
    except json.JSONDecodeError as error:
        raise fail("(file)", f"not valid JSON ({error})") from error

    everywhere = {key: section for section, keys in LAB_CONFIG_KEYS.items() for key in keys}

    def check_keys(mapping: Any, section: str, where: str) -> dict:
        if not isinstance(mapping, dict):
            raise fail(
                where.rstrip(".") or "(file)",
                f"must be an object with keys {sorted(LAB_CONFIG_KEYS[section])}",
            )
        allowed = LAB_CONFIG_KEYS[section]
        for key in mapping:
            if key in allowed:
                continue
            hint = difflib.get_close_matches(key, sorted(allowed), n=1)
            if hint:
                raise fail(f"{where}{key}", f"unknown key; did you mean {where}{hint[0]!r}?")
            if key in everywhere:
                home = everywhere[key].replace("[]", "[i]")
                raise fail(
                    f"{where}{key}",
                    f"misplaced: this key belongs under {home or 'the top level'!r}",
                )
            raise fail(f"{where}{key}", f"unknown key; allowed here: {sorted(allowed)}")
        return mapping

    def get(mapping: dict, key: str, where: str) -> Any:
        if key not in mapping:
            raise fail(f"{where}{key}", "missing")
        return mapping[key]

    def integer(value: Any, key: str, low: int, high: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail(key, f"must be an integer, got {value!r}")
        if value < low or (high is not None and value > high):
            raise fail(
                key, f"must lie in {low} .. {high if high is not None else '∞'}, got {value}"
            )
        return value

    def number(value: Any, key: str, positive: bool = True) -> float:
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise fail(key, f"must be a finite number, got {value!r}")
        if positive and value <= 0:
            raise fail(key, f"must be positive, got {value}")
        return float(value)

    def vector(value: Any, key: str, size: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != size:
            raise fail(key, f"must be a list of {size} numbers, got {value!r}")
        return tuple(number(v, f"{key}[{i}]", positive=False) for i, v in enumerate(value))

    def channels(items: Any, where: str) -> tuple[Channel, ...]:
        if not isinstance(items, list):
            raise fail(where, "must be a list of channels")
        out = []
        for i, item in enumerate(items):
            here = f"{where}[{i}]."
            check_keys(item, f"{where}[]", here)
            out.append(
                Channel(
                    integer(get(item, "serial", here), f"{here}serial", 0),
                    integer(get(item, "channel", here), f"{here}channel", 0, 63),
                    integer(item.get("hub_port", -1), f"{here}hub_port", -1, 63),
                )
            )
        return tuple(out)

    check_keys(raw, "", "")
    valves = check_keys(get(raw, "valves", ""), "valves", "valves.")
    outputs = channels(get(valves, "outputs", "valves."), "valves.outputs")
    if len(outputs) != 3:
        raise fail("valves.outputs", f"need 3 channels (one per chamber), got {len(outputs)}")
    inputs = channels(valves.get("inputs", []), "valves.inputs")
    if inputs and len(inputs) != 3:
        raise fail("valves.inputs", f"need 3 channels or none, got {len(inputs)}")
    for where, group in (("valves.outputs", outputs), ("valves.inputs", inputs)):
        seen: dict[Channel, int] = {}
        for i, ch in enumerate(group):
            if ch in seen:
                raise fail(
                    f"{where}[{i}]", f"same serial, hub port and channel as {where}[{seen[ch]}]"
                )
            seen[ch] = i
    input_gain = number(valves.get("input_gain", 1.0), "valves.input_gain")
    robot = check_keys(get(raw, "robot", ""), "robot", "robot.")
    max_p = number(get(robot, "max_pressure_kpa", "robot."), "robot.max_pressure_kpa")
    camera = check_keys(raw.get("camera") or {}, "camera", "camera.")
    serial = camera.get("serial")
    if serial is not None and not isinstance(serial, str):
        raise fail(
            "camera.serial", f"must be a string (RealSense serials are text), got {serial!r}"
        )
    failsafe_ms = integer(raw.get("failsafe_ms", 1000), "failsafe_ms", *FAILSAFE_RANGE_MS)
    cal = check_keys(get(raw, "calibration", ""), "calibration", "calibration.")
    rules = check_keys(raw.get("vision", {}), "vision", "vision.")
    try:
        segmentation = Segmentation(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in rules.items()}
        )
    except (TypeError, ValueError) as error:
        raise fail("vision", str(error)) from None
    try:
        calibration = Calibration(
            base_px=vector(get(cal, "base_px", "calibration."), "calibration.base_px", 2),
            tangent=vector(cal.get("tangent", [0.0, 1.0]), "calibration.tangent", 2),
            normal=vector(cal.get("normal", [-1.0, 0.0]), "calibration.normal", 2),
            mm_per_px=None
            if cal.get("mm_per_px") is None
            else number(cal["mm_per_px"], "calibration.mm_per_px"),
            lambda_range_mm=vector(
                cal.get("lambda_range_mm", [30.0, 500.0]), "calibration.lambda_range_mm", 2
            ),
            max_abs_kappa_per_mm=number(
                cal.get("max_abs_kappa_per_mm", 0.05), "calibration.max_abs_kappa_per_mm"
            ),
            segmentation=segmentation,
        )
    except ValueError as error:
        if str(error).startswith(str(path)):
            raise
        raise fail("calibration", str(error)) from None
    part_number = get(valves, "part_number", "valves.")
    if not isinstance(part_number, str):
        raise fail("valves.part_number", f"must be a string, got {part_number!r}")
    try:
        full_scale = full_scale_kpa(part_number)
    except ValueError as error:
        raise fail("valves.part_number", str(error)) from None
    if max_p > full_scale:
        raise fail("robot.max_pressure_kpa", f"{max_p} kPa exceeds the valve's {full_scale} kPa")
    try:
        config = LabConfig(
            valve_part_number=part_number,
            outputs=outputs,
            inputs=inputs,
            input_gain=input_gain,
            max_pressure_kpa=max_p,
            calibration=calibration,
            camera_serial=serial,
            failsafe_ms=failsafe_ms,
        )
    except ValueError as error:
        raise fail("(file)", str(error)) from None
    return config


class LabRig(Rig):
    """Festo VPPE valves on Phidget22 outputs and a live RealSense camera.

    ``valve_api`` and ``camera`` let tests substitute fakes of the real APIs.
    """

    def __init__(
        self,
        config: LabConfig,
        record_to: str | Path | None = None,
        valve_api: tuple | None = None,
        camera: Any = None,
    ) -> None:
        self.config = config
        self.max_pressure_kpa = config.max_pressure_kpa
        self.calibration = config.calibration
        self._valves = ValveBank(
            list(config.outputs),
            config.full_scale_kpa,
            config.max_pressure_kpa,
            inputs=list(config.inputs) or None,
            input_gain=config.input_gain,
            failsafe_ms=config.failsafe_ms,
            api=valve_api,
        )
        # vent at interpreter exit too; SIGINT and SIGTERM vent before they raise (the
        # valve bank guards them), so every `with`/`finally` block runs on vented valves
        # (a hard kill is left to the hardware failsafe)
        atexit.register(self.vent)
        try:
            self._camera = camera or LiveCamera(config.camera_serial, record_to=record_to)
        except BaseException:
            self.vent()
            raise

    def command(self, pressures_kpa: ArrayLike) -> NDArray[np.float64]:
        clamped = clamp_pressure(pressures_kpa, self.max_pressure_kpa)
        self._valves.set_pressures(clamped)
        return clamped

    def advance(self, dt_s: float) -> None:
        """Wait dt_s in real time, refreshing the failsafe well within its period."""
        end = time.monotonic() + dt_s
        while (left := end - time.monotonic()) > 0:
            self._valves.refresh()
            time.sleep(min(left, self.config.failsafe_ms / 4000.0))

    def capture(self) -> Capture:
        frames = self._camera.grab()
        return Capture(frames, self._valves.actual_pressures())

    def vent(self) -> None:
        """Vent every valve, then close the camera; retries what is not yet confirmed.

        The rig counts as vented (:attr:`vented`) only once every channel accepted
        0 V; until then it stays registered to vent again at interpreter exit.
        """
        try:
            self._valves.vent()
        finally:
            camera = getattr(self, "_camera", None)
            if camera is not None:
                camera.close()
        if self._valves.vented:
            atexit.unregister(self.vent)

    @property
    def vented(self) -> bool:
        """Every valve channel confirmed at 0 V."""
        return self._valves.vented

    def describe(self) -> dict[str, Any]:
        c = self.config
        return {
            "kind": "lab",
            "valve_part_number": c.valve_part_number,
            "valve_full_scale_kpa": c.full_scale_kpa,
            "max_pressure_kpa": c.max_pressure_kpa,
            "outputs": [asdict(ch) for ch in c.outputs],
            "inputs": [asdict(ch) for ch in c.inputs],
            "camera_serial": c.camera_serial,
            "calibration": asdict(c.calibration),
            "hardware_failsafe": self._valves.hardware_failsafe,
        }
