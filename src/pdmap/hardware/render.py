"""Synthetic camera frames of the simulated segment (what a D435 beside the robot would see).

The camera looks at the bending plane (the base frame's x-z plane) from a
distance; image u follows base x, image v follows base z (down the hanging
robot). The body is a filled polygon of ±R normal offsets around the
projected centreline with a *flat* tip face, the mount a dark block over the
base, and a green marker sits on the tip face. Depth is the robot at its
distance in front of a background plane. Frames are noise-free: camera noise
is added after playback (:class:`CameraNoise`), so recordings stay small.

In 3-D (:class:`SpatialScene`, :func:`render_spatial`) the camera may stand
anywhere (a :class:`pdmap.vision3d.CameraPose`) and the segment bend in any
direction: the body is ray cast as a tube with its true depth, foreshortened
where it bends towards or away from the camera, and the tip marker is a ball.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np
from numba import njit
from numpy.typing import NDArray

from pdmap import checks
from pdmap.hardware.camera import CameraIntrinsics
from pdmap.vision3d import CameraPose, SpatialCalibration

BODY_BGR = (40, 120, 240)  # orange
MARKER_BGR = (60, 200, 40)  # green
MOUNT_BGR = (60, 60, 60)
BACKGROUND_BGR = (215, 215, 215)
_SUBPIXEL_BITS = 4
ANTIALIAS = False


@dataclass(frozen=True)
class Scene:
    """Camera, robot placement and appearance of the virtual rig."""

    intrinsics: CameraIntrinsics = field(default_factory=CameraIntrinsics.d435_color)
    distance_mm: float = 500.0  # camera to the bending plane
    background_mm: float = 900.0  # camera to the wall behind the robot
    base_pixel: tuple[float, float] = (320.0, 60.0)  # where the base centre appears (u, v)
    body_radius_mm: float = 15.0
    marker_radius_mm: float = 7.0

    def project(self, points_mm: NDArray) -> tuple[NDArray, NDArray]:
        """Base-frame points ``(n, 3)`` -> pixel coordinates ``(n, 2)`` and camera depth [mm]."""
        k = self.intrinsics
        depth = self.distance_mm + points_mm[:, 1]
        base_x = (self.base_pixel[0] - k.ppx) * self.distance_mm / k.fx
        base_y = (self.base_pixel[1] - k.ppy) * self.distance_mm / k.fy
        u = k.ppx + k.fx * (points_mm[:, 0] + base_x) / depth
        v = k.ppy + k.fy * (points_mm[:, 2] + base_y) / depth
        return np.column_stack([u, v]), depth


def _fixed_point(polygon_px: NDArray) -> NDArray[np.int32]:
    """Polygon vertices in OpenCV's fixed point (:data:`_SUBPIXEL_BITS` fractional bits)."""
    return np.round(polygon_px * (1 << _SUBPIXEL_BITS)).astype(np.int32)


def _fill(
    image: NDArray, points: NDArray[np.int32], color: tuple[int, ...], antialias: bool
) -> None:
    """Fill the polygon of fixed-point vertices ``points`` (:func:`_fixed_point`) on ``image``."""
    line = cv2.LINE_AA if antialias else cv2.LINE_8
    cv2.fillPoly(image, [points], color, lineType=line, shift=_SUBPIXEL_BITS)


def body_outline(centreline_px: NDArray, radius_px: float) -> NDArray:
    """Polygon of the body: ±radius normal offsets of the centreline, joined by a flat tip face.

    The tangent is the centreline's central difference (one-sided at the ends, as
    ``np.gradient``), normalised; the normal is the tangent turned by +90°.
    """
    tangent = np.empty_like(centreline_px, dtype=np.float64)
    tangent[1:-1] = (centreline_px[2:] - centreline_px[:-2]) / 2.0
    tangent[0] = centreline_px[1] - centreline_px[0]
    tangent[-1] = centreline_px[-1] - centreline_px[-2]
    tangent /= np.sqrt(tangent[:, :1] ** 2 + tangent[:, 1:] ** 2)
    offset = radius_px * np.column_stack([-tangent[:, 1], tangent[:, 0]])
    return np.vstack([centreline_px + offset, (centreline_px - offset)[::-1]])


def render(scene: Scene, backbone_mm: NDArray) -> tuple[NDArray[np.uint8], NDArray[np.uint16]]:
    """Color (BGR, uint8) and depth (uint16, mm) frames of a backbone ``(n, 3)`` in the base frame."""
    k = scene.intrinsics
    centre_px, depth = scene.project(backbone_mm)
    px_per_mm = k.fx / scene.distance_mm
    radius_px = scene.body_radius_mm * px_per_mm
    color = _background(k.height, k.width).copy()
    outline = _fixed_point(body_outline(centre_px, radius_px))
    _fill(color, outline, BODY_BGR, antialias=ANTIALIAS)
    mount = _mount(*scene.base_pixel, 1.4 * radius_px)
    _fill(color, mount, MOUNT_BGR, antialias=ANTIALIAS)
    tip = centre_px[-1]
    marker_px = scene.marker_radius_mm * px_per_mm
    cv2.circle(
        color,
        tuple(np.round(tip * (1 << _SUBPIXEL_BITS)).astype(int)),
        round(marker_px * (1 << _SUBPIXEL_BITS)),
        MARKER_BGR,
        -1,
        cv2.LINE_AA if ANTIALIAS else cv2.LINE_8,
        _SUBPIXEL_BITS,
    )
    depth_mm = np.full((k.height, k.width), round(scene.background_mm), np.uint16)
    robot_mm = (round(float(np.median(depth))),)
    _fill(depth_mm, outline, robot_mm, antialias=False)
    _fill(depth_mm, mount, robot_mm, antialias=False)
    return color, depth_mm


@lru_cache(maxsize=16)
def _mount(bu: float, bv: float, half_width_px: float) -> NDArray[np.int32]:
    """The mount: a block from the image's top edge down to the base pixel (bu, bv),
    ``half_width_px`` either side of it (fixed-point vertices, read-only)."""
    points = _fixed_point(
        np.array(
            [
                [bu - half_width_px, 0],
                [bu + half_width_px, 0],
                [bu + half_width_px, bv],
                [bu - half_width_px, bv],
            ]
        )
    )
    points.flags.writeable = False
    return points


@lru_cache(maxsize=4)
def _background(height: int, width: int) -> NDArray[np.uint8]:
    """The empty scene's colour frame (read-only; render draws on a copy)."""
    frame = np.empty((height, width, 3), np.uint8)
    frame[:] = BACKGROUND_BGR
    frame.flags.writeable = False
    return frame


class CameraNoise:
    """Seeded sensor noise for noise-free frames: Gaussian grey-level noise on colour,
    Gaussian noise on depth, rounded to whole grey levels and millimetres.

    The deviates are drawn once, from ``seed``, into banks twice a frame's size;
    each frame's noise is the window of the banks at offsets drawn from
    (seed, frame number). A frame then costs two saturating integer passes per
    pixel, not a million fresh Gaussian draws, and a replay gives the same noisy
    frame whatever order or subset of frames it sees.
    """

    def __init__(self, seed: int, grey_sigma: float = 4.0, depth_sigma_mm: float = 1.0) -> None:
        if grey_sigma < 0 or depth_sigma_mm < 0:
            raise ValueError(f"noise levels must be >= 0, got {grey_sigma}, {depth_sigma_mm}")
        self.seed = seed
        self.grey_sigma = grey_sigma
        self.depth_sigma_mm = depth_sigma_mm
        self._banks: dict[tuple[int, int], tuple[_Bank, _Bank]] = {}

    def _banks_for(self, color_size: int, depth_size: int) -> tuple[_Bank, _Bank]:
        key = (color_size, depth_size)
        if key not in self._banks:
            rng = np.random.default_rng([self.seed, color_size, depth_size])
            self._banks[key] = tuple(
                _Bank(np.round(rng.normal(0.0, sigma, 2 * size)).astype(np.int16), dtype)
                for sigma, size, dtype in (
                    (self.grey_sigma, color_size, np.uint8),
                    (self.depth_sigma_mm, depth_size, np.uint16),
                )
            )
        return self._banks[key]

    def __call__(
        self, color: NDArray[np.uint8], depth_mm: NDArray[np.uint16], frame_number: int
    ) -> tuple[NDArray[np.uint8], NDArray[np.uint16]]:
        """The frame with its noise (new arrays; the inputs are left as they were)."""
        color_bank, depth_bank = self._banks_for(color.size, depth_mm.size)
        start_color, start_depth = np.random.default_rng([self.seed, frame_number]).integers(
            0, (color.size + 1, depth_mm.size + 1)
        )
        return color_bank.add(color, start_color), depth_bank.add(depth_mm, start_depth)


class _Bank:
    """Integer deviates n, kept as their positive and negative parts n⁺ = max(n, 0) and
    n⁻ = max(−n, 0) in the image's own unsigned type (clipped to its range).

    Only one part of each deviate is nonzero, so (x ⊕ n⁺) ⊖ n⁻ with saturating ⊕ and ⊖
    is x + n clipped to the type's range, exactly: two passes of OpenCV's SIMD
    arithmetic on one type, several times faster than one pass adding signed 16-bit
    deviates to 8-bit pixels.
    """

    def __init__(self, deviates: NDArray[np.int16], dtype: type[np.unsignedinteger]) -> None:
        top, wide = np.iinfo(dtype).max, deviates.astype(np.int32)
        self.positive = np.clip(wide, 0, top).astype(dtype)
        self.negative = np.clip(-wide, 0, top).astype(dtype)

    def add(self, image: NDArray, start: int) -> NDArray:
        """``image`` plus the deviates from ``start`` on, saturated (a new array)."""
        window = slice(start, start + image.size)
        noisy = cv2.add(image, self.positive[window].reshape(image.shape))
        return cv2.subtract(noisy, self.negative[window].reshape(image.shape), dst=noisy)


# -- the segment in 3-D ----------------------------------------------------------------------
#: Labels of the spatial renderer's surfaces (0: the background wall).
_BODY, _MARKER, _MOUNT = 1, 2, 3
#: The spatial body is a union of balls along the centreline, this far apart at most [mm]:
#: the surface between two balls of radius R dips R − √(R² − h²/4), 0.02 mm for R = 15 mm.
BALL_SPACING_MM = 1.5


def _side_view_from_below() -> CameraPose:
    """The spatial scene's camera: 500 mm from the middle of the hanging segment (75 mm
    below the base), in the base's y-z plane on the +y side, looking 40° upwards at it.

    From there the marker stays in view over the workspace of the default segment up to
    120 kPa in every chamber but for bends of over about 57° straight away from the
    camera, and image u follows base x (as in the planar :class:`Scene`)."""
    target = np.array([0.0, 0.0, 75.0])
    elevation = np.deg2rad(40.0)
    eye = target + 500.0 * np.array([0.0, np.cos(elevation), np.sin(elevation)])
    return CameraPose.look_at(eye, target)


@dataclass(frozen=True)
class SpatialScene:
    """A depth camera anywhere around the segment, which may bend in any direction ψ.

    The body is a tube of radius ``body_radius_mm`` around the centreline with flat
    ends (normal to the tangent at the base and at the tip), the tip marker a ball of
    ``marker_radius_mm`` sitting on the centre of the tip face (its centre
    ``marker_radius_mm`` beyond the tip along the tip tangent), the mount a dark
    cylinder of ``mount_radius_mm`` reaching ``mount_height_mm`` up from the base
    (towards −z), the background a wall at ``background_mm`` camera depth. The default
    camera stands 500 mm from the middle of the hanging segment (75 mm below the base),
    on the base's +y side, and looks 40° upwards at it: from the side, so depth sees
    bending towards and away from it, and from below, so the marker stays in view.
    """

    pose: CameraPose = field(default_factory=_side_view_from_below)
    intrinsics: CameraIntrinsics = field(default_factory=CameraIntrinsics.d435_color)
    background_mm: float = 1200.0
    body_radius_mm: float = 15.0
    marker_radius_mm: float = 7.0
    mount_radius_mm: float = 21.0
    mount_height_mm: float = 40.0

    def __post_init__(self) -> None:
        for name in (
            "background_mm",
            "body_radius_mm",
            "marker_radius_mm",
            "mount_radius_mm",
            "mount_height_mm",
        ):
            checks.positive(name, getattr(self, name))
        if self.mount_radius_mm < self.body_radius_mm:
            raise ValueError(
                f"mount_radius_mm = {self.mount_radius_mm:g} is narrower than the body "
                f"({self.body_radius_mm:g} mm): the base would show past the mount"
            )

    def calibration(self, **workspace: object) -> SpatialCalibration:
        """The exact calibration of this scene for :func:`pdmap.vision3d.measure` (its pose
        and radii); ``workspace`` passes the other fields of :class:`SpatialCalibration`."""
        return SpatialCalibration(
            pose=self.pose,
            body_radius_mm=self.body_radius_mm,
            marker_radius_mm=self.marker_radius_mm,
            **workspace,
        )


def resample_backbone(backbone_mm: NDArray, spacing_mm: float) -> NDArray[np.float64]:
    """The polyline ``(n, 3)`` at equal arclength steps of at most ``spacing_mm`` (linear
    between its points; the first and last points kept)."""
    steps = np.linalg.norm(np.diff(backbone_mm, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    fine = np.linspace(0.0, s[-1], max(2, int(np.ceil(s[-1] / spacing_mm)) + 1))
    return np.column_stack([np.interp(fine, s, column) for column in backbone_mm.T])


def end_tangent(backbone_mm: NDArray) -> NDArray[np.float64]:
    """Unit tangent at the last point of a backbone ``(n, 3)`` sampled at equal steps:
    the one-sided second-order difference 3 p_n − 4 p_(n−1) + p_(n−2), normalised
    (the first-order p_n − p_(n−1) for two points)."""
    if len(backbone_mm) >= 3:
        tangent = 3.0 * backbone_mm[-1] - 4.0 * backbone_mm[-2] + backbone_mm[-3]
    else:
        tangent = backbone_mm[-1] - backbone_mm[-2]
    return tangent / np.linalg.norm(tangent)


def render_spatial(
    scene: SpatialScene, backbone_mm: NDArray
) -> tuple[NDArray[np.uint8], NDArray[np.uint16]]:
    """Color (BGR, uint8) and depth (uint16, mm) frames of a backbone ``(n, 3)`` in the base
    frame (at equal steps, from the base, as :func:`pdmap.physics.kinematics.backbone` gives),
    seen by ``scene``'s camera.

    Ray casting with a depth buffer, per pixel centre (u, v): the ray X = Z d,
    d = ((u − ppx)/fx, (v − ppy)/fy, 1), meets each surface at the camera depth Z
    (what a depth camera reports), and the nearest surface wins. Balls (centre c,
    radius r): Z = (d·c − √((d·c)² − ‖d‖² (‖c‖² − r²))) / ‖d‖². The body's balls, at
    most :data:`BALL_SPACING_MM` apart along the centreline, count only where that
    entry point lies between the base and the tip planes; the flat tip face is a disc
    there (plane (X − p)·n = 0: Z = n·p / n·d, inside radius R), the base face lies
    inside the mount, which is no narrower. The mount is a cylinder (its side from the
    same quadratic in the components across its axis, its ends discs). Colours are flat
    (no shading); depth is Z rounded to whole mm.
    """
    backbone_mm = np.asarray(backbone_mm, dtype=float)
    if backbone_mm.ndim != 2 or backbone_mm.shape[1] != 3 or len(backbone_mm) < 2:
        raise ValueError(f"backbone must be (n >= 2, 3) points, got shape {backbone_mm.shape}")
    if not np.isfinite(backbone_mm).all():
        raise ValueError("backbone points must be finite")
    if not (np.linalg.norm(np.diff(backbone_mm, axis=0), axis=1) > 0).all():
        raise ValueError("backbone points must be distinct (a segment of no length?)")
    k, pose = scene.intrinsics, scene.pose
    rot = pose.matrix
    tip_t = end_tangent(backbone_mm)
    into_body = -end_tangent(backbone_mm[::-1])  # the tangent at the base, into the body
    centres = pose.to_camera(resample_backbone(backbone_mm, BALL_SPACING_MM))
    marker = pose.to_camera(backbone_mm[-1] + scene.marker_radius_mm * tip_t)
    # the planes that bound the body's balls, with outward normals: base and tip
    planes = np.array([centres[0], centres[-1]])
    normals = np.array([-(rot @ into_body), rot @ tip_t])
    up = rot @ np.array([0.0, 0.0, -1.0])  # the mount's axis, from the base away from the body
    mount_bottom, mount_top = pose.translation_mm, pose.translation_mm + scene.mount_height_mm * up
    r_body, r_mount, h_mount = scene.body_radius_mm, scene.mount_radius_mm, scene.mount_height_mm
    # the bounding balls (x, y, z, r) of the body's balls, the marker, the tip face and the mount
    bounds = np.vstack(
        [
            np.column_stack([centres, np.full(len(centres), r_body)]),
            [[*marker, scene.marker_radius_mm], [*centres[-1], r_body]],
            [[*(mount_bottom + 0.5 * h_mount * up), np.hypot(r_mount, 0.5 * h_mount)]],
        ]
    )
    boxes = _pixel_boxes(bounds, k)
    window = (*boxes[:, :2].min(axis=0), *boxes[:, 2:].max(axis=0))
    zbuf = np.full((window[3] - window[1], window[2] - window[0]), float(scene.background_mm))
    label = np.zeros(zbuf.shape, np.uint8)
    camera = np.array([k.fx, k.fy, k.ppx, k.ppy])
    n = len(centres)
    _cast_balls(zbuf, label, window, camera, bounds[:n], boxes[:n], planes, normals, _BODY)
    _cast_balls(
        zbuf,
        label,
        window,
        camera,
        bounds[n : n + 1],
        boxes[n : n + 1],
        planes[:0],
        normals[:0],
        _MARKER,
    )
    _cast_disc(zbuf, label, window, camera, centres[-1], normals[1], r_body, boxes[n + 1], _BODY)
    for end in (mount_bottom, mount_top):
        _cast_disc(zbuf, label, window, camera, end, up, r_mount, boxes[-1], _MOUNT)
    _cast_cylinder(
        zbuf, label, window, camera, mount_bottom, up, r_mount, h_mount, boxes[-1], _MOUNT
    )
    color = _background(k.height, k.width).copy()
    depth_mm = np.full((k.height, k.width), round(scene.background_mm), np.uint16)
    rows, cols = slice(window[1], window[3]), slice(window[0], window[2])
    color[rows, cols] = _PALETTE[label]
    depth_mm[rows, cols] = np.rint(zbuf).astype(np.uint16)
    return color, depth_mm


_PALETTE = np.array([BACKGROUND_BGR, BODY_BGR, MARKER_BGR, MOUNT_BGR], np.uint8)


def _pixel_boxes(spheres: NDArray, k: CameraIntrinsics) -> NDArray[np.int64]:
    """Pixel boxes (u0, v0, u1, v1), end-exclusive and inside the image, holding each ball
    (x, y, z, r) of camera coordinates: the box of the projected corners of its cube. The
    spatial renderer's boxes of each surface are those of a ball round it."""
    corners = spheres[:, None, :3] + spheres[:, None, 3:] * np.array(
        [[i, j, l] for i in (-1, 1) for j in (-1, 1) for l in (-1, 1)], dtype=float
    )
    z = corners[..., 2]
    if z.min() <= 1.0:
        raise ValueError("part of the robot or its mount is behind the camera or at its lens")
    u = k.ppx + k.fx * corners[..., 0] / z
    v = k.ppy + k.fy * corners[..., 1] / z
    boxes = np.column_stack(
        [np.floor(u.min(1)), np.floor(v.min(1)), np.ceil(u.max(1)) + 1, np.ceil(v.max(1)) + 1]
    )
    limits = np.array([k.width, k.height, k.width, k.height])
    return np.clip(boxes, 0, limits).astype(np.int64)


@njit(cache=True)
def _cast_balls(zbuf, label, window, camera, spheres, boxes, points, normals, tag):
    """Nearest entry into each ball, kept where (X − p)·n <= 0 for every plane (p, n)."""
    fx, fy, ppx, ppy = camera
    for b in range(len(spheres)):
        cx, cy, cz, r = spheres[b]
        cc = cx * cx + cy * cy + cz * cz - r * r
        for v in range(boxes[b, 1], boxes[b, 3]):
            dy = (v - ppy) / fy
            for u in range(boxes[b, 0], boxes[b, 2]):
                dx = (u - ppx) / fx
                a = dx * dx + dy * dy + 1.0
                half_b = dx * cx + dy * cy + cz
                disc = half_b * half_b - a * cc
                if disc < 0.0:
                    continue
                z = (half_b - np.sqrt(disc)) / a
                if z <= 0.0 or z >= zbuf[v - window[1], u - window[0]]:
                    continue
                inside = True
                for p in range(len(normals)):
                    side = (
                        (z * dx - points[p, 0]) * normals[p, 0]
                        + (z * dy - points[p, 1]) * normals[p, 1]
                        + (z - points[p, 2]) * normals[p, 2]
                    )
                    if side > 0.0:
                        inside = False
                if inside:
                    zbuf[v - window[1], u - window[0]] = z
                    label[v - window[1], u - window[0]] = tag


@njit(cache=True)
def _cast_disc(zbuf, label, window, camera, centre, normal, radius, box, tag):
    """The disc of ``radius`` round ``centre`` in the plane normal to ``normal``."""
    fx, fy, ppx, ppy = camera
    offset = centre[0] * normal[0] + centre[1] * normal[1] + centre[2] * normal[2]
    for v in range(box[1], box[3]):
        dy = (v - ppy) / fy
        for u in range(box[0], box[2]):
            dx = (u - ppx) / fx
            nd = dx * normal[0] + dy * normal[1] + normal[2]
            if nd == 0.0:
                continue
            z = offset / nd
            if z <= 0.0 or z >= zbuf[v - window[1], u - window[0]]:
                continue
            ex, ey, ez = z * dx - centre[0], z * dy - centre[1], z - centre[2]
            if ex * ex + ey * ey + ez * ez <= radius * radius:
                zbuf[v - window[1], u - window[0]] = z
                label[v - window[1], u - window[0]] = tag


@njit(cache=True)
def _cast_cylinder(zbuf, label, window, camera, start, axis, radius, height, box, tag):
    """The side of the cylinder of ``radius`` from ``start`` ``height`` along the unit ``axis``."""
    fx, fy, ppx, ppy = camera
    sa = start[0] * axis[0] + start[1] * axis[1] + start[2] * axis[2]
    px, py, pz = start[0] - sa * axis[0], start[1] - sa * axis[1], start[2] - sa * axis[2]
    cc = px * px + py * py + pz * pz - radius * radius
    for v in range(box[1], box[3]):
        dy = (v - ppy) / fy
        for u in range(box[0], box[2]):
            dx = (u - ppx) / fx
            da = dx * axis[0] + dy * axis[1] + axis[2]
            qx, qy, qz = dx - da * axis[0], dy - da * axis[1], 1.0 - da * axis[2]
            a = qx * qx + qy * qy + qz * qz
            half_b = qx * px + qy * py + qz * pz
            disc = half_b * half_b - a * cc
            if a == 0.0 or disc < 0.0:
                continue
            z = (half_b - np.sqrt(disc)) / a
            along = z * da - sa
            if z <= 0.0 or not 0.0 <= along <= height:
                continue
            if z < zbuf[v - window[1], u - window[0]]:
                zbuf[v - window[1], u - window[0]] = z
                label[v - window[1], u - window[0]] = tag
