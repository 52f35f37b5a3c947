"""Vision: λ and signed κ measured back from rendered frames, and frames it must refuse."""

import re

import cv2
import numpy as np
import pytest

from pdmap import vision
from pdmap.hardware import render
from pdmap.hardware.camera import Frameset
from pdmap.physics import kinematics
from pdmap.physics.robot import SimulatedSegment

SCENE = render.Scene()
CALIBRATION = vision.Calibration(base_px=SCENE.base_pixel)


def frame_of(length_mm, kappa_planar, noise_seed=None, out_of_plane=0.0):
    _, kappa, psi = kinematics.planar_to_spatial(length_mm, kappa_planar)
    kx, ky = kappa * np.cos(psi), kappa * np.sin(psi) + out_of_plane
    backbone = kinematics.backbone(length_mm, np.hypot(kx, ky), np.arctan2(ky, kx), 80)
    color, depth = render.render(SCENE, backbone)
    if noise_seed is not None:
        color, depth = render.CameraNoise(noise_seed)(color, depth, frame_number=1)
    return Frameset(1, 0.0, color, depth, SCENE.intrinsics)


def workspace():
    """λ from rest to full extension and κ from -κmax to +κmax of the simulated segment."""
    seg = SimulatedSegment()
    lam_rest, _ = seg.planar_equilibrium(0, 0)
    lam_max, _ = seg.planar_equilibrium(120, 120)
    kappa_max = abs(seg.planar_equilibrium(120, 0)[1])
    return np.linspace(lam_rest, lam_max, 5), np.linspace(-kappa_max, kappa_max, 9)


def test_accuracy_over_the_whole_workspace_with_camera_noise():
    lengths, kappas = workspace()
    errors = []
    for i, length in enumerate(lengths):
        for j, kappa in enumerate(kappas):
            m = vision.measure(frame_of(length, kappa, noise_seed=100 * i + j), CALIBRATION)
            assert m.found, (length, kappa, m.reason)
            errors.append((m.lambda_mm - length, 1e3 * (m.kappa_per_mm - kappa)))
    errors = np.abs(errors)
    assert errors[:, 0].max() <= 1.0  # mm
    assert errors[:, 1].max() <= 0.3  # 1/m


def test_sign_convention_p1_bends_to_positive_curvature():
    seg = SimulatedSegment()
    q = seg.equilibrium([100.0, 0.0, 0.0])
    backbone = kinematics.backbone(q[0], np.hypot(q[1], q[2]), np.arctan2(q[2], q[1]))
    color, depth = render.render(SCENE, backbone)
    m = vision.measure(Frameset(1, 0.0, color, depth, SCENE.intrinsics), CALIBRATION)
    assert m.kappa_per_mm > 0.005
    assert m.kappa_per_mm == pytest.approx(-q[1], abs=3e-4)


def test_straight_robot_measures_zero_curvature_and_its_length():
    m = vision.measure(frame_of(131.0, 0.0), CALIBRATION)
    assert m.kappa_per_mm == pytest.approx(0.0, abs=5e-5)
    assert m.lambda_mm == pytest.approx(131.0, abs=0.5)


def test_a_frame_without_the_robot_is_flagged():
    empty = np.full((480, 640, 3), render.BACKGROUND_BGR, np.uint8)
    m = vision.measure(
        Frameset(1, 0.0, empty, np.zeros((480, 640), np.uint16), SCENE.intrinsics), CALIBRATION
    )
    assert not m.found
    assert "not found" in m.reason
    assert np.isnan(m.lambda_mm)


def test_a_hidden_marker_is_flagged():
    frames = frame_of(130.0, 0.004)
    frames.color_bgr[vision.marker_mask(frames.color_bgr)] = render.BODY_BGR
    m = vision.measure(frames, CALIBRATION)
    assert not m.found
    assert m.reason == "tip marker not found"


def test_a_stray_green_object_is_not_taken_for_the_tip():
    frames = frame_of(130.0, 0.004)
    frames.color_bgr[vision.marker_mask(frames.color_bgr)] = render.BODY_BGR
    cv2.circle(frames.color_bgr, (600, 420), 25, render.MARKER_BGR, -1)
    m = vision.measure(frames, CALIBRATION)
    assert not m.found
    assert m.reason == "fitted arc leaves the body"


def test_arc_from_tip_is_regular_at_zero_curvature():
    length, kappa = vision.arc_from_tip(np.array([0.0, 125.0]), CALIBRATION)
    assert (length, kappa) == (125.0, 0.0)
    with pytest.raises(ValueError, match="orthogonal"):
        vision.Calibration(base_px=(0, 0), tangent=(0, 1), normal=(0.5, 0.5))


def test_the_fitted_arc_runs_from_the_base_to_the_tip_marker():
    m = vision.measure(frame_of(140.0, -0.006, noise_seed=3), CALIBRATION)
    np.testing.assert_allclose(m.arc_px[0], SCENE.base_pixel, atol=1e-9)
    np.testing.assert_allclose(m.arc_px[-1], m.tip_px, atol=1e-6)
    # the arc's drawn length in pixels is λ over the scale, up to the polyline's chords
    drawn = np.linalg.norm(np.diff(m.arc_px, axis=0), axis=1).sum() * SCENE.distance_mm / 615.0
    assert drawn == pytest.approx(m.lambda_mm, rel=1e-3)


@pytest.mark.parametrize(
    ("depth_factor", "fx_factor"), [(2.0, 1.0), (0.5, 1.0), (1.0, 1.5), (3.0, 1.0)]
)
def test_a_wrong_depth_scale_or_focal_length_is_caught_by_the_bodys_diameter(
    depth_factor, fx_factor
):
    checked = vision.Calibration(
        base_px=SCENE.base_pixel, body_diameter_mm=2 * SCENE.body_radius_mm
    )
    good = frame_of(130.0, 0.004, noise_seed=1)
    right = vision.measure(good, checked)
    assert right.found
    assert right.lambda_mm == pytest.approx(130.0, abs=2.0)
    k = SCENE.intrinsics
    wrong = Frameset(
        1,
        0.0,
        good.color_bgr,
        (good.depth_raw * depth_factor).astype(good.depth_raw.dtype),
        type(k)(k.width, k.height, k.fx * fx_factor, k.fy * fx_factor, k.ppx, k.ppy),
    )
    unchecked = vision.measure(wrong, CALIBRATION)
    caught = vision.measure(wrong, checked)
    if unchecked.found:  # without the diameter, a wrong λ would be reported as found
        assert abs(unchecked.lambda_mm - 130.0) > 20.0
    assert not caught.found
    assert "is the depth scale or focal length right?" in caught.reason


def test_a_base_calibrated_beside_the_body_is_flagged():
    frames = frame_of(130.0, 0.004, noise_seed=2)
    u, v = SCENE.base_pixel
    assert vision.measure(frames, vision.Calibration(base_px=(u, v))).found
    beside = vision.measure(frames, vision.Calibration(base_px=(u + 15.0, v)))
    assert not beside.found
    assert re.search(r"1[4-6] px beside the calibrated base", beside.reason)


def test_a_body_rule_that_matches_the_background_is_flagged():
    frames = frame_of(130.0, 0.0, noise_seed=3)
    loose = vision.Segmentation(body_red_minus_blue=-255, body_red_min=-255)
    flagged = vision.measure(
        frames, vision.Calibration(base_px=SCENE.base_pixel, segmentation=loose)
    )
    assert not flagged.found
    assert "matches 100% of the image" in flagged.reason


def test_a_half_hidden_or_enlarged_marker_is_caught_by_its_diameter():
    checked = vision.Calibration(
        base_px=SCENE.base_pixel, marker_diameter_mm=2 * SCENE.marker_radius_mm
    )
    frames = frame_of(130.0, 0.004, noise_seed=4)
    assert vision.measure(frames, checked).found
    tip = vision.measure(frames, checked).tip_px
    green = vision.marker_mask(frames.color_bgr)
    ys, xs = np.nonzero(green)
    half = frames.color_bgr.copy()
    hidden = xs > tip[0]  # the right half of the marker behind something grey
    half[ys[hidden], xs[hidden]] = (90, 90, 90)
    covered = vision.measure(Frameset(1, 0.0, half, frames.depth_raw, frames.intrinsics), checked)
    assert not covered.found
    assert "of its expected area" in covered.reason
    grown = frames.color_bgr.copy()
    cv2.circle(
        grown, (int(tip[0]) + 12, int(tip[1])), 10, (0, 255, 0), -1
    )  # a green patch touching it
    merged = vision.measure(Frameset(1, 0.0, grown, frames.depth_raw, frames.intrinsics), checked)
    assert not merged.found


@pytest.mark.parametrize("seed", range(4))
def test_the_colour_rules_select_exactly_the_pixels_they_define(seed):
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    image[:20] = rng.integers(100, 256, (20, 80, 3), dtype=np.uint8)  # light pixels too
    for _ in range(25):
        margin_rb, red_min, margin_g, green_min = (int(v) for v in rng.integers(-255, 256, 4))
        rules = vision.Segmentation(
            margin_rb,
            red_min,
            margin_g,
            green_min,
            tuple(int(k) for k in rng.permutation(3)),
            tuple(int(k) for k in rng.permutation(3)),
        )
        planes = image.astype(np.int16)
        blue, red = planes[..., rules.body_channels[0]], planes[..., rules.body_channels[2]]
        body = (red - blue > margin_rb) & (red > red_min)
        b, g, r = (planes[..., k] for k in rules.marker_channels)
        marker = (g - np.maximum(b, r) > margin_g) & (g > green_min)
        np.testing.assert_array_equal(vision.body_mask(image, rules), body)
        np.testing.assert_array_equal(vision.marker_mask(image, rules), marker)
        # measure applies the rules only inside a window: it must hold every pixel they select
        rows, cols = vision._candidate_window(image, rules)
        outside = np.ones(body.shape, bool)
        outside[rows, cols] = False
        assert not (body | marker)[outside].any()


def test_dark_things_far_from_the_robot_change_no_measurement():
    frames = frame_of(135.0, -0.008, noise_seed=5)
    alone = vision.measure(frames, CALIBRATION)
    cluttered = frames.color_bgr.copy()
    cluttered[440:470, 10:40] = (30, 30, 30)  # a dark block in a far corner widens the window
    cluttered[5:15, 600:630] = (0, 90, 200)  # and a small orange patch, another body region
    other = vision.measure(
        Frameset(1, 0.0, cluttered, frames.depth_raw, frames.intrinsics), CALIBRATION
    )
    assert alone.found
    assert other.found
    assert (other.lambda_mm, other.kappa_per_mm, other.tip_px) == (
        alone.lambda_mm,
        alone.kappa_per_mm,
        alone.tip_px,
    )


def test_the_depth_median_is_numpys_median_of_the_scaled_depths():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 10, 11, 6137):
        raw = rng.integers(1, 65536, n).astype(np.uint16)
        for scale in (1.0, 1e-3 * 1e3, 0.1, 0.125 * 7.3):
            assert vision._median(raw, scale) == np.median(raw * scale)
        lateral = rng.normal(0.0, 30.0, n)
        assert vision._median(lateral) == np.median(lateral)
    assert np.isnan(vision._median(np.zeros(0, np.uint16), 1.0))
