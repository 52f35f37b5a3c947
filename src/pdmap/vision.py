"""Measure backbone length λ and signed curvature κ from one camera frame.

Method: segment the body (orange) and the tip marker
(green) by colour; the marker's centroid is the tip. Calibrated once per
rig: the base point b in the image and the base tangent t; n is t turned
towards where the tip moves under p1 alone, so κ > 0 is pdmap's sign. With
d = (tip - b) in mm (mm/px = Z/fx, Z the median depth over the body) and
a = t·d, c = n·d, the constant-curvature arc through b with tangent t gives::

    κ = 2c / |d|²,   λ = atan2(κ a, 1 - κ c) / κ   (→ a as κ → 0).

A frame is flagged (``found = False`` with a reason), never measured, when:
the body or the marker is not found; colour and depth differ in size; more
than one green region is seen (a second marker, a green object, a green patch
on the body); the body does not run connected from the base to the marker or
goes on past it (the marker is not at the tip); the fitted arc leaves the
body; or λ, κ fall outside the calibration's workspace (a depth scale off by
an order of magnitude gives a length ten times too long or too short).

The colour rules are parameters (:class:`Segmentation`), so a robot that is
not orange with a green tip can be measured; :func:`mask_overlay` shows what
they select on a frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from pdmap.hardware.camera import Frameset
from pdmap.physics.kinematics import arc_offsets


@dataclass(frozen=True)
class Segmentation:
    """Colour rules on 8-bit BGR pixels (defaults: an orange body and a green tip marker).

    Body: R − B > ``body_red_minus_blue`` and R > ``body_red_min``.
    Marker: G − max(R, B) > ``marker_green_margin`` and G > ``marker_green_min``.
    ``channels`` reorders the image first, e.g. ``(1, 0, 2)`` to treat a green
    body as red: the rule's "red" is the image channel ``channels[2]``.
    """

    body_red_minus_blue: int = 110
    body_red_min: int = 150
    marker_green_margin: int = 80
    marker_green_min: int = 120
    body_channels: tuple[int, int, int] = (0, 1, 2)
    marker_channels: tuple[int, int, int] = (0, 1, 2)

    def __post_init__(self) -> None:
        for name in (
            "body_red_minus_blue",
            "body_red_min",
            "marker_green_margin",
            "marker_green_min",
        ):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | np.integer)
                or not -255 <= value <= 255
            ):
                raise ValueError(
                    f"{name} must be an integer grey level in -255 .. 255, got {value!r}"
                )
        for name in ("body_channels", "marker_channels"):
            if sorted(getattr(self, name)) != [0, 1, 2]:
                raise ValueError(
                    f"{name} must be a permutation of (0, 1, 2), got {getattr(self, name)!r}"
                )


#: How far the body's apparent width may stray from its diameter (relative).
WIDTH_TOLERANCE = 0.25
#: How far the marker's area may stray from a disk of its diameter (relative).
MARKER_AREA_TOLERANCE = 0.35
#: How far from the calibrated base the body's middle may begin, in body widths.
BASE_TOLERANCE = 0.25
#: A body rule that matches more of the image than this has found the background.
MAX_BODY_SHARE = 0.4


@dataclass(frozen=True)
class Calibration:
    """Where the robot's base is in the image, which way is 'right' (κ > 0), and what
    shapes are plausible (the workspace a measurement must fall in)."""

    base_px: tuple[float, float]
    tangent: tuple[float, float] = (0.0, 1.0)  # image direction from the base into the robot
    normal: tuple[float, float] = (-1.0, 0.0)  # image direction the tip moves under p1 alone
    mm_per_px: float | None = None  # fixed scale; None: Z / fx from the depth over the body
    lambda_range_mm: tuple[float, float] = (30.0, 500.0)  # plausible backbone lengths
    max_abs_kappa_per_mm: float = 0.05  # plausible curvature (a 20 mm bend radius)
    segmentation: Segmentation = field(default_factory=Segmentation)
    #: The body's outer diameter; when given, the body's apparent width at the measured
    #: scale must match it within WIDTH_TOLERANCE (a depth scale or focal length gone wrong)
    body_diameter_mm: float | None = None
    #: The tip marker's diameter; when given, the marker's area at the measured scale must
    #: match it within MARKER_AREA_TOLERANCE (a half-hidden marker, a green patch merged in)
    marker_diameter_mm: float | None = None

    def __post_init__(self) -> None:
        t, n = np.asarray(self.tangent, float), np.asarray(self.normal, float)
        if not (np.isclose(t @ t, 1) and np.isclose(n @ n, 1) and abs(t @ n) < 1e-9):
            raise ValueError("calibration tangent and normal must be orthogonal unit vectors")
        lo, hi = self.lambda_range_mm
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
            raise ValueError(
                f"lambda_range_mm must be (low, high) with 0 <= low < high, got {self.lambda_range_mm}"
            )
        if not (np.isfinite(self.max_abs_kappa_per_mm) and self.max_abs_kappa_per_mm > 0):
            raise ValueError(
                f"max_abs_kappa_per_mm must be positive, got {self.max_abs_kappa_per_mm}"
            )
        for name in ("mm_per_px", "body_diameter_mm", "marker_diameter_mm"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, got {value}")


@dataclass(frozen=True)
class Measurement:
    """λ and κ of one frame, or why the frame was flagged (``found = False``)."""

    found: bool
    lambda_mm: float = np.nan
    kappa_per_mm: float = np.nan
    tip_px: tuple[float, float] = (np.nan, np.nan)
    reason: str = ""
    arc_px: NDArray[np.float64] | None = field(default=None, compare=False)  # fitted arc, (n, 2)


def body_mask(color_bgr: NDArray[np.uint8], rules: Segmentation | None = None) -> NDArray[np.bool_]:
    """Body pixels (default orange: red high, blue low)."""
    rules = rules or Segmentation()
    planes = cv2.split(color_bgr)
    blue, red = planes[rules.body_channels[0]], planes[rules.body_channels[2]]
    return (_difference(red, blue) > rules.body_red_minus_blue) & (red > rules.body_red_min)


def marker_mask(
    color_bgr: NDArray[np.uint8], rules: Segmentation | None = None
) -> NDArray[np.bool_]:
    """Marker pixels (default green: green well above red and blue)."""
    rules = rules or Segmentation()
    planes = cv2.split(color_bgr)
    blue, green, red = (planes[k] for k in rules.marker_channels)
    return (_difference(green, cv2.max(blue, red)) > rules.marker_green_margin) & (
        green > rules.marker_green_min
    )


def _difference(a: NDArray[np.uint8], b: NDArray[np.uint8]) -> NDArray[np.int16]:
    """a - b of two channels as signed integers, in one pass (it may be negative)."""
    return cv2.subtract(a, b, dtype=cv2.CV_16S)


def mask_overlay(
    color_bgr: NDArray[np.uint8], rules: Segmentation | None = None
) -> NDArray[np.uint8]:
    """The frame with the body mask tinted blue and the marker mask magenta (RGB, for imshow):
    check a :class:`Segmentation` on one frame of a new robot before recording with it."""
    rgb = color_bgr[..., ::-1].astype(np.float64) * 0.5
    rgb[body_mask(color_bgr, rules)] = (40, 90, 255)
    rgb[marker_mask(color_bgr, rules)] = (255, 0, 255)
    return rgb.astype(np.uint8)


def _bounding_box(mask: NDArray[np.bool_]) -> tuple[slice, slice]:
    """Rows and columns of the smallest window holding every pixel of ``mask`` (labelling
    connected regions there instead of in the whole frame finds the same regions)."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return slice(0, 0), slice(0, 0)
    return slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1)


def _regions(mask: NDArray[np.bool_]) -> tuple[int, NDArray, NDArray, NDArray, tuple[int, int]]:
    """``cv2.connectedComponentsWithStats`` (8-connected) of ``mask`` inside its bounding box:
    count, labels and stats of the window, centroids in frame pixels, the window's origin (x, y)."""
    rows, cols = _bounding_box(mask)
    window = np.ascontiguousarray(mask[rows, cols], dtype=np.uint8)
    if window.size == 0:
        return 1, window, np.zeros((1, 5), np.int32), np.zeros((1, 2)), (0, 0)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(window, 8)
    origin = (cols.start, rows.start)
    return n, labels, stats, centroids + np.asarray(origin, dtype=float), origin


def _blobs(mask: NDArray[np.bool_], min_pixels: int) -> tuple[NDArray, NDArray]:
    """Areas and centroids (frame pixels) of the connected regions of at least ``min_pixels``."""
    n, _, stats, centroids, _ = _regions(mask)
    keep = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= min_pixels]
    return stats[keep, cv2.CC_STAT_AREA], centroids[keep]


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
    depth = frames.depth_raw[mask] * (frames.depth_scale_m * 1e3)  # the body's pixels only
    depth = depth[depth > 0]
    return float(np.median(depth)) / frames.intrinsics.fx


def measure(frames: Frameset, calibration: Calibration, min_pixels: int = 30) -> Measurement:
    """λ and signed κ of the robot in one frameset, or a flagged measurement with its reason."""
    color, depth = frames.color_bgr, frames.depth_raw
    if depth is not None and depth.shape[:2] != color.shape[:2]:
        return Measurement(
            False,
            reason=f"colour {color.shape[1]}x{color.shape[0]} and depth "
            f"{depth.shape[1]}x{depth.shape[0]} differ in size (align depth to colour)",
        )
    rules = calibration.segmentation
    body = body_mask(color, rules)
    if body.sum() < 20 * min_pixels:
        return Measurement(False, reason="robot body not found")
    if body.mean() > MAX_BODY_SHARE:
        return Measurement(
            False,
            reason=f"the body's colour rule matches {body.mean():.0%} of the image: the "
            "background, not the robot (tighten the vision rules)",
        )
    areas, centroids = _blobs(marker_mask(color, rules), min_pixels)
    if len(areas) == 0:
        return Measurement(False, reason="tip marker not found")
    if len(areas) > 1:
        return Measurement(False, reason=f"{len(areas)} green regions: the tip marker is ambiguous")
    tip = (float(centroids[0, 0]), float(centroids[0, 1]))
    mm_per_px = scale_mm_per_px(frames, body, calibration)
    if not np.isfinite(mm_per_px) or mm_per_px <= 0:
        return Measurement(False, tip_px=tip, reason="no valid depth over the body")
    if calibration.marker_diameter_mm is not None:
        expected_px = np.pi * (calibration.marker_diameter_mm / 2.0) ** 2 / mm_per_px**2
        if abs(areas[0] / expected_px - 1.0) > MARKER_AREA_TOLERANCE:
            return Measurement(
                False,
                tip_px=tip,
                reason=f"the tip marker covers {areas[0] / expected_px:.0%} of its expected area "
                "(half hidden, or another green patch merged into it)",
            )
    problem = _body_problem(body, tip, calibration)
    if problem:
        return Measurement(False, tip_px=tip, reason=problem)
    d = (np.asarray(tip) - np.asarray(calibration.base_px)) * mm_per_px
    if np.hypot(*d) < 1.0:  # a tip on its own base: no arc to fit
        return Measurement(False, tip_px=tip, reason="the tip marker sits on the calibrated base")
    length, kappa = arc_from_tip(d, calibration)
    if calibration.body_diameter_mm is not None:
        # area / length in pixels is the apparent width, whatever the scale; at the scale
        # measured it must be the body's known diameter
        width_mm = body.sum() * mm_per_px**2 / length
        if abs(width_mm / calibration.body_diameter_mm - 1.0) > WIDTH_TOLERANCE:
            return Measurement(
                False,
                tip_px=tip,
                reason=f"the body looks {width_mm:.1f} mm wide at this scale, not its "
                f"{calibration.body_diameter_mm:g} mm (is the depth scale or focal length right?)",
            )
    lo, hi = calibration.lambda_range_mm
    if not lo <= length <= hi:
        return Measurement(
            False,
            tip_px=tip,
            reason=f"λ = {length:.1f} mm is outside the workspace "
            f"{lo:g}-{hi:g} mm (is the depth scale right?)",
        )
    if abs(kappa) > calibration.max_abs_kappa_per_mm:
        return Measurement(
            False,
            tip_px=tip,
            reason=f"|κ| = {abs(kappa):.4f} 1/mm exceeds the workspace's "
            f"{calibration.max_abs_kappa_per_mm:g} 1/mm",
        )
    # the arc must run inside the body; a stray green blob elsewhere fails this
    arc = arc_pixels(length, kappa, calibration, mm_per_px)
    pts = np.round(arc[5:-5]).astype(int)
    h, w = body.shape
    inside = (pts[:, 0] >= 0) & (pts[:, 0] < w) & (pts[:, 1] >= 0) & (pts[:, 1] < h)
    if not inside.all() or body[pts[:, 1], pts[:, 0]].mean() < 0.9:
        return Measurement(False, tip_px=tip, reason="fitted arc leaves the body", arc_px=arc)
    return Measurement(True, length, kappa, tip, arc_px=arc)


def _body_problem(
    body: NDArray[np.bool_], tip: tuple[float, float], calibration: Calibration
) -> str:
    """Why the body and the marker do not form one robot from the base to the tip, or "".

    The largest body region must start at the calibrated base (within a few body
    widths) and must not go on along the base tangent past the marker by more
    than about a body width (then the marker is not at the tip). Along the
    tangent an arc is monotonic up to a quarter turn, beyond any soft
    segment's workspace here.
    """
    _, labels, stats, _, origin = _regions(body)
    main = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    ys, xs = np.nonzero(labels == main)
    pixels = np.column_stack([xs, ys]) + np.asarray(origin) - np.asarray(calibration.base_px)
    tip_offset = np.asarray(tip) - np.asarray(calibration.base_px)
    along = pixels @ np.asarray(calibration.tangent)
    width = stats[main, cv2.CC_STAT_AREA] / max(1.0, float(np.ptp(along)))  # body diameter [px]
    if np.hypot(pixels[:, 0], pixels[:, 1]).min() > 3.0 * width + 5.0:
        return "the body does not start at the calibrated base"
    # where the body begins, its middle must be the calibrated base (a base a few pixels off
    # bends every arc fitted from it)
    start = (along >= 0) & (along <= width)
    if start.sum() > 10:
        lateral = float(np.median(pixels[start] @ np.asarray(calibration.normal)))
        if abs(lateral) > BASE_TOLERANCE * width:
            return (
                f"the body begins {abs(lateral):.0f} px beside the calibrated base "
                "(recalibrate base_px)"
            )
    if along.max() - tip_offset @ np.asarray(calibration.tangent) > width:
        return "the body goes on past the green marker: the marker is not at the tip"
    return ""
