"""Measure backbone length λ and signed curvature κ from one camera frame.

Method (research note §7): segment the body (orange) and the tip marker
(green) by colour; the marker's centroid is the tip. Calibrated once per
rig: the base point b in the image and the base tangent t; n is t turned
towards where the tip moves under p1 alone, so κ > 0 is pdmap's sign. With
d = (tip - b) in mm (mm/px = Z/fx, Z the median depth over the body) and
a = t·d, c = n·d, the constant-curvature arc through b with tangent t gives

    κ = 2c / |d|²,   λ = atan2(κ a, 1 - κ c) / κ   (→ a as κ → 0).

A frame where the body or the marker is not found, or where the fitted arc
leaves the body, is flagged (``found = False`` with a reason), never measured.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from pdmap.camera import Frameset
from pdmap.kinematics import arc_offsets


@dataclass(frozen=True)
class Calibration:
    """Where the robot's base is in the image and which way is 'right' (κ > 0)."""

    base_px: tuple[float, float]
    tangent: tuple[float, float] = (0.0, 1.0)  # image direction from the base into the robot
    normal: tuple[float, float] = (-1.0, 0.0)  # image direction the tip moves under p1 alone
    mm_per_px: float | None = None  # fixed scale; None: Z / fx from the depth over the body

    def __post_init__(self) -> None:
        t, n = np.asarray(self.tangent, float), np.asarray(self.normal, float)
        if not (np.isclose(t @ t, 1) and np.isclose(n @ n, 1) and abs(t @ n) < 1e-9):
            raise ValueError("calibration tangent and normal must be orthogonal unit vectors")


@dataclass(frozen=True)
class Measurement:
    """λ and κ of one frame, or why the frame was flagged (``found = False``)."""

    found: bool
    lambda_mm: float = np.nan
    kappa_per_mm: float = np.nan
    tip_px: tuple[float, float] = (np.nan, np.nan)
    reason: str = ""
    arc_px: NDArray[np.float64] | None = field(default=None, compare=False)  # fitted arc, (n, 2)


def body_mask(color_bgr: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Orange pixels: red high, blue low."""
    c = color_bgr.astype(np.int16)
    return (c[..., 2] - c[..., 0] > 110) & (c[..., 2] > 150)


def marker_mask(color_bgr: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Green pixels: green well above red and blue."""
    c = color_bgr.astype(np.int16)
    return (c[..., 1] - np.maximum(c[..., 0], c[..., 2]) > 80) & (c[..., 1] > 120)


def _largest_blob_centroid(mask: NDArray[np.bool_], min_pixels: int) -> tuple[float, float] | None:
    n, _labels, stats, centroids = cv2.connectedComponentsWithStats(mask.astype(np.uint8), 8)
    if n < 2:
        return None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[best, cv2.CC_STAT_AREA] < min_pixels:
        return None
    return float(centroids[best, 0]), float(centroids[best, 1])


def arc_from_tip(displacement_mm: NDArray, calibration: Calibration) -> tuple[float, float]:
    """(λ, κ) of the constant-curvature arc from the base to a tip displacement d [mm]."""
    a = float(np.asarray(calibration.tangent) @ displacement_mm)
    c = float(np.asarray(calibration.normal) @ displacement_mm)
    kappa = 2.0 * c / (a * a + c * c)
    if abs(kappa) * np.hypot(a, c) < 1e-12:
        return a, kappa
    return float(np.arctan2(kappa * a, 1.0 - kappa * c) / kappa), kappa


def arc_pixels(
    length_mm: float,
    kappa_per_mm: float,
    calibration: Calibration,
    mm_per_px: float,
    n_points: int = 40,
) -> NDArray[np.float64]:
    """Image points ``(n, 2)`` of the arc (λ, κ) drawn from the calibrated base."""
    u, v = arc_offsets(np.linspace(0.0, length_mm, n_points), kappa_per_mm)
    t, n = np.asarray(calibration.tangent), np.asarray(calibration.normal)
    return np.asarray(calibration.base_px) + (np.outer(v, t) + np.outer(u, n)) / mm_per_px


def scale_mm_per_px(frames: Frameset, mask: NDArray[np.bool_], calibration: Calibration) -> float:
    if calibration.mm_per_px is not None:
        return calibration.mm_per_px
    depth = frames.depth_mm[mask]
    depth = depth[depth > 0]
    return float(np.median(depth)) / frames.intrinsics.fx


def measure(frames: Frameset, calibration: Calibration, min_pixels: int = 30) -> Measurement:
    """λ and signed κ of the robot in one frameset, or a flagged measurement."""
    body = body_mask(frames.color_bgr)
    if body.sum() < 20 * min_pixels:
        return Measurement(False, reason="robot body not found")
    tip = _largest_blob_centroid(marker_mask(frames.color_bgr), min_pixels)
    if tip is None:
        return Measurement(False, reason="tip marker not found")
    mm_per_px = scale_mm_per_px(frames, body, calibration)
    if not np.isfinite(mm_per_px) or mm_per_px <= 0:
        return Measurement(False, tip_px=tip, reason="no valid depth over the body")
    d = (np.asarray(tip) - np.asarray(calibration.base_px)) * mm_per_px
    length, kappa = arc_from_tip(d, calibration)
    # the arc must run inside the body; a stray green blob elsewhere fails this
    arc = arc_pixels(length, kappa, calibration, mm_per_px)
    pts = np.round(arc[5:-5]).astype(int)
    h, w = body.shape
    inside = (pts[:, 0] >= 0) & (pts[:, 0] < w) & (pts[:, 1] >= 0) & (pts[:, 1] < h)
    if not inside.all() or body[pts[:, 1], pts[:, 0]].mean() < 0.9:
        return Measurement(False, tip_px=tip, reason="fitted arc leaves the body", arc_px=arc)
    return Measurement(True, length, kappa, tip, arc_px=arc)
