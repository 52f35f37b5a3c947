"""Constant-curvature kinematics of one three-chamber segment (equations 1-2 of the paper).

Deformation coordinates (eq. 1): q = (λ, κ, ψ), backbone length λ [mm],
curvature κ ≥ 0 [1/mm] and bending direction ψ [rad]. Chambers sit at
φ_i = 0°, 120°, 240° around the backbone, a distance r [mm] from it.

Base frame (used by :func:`backbone`): origin at the centre of the mounted
base, z along the base tangent (into the robot), x towards chamber 1
(φ = 0), y completing a right-handed frame. The segment bends *towards*
the direction ψ: the chamber at angle ψ is the shortest one.

Signed planar curvature, the convention used everywhere else in pdmap:
with p2 = p3 the bending plane is x-z and

    κ_planar = -κ cos ψ,

so κ_planar > 0 when the segment bends away from chamber 1 (towards -x,
what p1 alone does, the paper's "right bending") and κ_planar < 0 when it
bends away from chambers 2 and 3 (p23 alone, "left bending").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Angular positions φ_i of the three chambers [rad].
CHAMBER_ANGLES_RAD = np.deg2rad([0.0, 120.0, 240.0])


def chamber_lengths(
    length_mm: ArrayLike, curvature_per_mm: ArrayLike, direction_rad: ArrayLike, offset_mm: float
) -> NDArray[np.float64]:
    """Chamber lengths from q = (λ, κ, ψ), equation 2.

    l_i = λ (1 - κ r cos(ψ - φ_i)), which is the paper's
    [λ(1 - κr cos ψ), λ(1 - κr cos(120° - ψ)), λ(1 - κr cos(120° + ψ))].
    Broadcasts over its inputs; the chamber index is the last axis.
    """
    lam = np.asarray(length_mm, dtype=float)[..., None]
    kappa = np.asarray(curvature_per_mm, dtype=float)[..., None]
    psi = np.asarray(direction_rad, dtype=float)[..., None]
    return lam * (1.0 - kappa * offset_mm * np.cos(psi - CHAMBER_ANGLES_RAD))


def configuration_from_lengths(
    lengths_mm: ArrayLike, offset_mm: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Exact inverse of equation 2: chamber lengths l -> (λ, κ, ψ).

    λ = (l1 + l2 + l3)/3,
    κ = 2 sqrt(l1² + l2² + l3² - l1 l2 - l2 l3 - l1 l3) / (r (l1 + l2 + l3)),
    ψ = atan2(√3 (l3 - l2), l2 + l3 - 2 l1).

    The radicand is written as ½ Σ (l_i - l_j)², which is never negative and
    has no cancellation near κ = 0; there κ → 0 smoothly and ψ, undefined,
    is returned as 0.
    """
    l = np.asarray(lengths_mm, dtype=float)
    l1, l2, l3 = l[..., 0], l[..., 1], l[..., 2]
    total = l1 + l2 + l3
    radicand = 0.5 * ((l1 - l2) ** 2 + (l2 - l3) ** 2 + (l1 - l3) ** 2)
    kappa = 2.0 * np.sqrt(radicand) / (offset_mm * total)
    psi = np.arctan2(np.sqrt(3.0) * (l3 - l2), l2 + l3 - 2.0 * l1)
    return total / 3.0, kappa, psi


def planar_curvature(curvature_per_mm: ArrayLike, direction_rad: ArrayLike) -> NDArray[np.float64]:
    """Signed planar curvature κ_planar = -κ cos ψ (positive: bent away from chamber 1)."""
    return -np.asarray(curvature_per_mm, dtype=float) * np.cos(direction_rad)


def planar_state(state: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(λ, κ_planar) of simulator states q = (λ, κx, κy), ``(..., 3)``: κ_planar = -κx.

    The one place the sign flip of the state form is written: κx > 0 bends
    towards chamber 1 (+x), which is κ_planar < 0 (left); κy, the bending
    out of the plane that fabrication errors cause, is not seen by a planar
    camera and is dropped.
    """
    q = np.asarray(state, dtype=float)
    return q[..., 0], -q[..., 1]


def planar_to_spatial(
    length_mm: ArrayLike, planar_curvature_per_mm: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(λ, κ_planar) -> (λ, κ, ψ): ψ = π for κ_planar > 0, ψ = 0 otherwise."""
    kp = np.asarray(planar_curvature_per_mm, dtype=float)
    lam = np.broadcast_to(np.asarray(length_mm, dtype=float), kp.shape)
    return lam.copy(), np.abs(kp), np.where(kp > 0, np.pi, 0.0)


def planar_chamber_lengths(
    length_mm: ArrayLike, planar_curvature_per_mm: ArrayLike, offset_mm: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Planar form of equation 2 (p2 = p3): l1 = λ(1 + r κ_planar), l2 = l3 = λ(1 - r κ_planar / 2)."""
    lam = np.asarray(length_mm, dtype=float)
    kp = np.asarray(planar_curvature_per_mm, dtype=float)
    return lam * (1.0 + offset_mm * kp), lam * (1.0 - 0.5 * offset_mm * kp)


def planar_configuration(
    l1_mm: ArrayLike, l23_mm: ArrayLike, offset_mm: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of :func:`planar_chamber_lengths`: λ = (l1 + 2 l23)/3, κ_planar = 2(l1 - l23)/(3 r λ)."""
    l1 = np.asarray(l1_mm, dtype=float)
    l23 = np.asarray(l23_mm, dtype=float)
    lam = (l1 + 2.0 * l23) / 3.0
    return lam, 2.0 * (l1 - l23) / (3.0 * offset_mm * lam)


def arc_offsets(arclength_mm: ArrayLike, curvature_per_mm: ArrayLike) -> tuple[NDArray, NDArray]:
    """Point of a constant-curvature arc at arclength s, in its own plane.

    Returns (u, v) = ((1 - cos κs)/κ, sin(κs)/κ): u across the base tangent,
    towards the centre of curvature, v along it. Written as
    u = (κ s²/2) sinc²(κs/2) and v = s sinc(κs), exact and finite at κ = 0.
    """
    s = np.asarray(arclength_mm, dtype=float)
    k = np.asarray(curvature_per_mm, dtype=float)
    half = np.sinc(k * s / (2.0 * np.pi))  # numpy's sinc is sin(πx)/(πx)
    return 0.5 * k * s**2 * half**2, s * np.sinc(k * s / np.pi)


def backbone(
    length_mm: float, curvature_per_mm: float, direction_rad: float, n_points: int = 50
) -> NDArray[np.float64]:
    """Backbone centreline of a constant-curvature segment, ``(n_points, 3)`` in the base frame [mm].

    p(s) = ((1 - cos κs)/κ cos ψ, (1 - cos κs)/κ sin ψ, sin(κs)/κ), s ∈ [0, λ]:
    the arc leaves the base along +z and bends towards direction ψ.
    """
    s = np.linspace(0.0, length_mm, n_points)
    u, v = arc_offsets(s, curvature_per_mm)
    return np.column_stack([u * np.cos(direction_rad), u * np.sin(direction_rad), v])


def planar_backbone(
    length_mm: float, planar_curvature_per_mm: float, n_points: int = 50
) -> NDArray[np.float64]:
    """Backbone in the bending plane, ``(n_points, 2)`` as (x, z) [mm].

    x = -(1 - cos κ_p s)/κ_p: positive κ_planar bends towards -x, away from chamber 1.
    """
    s = np.linspace(0.0, length_mm, n_points)
    u, v = arc_offsets(s, planar_curvature_per_mm)
    return np.column_stack([-u, v])
