"""How recorded frames are measured: as they come from a camera, or with seeded camera noise.

A simulated rig's frames are noise-free (so recordings stay small); their
measurement adds the sensor noise first, drawn from (seed, frame number), so a
replay gives the same dataset whatever order or subset of frames it sees.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from pdmap import vision, vision3d
from pdmap.hardware import render
from pdmap.hardware.camera import Frameset
from pdmap.vision import Calibration, Measurement
from pdmap.vision3d import SpatialCalibration, SpatialMeasurement


def noisy_measure(
    calibration: Calibration | SpatialCalibration,
    seed: int,
    grey_sigma: float = 4.0,
    depth_sigma_mm: float = 1.0,
) -> Callable[[Frameset], Measurement | SpatialMeasurement]:
    """A frame measurer that first adds seeded camera noise (for noise-free recordings):
    :func:`pdmap.vision.measure`, or :func:`pdmap.vision3d.measure` for a spatial calibration.

    The noise of each frame (σ ``grey_sigma`` grey levels on colour, ``depth_sigma_mm`` on
    depth) is set by (seed, frame number) (:class:`render.CameraNoise`), so a replay gives
    the same dataset whatever order or subset of frames it sees.
    """

    noise = render.CameraNoise(seed, grey_sigma, depth_sigma_mm)
    measured = vision3d.measure if isinstance(calibration, SpatialCalibration) else vision.measure

    def measure(frames: Frameset) -> Measurement | SpatialMeasurement:
        frames.color_bgr, frames.depth_raw = noise(
            frames.color_bgr, frames.depth_raw, frames.frame_number
        )
        return measured(frames, calibration)

    return measure


class ExampleFrames:
    """Keeps copies of a few chosen frames (and their measurements) during a replay."""

    def __init__(self, rows: ArrayLike) -> None:
        self.rows = {int(r) for r in np.asarray(rows).ravel()}
        self.frames: dict[int, tuple[Frameset, Measurement]] = {}

    def __call__(self, row: int, frames: Frameset, measurement: Measurement) -> None:
        if row in self.rows:
            self.frames[row] = (frames, measurement)
