"""Geometric calibration of the camera view from two frames: the robot at rest, then bent by chamber 1.

:func:`pdmap.vision.measure` needs to know where the robot's base is in the
image (b), the image direction from the base into the robot (the base
tangent t) and the image direction the tip moves when chamber 1 alone is
pressurised (n, which fixes pdmap's sign: κ > 0 bends away from chamber 1).
Finding them by hand is error-prone; two frames give all three:

* the rest frame (every chamber vented, the robot hanging straight): the body
  mask's principal axis, oriented towards the tip marker; the base b is where
  that axis leaves the body at its end far from the marker (where the mount
  hides the rest); t = (m_0 - b) / ‖m_0 - b‖ with m_0 the marker's centroid;
* the bent frame (chamber 1 alone pressurised): the marker moved by
  d = m_1 - m_0; its component across the tangent, d_⊥ = d - (d·t) t, gives
  n = d_⊥ / ‖d_⊥‖ (orthogonal to t by construction).

``pdmap calibrate`` takes the two frames on the rig; :func:`calibration_from_frames`
is the computation, for frames from anywhere.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
from numpy.typing import NDArray

from pdmap import vision
from pdmap.hardware.camera import Frameset
from pdmap.vision import Calibration, Segmentation

#: The least sideways tip movement [px] under chamber 1 that fixes the normal's direction.
MIN_MOVE_PX = 10.0


def calibration_from_frames(
    rest: Frameset,
    bent: Frameset,
    segmentation: Segmentation | None = None,
    like: Calibration | None = None,
) -> Calibration:
    """The base pixel, base tangent and normal (see the module's docstring) from a frame
    of the robot at rest and one bent by chamber 1 alone. ``like``: a calibration whose
    other settings (workspace, diameters) the result keeps. Refuses frames in which the
    body or the marker is missing or ambiguous, and a bend too small to tell the side."""
    rules = segmentation or (like.segmentation if like is not None else Segmentation())
    body = vision.body_mask(rest.color_bgr, rules)
    if body.sum() < 30:
        raise ValueError(
            "rest frame: no robot body found (check the colour rules on a preview frame)"
        )
    m0 = _marker(rest.color_bgr, rules, "rest frame")
    m1 = _marker(bent.color_bgr, rules, "bent frame")
    rows, cols = np.nonzero(body)
    pixels = np.column_stack([cols, rows]).astype(float)  # (u, v)
    centre = pixels.mean(axis=0)
    axis = np.linalg.eigh(np.cov(pixels, rowvar=False))[1][:, -1]  # the body's long axis
    if (m0 - centre) @ axis < 0:
        axis = -axis  # from the base towards the marker
    along = (pixels - centre) @ axis
    # on the axis, at the body's end (the outer edge of its last pixels, half a pixel out)
    base = centre + (along.min() - 0.5) * axis
    tangent = (m0 - base) / np.linalg.norm(m0 - base)
    move = m1 - m0
    across = move - (move @ tangent) * tangent
    if np.linalg.norm(across) < MIN_MOVE_PX:
        raise ValueError(
            f"the tip moved {np.linalg.norm(across):.1f} px across the robot under chamber 1, "
            f"less than {MIN_MOVE_PX:g} px: bend it further (a higher pressure)"
        )
    normal = across / np.linalg.norm(across)
    fields = {"base_px": tuple(base), "tangent": tuple(tangent), "normal": tuple(normal)}
    if like is None:
        return Calibration(**fields, segmentation=rules)
    return replace(like, **fields, segmentation=rules)


def _marker(color_bgr: NDArray[np.uint8], rules: Segmentation, which: str) -> NDArray:
    """The centroid (u, v) of the one green marker region of a frame."""
    mask = vision.marker_mask(color_bgr, rules).astype(np.uint8)
    n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, 8)
    regions = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= 30]
    if len(regions) != 1:
        raise ValueError(
            f"{which}: {len(regions)} marker regions found, expected exactly one "
            "(check the colour rules on a preview frame)"
        )
    return centroids[regions[0]]
