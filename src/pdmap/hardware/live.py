"""Measuring a rig as it runs: one sample at a time, through the rig interface and the vision step.

The same path as a recorded session (command, advance, capture, measure),
without writing a session folder: what recalibration and control need on the
lab rig and on the simulated one alike.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import vision, vision3d
from pdmap.acquisition import babbling, session
from pdmap.acquisition.schema import PLANAR
from pdmap.hardware.camera import Frameset
from pdmap.hardware.rig import Capture, Rig
from pdmap.vision import Measurement
from pdmap.vision3d import SpatialCalibration, SpatialMeasurement


@dataclass
class Sample:
    """One measured state: pressures at the valves (commanded where the rig reads none), and
    the shape: λ, κ (planar vision) or λ, κx, κy (:mod:`pdmap.vision3d`)."""

    pressures_kpa: NDArray[np.float64]  # (3,)
    measurement: Measurement | SpatialMeasurement
    capture: Capture

    @property
    def found(self) -> bool:
        return self.measurement.found

    @property
    def q(self) -> NDArray[np.float64]:
        """[λ mm, κ 1/mm] (planar), or [λ mm, κx 1/mm, κy 1/mm] measured in 3-D; NaN when the
        frame was not measured."""
        m = self.measurement
        if isinstance(m, SpatialMeasurement):
            q = [m.lambda_mm, m.kappa_x_per_mm, m.kappa_y_per_mm]
        else:
            q = [m.lambda_mm, m.kappa_per_mm]
        return np.array(q, dtype=float) if m.found else np.full(len(q), np.nan)


def frame_measurer(
    rig: Rig, noise_seed: int | None = 0
) -> Callable[[Frameset], Measurement | SpatialMeasurement]:
    """How a rig's frames are measured: with seeded camera noise on a simulated rig
    (its frames are noise-free), as they come on the lab rig; by :mod:`pdmap.vision`, or by
    :mod:`pdmap.vision3d` where the rig's calibration is a 3-D one."""
    if rig.noise_free_frames and noise_seed is not None:
        return session.noisy_measure(rig.calibration, noise_seed)
    measured = (
        vision3d.measure if isinstance(rig.calibration, SpatialCalibration) else vision.measure
    )
    return lambda frames: measured(frames, rig.calibration)


def sample(
    rig: Rig,
    pressures_kpa: ArrayLike,
    settle_s: float,
    measure: Callable[[Frameset], Measurement | SpatialMeasurement],
) -> Sample:
    """Command pressures (clamped by the rig), wait ``settle_s``, capture and measure."""
    sent = rig.command(pressures_kpa)
    rig.advance(settle_s)
    capture = rig.capture()
    actual = capture.actual_kpa if capture.actual_kpa is not None else sent
    return Sample(np.asarray(actual, dtype=float), measure(capture.frames), capture)


def babble(
    rig: Rig, times_s: ArrayLike, commands_kpa: ArrayLike, noise_seed: int = 0
) -> NDArray[np.float64]:
    """Run a babbling schedule and return its training vectors [p1, p23, λ, κ] ``(n, 4)``
    (:data:`pdmap.acquisition.schema.PLANAR`, p23 the mean of p2 and p3, as a recording's dataset):
    pressures at the valves, deformations measured by vision (unmeasured frames dropped)."""
    if isinstance(rig.calibration, SpatialCalibration):
        raise TypeError(
            "live.babble gives planar vectors [p1, p23, λ, κ]; this rig measures (λ, κx, κy) in "
            "3-D: record a spatial session (pdmap.acquisition.session) or use "
            "pdmap.analysis.spatial.record"
        )
    times, commands = babbling.checked_schedule(times_s, commands_kpa, least=2)
    steps = np.diff(times, append=times[-1] + (times[-1] - times[0]) / (len(times) - 1))
    measure = frame_measurer(rig, noise_seed)
    pressures, shapes = [], []
    for command, step in zip(commands, steps, strict=True):
        taken = sample(rig, command, float(step), measure)
        if taken.found:
            pressures.append(taken.pressures_kpa)
            shapes.append(taken.q)
    if not pressures:
        return np.empty((0, len(PLANAR)))
    return PLANAR.vector(np.array(pressures), np.array(shapes))
