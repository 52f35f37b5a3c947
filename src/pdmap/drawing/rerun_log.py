"""Rerun (.rrd) logs of a session: camera frames, the detected arc, the 3D backbone, p(t), q(t);
of a trained map (:class:`LatticeLog`); of closed-loop control, planar (:class:`ControlLog`)
and in 3-D (:class:`SpatialControlLog`: depth points, backbones, the BMU on a 3-D lattice).

Uses an explicit ``rr.RecordingStream`` (never the global one) writing to a
file, with a default blueprint: camera view, 3D view, and time series of
pressures and configuration on one ``frame`` timeline (plus ``time``).
Open the file with the pinned viewer: ``.venv/bin/rerun results/rerun/x.rrd``.
"""

from __future__ import annotations

import os
import time
import weakref
from pathlib import Path
from typing import Any, Self

import cv2
import numpy as np
from numpy.typing import NDArray

from pdmap import atomic, checks, optional, vision
from pdmap.acquisition.schema import PLANAR
from pdmap.acquisition.session import Recording
from pdmap.hardware.camera import Frameset
from pdmap.hardware.rig import Capture
from pdmap.physics import kinematics
from pdmap.vision import Calibration, Measurement

rr = optional.require("rerun", "Rerun logging")
rrb = optional.require("rerun.blueprint", "Rerun logging")

PRESSURE_NAMES = ["p1 [kPa]", "p2 [kPa]", "p3 [kPa]"]


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/camera", name="camera"),
            rrb.Vertical(
                rrb.Spatial3DView(origin="/robot", name="backbone"),
                rrb.TimeSeriesView(origin="/pressure", name="pressures"),
                rrb.TimeSeriesView(origin="/q", name="λ, κ"),
            ),
        ),
        collapse_panels=True,
    )


def _planar_xyz(lambda_mm: float, kappa_per_mm: float) -> NDArray[np.float64]:
    """The planar backbone in the 3D view's frame (x across, z down the robot)."""
    backbone = kinematics.planar_backbone(lambda_mm, kappa_per_mm)
    return np.column_stack([backbone[:, 0], np.zeros(len(backbone)), -backbone[:, 1]])


def _backbone(
    lambda_mm: float, kappa_per_mm: float, color=(240, 120, 40), radius=2.0
) -> rr.LineStrips3D:
    return rr.LineStrips3D(
        [_planar_xyz(lambda_mm, kappa_per_mm)], radii=radius, colors=[list(color)]
    )


def _umatrix_image(umatrix: NDArray) -> rr.Image:
    """The U-matrix as an RGB image (magma: dark valleys, bright ridges), node (row, column) at pixel (y, x)."""
    import matplotlib as mpl

    span = np.ptp(umatrix) or 1.0
    rgb = mpl.colormaps["magma"]((umatrix - umatrix.min()) / span)[..., :3]
    return rr.Image((255 * rgb).astype(np.uint8))


class _RrdFile:
    """An .rrd file written beside its target and renamed over it on :meth:`close`, so two
    runs writing the same log at once, or an interrupted run, never leave a mixed file.

    The temporary file (:func:`pdmap.atomic.temporary_beside`) is removed if the log is
    never closed: by ``with`` on an exception, else when the object is collected or the
    interpreter exits.
    """

    def __init__(
        self,
        path: str | Path,
        recording_id: str,
        default_blueprint: rrb.Blueprint,
        provenance: dict[str, Any] | None = None,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._temporary = atomic.temporary_beside(self.path, ".rrd")
        self._discard = weakref.finalize(self, self._temporary.unlink, missing_ok=True)
        self.stream = rr.RecordingStream("pdmap", recording_id=recording_id)
        self.stream.save(self._temporary, default_blueprint=default_blueprint)
        if provenance:
            self.stream.send_property(
                "provenance", rr.AnyValues(**{k: str(v) for k, v in provenance.items()})
            )

    def close(self) -> None:
        """Flush, close and move the finished file into place."""
        self.stream.flush()
        self.stream.disconnect()
        os.replace(self._temporary, self.path)
        self._discard.detach()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        if kind is None:
            self.close()
        else:  # the log is incomplete: the previous file, if any, stays
            self.stream.disconnect()
            self._discard()


def _session_series(stream: rr.RecordingStream) -> None:
    """The names of a session's time series (static)."""
    stream.log("/pressure", rr.SeriesLines(names=PRESSURE_NAMES), static=True)
    stream.log("/q/lambda_mm", rr.SeriesLines(names="λ [mm]"), static=True)
    stream.log("/q/kappa_per_m", rr.SeriesLines(names="κ [1/m]"), static=True)


def _log_sample(
    s: rr.RecordingStream,
    frame_number: int,
    time_s: float,
    color_bgr: NDArray[np.uint8],
    pressures_kpa: NDArray,
    lambda_mm: float,
    kappa_per_mm: float,
    arc_px: NDArray | None,
) -> None:
    """One sample on ``s``: the JPEG frame, the measured arc over it, the backbone, p and q."""
    s.set_time("frame", sequence=int(frame_number))
    s.set_time("time", duration=float(time_s))
    s.log("/camera/image", _jpeg(color_bgr))
    if arc_px is not None:
        s.log("/camera/arc", rr.LineStrips2D([arc_px], colors=[[0, 120, 255]], radii=1.5))
    s.log("/pressure", rr.Scalars(np.asarray(pressures_kpa, dtype=float)))
    if np.isfinite(lambda_mm):
        s.log("/q/lambda_mm", rr.Scalars(lambda_mm))
        s.log("/q/kappa_per_m", rr.Scalars(1e3 * kappa_per_mm))
        s.log("/robot/backbone", _backbone(lambda_mm, kappa_per_mm))


class SessionLog(_RrdFile):
    """One .rrd file per session; call :meth:`log_sample` per frame, then :meth:`close`."""

    def __init__(
        self, path: str | Path, recording_id: str, provenance: dict[str, Any] | None = None
    ):
        super().__init__(path, recording_id, blueprint(), provenance)
        _session_series(self.stream)

    def log_sample(
        self,
        frame_number: int,
        time_s: float,
        color_bgr: NDArray[np.uint8],
        pressures_kpa: NDArray,
        lambda_mm: float,
        kappa_per_mm: float,
        arc_px: NDArray | None = None,
    ) -> None:
        """Log one sample: the JPEG frame, the measured arc over it, the backbone, p and q."""
        _log_sample(
            self.stream,
            frame_number,
            time_s,
            color_bgr,
            pressures_kpa,
            lambda_mm,
            kappa_per_mm,
            arc_px,
        )

    def log_measurement(
        self, row: int, frames: Frameset, measurement: Measurement, recording: Recording
    ) -> None:
        """Log one replayed frame with its measurement (an ``on_frame`` callback of a replay)."""
        self.log_sample(
            frames.frame_number,
            float(recording.log["time_s"][row]),
            frames.color_bgr,
            recording.pressures_kpa[row],
            measurement.lambda_mm,
            measurement.kappa_per_mm,
            measurement.arc_px if measurement.found else None,
        )


class LiveView:
    """A session shown in a Rerun viewer while it is recorded: each sample's frame, the arc
    vision measures on it, the backbone, the pressures and the shape, as they come.

    ``where``: ``"spawn"`` starts the pinned viewer (``.venv/bin/rerun``) beside the
    process; a ``rerun+http://...`` address sends to a viewer already running there.
    Nothing is written to disk (the session folder is the record); use
    :meth:`on_sample` as ``session.record(..., on_sample=view.on_sample)``.
    ``stream`` replaces the viewer connection (tests give a stream that saves to a file).
    """

    def __init__(
        self,
        calibration: Calibration,
        recording_id: str,
        where: str = "spawn",
        stream: rr.RecordingStream | None = None,
    ) -> None:
        self.calibration = calibration
        if stream is None:
            stream = rr.RecordingStream("pdmap", recording_id=recording_id)
            if where == "spawn":
                stream.spawn()
            elif where.startswith(("rerun://", "rerun+http://", "rerun+https://")):
                stream.connect_grpc(where)
            else:
                raise ValueError(
                    f"where must be 'spawn' or a viewer's address (rerun+http://host:9876/proxy), "
                    f"got {where!r}"
                )
        self.stream = stream
        self.stream.send_blueprint(blueprint())
        _session_series(self.stream)
        self._start_s = time.monotonic()

    def on_sample(self, k: int, capture: Capture) -> None:
        """Measure sample ``k``'s frame and show it (a ``session.record`` callback)."""
        frames = capture.frames
        m = vision.measure(frames, self.calibration)
        pressures = capture.actual_kpa if capture.actual_kpa is not None else [np.nan] * 3
        _log_sample(
            self.stream,
            frames.frame_number if frames.frame_number >= 0 else k,
            time.monotonic() - self._start_s,
            frames.color_bgr,
            np.asarray(pressures, dtype=float),
            m.lambda_mm,
            m.kappa_per_mm,
            m.arc_px if m.found else None,
        )

    def close(self) -> None:
        """Flush what is left to the viewer and disconnect."""
        self.stream.flush()
        self.stream.disconnect()


def _jpeg(color_bgr: NDArray[np.uint8], quality: int = 85) -> rr.EncodedImage:
    """A BGR frame as a JPEG image for Rerun, encoded by OpenCV (a quarter of the time of
    ``rr.Image.compress``, which converts to RGB and goes through PIL)."""
    ok, encoded = cv2.imencode(
        ".jpg", np.ascontiguousarray(color_bgr), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise ValueError(f"OpenCV could not encode a {color_bgr.shape} frame as JPEG")
    return rr.EncodedImage(contents=encoded.tobytes(), media_type="image/jpeg")


def lattice_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="/lattice", name="map (U-matrix, clusters, BMU)"),
                rrb.TimeSeriesView(origin="/q", name="λ, κ"),
            ),
            rrb.Spatial3DView(origin="/robot", name="backbone"),
        ),
        collapse_panels=True,
    )


class LatticeLog(_RrdFile):
    """A trained map in Rerun: the U-matrix and the cluster labels as images, and the
    best-matching unit of every sample as a point moving over them.

    Samples are logged on the ``frame`` and ``time`` timelines of the session log
    (:class:`SessionLog`) under the same recording id, so opening both files
    together (``rerun 02_….rrd 04_….rrd``) shows the camera, the robot and its
    place on the map at one position of the timeline. Lattice pixel (x, y) is
    node (column, row), row 0 at the top as in any image.
    """

    def __init__(
        self,
        path: str | Path,
        recording_id: str,
        umatrix: NDArray,
        cluster_layers: dict[str, tuple[NDArray, tuple[str, ...], tuple[str, ...]]],
        provenance: dict[str, Any] | None = None,
    ):
        import matplotlib as mpl

        super().__init__(path, recording_id, lattice_blueprint(), provenance)
        s = self.stream
        s.log("/lattice/umatrix", _umatrix_image(umatrix), static=True)
        for name, (labels, names, colours) in cluster_layers.items():
            infos = [
                rr.AnnotationInfo(id=k, label=label, color=mpl.colors.to_rgb(colour))
                for k, (label, colour) in enumerate(zip(names, colours, strict=True))
            ]
            s.log(f"/lattice/{name}", rr.AnnotationContext(infos), static=True)
            s.log(
                f"/lattice/{name}",
                rr.SegmentationImage(labels.astype(np.uint8), opacity=0.4),
                static=True,
            )
        s.log("/q/lambda_mm", rr.SeriesLines(names="λ [mm]"), static=True)
        s.log("/q/kappa_per_m", rr.SeriesLines(names="κ [1/m]"), static=True)

    def log_sample(
        self,
        frame_number: int,
        time_s: float,
        node_rc: NDArray,
        lambda_mm: float,
        kappa_per_mm: float,
    ) -> None:
        """One sample: its best-matching unit (row, column), its measured backbone and q."""
        s = self.stream
        s.set_time("frame", sequence=int(frame_number))
        s.set_time("time", duration=float(time_s))
        row, col = (float(v) for v in node_rc)
        s.log("/lattice/bmu", rr.Points2D([[col, row]], radii=1.2, colors=[[53, 208, 255]]))
        s.log("/q/lambda_mm", rr.Scalars(lambda_mm))
        s.log("/q/kappa_per_m", rr.Scalars(1e3 * kappa_per_mm))
        s.log("/robot/backbone", _backbone(lambda_mm, kappa_per_mm))


def control_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="/camera", name="camera"),
                rrb.Spatial2DView(origin="/lattice", name="map: best-matching unit"),
            ),
            rrb.Vertical(
                rrb.Spatial3DView(origin="/robot", name="target (green) and reached (orange)"),
                rrb.TimeSeriesView(origin="/pressure", name="pressures"),
                rrb.TimeSeriesView(origin="/error", name="error [% of range]"),
            ),
        ),
        collapse_panels=True,
    )


class ControlLog(_RrdFile):
    """Closed-loop control in Rerun, one ``step`` (iteration) at a time: the camera frame,
    target and reached backbones, pressures, error, and the reached shape's
    best-matching unit over the map's U-matrix."""

    def __init__(self, path: str | Path, recording_id: str, umatrix: NDArray) -> None:

        super().__init__(path, recording_id, control_blueprint())
        s = self.stream
        s.log("/lattice/umatrix", _umatrix_image(umatrix), static=True)
        s.log("/pressure", rr.SeriesLines(names=["p1 [kPa]", "p23 [kPa]"]), static=True)
        s.log("/error", rr.SeriesLines(names=["λ [%]", "κ [%]"]), static=True)
        self.step = 0

    def log_step(
        self,
        color_bgr: NDArray[np.uint8],
        target: NDArray,
        reached: NDArray,
        pressures_kpa: NDArray,
        error_pct: NDArray,
        node_rc: NDArray,
    ) -> None:
        s = self.stream
        s.set_time("step", sequence=self.step)
        s.log("/camera/image", _jpeg(color_bgr))
        s.log("/robot/target", _backbone(*target, color=(60, 200, 40), radius=1.5))
        s.log("/robot/reached", _backbone(*reached))
        s.log("/pressure", rr.Scalars(np.asarray(pressures_kpa, dtype=float)))
        s.log("/error", rr.Scalars(np.asarray(error_pct, dtype=float)))
        row, col = (float(v) for v in node_rc)
        s.log("/lattice/bmu", rr.Points2D([[col, row]], radii=1.2, colors=[[53, 208, 255]]))
        self.step += 1

    def step_logger(self, som: Any, target: NDArray):
        """An ``on_step`` callback for :meth:`pdmap.control.Controller.reach` logging every
        iteration towards ``target`` with the reached shape's best-matching unit on ``som``."""

        names = list(som.feature_names or PLANAR.names)  # the map's own column order

        def on_step(step: Any, sample: Any) -> None:
            values = dict(zip(PLANAR.names, [*step.pressures_kpa, *step.measured], strict=True))
            node = som.lattice_position(som.bmu([[values[n] for n in names]]))[0]
            self.log_step(
                sample.capture.frames.color_bgr,
                target,
                step.measured,
                step.pressures_kpa,
                step.error_pct,
                node,
            )

        return on_step


# -- control in 3-D (notebook 08) ----------------------------------------------------------
#: Colours of the 3-D control log: target, reached (measured), the simulator's truth.
TARGET_RGB, REACHED_RGB, TRUE_RGB = (60, 200, 40), (240, 120, 40), (150, 150, 150)


def spatial_control_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="/camera", name="camera"),
                rrb.Spatial3DView(origin="/lattice", name="map: best-matching unit (lattice)"),
            ),
            rrb.Vertical(
                rrb.Spatial3DView(
                    origin="/robot",
                    name="depth points, target (green) and reached (orange) backbones [mm]",
                ),
                rrb.TimeSeriesView(origin="/pressure", name="pressures [kPa]"),
                rrb.TimeSeriesView(origin="/error", name="error [% of range]"),
                rrb.TimeSeriesView(origin="/psi", name="bending direction ψ [°]"),
            ),
        ),
        collapse_panels=True,
    )


def _spatial_backbone(
    shape: NDArray, color: tuple[int, int, int], radius: float
) -> rr.LineStrips3D:
    """The backbone of (λ, κx, κy) in the base frame (kinematics, equation 2's arc) [mm]."""
    lam, kx, ky = (float(v) for v in shape)
    points = kinematics.backbone(lam, float(np.hypot(kx, ky)), float(np.arctan2(ky, kx)), 60)
    return rr.LineStrips3D([points], radii=radius, colors=[list(color)])


def _finite(name: str, value: Any, size: int, what: str) -> NDArray[np.float64]:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be {size} numbers {what}, got {value!r}") from error
    if array.shape != (size,) or not np.isfinite(array).all():
        raise ValueError(f"{name} must be {size} finite numbers {what}, got {value!r}")
    return array


def depth_points(
    frames: Frameset, calibration: Any, max_points: int = 4000
) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
    """The robot's depth points in the base frame ``(m, 3)`` [mm] and their colours
    ``(m, 3)`` (RGB, from the colour frame): the body's and the tip marker's pixels (the
    segmentation of :mod:`pdmap.vision3d`) that have a depth, back-projected and taken into
    the base frame with the calibrated pose; every k-th, so that at most ``max_points``."""
    from pdmap import vision3d

    if not isinstance(calibration, vision3d.SpatialCalibration):
        raise TypeError(
            f"calibration must be a pdmap.vision3d.SpatialCalibration (the camera's pose), "
            f"got {type(calibration).__name__}"
        )
    if not isinstance(frames, Frameset):
        raise TypeError(f"frames must be a Frameset, got {type(frames).__name__}")
    if frames.depth_raw is None or frames.depth_raw.shape[:2] != frames.color_bgr.shape[:2]:
        return np.empty((0, 3)), np.empty((0, 3), np.uint8)
    max_points = int(max_points)
    if max_points < 1:
        raise ValueError(f"max_points must be at least 1, got {max_points}")
    rules = calibration.segmentation
    robot = vision.body_mask(frames.color_bgr, rules) | vision.marker_mask(frames.color_bgr, rules)
    depth = frames.depth_raw
    v, u = np.nonzero(robot & (depth > 0))
    stride = max(1, -(-len(v) // max_points))
    v, u = v[::stride], u[::stride]
    k = frames.intrinsics
    z = depth[v, u] * (frames.depth_scale_m * 1e3)
    camera = np.column_stack([z * (u - k.ppx) / k.fx, z * (v - k.ppy) / k.fy, z])
    return calibration.pose.to_base(camera), frames.color_bgr[v, u][:, ::-1].copy()


class SpatialControlLog(_RrdFile):
    """Closed-loop control in 3-D in Rerun (notebook 08), one ``step`` (iteration) at a
    time, with the ``target`` (waypoint) it belongs to:

    * ``/robot`` (the base frame, z down the hanging segment, mm): the depth points of the
      frame the controller measured (body and marker, their colours), the target's
      backbone (green), the measured shape's (orange, from kinematics) and, on a
      simulator, the true shape's (grey);
    * ``/camera/image``: the colour frame; ``/pressure``: p1, p2, p3 [kPa]; ``/error``: the
      error of λ, κx, κy [% of their ranges]; ``/psi``: target and reached ψ [°];
    * ``/lattice``: every node of the map at its lattice position, coloured by the U-matrix
      (static), and the best-matching unit of [p, measured shape] (cyan).

    ``som``: the map the controller uses, named in the spatial schema; ``calibration``: the
    rig's :class:`~pdmap.vision3d.SpatialCalibration` (to place the depth points).
    """

    def __init__(
        self,
        path: str | Path,
        recording_id: str,
        som: Any,
        calibration: Any,
        provenance: dict[str, Any] | None = None,
        max_points: int = 4000,
    ) -> None:
        import matplotlib as mpl

        from pdmap.acquisition.schema import SPATIAL
        from pdmap.vision3d import SpatialCalibration

        if not isinstance(calibration, SpatialCalibration):
            raise TypeError(
                "calibration must be the rig's pdmap.vision3d.SpatialCalibration "
                f"(rig.calibration of a SpatialSimulatedRig), got {type(calibration).__name__}"
            )
        names = list(getattr(som, "feature_names", None) or [])
        if sorted(names) != sorted(SPATIAL.names):
            raise ValueError(
                f"the map must hold the spatial columns {list(SPATIAL.names)} (named by "
                f"fit(feature_names=...)), it holds {names or 'unnamed columns'}"
            )
        self.max_points = checks.integer("max_points", max_points, 1)
        self.som, self.calibration, self._names = som, calibration, names
        super().__init__(path, recording_id, spatial_control_blueprint(), provenance)
        s = self.stream
        s.log("/robot", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
        s.log("/pressure", rr.SeriesLines(names=PRESSURE_NAMES), static=True)
        s.log("/error", rr.SeriesLines(names=["λ [%]", "κx [%]", "κy [%]"]), static=True)
        s.log("/psi", rr.SeriesLines(names=["target ψ [°]", "reached ψ [°]"]), static=True)
        umatrix = som.umatrix()
        span = np.ptp(umatrix) or 1.0
        rgb = mpl.colormaps["magma"](((umatrix - umatrix.min()) / span).ravel())[:, :3]
        nodes = self._lattice_xyz(np.arange(som.lattice.n_nodes))
        s.log(
            "/lattice/nodes",
            rr.Points3D(nodes, radii=0.12, colors=(255 * rgb).astype(np.uint8)),
            static=True,
        )
        self.step, self.target = 0, -1

    def _lattice_xyz(self, nodes: NDArray) -> NDArray[np.float64]:
        """Lattice positions of flat node indices as 3-D points (a 2-D lattice at z = 0)."""
        position = np.atleast_2d(self.som.lattice_position(nodes)).astype(float)
        return np.column_stack([position, np.zeros((len(position), 3 - position.shape[1]))])

    def log_step(
        self,
        frames: Frameset,
        target: NDArray,
        reached: NDArray,
        pressures_kpa: NDArray,
        error_pct: NDArray,
        true: NDArray | None = None,
    ) -> None:
        """One iteration: the frame (and its depth points), the target and reached shapes
        (λ mm, κx, κy 1/mm), the simulator's true shape if given, p1..p3 [kPa], the error
        [% of range] and the best-matching unit of [p, reached] on the lattice."""
        from pdmap.acquisition.schema import SPATIAL

        words = "(λ [mm], κx, κy [1/mm])"
        target = _finite("target", target, 3, words)
        reached = _finite("reached", reached, 3, words)
        pressures = _finite("pressures_kpa", pressures_kpa, 3, "(p1, p2, p3) [kPa]")
        error = _finite("error_pct", error_pct, 3, "(λ, κx, κy) [% of range]")
        if np.abs(target[1:]).max() > 0.2 or np.abs(reached[1:]).max() > 0.2:
            raise ValueError(
                f"curvatures must be in 1/mm (κx, κy of target {target[1:]}, reached "
                f"{reached[1:]}): in 1/m? (1/m = 0.001 1/mm)"
            )
        s = self.stream
        s.set_time("step", sequence=self.step)
        s.set_time("target", sequence=max(self.target, 0))
        s.log("/camera/image", _jpeg(frames.color_bgr))
        points, colours = depth_points(frames, self.calibration, self.max_points)
        s.log("/robot/depth", rr.Points3D(points, radii=0.6, colors=colours))
        s.log("/robot/target", _spatial_backbone(target, TARGET_RGB, 1.5))
        s.log("/robot/reached", _spatial_backbone(reached, REACHED_RGB, 2.0))
        if true is not None:
            s.log("/robot/true", _spatial_backbone(_finite("true", true, 3, words), TRUE_RGB, 0.8))
        s.log("/pressure", rr.Scalars(pressures))
        s.log("/error", rr.Scalars(error))
        psi = np.rad2deg(np.arctan2([target[2], reached[2]], [target[1], reached[1]]))
        s.log("/psi", rr.Scalars(psi))
        values = dict(zip(SPATIAL.pressures + SPATIAL.shape, [*pressures, *reached], strict=True))
        node = self.som.bmu([[values[n] for n in self._names]])
        s.log(
            "/lattice/bmu", rr.Points3D(self._lattice_xyz(node), radii=0.6, colors=[[53, 208, 255]])
        )
        self.step += 1

    def step_logger(self, target: NDArray):
        """An ``on_step`` callback for :meth:`pdmap.control.Controller.reach` of a spatial
        controller, logging every iteration towards ``target`` (a new waypoint on the
        ``target`` timeline)."""
        target = _finite("target", target, 3, "(λ [mm], κx, κy [1/mm])")
        self.target += 1

        def on_step(step: Any, sample: Any) -> None:
            self.log_step(
                sample.capture.frames,
                target,
                step.measured,
                step.pressures_kpa,
                step.error_pct,
                step.true,
            )

        return on_step
