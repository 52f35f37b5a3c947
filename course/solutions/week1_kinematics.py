"""Week 1, worked solution: constant-curvature kinematics (equations 1-2 of the paper).

Units: mm, 1/mm, rad. Chambers sit at φ_i = 0°, 120°, 240° around the backbone,
a distance r from it. The segment bends towards the direction ψ.
"""

import numpy as np

CHAMBER_ANGLES = np.radians([0.0, 120.0, 240.0])


def chamber_lengths(length, curvature, direction, offset):
    """Equation 2: l_i = λ (1 - κ r cos(ψ - φ_i)), φ_i = 0°, 120°, 240°.

    Inputs broadcast against each other; the result has one more axis, last,
    for the three chambers: shape ``(..., 3)``.
    """
    lam = np.asarray(length, dtype=float)[..., np.newaxis]
    kappa = np.asarray(curvature, dtype=float)[..., np.newaxis]
    psi = np.asarray(direction, dtype=float)[..., np.newaxis]
    return lam * (1.0 - kappa * offset * np.cos(psi - CHAMBER_ANGLES))


def configuration_from_lengths(lengths, offset):
    """Inverse of equation 2: chamber lengths ``(..., 3)`` to (λ, κ, ψ).

    λ = (l1 + l2 + l3) / 3
    κ = 2 sqrt(((l1 - l2)² + (l2 - l3)² + (l1 - l3)²) / 2) / (r (l1 + l2 + l3))
    ψ = atan2(√3 (l3 - l2), l2 + l3 - 2 l1)

    At κ = 0 (equal lengths) ψ is undefined; return 0 there.
    """
    l1, l2, l3 = np.moveaxis(np.asarray(lengths, dtype=float), -1, 0)
    total = l1 + l2 + l3
    spread = np.sqrt(0.5 * ((l1 - l2) ** 2 + (l2 - l3) ** 2 + (l1 - l3) ** 2))
    kappa = 2.0 * spread / (offset * total)
    psi = np.arctan2(np.sqrt(3.0) * (l3 - l2), l2 + l3 - 2.0 * l1)
    psi = np.where(spread == 0.0, 0.0, psi)
    return total / 3.0, kappa, psi


def planar_curvature(curvature, direction):
    """Signed planar curvature, pdmap's convention: κ_planar = -κ cos ψ.

    Positive when the segment bends away from chamber 1 (ψ = π, "right", R).
    """
    return -np.asarray(curvature, dtype=float) * np.cos(direction)


def _arc(s, kappa):
    """(u, v) = ((1 - cos κs)/κ, sin(κs)/κ): across and along the base tangent.

    1 - cos a is written as 2 sin²(a/2), which keeps its digits when κs is
    small; κ = 0 is the straight segment, u = 0 and v = s.
    """
    s = np.asarray(s, dtype=float)
    if kappa == 0.0:
        return np.zeros_like(s), s.copy()
    return 2.0 * np.sin(0.5 * kappa * s) ** 2 / kappa, np.sin(kappa * s) / kappa


def backbone(length, curvature, direction, n_points=50):
    """Backbone points p(s) for s = linspace(0, λ, n_points), shape ``(n_points, 3)``.

    p(s) = ((1 - cos κs)/κ cos ψ, (1 - cos κs)/κ sin ψ, sin(κs)/κ),
    base at the origin, leaving along +z; κ = 0 gives the straight line (0, 0, s).
    """
    s = np.linspace(0.0, length, n_points)
    u, v = _arc(s, curvature)
    return np.column_stack([u * np.cos(direction), u * np.sin(direction), v])


def tip_position(length, curvature, direction):
    """The tip, p(λ): the last point of the backbone, shape ``(3,)``."""
    u, v = _arc(float(length), curvature)
    return np.array([u * np.cos(direction), u * np.sin(direction), v])
