"""Week 1 assignment: constant-curvature kinematics (equations 1-2 of the paper, notebook 01).

Implement every function below with NumPy only (do not import pdmap), then check your
work from the repository root:

    .venv/bin/python course/check.py week1 course/assignments/week1_kinematics.py

Units: mm, 1/mm, rad. The configuration is q = (λ, κ, ψ) (equation 1): backbone length
λ, curvature κ ≥ 0 and bending direction ψ. The three chambers sit at φ_i = 0°, 120°,
240° around the backbone, a distance r (``offset``) from it. The segment bends *towards*
ψ: the chamber at angle ψ is the shortest.

Base frame: origin at the centre of the base, z along the base tangent (into the
robot), x towards chamber 1 (φ = 0), y completing a right-handed frame.
"""

import numpy as np

CHAMBER_ANGLES = np.radians([0.0, 120.0, 240.0])


def chamber_lengths(length, curvature, direction, offset):
    """Equation 2: l_i = λ (1 - κ r cos(ψ - φ_i)), φ_i = 0°, 120°, 240°.

    The paper writes it as [λ(1 - κr cos ψ), λ(1 - κr cos(120° - ψ)), λ(1 - κr cos(120° + ψ))].
    ``length``, ``curvature`` and ``direction`` may be scalars or arrays that broadcast
    against each other; return an array with one more axis, last, for the three
    chambers: shape ``(..., 3)``.
    """
    raise NotImplementedError


def configuration_from_lengths(lengths, offset):
    """Inverse of equation 2: chamber lengths ``(..., 3)`` to the tuple (λ, κ, ψ).

    λ = (l1 + l2 + l3) / 3
    κ = 2 sqrt(l1² + l2² + l3² - l1 l2 - l2 l3 - l1 l3) / (r (l1 + l2 + l3))
    ψ = atan2(√3 (l3 - l2), l2 + l3 - 2 l1)

    Hint: the radicand equals ((l1 - l2)² + (l2 - l3)² + (l1 - l3)²) / 2, which cannot
    go negative by rounding. When all three lengths are equal (κ = 0) ψ is undefined:
    return ψ = 0 there.
    """
    raise NotImplementedError


def planar_curvature(curvature, direction):
    """pdmap's signed planar curvature: κ_planar = -κ cos ψ.

    With p2 = p3 the robot bends in the plane of chamber 1 only: ψ = π (away from
    chamber 1, what p1 alone does, the paper's "right" bending R) gives κ_planar > 0,
    ψ = 0 (towards chamber 1, "left", L) gives κ_planar < 0.
    """
    raise NotImplementedError


def backbone(length, curvature, direction, n_points=50):
    """Backbone centreline p(s) at s = linspace(0, λ, n_points), shape ``(n_points, 3)`` [mm].

    p(s) = ((1 - cos κs)/κ cos ψ, (1 - cos κs)/κ sin ψ, sin(κs)/κ): the arc leaves the
    base at the origin along +z and bends towards direction ψ. ``curvature`` is a scalar.

    The formula is 0/0 at κ = 0, where the backbone is the straight line (0, 0, s): handle
    it. Hint: 1 - cos a = 2 sin²(a/2) keeps its digits when κs is small; the checks also
    try κ = 1e-9 1/mm.
    """
    raise NotImplementedError


def tip_position(length, curvature, direction):
    """The tip, p(λ) of :func:`backbone`, shape ``(3,)`` [mm]; κ = 0 gives (0, 0, λ)."""
    raise NotImplementedError
