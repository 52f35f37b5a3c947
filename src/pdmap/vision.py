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
    return _body_pixels(cv2.split(color_bgr), rules or Segmentation())


def marker_mask(
    color_bgr: NDArray[np.uint8], rules: Segmentation | None = None
) -> NDArray[np.bool_]:
    """Marker pixels (default green: green well above red and blue)."""
    return _marker_pixels(cv2.split(color_bgr), rules or Segmentation())


def _body_pixels(planes: tuple[NDArray[np.uint8], ...], rules: Segmentation) -> NDArray[np.bool_]:
    """:func:`body_mask` of a frame split into its three channel planes."""
    blue, red = planes[rules.body_channels[0]], planes[rules.body_channels[2]]
    return _both(_exceeds(red, blue, rules.body_red_minus_blue), _above(red, rules.body_red_min))


def _marker_pixels(planes: tuple[NDArray[np.uint8], ...], rules: Segmentation) -> NDArray[np.bool_]:
    """:func:`marker_mask` of a frame split into its three channel planes."""
    blue, green, red = (planes[k] for k in rules.marker_channels)
    return _both(
        _exceeds(green, cv2.max(blue, red), rules.marker_green_margin),
        _above(green, rules.marker_green_min),
    )


def _above(a: NDArray[np.uint8], level: int) -> NDArray[np.uint8]:
    """1 where a > level, else 0 (``level`` any integer in -255 .. 255)."""
    return cv2.threshold(a, level, 1, cv2.THRESH_BINARY)[1]


def _exceeds(a: NDArray[np.uint8], b: NDArray[np.uint8], margin: int) -> NDArray[np.uint8]:
    """1 where a − b > margin, else 0, on 8-bit channels without a signed copy: for margin >= 0
    the saturating difference a ⊖ b (0 where b >= a) exceeds it exactly where a − b does; for
    margin < 0, a − b > margin is b − a < −margin, i.e. b ⊖ a <= −margin − 1."""
    if margin >= 0:
        return cv2.threshold(cv2.subtract(a, b), margin, 1, cv2.THRESH_BINARY)[1]
    return cv2.threshold(cv2.subtract(b, a), -margin - 1, 1, cv2.THRESH_BINARY_INV)[1]


def _both(a: NDArray[np.uint8], b: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """The pixels where two 0/1 masks are both 1, as booleans."""
    return cv2.bitwise_and(a, b).view(np.bool_)


def _candidate_window(color_bgr: NDArray[np.uint8], rules: Segmentation) -> tuple[slice, slice]:
    """Rows and columns of a window of the frame that holds every body and marker pixel.

    Either rule needs a channel well below full scale: a body pixel has its rule's
    blue below red − ``body_red_minus_blue`` <= 255 − ``body_red_minus_blue``, a marker
    pixel its blue and red below 255 − ``marker_green_margin``. The window is the
    bounding box of the pixels with some channel at most 254 − the smaller margin (the
    robot and its mount on a light background): the rows whose darkest byte is that
    dark, then the columns of those rows; the colour rules then run inside it only. A
    margin below 0 bounds nothing: the window is the whole frame. An empty window
    (0 x 0) has no body and no marker.
    """
    height, width = color_bgr.shape[:2]
    limit = 254 - min(rules.body_red_minus_blue, rules.marker_green_margin)
    if limit >= 255:
        return slice(0, height), slice(0, width)
    rows = np.flatnonzero(color_bgr.reshape(height, -1).min(axis=1) <= limit)
    if rows.size == 0:
        return slice(0, 0), slice(0, 0)
    band = color_bgr[rows[0] : rows[-1] + 1].reshape(-1, width * 3)
    cols = np.flatnonzero(band.min(axis=0).reshape(width, 3).min(axis=1) <= limit)
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


def mask_overlay(
    color_bgr: NDArray[np.uint8], rules: Segmentation | None = None
) -> NDArray[np.uint8]:
    """The frame with the body mask tinted blue and the marker mask magenta (RGB, for imshow):
    check a :class:`Segmentation` on one frame of a new robot before recording with it."""
    rgb = color_bgr[..., ::-1].astype(np.float64) * 0.5
    rgb[body_mask(color_bgr, rules)] = (40, 90, 255)
    rgb[marker_mask(color_bgr, rules)] = (255, 0, 255)
    return rgb.astype(np.uint8)


def _blobs(
    mask: NDArray[np.bool_], min_pixels: int, origin: tuple[int, int] = (0, 0)
) -> tuple[NDArray, NDArray]:
    """Areas and centroids (frame pixels) of the connected regions (8-connected) of at least
    ``min_pixels``, ``mask`` covering the frame from pixel ``origin`` (x, y) on. They are
    labelled inside the mask's bounding box, where they are the regions of the whole frame."""
    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
    if w == 0:
        return np.zeros(0, np.int32), np.zeros((0, 2))
    box = np.ascontiguousarray(mask[y : y + h, x : x + w], dtype=np.uint8)
    n, _, stats, centroids = cv2.connectedComponentsWithStats(box, 8)
    keep = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= min_pixels]
    corner = np.asarray((origin[0] + x, origin[1] + y), dtype=float)
    return stats[keep, cv2.CC_STAT_AREA], centroids[keep] + corner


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


def scale_mm_per_px(
    frames: Frameset,
    mask: NDArray[np.bool_],
    calibration: Calibration,
    origin: tuple[int, int] = (0, 0),
) -> float:
    """Millimetres per pixel at the body: the calibration's fixed scale, else the median
    depth over the pixels of ``mask`` (the body; 0, no depth, left out) divided by fx.
    ``mask`` covers the frame from pixel ``origin`` (x, y) on (the whole frame by default)."""
    if calibration.mm_per_px is not None:
        return calibration.mm_per_px
    x, y = origin
    raw = frames.depth_raw[y : y + mask.shape[0], x : x + mask.shape[1]][mask]  # the body's
    return _median(raw[raw > 0], frames.depth_scale_m * 1e3) / frames.intrinsics.fx


def _median(values: NDArray, scale: float = 1.0) -> float:
    """``np.median(values * scale)`` for ``scale`` > 0, from one partition of ``values`` (no
    scaled copy, no check for NaN): the middle order statistic times ``scale``, or the mean
    of the two middle ones. Rounding keeps the order of the products, so the order
    statistics of the scaled values are those of ``values``, scaled. NaN for no values."""
    n = len(values)
    if n == 0:
        return float("nan")
    k = n // 2
    if n % 2:
        return float(np.partition(values, k)[k]) * scale
    low, high = np.partition(values, (k - 1, k))[k - 1 : k + 1]
    return (float(low) * scale + float(high) * scale) / 2.0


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
    # the rules run only in the window that can hold body or marker pixels (the same masks)
    rows, cols = _candidate_window(color, rules)
    window, origin = color[rows, cols], (cols.start, rows.start)
    if window.size == 0:
        return Measurement(False, reason="robot body not found")
    # one copy of the window: OpenCV splits a contiguous image several times faster than a view
    planes = cv2.split(np.ascontiguousarray(window))
    body = _body_pixels(planes, rules)
    body_pixels = cv2.countNonZero(body.view(np.uint8))
    if body_pixels < 20 * min_pixels:
        return Measurement(False, reason="robot body not found")
    share = body_pixels / (color.shape[0] * color.shape[1])
    if share > MAX_BODY_SHARE:
        return Measurement(
            False,
            reason=f"the body's colour rule matches {share:.0%} of the image: the "
            "background, not the robot (tighten the vision rules)",
        )
    areas, centroids = _blobs(_marker_pixels(planes, rules), min_pixels, origin)
    if len(areas) == 0:
        return Measurement(False, reason="tip marker not found")
    if len(areas) > 1:
        return Measurement(False, reason=f"{len(areas)} green regions: the tip marker is ambiguous")
    tip = (float(centroids[0, 0]), float(centroids[0, 1]))
    mm_per_px = scale_mm_per_px(frames, body, calibration, origin)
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
    problem = _body_problem(body, origin, tip, calibration)
    if problem:
        return Measurement(False, tip_px=tip, reason=problem)
    d = (np.asarray(tip) - np.asarray(calibration.base_px)) * mm_per_px
    if np.hypot(*d) < 1.0:  # a tip on its own base: no arc to fit
        return Measurement(False, tip_px=tip, reason="the tip marker sits on the calibrated base")
    length, kappa = arc_from_tip(d, calibration)
    if calibration.body_diameter_mm is not None:
        # area / length in pixels is the apparent width, whatever the scale; at the scale
        # measured it must be the body's known diameter
        width_mm = body_pixels * mm_per_px**2 / length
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
    h, w = color.shape[:2]
    inside = (pts[:, 0] >= 0) & (pts[:, 0] < w) & (pts[:, 1] >= 0) & (pts[:, 1] < h)
    if not inside.all() or _covered(body, origin, pts).mean() < 0.9:
        return Measurement(False, tip_px=tip, reason="fitted arc leaves the body", arc_px=arc)
    return Measurement(True, length, kappa, tip, arc_px=arc)


def _covered(
    mask: NDArray[np.bool_], origin: tuple[int, int], points_px: NDArray[np.int64]
) -> NDArray[np.bool_]:
    """Whether each frame pixel (x, y) of ``points_px`` is in ``mask``, which covers the frame
    from pixel ``origin`` on (False outside it)."""
    x, y = points_px[:, 0] - origin[0], points_px[:, 1] - origin[1]
    within = (x >= 0) & (x < mask.shape[1]) & (y >= 0) & (y < mask.shape[0])
    covered = np.zeros(len(points_px), dtype=bool)
    covered[within] = mask[y[within], x[within]]
    return covered


def _body_problem(
    body: NDArray[np.bool_],
    origin: tuple[int, int],
    tip: tuple[float, float],
    calibration: Calibration,
) -> str:
    """Why the body and the marker do not form one robot from the base to the tip, or "".

    The largest body region must start at the calibrated base (within a few body
    widths) and must not go on along the base tangent past the marker by more
    than about a body width (then the marker is not at the tip). Along the
    tangent an arc is monotonic up to a quarter turn, beyond any soft
    segment's workspace here. ``body`` covers the frame from pixel ``origin`` (x, y) on.
    """
    # the regions in the body's bounding box, labelled as cv2.connectedComponentsWithStats
    # does; their areas counted from the labels where there are several (several times
    # faster than its statistics), the mask's own count where the body is one region
    x, y, w, h = cv2.boundingRect(body.view(np.uint8))
    box = np.ascontiguousarray(body[y : y + h, x : x + w], dtype=np.uint8)
    n, labels = cv2.connectedComponents(box, connectivity=8)
    if n == 2:
        main, area, region = 1, cv2.countNonZero(box), box
    else:
        areas = np.bincount(labels.ravel(), minlength=n)
        main = 1 + int(np.argmax(areas[1:]))
        area, region = areas[main], cv2.compare(labels, main, cv2.CMP_EQ)
    points = cv2.findNonZero(region).reshape(-1, 2)  # (x, y) in the box, row by row
    # the region's pixels from the base, one coordinate at a time (whole numbers: exact)
    bx, by = calibration.base_px
    px = points[:, 0].astype(np.float64)
    px += origin[0] + x
    px -= bx
    py = points[:, 1].astype(np.float64)
    py += origin[1] + y
    py -= by
    (tx, ty), (nx, ny) = calibration.tangent, calibration.normal
    along = px * tx + py * ty
    width = area / max(1.0, float(np.ptp(along)))  # body diameter [px]
    if float((px * px + py * py).min()) > (3.0 * width + 5.0) ** 2:
        return "the body does not start at the calibrated base"
    # where the body begins, its middle must be the calibrated base (a base a few pixels off
    # bends every arc fitted from it)
    start = (along >= 0) & (along <= width)
    if np.count_nonzero(start) > 10:
        lateral = _median(px[start] * nx + py[start] * ny)
        if abs(lateral) > BASE_TOLERANCE * width:
            return (
                f"the body begins {abs(lateral):.0f} px beside the calibrated base "
                "(recalibrate base_px)"
            )
    tip_along = (tip[0] - bx) * tx + (tip[1] - by) * ty
    if along.max() - tip_along > width:
        return "the body goes on past the green marker: the marker is not at the tip"
    return ""
