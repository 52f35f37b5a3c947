"""The rig: applies pressures and returns camera framesets. Two of them, one interface.

A rig is a context manager that vents every chamber on every exit path
(normal end, exception, KeyboardInterrupt)::

    with SimulatedRig(record_to=folder / "camera.db3") as rig:
        rig.command([60, 20, 20]); rig.advance(0.25); capture = rig.capture()

* :class:`SimulatedRig`: the simulated segment behind the valve model,
  seen by a virtual RealSense (a pyrealsense2 software device) facing its
  bending plane; :class:`SpatialSimulatedRig`: the same segment bent in any
  direction, seen in 3-D (colour + depth) by a camera anywhere around it.
* :class:`LabRig`: Festo VPPE valves on Phidget22 outputs and a live RealSense,
  configured by a lab file (:mod:`pdmap.hardware.lab_config`).
"""

from __future__ import annotations

import atexit
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap.hardware import render
from pdmap.hardware.camera import Frameset, LiveCamera, VirtualCamera
from pdmap.hardware.lab_config import LAB_CONFIG_KEYS, LabConfig, load_lab_config, valve_bank
from pdmap.hardware.valves import clamp_pressure
from pdmap.physics import kinematics
from pdmap.physics.dynamics import Dynamics, SegmentSimulation
from pdmap.physics.robot import SimulatedSegment
from pdmap.vision import Calibration
from pdmap.vision3d import SpatialCalibration

# the lab configuration lives in pdmap.hardware.lab_config; its names stay importable from here
__all__ = [
    "LAB_CONFIG_KEYS",
    "Capture",
    "LabConfig",
    "LabRig",
    "Rig",
    "SimulatedRig",
    "SpatialSimulatedRig",
    "load_lab_config",
]


@dataclass
class Capture:
    """What one sample of a rig gives: frames, and pressures measured at the valves."""

    frames: Frameset
    actual_kpa: NDArray[np.float64] | None
    truth: dict[str, float] | None = None  # simulator only: the true λ, κ (or λ, κx, κy)


class Rig:
    """Common behaviour: clamped commands and venting on every exit path."""

    max_pressure_kpa: float
    calibration: Calibration
    #: True where frames come without sensor noise (rendered): measurers then add seeded noise.
    noise_free_frames: bool = False
    #: True where the camera measures (λ, κx, κy) in 3-D (:mod:`pdmap.vision3d`), not (λ, κ).
    spatial: bool = False
    #: Chambers the rig drives, one pressure each per command (the simulated segment's 3).
    n_chambers: int = 3

    def require_chambers(self, n: int, purpose: str) -> None:
        """Refuse, before anything moves, work that needs ``n`` chambers on a rig that
        drives another number (``purpose``: what needs them, for the message)."""
        if n != self.n_chambers:
            raise ValueError(f"{purpose}; this rig drives {self.n_chambers} chambers")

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
        self.calibration = self._calibration()
        self.substep_s = substep_s
        self._sim = SegmentSimulation(self.segment, self.dynamics)
        self._command = np.zeros(3)
        self._p_valve, _, self._q = self._sim.step(self._command, substep_s)
        self._time_s = 0.0
        self._camera = VirtualCamera(self.scene.intrinsics, record_to=record_to)
        self._vented = False

    def _calibration(self) -> Calibration:
        """The planar vision's calibration of this rig's scene (exact: the base pixel, radii)."""
        return Calibration(
            base_px=self.scene.base_pixel,
            body_diameter_mm=2.0 * self.scene.body_radius_mm,
            marker_diameter_mm=2.0 * self.scene.marker_radius_mm,
        )

    def command(self, pressures_kpa: ArrayLike) -> NDArray[np.float64]:
        self._command = clamp_pressure(pressures_kpa, self.max_pressure_kpa)
        return self._command.copy()

    def advance(self, dt_s: float) -> None:
        steps = max(1, round(dt_s / self.substep_s))
        ran = self._sim.run(np.tile(self._command, (steps, 1)), dt_s / steps)
        self._p_valve, self._q = ran["p_valve_kpa"][-1], ran["q"][-1]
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


class SpatialSimulatedRig(SimulatedRig):
    """The simulated segment bent in any direction, filmed in 3-D by a virtual D435.

    As :class:`SimulatedRig` (valve model, dynamics, one colour + depth pair per
    capture recorded through :class:`VirtualCamera`), but the frames are those of
    :func:`render.render_spatial` seen from ``scene``'s camera pose, the calibration is
    the scene's exact :class:`pdmap.vision3d.SpatialCalibration`, and the truth of a
    capture is λ [mm], κx and κy [1/mm] (the simulator's state, in the base frame).
    """

    spatial = True

    def __init__(
        self,
        segment: SimulatedSegment | None = None,
        dynamics: Dynamics | None = None,
        scene: render.SpatialScene | None = None,
        record_to: str | Path | None = None,
        substep_s: float = 0.05,
    ) -> None:
        super().__init__(segment, dynamics, scene or render.SpatialScene(), record_to, substep_s)

    def _calibration(self) -> SpatialCalibration:
        """The scene's exact 3-D calibration (its camera pose and the robot's radii)."""
        return self.scene.calibration()

    def capture(self) -> Capture:
        lam, kx, ky = self._q
        backbone = kinematics.backbone(lam, np.hypot(kx, ky), np.arctan2(ky, kx), n_points=80)
        color, depth = render.render_spatial(self.scene, backbone)
        frames = self._camera.push(color, depth, timestamp_ms=1e3 * self._time_s)
        truth = {"lambda_mm": float(lam), "kappa_x_per_mm": float(kx), "kappa_y_per_mm": float(ky)}
        return Capture(frames, self._p_valve.copy(), truth)

    def describe(self) -> dict[str, Any]:
        """Provenance for recording.json: as :meth:`SimulatedRig.describe` (the scene there
        holds the camera pose: rotation and translation [mm] of the base frame in camera
        coordinates, the intrinsics [px] and the radii [mm]; the calibration is the
        :class:`pdmap.vision3d.SpatialCalibration`), and ``vision``, the module that
        measures its frames."""
        return {**super().describe(), "vision": "pdmap.vision3d"}


# -- the lab ---------------------------------------------------------------------------------
class LabRig(Rig):
    """Festo VPPE valves on Phidget22 outputs and a live RealSense camera.

    Drives as many chambers as the configuration has outputs (1 to
    :data:`pdmap.hardware.valves.MAX_CHAMBERS`): a command is one pressure per
    chamber, clamped, and every valve is vented on every exit path. A command of
    another length, or a schedule that needs another number of chambers
    (:meth:`require_chambers`), is refused with an error naming the configuration file.
    A configuration with a ``[spatial]`` section (:attr:`LabConfig.spatial`) makes the rig
    a 3-D one: :attr:`spatial` is True and :attr:`calibration` is that
    :class:`pdmap.vision3d.SpatialCalibration`, so that its recordings are spatial
    (format 2) and measured by :mod:`pdmap.vision3d`; otherwise :attr:`calibration` is
    the planar :class:`pdmap.vision.Calibration`.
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
        self.n_chambers = config.n_chambers
        self.max_pressure_kpa = config.max_pressure_kpa
        self.spatial = config.spatial is not None
        self.calibration = config.spatial if config.spatial is not None else config.calibration
        self._valves = valve_bank(config, valve_api)
        # vent at interpreter exit too; SIGINT and SIGTERM vent before they raise (the
        # valve bank guards them), so every `with`/`finally` block runs on vented valves
        # (a hard kill is left to the hardware failsafe)
        atexit.register(self.vent)
        try:
            self._camera = camera or LiveCamera(
                config.camera_serial,
                config.camera_width,
                config.camera_height,
                config.camera_fps,
                record_to=record_to,
            )
        except BaseException:
            self.vent()
            raise

    def require_chambers(self, n: int, purpose: str) -> None:
        """As :meth:`Rig.require_chambers`, the error naming the configuration file."""
        self.config.require_chambers(n, purpose)

    def command(self, pressures_kpa: ArrayLike) -> NDArray[np.float64]:
        clamped = clamp_pressure(pressures_kpa, self.max_pressure_kpa)
        if clamped.shape != (self.n_chambers,):
            count = clamped.shape[0] if clamped.ndim == 1 else clamped.size
            self.require_chambers(count, f"a command of {count} pressures needs {count} chambers")
        self._valves.set_pressures(clamped)
        return clamped

    def advance(self, dt_s: float) -> None:
        """Wait dt_s in real time, refreshing the failsafe well within its period."""
        self._valves.hold(dt_s)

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
        """Provenance for recording.json: the valves, channels, camera and the calibration the
        frames are measured with; a spatial rig's is the
        :class:`pdmap.vision3d.SpatialCalibration` (the pose's rotation and translation [mm],
        the radii [mm], the workspace, the colours), with ``vision``, the module that
        measures its frames, and ``planar_calibration``, the file's ``[calibration]``."""
        c = self.config
        described = {
            "kind": "lab",
            "valve_part_number": c.valve_part_number,
            "valve_full_scale_kpa": c.full_scale_kpa,
            "max_pressure_kpa": c.max_pressure_kpa,
            "outputs": [asdict(ch) for ch in c.outputs],
            "inputs": [asdict(ch) for ch in c.inputs],
            "camera_serial": c.camera_serial,
            "camera_mode": [c.camera_width, c.camera_height, c.camera_fps],
            "calibration": asdict(self.calibration),
            "hardware_failsafe": self._valves.hardware_failsafe,
        }
        if self.spatial:
            described |= {"vision": "pdmap.vision3d", "planar_calibration": asdict(c.calibration)}
        return described
