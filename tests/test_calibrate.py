"""Geometric calibration from a rest frame and a chamber-1 frame (pdmap.calibrate)."""

import numpy as np
import pytest

from pdmap import vision
from pdmap.calibrate import calibration_from_frames
from pdmap.hardware import render
from pdmap.hardware.camera import Frameset
from pdmap.physics import kinematics
from pdmap.physics.robot import SimulatedSegment

SEGMENT = SimulatedSegment()


SCENE = render.Scene()


def frame(pressures, scene=SCENE, noise_seed=None):
    lam, kx, ky = SEGMENT.equilibrium(pressures)
    backbone = kinematics.backbone(lam, np.hypot(kx, ky), np.arctan2(ky, kx), 80)
    color, depth = render.render(scene, backbone)
    if noise_seed is not None:
        color, depth = render.CameraNoise(noise_seed)(color, depth, frame_number=1)
    return Frameset(1, 0.0, color, depth, scene.intrinsics)


@pytest.mark.parametrize("noise_seed", [None, 3])
def test_the_rendered_rig_s_calibration_is_found_back(noise_seed):
    """The simulated camera puts the base at (320, 60) px, the robot hanging down the image
    (tangent (0, 1)) and chamber 1 bending it to the image's left (normal (-1, 0))."""
    found = calibration_from_frames(
        frame([0.0, 0.0, 0.0], noise_seed=noise_seed),
        frame([40.0, 0.0, 0.0], noise_seed=noise_seed),
    )
    np.testing.assert_allclose(found.base_px, (320.0, 60.0), atol=1.5)
    assert np.degrees(np.arccos(np.clip(np.dot(found.tangent, (0.0, 1.0)), -1, 1))) < 1.0
    np.testing.assert_allclose(found.normal, (-1.0, 0.0), atol=0.02)
    # and measuring with it gives the shape back
    lam, kx, _ = SEGMENT.equilibrium([40.0, 0.0, 0.0])
    m = vision.measure(frame([40.0, 0.0, 0.0]), found)
    assert m.found
    assert m.lambda_mm == pytest.approx(lam, abs=1.0)
    assert m.kappa_per_mm == pytest.approx(-kx, abs=3e-4)  # pdmap's κ_planar = -κx, > 0 here


def test_a_camera_mounted_otherwise_is_calibrated_too():
    """The same rig seen with the base elsewhere in the image."""
    scene = render.Scene(base_pixel=(250.0, 90.0))
    found = calibration_from_frames(frame([0.0] * 3, scene), frame([50.0, 0.0, 0.0], scene))
    np.testing.assert_allclose(found.base_px, (250.0, 90.0), atol=1.5)


def test_frames_that_cannot_calibrate_are_refused_saying_why():
    rest = frame([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="bend it further"):
        calibration_from_frames(rest, frame([1.0, 0.0, 0.0]))
    empty = Frameset(1, 0.0, np.full_like(rest.color_bgr, 215), rest.depth_raw, rest.intrinsics)
    with pytest.raises(ValueError, match="no robot body found"):
        calibration_from_frames(empty, rest)
    two = rest.color_bgr.copy()
    two[400:420, 20:40] = render.MARKER_BGR  # a second green patch
    with pytest.raises(ValueError, match="2 marker regions found"):
        calibration_from_frames(rest, Frameset(1, 0.0, two, rest.depth_raw, rest.intrinsics))


def test_the_result_keeps_the_other_settings_it_is_given():
    like = vision.Calibration(
        base_px=(0.0, 0.0), body_diameter_mm=30.0, lambda_range_mm=(50.0, 300.0)
    )
    found = calibration_from_frames(frame([0.0] * 3), frame([40.0, 0, 0]), like=like)
    assert found.body_diameter_mm == 30.0
    assert found.lambda_range_mm == (50.0, 300.0)
