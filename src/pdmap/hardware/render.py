"""Synthetic camera frames of the simulated segment (what a D435 beside the robot would see).

The camera looks at the bending plane (the base frame's x-z plane) from a
distance; image u follows base x, image v follows base z (down the hanging
robot). The body is a filled polygon of ±R normal offsets around the
projected centreline with a *flat* tip face, the mount a dark block over the
base, and a green marker sits on the tip face. Depth is the robot at its
distance in front of a background plane. Frames are noise-free: camera noise
is added after playback (:class:`CameraNoise`), so recordings stay small.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from pdmap.hardware.camera import CameraIntrinsics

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


def _fill(image: NDArray, polygon_px: NDArray, color: tuple[int, ...], antialias: bool) -> None:
    pts = np.round(polygon_px * (1 << _SUBPIXEL_BITS)).astype(np.int32)
    line = cv2.LINE_AA if antialias else cv2.LINE_8
    cv2.fillPoly(image, [pts], color, lineType=line, shift=_SUBPIXEL_BITS)


def body_outline(centreline_px: NDArray, radius_px: float) -> NDArray:
    """Polygon of the body: ±radius normal offsets of the centreline, joined by a flat tip face."""
    tangent = np.gradient(centreline_px, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    return np.vstack(
        [centreline_px + radius_px * normal, (centreline_px - radius_px * normal)[::-1]]
    )


def render(scene: Scene, backbone_mm: NDArray) -> tuple[NDArray[np.uint8], NDArray[np.uint16]]:
    """Color (BGR, uint8) and depth (uint16, mm) frames of a backbone ``(n, 3)`` in the base frame."""
    k = scene.intrinsics
    centre_px, depth = scene.project(backbone_mm)
    px_per_mm = k.fx / scene.distance_mm
    radius_px = scene.body_radius_mm * px_per_mm
    color = _background(k.height, k.width).copy()
    outline = body_outline(centre_px, radius_px)
    _fill(color, outline, BODY_BGR, antialias=ANTIALIAS)
    bu, bv = scene.base_pixel
    mount = np.array(
        [
            [bu - 1.4 * radius_px, 0],
            [bu + 1.4 * radius_px, 0],
            [bu + 1.4 * radius_px, bv],
            [bu - 1.4 * radius_px, bv],
        ]
    )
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
    (seed, frame number). A frame then costs one integer addition per pixel,
    not a million fresh Gaussian draws, and a replay gives the same noisy frame
    whatever order or subset of frames it sees.
    """

    def __init__(self, seed: int, grey_sigma: float = 4.0, depth_sigma_mm: float = 1.0) -> None:
        if grey_sigma < 0 or depth_sigma_mm < 0:
            raise ValueError(f"noise levels must be >= 0, got {grey_sigma}, {depth_sigma_mm}")
        self.seed = seed
        self.grey_sigma = grey_sigma
        self.depth_sigma_mm = depth_sigma_mm
        self._banks: dict[tuple[int, int], tuple[NDArray[np.int16], NDArray[np.int16]]] = {}

    def _banks_for(self, color_size: int, depth_size: int) -> tuple[NDArray, NDArray]:
        key = (color_size, depth_size)
        if key not in self._banks:
            rng = np.random.default_rng([self.seed, color_size, depth_size])
            self._banks[key] = tuple(
                np.round(rng.normal(0.0, sigma, 2 * size)).astype(np.int16)
                for sigma, size in (
                    (self.grey_sigma, color_size),
                    (self.depth_sigma_mm, depth_size),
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
        # one saturating pass each: sums below 0 or above the dtype's range are clipped
        return (
            cv2.add(color, _window(color_bank, start_color, color.shape), dtype=cv2.CV_8U),
            cv2.add(depth_mm, _window(depth_bank, start_depth, depth_mm.shape), dtype=cv2.CV_16U),
        )


def _window(bank: NDArray, start: int, shape: tuple[int, ...]) -> NDArray:
    return bank[start : start + int(np.prod(shape))].reshape(shape)
