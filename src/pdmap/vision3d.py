"""Measure (λ, κx, κy) in 3-D from one colour + depth frame and a calibrated camera pose.

The planar step (:mod:`pdmap.vision`) sees one bending plane; here the depth
camera sees the segment bent in any direction ψ. Method:

1. segment the body (orange) and the tip marker (a green ball on the tip face)
   by colour (:class:`pdmap.vision.Segmentation`);
2. back-project their pixels (u, v) with the depth Z and the intrinsics::

       X_c = Z ((u − ppx)/fx, (v − ppy)/fy, 1),

   and take them into the base frame with the calibrated pose,
   x = Rᵀ (X_c − t) (:class:`CameraPose`: X_c = R x + t);
3. fit a ball of the marker's known radius r_m to the marker's points (its
   centre c, least squares on the distances ``|x_i − c| − r_m``);
4. the ball sits on the tip face, its centre r_m beyond the tip along the tip
   tangent, so tip = c − r_m t(λ, κ, ψ); with the arc from the tip
   (:func:`arc_from_tip`) this is solved by fixed-point iteration;
5. check the arc against the body's points: they must lie on the surface of the
   tube of radius R around it and cover it from the base to the tip.

A frame is flagged (``found = False`` with the reason), never guessed, when the
body or the marker is not seen, the marker is mostly hidden (the tip bent away
from the camera, behind the body), the depth is invalid (zero) over the body or
the marker, the marker is no ball of its radius, the body does not follow the
arc or is hidden over part of it, runs off the image, or λ and κ fall outside
the workspace.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.hardware.camera import Frameset
from pdmap.physics.kinematics import arc_offsets
from pdmap.vision import Segmentation, body_mask, marker_mask


def _array(name: str, value: ArrayLike, shape: tuple[int, ...], what: str) -> NDArray:
    """``value`` as a finite float array of ``shape``, or a ValueError naming ``name``."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be {what}, got {value!r}") from error
    if array.shape != shape or not np.isfinite(array).all():
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return array


def _vector(name: str, value: ArrayLike) -> NDArray[np.float64]:
    return _array(name, value, (3,), "three finite numbers")


@dataclass(frozen=True)
class CameraPose:
    """Where the robot's base frame is in camera coordinates: X_c = R x + t.

    ``rotation`` R (rows: the camera's x (image right), y (image down) and z (the
    optical axis) in base coordinates) must be a proper rotation, RᵀR = I and
    det R = +1 (a mirror image is refused); ``translation_mm`` t is the base
    origin in camera coordinates [mm].
    """

    rotation: tuple[tuple[float, float, float], ...]
    translation_mm: tuple[float, float, float]

    def __post_init__(self) -> None:
        r = _array("rotation", self.rotation, (3, 3), "a finite 3x3 matrix")
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6):
            raise ValueError(
                "rotation must be orthonormal (RᵀR = I): rows of unit length, at right angles"
            )
        if np.linalg.det(r) < 0:
            raise ValueError(
                "rotation has det −1: a mirror image, not a camera pose (one axis has the wrong sign)"
            )
        t = _vector("translation_mm", self.translation_mm)
        # stored as tuples of floats, whatever sequences or arrays were given (hashable, JSON)
        object.__setattr__(self, "rotation", tuple(map(tuple, r.tolist())))
        object.__setattr__(self, "translation_mm", tuple(t.tolist()))

    @classmethod
    def look_at(
        cls, eye_mm: ArrayLike, target_mm: ArrayLike, down: ArrayLike = (0.0, 0.0, 1.0)
    ) -> CameraPose:
        """A camera at ``eye_mm`` looking at ``target_mm`` (base frame [mm]), image down as
        close to ``down`` as it can be: z_c = (target − eye)/‖·‖, y_c = down − (down·z_c) z_c
        normalised, x_c = y_c × z_c; R has rows x_c, y_c, z_c and t = −R eye."""
        eye, target, down = (
            _vector(n, v) for n, v in (("eye_mm", eye_mm), ("target_mm", target_mm), ("down", down))
        )
        z = target - eye
        if np.linalg.norm(z) == 0:
            raise ValueError("eye_mm and target_mm coincide: no viewing direction")
        z /= np.linalg.norm(z)
        y = down - (down @ z) * z
        if np.linalg.norm(y) < 1e-9:
            raise ValueError("down is parallel to the viewing direction: image down is undefined")
        y /= np.linalg.norm(y)
        r = np.vstack([np.cross(y, z), y, z])
        return cls(tuple(map(tuple, r.tolist())), tuple((-r @ eye).tolist()))

    @property
    def matrix(self) -> NDArray[np.float64]:
        """R ``(3, 3)``."""
        return np.asarray(self.rotation, dtype=float)

    @property
    def eye_mm(self) -> NDArray[np.float64]:
        """The camera's centre in the base frame, −Rᵀ t [mm]."""
        return -self.matrix.T @ np.asarray(self.translation_mm)

    def to_camera(self, points_mm: ArrayLike) -> NDArray[np.float64]:
        """Base-frame points ``(n, 3)`` -> camera coordinates, X_c = R x + t."""
        return np.asarray(points_mm, dtype=float) @ self.matrix.T + self.translation_mm

    def to_base(self, points_mm: ArrayLike) -> NDArray[np.float64]:
        """Camera points ``(n, 3)`` -> the base frame, x = Rᵀ (X_c − t)."""
        return (np.asarray(points_mm, dtype=float) - self.translation_mm) @ self.matrix


@dataclass(frozen=True)
class SpatialCalibration:
    """The camera's pose in the base frame, the robot's radii and the plausible workspace.

    ``marker_radius_mm`` is the radius of the tip marker, a ball sitting on the centre
    of the tip face (its centre that far beyond the tip along the tip tangent).
    """

    pose: CameraPose
    body_radius_mm: float = 15.0
    marker_radius_mm: float = 7.0
    lambda_range_mm: tuple[float, float] = (30.0, 500.0)  # plausible backbone lengths
    max_abs_kappa_per_mm: float = 0.05  # plausible curvature (a 20 mm bend radius)
    segmentation: Segmentation = field(default_factory=Segmentation)

    def __post_init__(self) -> None:
        if not isinstance(self.pose, CameraPose):
            raise TypeError(
                f"pose must be a CameraPose (rotation and translation of the base frame in "
                f"camera coordinates), got {type(self.pose).__name__}"
            )
        for name in ("body_radius_mm", "marker_radius_mm", "max_abs_kappa_per_mm"):
            checks.positive(name, getattr(self, name))
        lo, hi = self.lambda_range_mm
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
            raise ValueError(
                f"lambda_range_mm must be (low, high) with 0 <= low < high, got {self.lambda_range_mm}"
            )
        if not isinstance(self.segmentation, Segmentation):
            raise TypeError(f"segmentation must be a Segmentation, got {self.segmentation!r}")


@dataclass(frozen=True)
class SpatialMeasurement:
    """(λ, κx, κy) of one frame, or why the frame was flagged (``found = False``)."""

    found: bool
    lambda_mm: float = np.nan
    kappa_x_per_mm: float = np.nan
    kappa_y_per_mm: float = np.nan
    reason: str = ""
    tip_mm: tuple[float, float, float] = (np.nan, np.nan, np.nan)  # in the base frame

    @property
    def kappa_per_mm(self) -> float:
        """κ = ‖(κx, κy)‖."""
        return float(np.hypot(self.kappa_x_per_mm, self.kappa_y_per_mm))

    @property
    def psi_rad(self) -> float:
        """ψ = atan2(κy, κx), the bending direction."""
        return float(np.arctan2(self.kappa_y_per_mm, self.kappa_x_per_mm))


#: The marker's share of the disc a whole ball of its radius would cover: below the least,
#: it is hidden (behind the body, or cut by the image's edge); above the most, another
#: green patch merged into it.
MARKER_SHARE_RANGE = (0.5, 1.35)
#: The ball fitted to the marker's points may miss them by this much (RMS) [mm].
MARKER_FIT_TOLERANCE_MM = 2.5
#: Half the body's pixels, at least, must have a depth.
MIN_VALID_DEPTH_SHARE = 0.5
#: The median distance of the body's points from the tube round the fitted arc [mm].
BODY_TOLERANCE_MM = 3.0
#: The share of the body's points that may lie more than 3 BODY_TOLERANCE_MM off the tube.
MAX_BODY_OUTLIER_SHARE = 0.05
#: The arc is cut into this many equal pieces; the body's points must fall on every one.
COVER_PIECES = 8


def back_project(frames: Frameset, mask: NDArray[np.uint8]) -> tuple[NDArray[np.float64], int]:
    """Camera points ``(m, 3)`` [mm] of the non-zero pixels of ``mask`` that have a depth, and
    how many of its pixels have none: X_c = Z ((u − ppx)/fx, (v − ppy)/fy, 1), Z the depth."""
    k = frames.intrinsics
    pixels = cv2.findNonZero(mask)
    if pixels is None:
        return np.empty((0, 3)), 0
    u, v = pixels.reshape(-1, 2).T  # (n, 1, 2) in OpenCV 4, (n, 2) in 5
    z = frames.depth_raw[v, u] * (frames.depth_scale_m * 1e3)
    valid = z > 0
    z, u, v = z[valid], u[valid], v[valid]
    points = np.column_stack([z * (u - k.ppx) / k.fx, z * (v - k.ppy) / k.fy, z])
    return points, int((~valid).sum())


def fit_ball(points_mm: NDArray, radius_mm: float) -> tuple[NDArray[np.float64], float]:
    """Centre c of the ball of known radius r through points ``(m, 3)`` seen from the origin,
    and the RMS of the residuals e_i = ``|x_i − c| − r`` [mm].

    Gauss-Newton on Σ e_i²: J_i = −(x_i − c)/``|x_i − c|``, step δ from JᵀJ δ = −Jᵀe;
    it starts from the points' mean pushed 2r/3 away from the camera (the mean depth of
    the visible half of a ball, seen from afar, lies 2r/3 in front of its centre).
    """
    mean = points_mm.mean(axis=0)
    centre = mean + (2.0 / 3.0) * radius_mm * mean / np.linalg.norm(mean)
    for _ in range(20):
        offset = points_mm - centre
        distance = np.linalg.norm(offset, axis=1)
        jacobian = -offset / distance[:, None]
        step = np.linalg.solve(jacobian.T @ jacobian, -jacobian.T @ (distance - radius_mm))
        centre = centre + step
        if np.linalg.norm(step) < 1e-6:
            break
    residual = np.linalg.norm(points_mm - centre, axis=1) - radius_mm
    return centre, float(np.sqrt(np.mean(residual**2)))


def arc_from_tip(tip_mm: ArrayLike) -> tuple[float, float, float]:
    """(λ, κx, κy) of the constant-curvature arc from the base (tangent +z) to a tip t [mm].

    The tip of the arc is t = (u cos ψ, u sin ψ, v) with u = (1 − cos κλ)/κ and
    v = sin(κλ)/κ, so ψ = atan2(t_y, t_x), and with ρ = √(t_x² + t_y²)::

        κ = 2ρ / (ρ² + v²),   λ = atan2(κ v, 1 − κ ρ) / κ   (→ v as κ → 0),

    κx = κ cos ψ, κy = κ sin ψ.
    """
    t = _vector("tip_mm", tip_mm)
    rho, v = float(np.hypot(t[0], t[1])), float(t[2])
    if rho * rho + v * v == 0:
        raise ValueError("the tip lies on the base: no arc")
    psi = float(np.arctan2(t[1], t[0]))
    kappa = 2.0 * rho / (rho * rho + v * v)
    length = v if kappa * rho < 1e-12 else float(np.arctan2(kappa * v, 1.0 - kappa * rho) / kappa)
    return length, kappa * np.cos(psi), kappa * np.sin(psi)


def tip_tangent(length_mm: float, kappa_x_per_mm: float, kappa_y_per_mm: float) -> NDArray:
    """Unit tangent at the tip of the arc: (sin κλ cos ψ, sin κλ sin ψ, cos κλ)."""
    kappa = np.hypot(kappa_x_per_mm, kappa_y_per_mm)
    psi = np.arctan2(kappa_y_per_mm, kappa_x_per_mm)
    bend = kappa * length_mm
    return np.array([np.sin(bend) * np.cos(psi), np.sin(bend) * np.sin(psi), np.cos(bend)])


def arc_from_marker(centre_mm: ArrayLike, marker_radius_mm: float) -> tuple[float, float, float]:
    """(λ, κx, κy) of the arc whose tip carries the marker ball's centre c [mm] (base frame):
    c = tip + r_m t(tip), solved by the fixed-point iteration tip ← c − r_m t(arc_from_tip(tip))
    (it contracts by about r_m κ per step)."""
    centre = _vector("centre_mm", centre_mm)
    tip = centre - marker_radius_mm * tip_tangent(*arc_from_tip(centre))
    for _ in range(50):
        new = centre - marker_radius_mm * tip_tangent(*arc_from_tip(tip))
        moved = np.linalg.norm(new - tip)
        tip = new
        if moved < 1e-9:
            break
    return arc_from_tip(tip)


def tube_distances(
    points_mm: NDArray,
    length_mm: float,
    kappa_x_per_mm: float,
    kappa_y_per_mm: float,
    radius_mm: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Arclength s_i of the arc point nearest each point x_i ``(m, 3)`` (base frame) and its
    signed distance from the surface of the tube of ``radius_mm`` round the arc, flat-ended.

    In the bending plane's coordinates a = x·(cos ψ, sin ψ, 0), b = x_z and out of it
    w = x·(−sin ψ, cos ψ, 0), the nearest point of the arc's circle is at
    s = atan2(κ b, 1 − κ a)/κ (→ b as κ → 0), clamped to [0, λ]; with (u, v) the arc
    point there (:func:`pdmap.physics.kinematics.arc_offsets`) and d = √((a − u)² +
    (b − v)² + w²), the signed distance is max(d − R, t·(x − tip), −x_z): exact on the
    side and on the two flat ends, negative inside.
    """
    kappa = float(np.hypot(kappa_x_per_mm, kappa_y_per_mm))
    psi = float(np.arctan2(kappa_y_per_mm, kappa_x_per_mm))
    a = points_mm[:, 0] * np.cos(psi) + points_mm[:, 1] * np.sin(psi)
    w = -points_mm[:, 0] * np.sin(psi) + points_mm[:, 1] * np.cos(psi)
    b = points_mm[:, 2]
    s = b if kappa == 0 else np.arctan2(kappa * b, 1.0 - kappa * a) / kappa
    s = np.clip(s, 0.0, length_mm)
    u, v = arc_offsets(s, kappa)
    d = np.sqrt((a - u) ** 2 + (b - v) ** 2 + w**2)
    tip_u, tip_v = arc_offsets(length_mm, kappa)
    tangent = tip_tangent(length_mm, kappa_x_per_mm, kappa_y_per_mm)
    tip = np.array([tip_u * np.cos(psi), tip_u * np.sin(psi), tip_v])
    return s, np.maximum(np.maximum(d - radius_mm, (points_mm - tip) @ tangent), -b)


def _on_border(mask: NDArray[np.uint8]) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def _marker_region(mask: NDArray[np.uint8], min_pixels: int) -> NDArray[np.uint8] | str:
    """The one green region of at least ``min_pixels`` (8-connected), as a mask, or why
    there is not exactly one. Regions are labelled inside the mask's bounding box."""
    x, y, w, h = cv2.boundingRect(mask)
    if w == 0:
        return "tip marker not found (hidden behind the body, or out of view)"
    n, labels, stats, _ = cv2.connectedComponentsWithStats(
        mask[y : y + h, x : x + w], connectivity=8
    )
    regions = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= min_pixels]
    if not regions:
        return "tip marker not found (hidden behind the body, or out of view)"
    if len(regions) > 1:
        return f"{len(regions)} green regions: the tip marker is ambiguous"
    region = np.zeros_like(mask)
    region[y : y + h, x : x + w] = labels == regions[0]
    return region


def _flag(reason: str, tip: NDArray | None = None) -> SpatialMeasurement:
    if tip is None:
        return SpatialMeasurement(False, reason=reason)
    return SpatialMeasurement(False, reason=reason, tip_mm=tuple(float(x) for x in tip))


_EDGE = np.ones((3, 3), np.uint8)


def measure(
    frames: Frameset, calibration: SpatialCalibration, min_pixels: int = 30
) -> SpatialMeasurement:
    """(λ, κx, κy) of the robot in one colour + depth frameset, or a flagged measurement
    with its reason (see the module's description for the method and the flags).

    Pixels on the edge of the body's mask are not back-projected (a depth camera's edge
    pixels mix the robot with what lies behind it); the marker's all are (the ball fit
    needs the whole visible cap; mixed pixels there show in its residual).
    """
    color, depth = frames.color_bgr, frames.depth_raw
    if depth is None or depth.shape[:2] != color.shape[:2]:
        return _flag("no depth frame aligned to the colour frame (align depth to colour)")
    k = frames.intrinsics
    if (k.width, k.height) != (color.shape[1], color.shape[0]):
        return _flag(
            f"the intrinsics are for {k.width}x{k.height} but the frame is "
            f"{color.shape[1]}x{color.shape[0]}"
        )
    rules = calibration.segmentation
    body = body_mask(color, rules).view(np.uint8)
    if cv2.countNonZero(body) < 20 * min_pixels:
        return _flag("robot body not found (hidden, or out of view)")
    if _on_border(body):
        return _flag("the body runs off the image")
    marker = _marker_region(marker_mask(color, rules).view(np.uint8), min_pixels)
    if isinstance(marker, str):
        return _flag(marker)
    if _on_border(marker):
        return _flag("the tip marker runs off the image")
    marker_points, _ = back_project(frames, marker)
    if len(marker_points) < min_pixels:
        return _flag("no valid depth over the tip marker")
    centre_c, fit_rms = fit_ball(marker_points, calibration.marker_radius_mm)
    if not np.isfinite(fit_rms):
        return _flag("the marker's depth fits no ball (the fit diverged)")
    share = cv2.countNonZero(marker) / _ball_area_px(centre_c, calibration.marker_radius_mm, frames)
    lo, hi = MARKER_SHARE_RANGE
    if share < lo:
        return _flag(
            f"the tip marker is {1 - share:.0%} hidden (the tip bent away, behind the body?)"
        )
    if share > hi:
        return _flag(
            f"the tip marker covers {share:.0%} of its expected area (another green patch "
            "merged into it?)"
        )
    if fit_rms > MARKER_FIT_TOLERANCE_MM:
        return _flag(
            f"the marker's depth misses a ball of {calibration.marker_radius_mm:g} mm by "
            f"{fit_rms:.1f} mm RMS (not the marker, or the depth is off)"
        )
    pose = calibration.pose
    centre = pose.to_base(centre_c)
    length, kx, ky = arc_from_marker(centre, calibration.marker_radius_mm)
    tip = centre - calibration.marker_radius_mm * tip_tangent(length, kx, ky)
    body_points, missing = back_project(frames, cv2.erode(body, _EDGE))
    if len(body_points) < MIN_VALID_DEPTH_SHARE * (len(body_points) + missing):
        return _flag(
            f"no valid depth over the body ({missing / (len(body_points) + missing):.0%} of its "
            "pixels have none)",
            tip,
        )
    lo, hi = calibration.lambda_range_mm
    if not lo <= length <= hi:
        return _flag(f"λ = {length:.1f} mm is outside the workspace {lo:g}-{hi:g} mm", tip)
    if np.hypot(kx, ky) > calibration.max_abs_kappa_per_mm:
        return _flag(
            f"κ = {np.hypot(kx, ky):.4f} 1/mm exceeds the workspace's "
            f"{calibration.max_abs_kappa_per_mm:g} 1/mm",
            tip,
        )
    problem = _body_problem(pose.to_base(body_points), length, kx, ky, calibration, min_pixels)
    if problem:
        return _flag(problem, tip)
    return SpatialMeasurement(True, length, kx, ky, tip_mm=tuple(float(x) for x in tip))


def _ball_area_px(centre_mm: NDArray, radius_mm: float, frames: Frameset) -> float:
    """Image area [px²] of a whole ball (camera centre c, radius r): the ellipse of the cone of
    half-angle α, sin α = r/``|c|``, whose axis makes β with the optical axis,
    π fx fy sin²α cos α / (cos²β − sin²α)^(3/2)."""
    k = frames.intrinsics
    distance = float(np.linalg.norm(centre_mm))
    sin_a = radius_mm / distance
    cos_b = centre_mm[2] / distance
    return float(
        np.pi * k.fx * k.fy * sin_a**2 * np.sqrt(1 - sin_a**2) / (cos_b**2 - sin_a**2) ** 1.5
    )


def _body_problem(
    points: NDArray,
    length: float,
    kx: float,
    ky: float,
    calibration: SpatialCalibration,
    min_pixels: int,
) -> str:
    """Why the body's points (base frame) do not lie on the tube round the arc from the
    base to the marker and cover it, or ""."""
    s, distance = tube_distances(points, length, kx, ky, calibration.body_radius_mm)
    off = float(np.median(np.abs(distance)))
    if off > BODY_TOLERANCE_MM:
        return (
            f"the body lies {off:.1f} mm (median) off the tube round the arc fitted to the "
            "marker (is the marker at the tip? is the calibration right?)"
        )
    outliers = float(np.mean(np.abs(distance) > 3 * BODY_TOLERANCE_MM))
    if outliers > MAX_BODY_OUTLIER_SHARE:
        return (
            f"{outliers:.0%} of the body's points lie off the tube round the fitted arc (the "
            "body goes on past the marker, or something orange is near it)"
        )
    counts = np.bincount(
        np.minimum((s / length * COVER_PIECES).astype(int), COVER_PIECES - 1),
        minlength=COVER_PIECES,
    )
    empty = np.flatnonzero(counts < min_pixels)
    if empty.size:
        piece = length / COVER_PIECES
        return (
            f"the body is hidden from s = {empty[0] * piece:.0f} to {(empty[-1] + 1) * piece:.0f} "
            "mm along the arc"
        )
    return ""
