"""Equations 1-2, their exact inverse, the planar signed form and the backbone curve."""

import numpy as np
import pytest

from pdmap.physics import kinematics as kin

R = 8.5


def test_random_round_trips_q_to_lengths_to_q():
    rng = np.random.default_rng(1)
    lam = rng.uniform(80, 200, 2000)
    kappa = rng.uniform(1e-5, 0.02, 2000)
    psi = rng.uniform(-np.pi, np.pi, 2000)
    back = kin.configuration_from_lengths(kin.chamber_lengths(lam, kappa, psi, R), R)
    np.testing.assert_allclose(back[0], lam, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back[1], kappa, rtol=0, atol=1e-9)
    # ψ compared on the circle
    np.testing.assert_allclose(np.angle(np.exp(1j * (back[2] - psi))), 0, atol=1e-9)


def test_closed_form_values_of_equation_2():
    # λ = 100, κ = 0.01, ψ = 0: l1 = 100(1 - 0.085), l2 = l3 = 100(1 + 0.0425)
    np.testing.assert_allclose(kin.chamber_lengths(100, 0.01, 0.0, R), [91.5, 104.25, 104.25])
    # ψ = 90°: chamber 1 unchanged, l2 = λ(1 - κr cos 30°), l3 = λ(1 + κr cos 30°)
    c30 = np.cos(np.pi / 6) * 0.085
    np.testing.assert_allclose(
        kin.chamber_lengths(100, 0.01, np.pi / 2, R), [100, 100 * (1 - c30), 100 * (1 + c30)]
    )


def test_inverse_is_regular_as_curvature_vanishes():
    for kappa in [1e-3, 1e-6, 1e-9, 1e-12, 0.0]:
        lam, k, _ = kin.configuration_from_lengths(kin.chamber_lengths(120, kappa, 1.0, R), R)
        assert lam == pytest.approx(120, abs=1e-12)
        assert k == pytest.approx(kappa, abs=1e-12)
    assert kin.configuration_from_lengths([120.0, 120.0, 120.0], R)[2] == 0.0


@pytest.mark.parametrize("kappa_planar", [-0.012, -0.003, 0.0, 0.004, 0.015])
def test_planar_form_agrees_with_the_3d_form(kappa_planar):
    lam = 131.0
    l1, l23 = kin.planar_chamber_lengths(lam, kappa_planar, R)
    _, kappa, psi = kin.planar_to_spatial(lam, kappa_planar)
    np.testing.assert_allclose(kin.chamber_lengths(lam, kappa, psi, R), [l1, l23, l23], atol=1e-12)
    np.testing.assert_allclose(
        kin.planar_configuration(l1, l23, R), [lam, kappa_planar], atol=1e-12
    )
    assert kin.planar_curvature(kappa, psi) == pytest.approx(kappa_planar, abs=1e-15)


def test_sign_convention_p1_side_longer_means_positive_curvature():
    # chamber 1 longer than chambers 2, 3: the segment bends away from chamber 1
    lam, kappa, psi = kin.configuration_from_lengths([130.0, 120.0, 120.0], R)
    assert psi == pytest.approx(np.pi)
    assert kin.planar_curvature(kappa, psi) > 0
    assert kin.planar_configuration(130.0, 120.0, R)[1] > 0
    # and its backbone moves towards -x, away from chamber 1 at +x
    assert kin.backbone(lam, kappa, psi)[-1, 0] < 0
    assert kin.planar_backbone(lam, kin.planar_curvature(kappa, psi))[-1, 0] < 0


@pytest.mark.parametrize(("kappa", "psi"), [(0.0, 0.0), (1e-9, 2.0), (0.01, 0.3), (0.03, -2.5)])
def test_backbone_length_is_lambda_and_tip_tangent_turns_by_lambda_kappa(kappa, psi):
    lam = 140.0
    pts = kin.backbone(lam, kappa, psi, n_points=4001)
    np.testing.assert_allclose(pts[0], 0.0)
    assert np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() == pytest.approx(lam, rel=1e-6)
    # tangent angle from the base tangent, unwrapped along the curve (λκ may exceed π)
    d = np.diff(pts, axis=0)
    across = d[:, 0] * np.cos(psi) + d[:, 1] * np.sin(psi)
    turn = np.unwrap(np.arctan2(across, d[:, 2]))[-1]
    assert turn == pytest.approx(lam * kappa, abs=2e-4 + lam * kappa * 1e-3)
    # the arc stays in the plane spanned by the base tangent and direction ψ
    normal = np.array([-np.sin(psi), np.cos(psi), 0.0])
    np.testing.assert_allclose(pts @ normal, 0.0, atol=1e-9)


def test_quarter_circle_tip_position():
    # λκ = π/2: the tip sits at (1/κ, 0, 1/κ) rotated to ψ
    kappa = 0.01
    tip = kin.backbone(np.pi / 2 / kappa, kappa, np.pi / 2)[-1]
    np.testing.assert_allclose(tip, [0.0, 100.0, 100.0], atol=1e-9)
