"""The ``pdmap`` command: a lab's first-day checks, importing its data, reproducing the results.

The commands::

    pdmap preview --config lab.toml   grab one camera frame; write it with the colour
                                      masks and the measured arc drawn, and print λ, κ
                                      (λ, κx, κy in 3-D, with a [spatial] section)
    pdmap jog --config lab.toml --chamber 1 --kpa 20
                                      set one chamber (of the 1 to 8 the configuration
                                      has), hold, read the valves' actual pressures
                                      back, vent
    pdmap calibrate --config lab.toml   a frame at rest and one with chamber 1 pressurised:
                                      print the calibration (base pixel, tangent,
                                      normal) to paste into the configuration
                                      (planar only: a 3-D pose is set in [spatial])
    pdmap import RECORDING LOG FOLDER ...
                                      a lab's RealSense recording and pressure log into
                                      a session folder (``pdmap import --help``)
    pdmap reproduce [NN ...]          run the notebooks (in a checkout), as ``make reproduce``

Every command takes ``--help``. Errors are one line naming the file or the
setting; the exit status is 1 on an error, 2 on a wrong command line. The
valves are vented on every way out of ``jog`` and ``calibrate``, Ctrl-C included.
``preview``, ``jog`` and ``calibrate`` work for a robot of any number of chambers
the configuration allows (one output each).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pdmap import atomic, vision, vision3d
from pdmap._repo import paths
from pdmap.calibrate import calibration_from_frames
from pdmap.errors import RecordingError, ValveError
from pdmap.hardware.camera import CameraIntrinsics, Frameset, LiveCamera
from pdmap.hardware.lab_config import LabConfig, load_lab_config, valve_bank
from pdmap.hardware.valves import voltage_to_pressure
from pdmap.physics import kinematics

#: What ``jog`` holds a chamber for, unless told [s].
JOG_HOLD_S = 2.0
#: Colours of the preview's drawing (BGR): the fitted arc, the base and the tip.
ARC_BGR, BASE_BGR, TIP_BGR = (0, 255, 255), (255, 255, 255), (0, 255, 0)
#: Points of the measured 3-D backbone the preview draws.
PREVIEW_BACKBONE_POINTS = 80
#: Projected pixels are clipped to ±this [px]: off any image, inside OpenCV's coordinates.
FAR_PX = 1e6


def preview(
    config: LabConfig, camera: Any, out: Path
) -> vision.Measurement | vision3d.SpatialMeasurement:
    """Grab one frameset from ``camera``, measure it and write ``out`` (PNG): the frame with
    the body mask tinted blue, the marker magenta, the base a white cross, the measured arc
    yellow and the tip green. A planar configuration measures with its ``[calibration]``
    (:func:`pdmap.vision.measure`), a spatial one with its ``[spatial]`` pose
    (:func:`pdmap.vision3d.measure`), whose base, backbone and tip are projected into the
    image."""
    frames = camera.grab()
    if config.spatial is not None:
        measured, image = _spatial_preview(frames, config.spatial)
    else:
        measured, image = _planar_preview(frames, config.calibration)
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"{out}: OpenCV could not encode the preview")
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic.replacing(out, "wb") as stream:
        stream.write(png.tobytes())
    return measured


def _planar_preview(
    frames: Frameset, calibration: vision.Calibration
) -> tuple[vision.Measurement, np.ndarray]:
    """The planar measurement of ``frames`` and its drawing (BGR)."""
    measured = vision.measure(frames, calibration)
    rgb = vision.mask_overlay(frames.color_bgr, calibration.segmentation)
    image = np.ascontiguousarray(rgb[..., ::-1])  # to BGR for OpenCV
    base = tuple(round(float(v)) for v in calibration.base_px)
    cv2.drawMarker(image, base, BASE_BGR, cv2.MARKER_CROSS, 16, 2)
    if measured.found and measured.arc_px is not None:
        arc = np.round(measured.arc_px).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(image, [arc], isClosed=False, color=ARC_BGR, thickness=2)
        tip = tuple(round(float(v)) for v in measured.tip_px)
        cv2.circle(image, tip, 6, TIP_BGR, 2)
    return measured, image


def _spatial_preview(
    frames: Frameset, calibration: vision3d.SpatialCalibration
) -> tuple[vision3d.SpatialMeasurement, np.ndarray]:
    """The 3-D measurement of ``frames`` and its drawing (BGR): the base origin, the measured
    backbone (:data:`PREVIEW_BACKBONE_POINTS` points) and the tip, projected by the pose."""
    measured = vision3d.measure(frames, calibration)
    rgb = vision.mask_overlay(frames.color_bgr, calibration.segmentation)
    image = np.ascontiguousarray(rgb[..., ::-1])  # to BGR for OpenCV
    pose, k = calibration.pose, frames.intrinsics
    for base in _project(np.zeros((1, 3)), pose, k):
        cv2.drawMarker(image, tuple(base.tolist()), BASE_BGR, cv2.MARKER_CROSS, 16, 2)
    if measured.found:
        centreline = kinematics.backbone(
            measured.lambda_mm, measured.kappa_per_mm, measured.psi_rad, PREVIEW_BACKBONE_POINTS
        )
        arc = _project(centreline, pose, k).reshape(-1, 1, 2)
        cv2.polylines(image, [arc], isClosed=False, color=ARC_BGR, thickness=2)
        for tip in _project(np.asarray([measured.tip_mm]), pose, k):
            cv2.circle(image, tuple(tip.tolist()), 6, TIP_BGR, 2)
    return measured, image


def _project(
    points_mm: np.ndarray, pose: vision3d.CameraPose, intrinsics: CameraIntrinsics
) -> np.ndarray:
    """Whole pixels ``(m, 2)`` (int32) of the base-frame points ``(n, 3)`` [mm] in front of
    the camera (camera depth Z > 0; the others are left out): X_c = R x + t, then
    u = ppx + fx X/Z, v = ppy + fy Y/Z, each clipped to ±:data:`FAR_PX` (far off the image,
    within OpenCV's drawing range)."""
    camera = pose.to_camera(points_mm)
    camera = camera[camera[:, 2] > 0]
    k = intrinsics
    u = k.ppx + k.fx * camera[:, 0] / camera[:, 2]
    v = k.ppy + k.fy * camera[:, 1] / camera[:, 2]
    return np.round(np.clip(np.column_stack([u, v]), -FAR_PX, FAR_PX)).astype(np.int32)


def jog(
    config: LabConfig, chamber: int, pressure_kpa: float, hold_s: float, valve_api: Any = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Set ``chamber`` (1-based) to ``pressure_kpa`` (clamped to the robot's maximum), the
    others to 0, hold ``hold_s`` refreshing the failsafe, read the actual pressures (None
    without inputs), and vent. Returns (commanded, actual) [kPa]."""
    if not 1 <= chamber <= config.n_chambers:
        where = f"{config.source}: " if config.source is not None else ""
        raise ValueError(
            f"chamber must be 1-{config.n_chambers} ({where}valves.outputs has "
            f"{config.n_chambers}), got {chamber}"
        )
    if not np.isfinite(pressure_kpa) or pressure_kpa < 0:
        raise ValueError(f"the pressure must be a finite number >= 0 kPa, got {pressure_kpa}")
    if not 0 <= hold_s <= 60:
        raise ValueError(f"the hold must lie in 0-60 s, got {hold_s}")
    wanted = np.zeros(config.n_chambers)
    wanted[chamber - 1] = pressure_kpa
    bank = valve_bank(config, valve_api)
    try:
        volts = bank.set_pressures(wanted)
        # what the valves were told
        sent = voltage_to_pressure(volts, config.full_scale_kpa, config.valve.setpoint_v[1])
        bank.hold(hold_s)
        actual = bank.actual_pressures()
    finally:
        bank.vent()
    return sent, actual


def calibrate(
    config: LabConfig, camera: Any, pressure_kpa: float, settle_s: float, valve_api: Any = None
) -> vision.Calibration:
    """The camera calibration from the rig itself (:mod:`pdmap.calibrate`): a frame with every
    chamber vented, then one with chamber 1 at ``pressure_kpa`` after ``settle_s``; vents.
    A spatial configuration is refused (:func:`_require_planar`)."""
    _require_planar(config)
    if not np.isfinite(pressure_kpa) or pressure_kpa <= 0:
        raise ValueError(f"the pressure must be a finite number > 0 kPa, got {pressure_kpa}")
    bank = valve_bank(config, valve_api)
    try:
        bank.set_pressures(np.zeros(config.n_chambers))
        bank.hold(settle_s)
        rest = camera.grab()
        bank.set_pressures(np.eye(config.n_chambers)[0] * pressure_kpa)
        bank.hold(settle_s)
        bent = camera.grab()
    finally:
        bank.vent()
    return calibration_from_frames(rest, bent, like=config.calibration)


def _require_planar(config: LabConfig) -> None:
    """A ValueError naming the file if ``config`` has ``[spatial]``: calibrate finds the planar
    view only, and a 3-D camera pose is measured and written into ``[spatial]``."""
    if config.spatial is not None:
        where = f"{config.source}: " if config.source is not None else ""
        raise ValueError(
            f"{where}this is a 3-D configuration ([spatial]): calibrate finds the planar "
            "[calibration] (base_px, tangent, normal) only; the 3-D camera pose is set in "
            "[spatial] (rotation, translation_mm), e.g. with CameraPose.look_at from where the "
            'camera is (docs/lab.md, "The rig in 3-D")'
        )


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pdmap",
        description="pdmap: a lab's first-day checks, importing its data, reproducing the results.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = commands.add_parser(
        "preview", help="grab one frame; write it with the masks and the measured arc"
    )
    p.add_argument("--config", required=True, type=Path, help="the lab configuration (TOML)")
    p.add_argument("--out", type=Path, default=Path("preview.png"), help="PNG to write")
    j = commands.add_parser("jog", help="set one chamber, read the valve back, vent")
    j.add_argument("--config", required=True, type=Path, help="the lab configuration (TOML)")
    j.add_argument(
        "--chamber",
        required=True,
        type=int,
        help="the chamber to set, 1 to the number of outputs in the configuration",
    )
    j.add_argument("--kpa", required=True, type=float, help="pressure to set [kPa]")
    j.add_argument("--hold-s", type=float, default=JOG_HOLD_S, help="seconds to hold")
    c = commands.add_parser(
        "calibrate", help="find the base pixel, tangent and normal from two frames on a planar rig"
    )
    c.add_argument("--config", required=True, type=Path, help="the lab configuration (TOML)")
    c.add_argument("--kpa", type=float, default=40.0, help="chamber 1's pressure for the bend")
    c.add_argument("--settle-s", type=float, default=2.0, help="seconds to settle before a frame")
    commands.add_parser(
        "import", help="a lab's recording and pressure log into a session", add_help=False
    )
    commands.add_parser("reproduce", help="run the notebooks (in a checkout)", add_help=False)
    return parser


def main(argv: list[str] | None = None, camera: Any = None, valve_api: Any = None) -> int:
    """Run the command in ``argv``; ``camera`` and ``valve_api`` replace the devices (tests)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "import":
        return _reporting("import", lambda: _import(argv[1:]))
    if argv and argv[0] == "reproduce":
        return _reporting("reproduce", lambda: _reproduce(argv[1:]))
    args = _parser().parse_args(argv)
    if args.command == "preview":
        return _reporting("preview", lambda: _preview(args, camera))
    if args.command == "calibrate":
        return _reporting("calibrate", lambda: _calibrate(args, camera, valve_api))
    return _reporting("jog", lambda: _jog(args, valve_api))


def _reporting(command: str, run) -> int:
    try:
        return run()
    except (
        ValueError,
        TypeError,
        FileNotFoundError,
        FileExistsError,
        RecordingError,
        ValveError,
        ImportError,
        RuntimeError,
    ) as error:
        print(f"pdmap {command}: error: {error}", file=sys.stderr)
        return 1


def _config(path: Path) -> LabConfig:
    return load_lab_config(
        paths.resolve(path) if not path.is_absolute() and not path.exists() else path
    )


def _preview(args: argparse.Namespace, camera: Any) -> int:
    config = _config(args.config)
    own = camera is None
    camera = camera or _camera(config)
    try:
        m = preview(config, camera, args.out)
    finally:
        if own:
            camera.close()
    if m.found and isinstance(m, vision3d.SpatialMeasurement):
        print(
            f"{args.out}: λ = {m.lambda_mm:.1f} mm, κx = {1e3 * m.kappa_x_per_mm:+.2f} 1/m, "
            f"κy = {1e3 * m.kappa_y_per_mm:+.2f} 1/m (|κ| {1e3 * m.kappa_per_mm:.2f} 1/m, "
            f"ψ {np.degrees(m.psi_rad):+.1f}°), tip at ({m.tip_mm[0]:.1f}, {m.tip_mm[1]:.1f}, "
            f"{m.tip_mm[2]:.1f}) mm"
        )
    elif m.found:
        print(
            f"{args.out}: λ = {m.lambda_mm:.1f} mm, κ = {1e3 * m.kappa_per_mm:+.2f} 1/m, "
            f"tip at ({m.tip_px[0]:.0f}, {m.tip_px[1]:.0f}) px"
        )
    else:
        print(f"{args.out}: not measured: {m.reason}")
    return 0


def _camera(config: LabConfig) -> LiveCamera:
    return LiveCamera(
        config.camera_serial, config.camera_width, config.camera_height, config.camera_fps
    )


def _calibrate(args: argparse.Namespace, camera: Any, valve_api: Any) -> int:
    config = _config(args.config)
    _require_planar(config)  # before the camera opens
    own = camera is None
    camera = camera or _camera(config)
    try:
        found = calibrate(config, camera, args.kpa, args.settle_s, valve_api)
    finally:
        if own:
            camera.close()

    def pair(values: tuple[float, float], digits: int) -> str:
        return f"[{values[0]:.{digits}f}, {values[1]:.{digits}f}]"

    old = config.calibration
    print("[calibration]  # from pdmap calibrate: paste into the lab configuration")
    print(f"base_px = {pair(found.base_px, 1)}  # was {pair(old.base_px, 1)}")
    print(f"tangent = {pair(found.tangent, 4)}  # was {pair(old.tangent, 4)}")
    print(f"normal = {pair(found.normal, 4)}  # was {pair(old.normal, 4)}")
    return 0


def _jog(args: argparse.Namespace, valve_api: Any) -> int:
    config = _config(args.config)
    sent, actual = jog(config, args.chamber, args.kpa, args.hold_s, valve_api)
    sent_kpa = round(float(sent[args.chamber - 1]), 6)
    asked = f"chamber {args.chamber}: asked {args.kpa:g} kPa, sent {sent_kpa:g} kPa"
    if sent_kpa < args.kpa:
        asked += f" (clamped to max_pressure_kpa = {config.max_pressure_kpa:g})"
    if actual is None:
        print(f"{asked}; no actual-value inputs configured; vented")
    else:
        readings = ", ".join(f"p{i + 1} {v:.1f}" for i, v in enumerate(actual))
        print(f"{asked}; the valves read back {readings} kPa after {args.hold_s:g} s; vented")
    return 0


def _import(argv: list[str]) -> int:
    from pdmap.acquisition import importers

    return importers.main(argv, prog="pdmap import")


def _reproduce(argv: list[str]) -> int:
    if not paths.IS_CHECKOUT:
        raise FileNotFoundError(
            f"{paths.ROOT}: not a pdmap checkout; reproduce runs the repository's notebooks "
            "(git clone the repository, or set PDMAP_HOME to a checkout)"
        )
    from pdmap._repo import notebooks

    return notebooks.main(argv)
