"""Vision in 3-D: (λ, κx, κy) measured back from rendered colour + depth frames of the segment
bent in any direction, and the frames it must refuse."""

import cv2
import numpy as np
import pytest

from pdmap import vision3d
from pdmap.hardware import render
from pdmap.hardware.camera import Frameset
from pdmap.physics import kinematics
from pdmap.physics.robot import SimulatedSegment

SCENE = render.SpatialScene()
CALIBRATION = SCENE.calibration()


def frame_of(length_mm, kx, ky, noise=None, frame_number=1, scene=SCENE):
    backbone = kinematics.backbone(length_mm, np.hypot(kx, ky), np.arctan2(ky, kx), 80)
    color, depth = render.render_spatial(scene, backbone)
    if noise is not None:
        color, depth = noise(color, depth, frame_number)
    return Frameset(frame_number, 0.0, color, depth, scene.intrinsics)


def bent(length_mm, bend_deg, psi_deg):
    """(λ, κx, κy) of a segment of length λ bent by an angle κλ towards ψ."""
    kappa = np.deg2rad(bend_deg) / length_mm
    return length_mm, kappa * np.cos(np.deg2rad(psi_deg)), kappa * np.sin(np.deg2rad(psi_deg))


def test_targets_over_the_whole_workspace_with_camera_noise():
    """48 frames at seeded random pressures in the whole cube [0, 120 kPa]³ of a segment with
    fabrication errors, with camera noise. Measured when this test was written: all 48
    found, λ 0.12 mm RMS, the curvature's magnitude 0.012 1/m RMS, ψ 0.21° RMS where
    κ ≥ 2 1/m (43 frames). On 1000 such frames (other seeds): 998 found (2 flagged, the
    tip bent away and the marker half hidden behind the body), λ 0.12 mm, κ 0.011 1/m,
    ψ 0.17° RMS; up to 100 kPa all 1000 found, λ 0.11 mm, κ 0.012 1/m, ψ 0.19° RMS.
    The targets: λ ≤ 1 mm, κ ≤ 0.3 1/m, ψ ≤ 3° RMS."""
    segment = SimulatedSegment.with_fabrication_errors(1)
    pressures = np.random.default_rng(7).uniform(0.0, 120.0, (48, 3))
    states = segment.equilibrium(pressures)
    noise = render.CameraNoise(seed=7)
    measured = []
    for i, state in enumerate(states):
        m = vision3d.measure(frame_of(*state, noise=noise, frame_number=i), CALIBRATION)
        if m.found:
            measured.append((*state, m.lambda_mm, m.kappa_x_per_mm, m.kappa_y_per_mm))
    found = np.array(measured)
    assert len(found) >= 0.95 * len(states)
    kappa_true = np.hypot(found[:, 1], found[:, 2])
    kappa_seen = np.hypot(found[:, 4], found[:, 5])
    psi_error = np.angle(
        np.exp(1j * (np.arctan2(found[:, 5], found[:, 4]) - np.arctan2(found[:, 2], found[:, 1])))
    )
    bent_enough = kappa_true >= 2e-3
    assert bent_enough.sum() >= 20
    assert np.sqrt(np.mean((found[:, 3] - found[:, 0]) ** 2)) <= 1.0  # mm
    assert 1e3 * np.sqrt(np.mean((kappa_seen - kappa_true) ** 2)) <= 0.3  # 1/m
    assert np.rad2deg(np.sqrt(np.mean(psi_error[bent_enough] ** 2))) <= 3.0


@pytest.mark.parametrize(
    ("bend_deg", "psi_deg"),
    [(0, 0), (40, 0), (40, 180), (45, 90), (45, -90), (60, 45), (60, -135), (20, 120)],
    ids=["straight", "+x", "-x", "towards", "away", "diagonal", "back-diagonal", "slight"],
)
def test_a_known_shape_is_measured_back_without_noise(bend_deg, psi_deg):
    length, kx, ky = bent(140.0, bend_deg, psi_deg)
    m = vision3d.measure(frame_of(length, kx, ky), CALIBRATION)
    assert m.found, m.reason
    assert m.lambda_mm == pytest.approx(length, abs=0.2)
    assert 1e3 * m.kappa_x_per_mm == pytest.approx(1e3 * kx, abs=0.05)
    assert 1e3 * m.kappa_y_per_mm == pytest.approx(1e3 * ky, abs=0.05)
    tip = kinematics.backbone(length, np.hypot(kx, ky), np.arctan2(ky, kx), 2)[-1]
    np.testing.assert_allclose(m.tip_mm, tip, atol=0.2)


@pytest.mark.parametrize(("bend_deg", "psi_deg"), [(45, 0), (45, 90), (45, 180), (25, -90)])
def test_the_marker_is_a_ball_at_its_true_depth_and_place(bend_deg, psi_deg):
    """Where the segment bends, towards the camera (ψ = 90°, the camera stands on the +y
    side), sideways or away (less: further, the body hides part of the marker), the
    marker's nearest depth is its centre's camera depth minus its radius, and its pixels'
    centroid the projection of its centre."""
    length, kx, ky = bent(140.0, bend_deg, psi_deg)
    frames = frame_of(length, kx, ky)
    backbone = kinematics.backbone(length, np.hypot(kx, ky), np.arctan2(ky, kx), 80)
    centre = SCENE.pose.to_camera(
        backbone[-1] + SCENE.marker_radius_mm * render.end_tangent(backbone)
    )
    marker = vision3d.marker_mask(frames.color_bgr)
    assert frames.depth_raw[marker].min() == pytest.approx(centre[2] - 7.0, abs=0.6)
    k = SCENE.intrinsics
    v, u = np.nonzero(marker)
    expected = (k.ppx + k.fx * centre[0] / centre[2], k.ppy + k.fy * centre[1] / centre[2])
    np.testing.assert_allclose((u.mean(), v.mean()), expected, atol=0.6)


def test_bending_towards_the_camera_comes_nearer_and_foreshortens():
    length = 140.0
    sideways, towards, away = (frame_of(*bent(length, 45, psi)) for psi in (0, 90, -90))
    straight = frame_of(length, 0.0, 0.0)

    def tip_depth(frames):
        return np.median(frames.depth_raw[vision3d.marker_mask(frames.color_bgr)])

    def image_length(frames):  # base pixel to the marker's centroid [px]
        v, u = np.nonzero(vision3d.marker_mask(frames.color_bgr))
        base = SCENE.pose.to_camera(np.zeros((1, 3)))[0]
        k = SCENE.intrinsics
        return np.hypot(
            u.mean() - k.ppx - k.fx * base[0] / base[2], v.mean() - k.ppy - k.fy * base[1] / base[2]
        )

    assert tip_depth(towards) < tip_depth(straight) - 20 < tip_depth(away) - 40
    assert image_length(towards) < 0.6 * image_length(sideways)
    # the body's depth follows the bend: the tube's surface lies on the tube round the arc
    body = cv2.erode(vision3d.body_mask(towards.color_bgr).view(np.uint8), np.ones((3, 3)))
    points, missing = vision3d.back_project(towards, body)
    assert missing == 0
    _, distance = vision3d.tube_distances(
        SCENE.pose.to_base(points), *bent(length, 45, 90), SCENE.body_radius_mm
    )
    assert np.median(np.abs(distance)) < 0.3
    assert np.abs(distance).max() < 1.0


def test_a_tip_bent_away_behind_the_body_is_flagged():
    m = vision3d.measure(frame_of(*bent(140.0, 75, -90)), CALIBRATION)
    assert not m.found
    assert "hidden" in m.reason or "not found" in m.reason
    assert np.isnan(m.lambda_mm)


def test_a_hidden_body_is_flagged():
    frames = frame_of(*bent(140.0, 40, 30))
    frames.color_bgr[vision3d.body_mask(frames.color_bgr)] = render.BACKGROUND_BGR
    m = vision3d.measure(frames, CALIBRATION)
    assert not m.found
    assert "body not found" in m.reason


def test_a_body_hidden_over_part_of_its_length_is_flagged():
    """Something grey in front of the middle of the body, nearer the camera."""
    frames = frame_of(*bent(140.0, 40, 30))
    rows = np.flatnonzero(vision3d.body_mask(frames.color_bgr).any(axis=1))
    middle = slice(rows[len(rows) // 2] - 12, rows[len(rows) // 2] + 12)
    frames.color_bgr[middle] = render.MOUNT_BGR
    frames.depth_raw[middle] = 300
    m = vision3d.measure(frames, CALIBRATION)
    assert not m.found
    assert "the body is hidden from s =" in m.reason


def test_no_valid_depth_over_the_body_or_the_marker_is_flagged():
    frames = frame_of(*bent(140.0, 40, 30))
    frames.depth_raw[vision3d.body_mask(frames.color_bgr)] = 0
    m = vision3d.measure(frames, CALIBRATION)
    assert not m.found
    assert "no valid depth over the body" in m.reason
    frames = frame_of(*bent(140.0, 40, 30))
    frames.depth_raw[vision3d.marker_mask(frames.color_bgr)] = 0
    m = vision3d.measure(frames, CALIBRATION)
    assert not m.found
    assert "no valid depth over the tip marker" in m.reason


def test_a_stray_green_object_is_not_taken_for_the_tip():
    frames = frame_of(*bent(140.0, 40, 30))
    cv2.circle(frames.color_bgr, (60, 400), 12, render.MARKER_BGR, -1)
    m = vision3d.measure(frames, CALIBRATION)
    assert not m.found
    assert "2 green regions" in m.reason


def test_a_frame_without_depth_aligned_to_colour_is_flagged():
    frames = frame_of(*bent(140.0, 40, 30))
    frames.depth_raw = frames.depth_raw[::2, ::2]
    assert "aligned" in vision3d.measure(frames, CALIBRATION).reason


def test_a_robot_running_off_the_image_is_flagged():
    pose = vision3d.CameraPose.look_at((0.0, 300.0, 400.0), (0.0, 0.0, 250.0))
    m = vision3d.measure(frame_of(140.0, 0.0, 0.0, scene=render.SpatialScene(pose)), CALIBRATION)
    assert not m.found
    assert "off the image" in m.reason


@pytest.mark.parametrize(
    "shift",
    [(12.0, 0.0, 0.0), (0.0, 0.0, 25.0)],
    ids=["sideways", "in depth"],
)
def test_a_wrong_camera_pose_is_caught_by_the_body(shift):
    """The calibrated pose off by a shift of the camera (camera coordinates, mm): the arc
    fitted to the marker then runs away from the body's points."""
    wrong = vision3d.CameraPose(
        SCENE.pose.rotation, tuple(np.add(SCENE.pose.translation_mm, shift))
    )
    m = vision3d.measure(frame_of(*bent(140.0, 40, 30)), vision3d.SpatialCalibration(wrong))
    assert not m.found
    assert "off the tube" in m.reason


def test_the_arc_through_a_tip_or_a_marker_inverts_the_backbone():
    rng = np.random.default_rng(3)
    for _ in range(50):
        length = rng.uniform(60.0, 200.0)
        kappa = rng.uniform(0.0, 2.5) / length  # bends up to 143°
        psi = rng.uniform(-np.pi, np.pi)
        backbone = kinematics.backbone(length, kappa, psi, 3)
        expected = (length, kappa * np.cos(psi), kappa * np.sin(psi))
        np.testing.assert_allclose(vision3d.arc_from_tip(backbone[-1]), expected, atol=1e-9)
        tangent = vision3d.tip_tangent(*expected)
        dense = kinematics.backbone(length, kappa, psi, 2000)
        np.testing.assert_allclose(tangent, render.end_tangent(dense), atol=1e-6)
        centre = backbone[-1] + 7.0 * tangent
        np.testing.assert_allclose(vision3d.arc_from_marker(centre, 7.0), expected, atol=1e-9)
    assert vision3d.arc_from_tip([0.0, 0.0, 120.0]) == (120.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="on the base"):
        vision3d.arc_from_tip([0.0, 0.0, 0.0])


def test_the_ball_fit_finds_a_ball_from_its_visible_cap():
    rng = np.random.default_rng(0)
    centre = np.array([20.0, -10.0, 480.0])
    directions = rng.normal(size=(400, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    cap = directions[directions @ (-centre / np.linalg.norm(centre)) > 0.3]  # facing the camera
    fitted, rms = vision3d.fit_ball(centre + 7.0 * cap + rng.normal(0, 0.3, cap.shape), 7.0)
    np.testing.assert_allclose(fitted, centre, atol=0.15)
    assert rms == pytest.approx(0.3, rel=0.2)


def test_look_at_places_the_camera_where_it_is_asked():
    eye, target = np.array([100.0, 400.0, 300.0]), np.array([0.0, 0.0, 80.0])
    pose = vision3d.CameraPose.look_at(eye, target)
    np.testing.assert_allclose(pose.eye_mm, eye, atol=1e-9)
    on_axis = pose.to_camera(target[None])[0]
    np.testing.assert_allclose(on_axis[:2], 0.0, atol=1e-9)
    assert on_axis[2] == pytest.approx(np.linalg.norm(target - eye))
    assert pose.to_camera([[0.0, 0.0, 200.0]])[0, 1] > on_axis[1]  # base +z is image down
    points = np.random.default_rng(1).normal(size=(5, 3))
    np.testing.assert_allclose(pose.to_base(pose.to_camera(points)), points, atol=1e-9)
    assert np.linalg.det(pose.matrix) == pytest.approx(1.0)


MIRROR = ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0))


@pytest.mark.parametrize(
    ("make", "error", "match"),
    [
        (
            lambda: vision3d.CameraPose(((1, 0, 0), (0, 2, 0), (0, 0, 1)), (0, 0, 500)),
            ValueError,
            "orthonormal",
        ),
        (lambda: vision3d.CameraPose(MIRROR, (0, 0, 500)), ValueError, "mirror"),
        (lambda: vision3d.CameraPose(((1, 0), (0, 1)), (0, 0, 500)), ValueError, "3x3"),
        (lambda: vision3d.CameraPose(((1, 0, 0), (0, 1)), (0, 0, 500)), ValueError, "3x3"),
        (lambda: vision3d.CameraPose(np.eye(3), (0, np.nan, 500)), ValueError, "translation_mm"),
        (lambda: vision3d.CameraPose.look_at((0, 0, 0), (0, 0, 0)), ValueError, "coincide"),
        (lambda: vision3d.CameraPose.look_at((0, 0, -100), (0, 0, 50)), ValueError, "parallel"),
        (lambda: vision3d.SpatialCalibration(np.eye(4)), TypeError, "CameraPose"),
        (
            lambda: vision3d.SpatialCalibration(SCENE.pose, body_radius_mm=-15.0),
            ValueError,
            "body_radius_mm",
        ),
        (
            lambda: vision3d.SpatialCalibration(SCENE.pose, marker_radius_mm=0.0),
            ValueError,
            "marker_radius_mm",
        ),
        (
            lambda: vision3d.SpatialCalibration(SCENE.pose, lambda_range_mm=(200.0, 100.0)),
            ValueError,
            "lambda_range_mm",
        ),
        (
            lambda: vision3d.SpatialCalibration(SCENE.pose, segmentation="orange"),
            TypeError,
            "Segmentation",
        ),
        (lambda: render.SpatialScene(mount_radius_mm=10.0), ValueError, "narrower"),
        (lambda: render.SpatialScene(background_mm=-1.0), ValueError, "background_mm"),
    ],
    ids=[
        "not orthonormal",
        "mirror",
        "not 3x3",
        "ragged",
        "nan translation",
        "no direction",
        "down along the view",
        "pose not a CameraPose",
        "negative body radius",
        "zero marker radius",
        "empty length range",
        "segmentation not rules",
        "narrow mount",
        "negative background",
    ],
)
def test_bad_calibrations_and_scenes_are_refused(make, error, match):
    with pytest.raises(error, match=match):
        make()


def test_the_spatial_renderer_refuses_what_it_cannot_draw():
    backbone = kinematics.backbone(140.0, 0.0, 0.0, 80)
    with pytest.raises(ValueError, match=r"\(n >= 2, 3\)"):
        render.render_spatial(SCENE, backbone[:, :2])
    with pytest.raises(ValueError, match="finite"):
        render.render_spatial(SCENE, np.where(backbone == backbone[5], np.nan, backbone))
    with pytest.raises(ValueError, match="distinct"):
        render.render_spatial(SCENE, np.zeros((80, 3)))
    behind = render.SpatialScene(vision3d.CameraPose.look_at((0, 500, 75), (0, 1000, 75)))
    with pytest.raises(ValueError, match="behind the camera"):
        render.render_spatial(behind, backbone)
