"""Compiled energy, gradient and steady state of the simulated segment (numba).

The formulas of :mod:`pdmap.physics.robot`, written once per point and looped
over points in compiled code: one point costs microseconds (the simulated
rig steps one state at a time) and thousands cost the same per point (a
babbling run's steady states at once). :class:`Constants` carries a
segment's geometry and material; states are rows q = (λ, κx, κy) [mm, 1/mm,
1/mm], pressures rows p = (p1, p2, p3) [kPa].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

#: Solver outcome per point.
CONVERGED, LEFT_DOMAIN, NOT_CONVERGED = 0, 1, 2
_TERMS = 10


class Constants(NamedTuple):
    """What the energy of one segment depends on (see :class:`pdmap.physics.robot.SimulatedSegment`)."""

    rest_length_mm: float
    body_area_mm2: float  # A_m
    shear_modulus_kpa: float  # μ
    gent_jm: float  # J_m
    bending_stiffness: float  # E I [kPa mm⁴]
    weight_mn: float
    tip_weight_mn: float
    gravity: NDArray[np.float64]  # ĝ (3,)
    rest_curvature_per_mm: NDArray[np.float64]  # κ0 (2,)
    areas_mm2: NDArray[np.float64]  # A_i (3,)
    offsets_mm: NDArray[np.float64]  # r_i (3,)
    cos_angles: NDArray[np.float64]  # cos φ_i (3,)
    sin_angles: NDArray[np.float64]  # sin φ_i (3,)


def _series_coefficients(start: int) -> NDArray[np.float64]:
    """(-1)^n / (2n + start)! for n < _TERMS."""
    return np.array([(-1.0) ** n / math.factorial(2 * n + start) for n in range(_TERMS)])


#: Rows: the series of G0, G1, G2 (start 1, 2, 3); columns: the power of u.
_SERIES = np.stack([_series_coefficients(start) for start in (1, 2, 3)])


@njit(cache=True)
def shape_functions(u: float) -> tuple[float, float, float, float, float, float]:
    """G0, G1, G2 of u = c² and their u-derivatives: (G0, G0', G1, G1', G2, G2').

    G0 = sin c / c, G1 = (1 - cos c)/c², G2 = (c - sin c)/c³; series (Horner)
    below c = 0.5, where the closed forms cancel, closed forms above.
    """
    if u < 0.25:
        v0 = v1 = v2 = s0 = s1 = s2 = 0.0
        for n in range(_TERMS - 1, -1, -1):
            if n:
                s0 = s0 * u + n * _SERIES[0, n]
                s1 = s1 * u + n * _SERIES[1, n]
                s2 = s2 * u + n * _SERIES[2, n]
            v0 = v0 * u + _SERIES[0, n]
            v1 = v1 * u + _SERIES[1, n]
            v2 = v2 * u + _SERIES[2, n]
        return v0, s0, v1, s1, v2, s2
    c = math.sqrt(u)
    sin, cos = math.sin(c), math.cos(c)
    return (
        sin / c,
        (c * cos - sin) / (2 * c**3),
        (1 - cos) / c**2,
        (c * sin - 2 * (1 - cos)) / (2 * c**4),
        (c - sin) / c**3,
        (c * (1 - cos) - 3 * (c - sin)) / (2 * c**5),
    )


@njit(cache=True)
def _gent_slack(stretch: float, jm: float) -> float:
    """1 - (I1 - 3)/J_m with I1 = s² + 2/s: positive inside the Gent law's domain."""
    if stretch <= 0:
        return -np.inf
    return 1.0 - (stretch**2 + 2.0 / stretch - 3.0) / jm


@njit(cache=True)
def gent_slope(stretch: float, c: Constants) -> float:
    """dW/ds of the Gent law per unit reference volume [kPa]; inf outside its domain."""
    slack = _gent_slack(stretch, c.gent_jm)
    if slack <= 0:
        return np.inf
    return 0.5 * c.shear_modulus_kpa * (2.0 * stretch - 2.0 / stretch**2) / slack


@njit(cache=True)
def mechanical_energy(q: NDArray, c: Constants) -> float:
    """U_axial + U_bend + U_gravity [µJ] at one state; inf outside the Gent law's domain."""
    lam, kx, ky = q[0], q[1], q[2]
    slack = _gent_slack(lam / c.rest_length_mm, c.gent_jm)
    if slack <= 0:
        return np.inf
    axial = -0.5 * c.shear_modulus_kpa * c.gent_jm * math.log(slack)
    axial *= c.body_area_mm2 * c.rest_length_mm
    dx, dy = kx - c.rest_curvature_per_mm[0], ky - c.rest_curvature_per_mm[1]
    bend = 0.5 * c.bending_stiffness * lam * (dx * dx + dy * dy)
    g0, _, g1, _, g2, _ = shape_functions(lam * lam * (kx * kx + ky * ky))
    com = (kx * lam * lam * g2, ky * lam * lam * g2, lam * g1)
    tip = (kx * lam * lam * g1, ky * lam * lam * g1, lam * g0)
    gravity = 0.0
    for i in range(3):
        gravity -= (c.weight_mn * com[i] + c.tip_weight_mn * tip[i]) * c.gravity[i]
    return axial + bend + gravity


@njit(cache=True)
def mechanical_gradient(q: NDArray, c: Constants, out: NDArray) -> None:
    """∇_q U_mech at one state into ``out`` (3,): [mN, mN·mm, mN·mm]; inf outside the domain."""
    lam, kx, ky = q[0], q[1], q[2]
    slope = gent_slope(lam / c.rest_length_mm, c)
    dx, dy = kx - c.rest_curvature_per_mm[0], ky - c.rest_curvature_per_mm[1]
    out[0] = c.body_area_mm2 * slope + 0.5 * c.bending_stiffness * (dx * dx + dy * dy)
    out[1] = c.bending_stiffness * lam * dx
    out[2] = c.bending_stiffness * lam * dy
    k2 = kx * kx + ky * ky
    g = shape_functions(lam * lam * k2)
    du = (2 * lam * k2, 2 * lam * lam * kx, 2 * lam * lam * ky)
    # ∂/∂q of the mean point (G2 across, G1 along) and of the tip (G1 across, G0 along)
    for weight, ga, da, gl, dl in (
        (c.weight_mn, g[4], g[5], g[2], g[3]),
        (c.tip_weight_mn, g[2], g[3], g[0], g[1]),
    ):
        if weight == 0.0:
            continue
        for j in range(3):
            # coordinates x = kx λ² G, y = ky λ² G, z = λ G_along, differentiated by q_j
            dxj = kx * lam * lam * da * du[j]
            dyj = ky * lam * lam * da * du[j]
            dzj = lam * dl * du[j]
            if j == 0:
                dxj += kx * 2 * lam * ga
                dyj += ky * 2 * lam * ga
                dzj += gl
            elif j == 1:
                dxj += lam * lam * ga
            else:
                dyj += lam * lam * ga
            out[j] -= weight * (dxj * c.gravity[0] + dyj * c.gravity[1] + dzj * c.gravity[2])


@njit(cache=True)
def input_matrix(q: NDArray, c: Constants, out: NDArray) -> None:
    """B(q) into ``out`` (3, 3): B_ij = A_j ∂l_j/∂q_i, l_j = λ (1 - r_j (κx cos φ_j + κy sin φ_j))."""
    lam, kx, ky = q[0], q[1], q[2]
    for j in range(3):
        r, cos, sin, area = c.offsets_mm[j], c.cos_angles[j], c.sin_angles[j], c.areas_mm2[j]
        out[0, j] = area * (1 - r * (kx * cos + ky * sin))
        out[1, j] = -area * lam * r * cos
        out[2, j] = -area * lam * r * sin


@njit(cache=True)
def energy(q: NDArray, p: NDArray, c: Constants) -> float:
    """U(q; p) = U_mech(q) - Σ p_i A_i l_i(q) [µJ] (equation 3's potential)."""
    work = 0.0
    for j in range(3):
        bend = q[1] * c.cos_angles[j] + q[2] * c.sin_angles[j]
        work += p[j] * c.areas_mm2[j] * q[0] * (1 - c.offsets_mm[j] * bend)
    return mechanical_energy(q, c) - work


@njit(cache=True)
def gradient(q: NDArray, p: NDArray, c: Constants, out: NDArray) -> None:
    """∇_q U(q; p) = ∇U_mech(q) - B(q) p into ``out`` (3,); zero at equilibrium."""
    mechanical_gradient(q, c, out)
    lam, kx, ky = q[0], q[1], q[2]
    for j in range(3):  # B(q) p, column by column
        force = c.areas_mm2[j] * p[j]
        r, cos, sin = c.offsets_mm[j], c.cos_angles[j], c.sin_angles[j]
        out[0] -= force * (1 - r * (kx * cos + ky * sin))
        out[1] += force * lam * r * cos
        out[2] += force * lam * r * sin


@njit(cache=True)
def _newton_step(q: NDArray, p: NDArray, g: NDArray, c: Constants, scale: NDArray) -> NDArray:
    """The Newton step -H⁻¹ g, H by central differences of the gradient, made a descent
    direction where H is not positive definite (eigenvalues taken in absolute value)."""
    h = np.empty((3, 3))
    up, down = np.empty(3), np.empty(3)
    for i in range(3):
        dq = 1e-6 * scale[i]
        shifted = q.copy()
        shifted[i] = q[i] + dq
        gradient(shifted, p, c, up)
        shifted[i] = q[i] - dq
        gradient(shifted, p, c, down)
        for j in range(3):
            h[j, i] = (up[j] - down[j]) / (2 * dq)
    h = 0.5 * (h + h.T)
    values, vectors = np.linalg.eigh(h)
    floor = 1e-8 * max(np.abs(values).max(), 1.0)
    along = (vectors.T @ g) / np.maximum(np.abs(values), floor)
    return -(vectors @ along)


@njit(cache=True)
def solve(q: NDArray, p: NDArray, c: Constants, tol: float) -> int:
    """q*(p) = argmin_q U(q; p) from the start ``q`` (3,), in place; returns the outcome.

    Damped Newton: Armijo backtracking along each step (near the minimum U is
    flat to rounding, which is allowed for); converged when the step is below
    ``tol`` relative to q's scale (λ0, 1/λ0, 1/λ0).
    """
    scale = np.array([c.rest_length_mm, 1.0 / c.rest_length_mm, 1.0 / c.rest_length_mm])
    g = np.empty(3)
    e = energy(q, p, c)
    for _ in range(100):
        gradient(q, p, c, g)
        step = _newton_step(q, p, g, c, scale)
        if np.all(np.abs(step) < tol * scale):
            q += step
            return CONVERGED
        slope = g @ step
        rounding = 1e-12 * abs(e)
        t = 1.0
        trial = q + step
        e_trial = energy(trial, p, c)
        while e_trial > e + 1e-4 * t * slope + rounding and t > 1e-6:
            t *= 0.5
            trial = q + t * step
            e_trial = energy(trial, p, c)
        if not np.isfinite(e_trial):
            return LEFT_DOMAIN
        q[:] = trial
        e = e_trial
    return NOT_CONVERGED


@njit(cache=True)
def solve_all(starts: NDArray, pressures: NDArray, c: Constants, tol: float) -> tuple:
    """:func:`solve` for every row: states ``(n, 3)`` and outcomes ``(n,)``."""
    q = starts.copy()
    outcome = np.empty(len(q), np.int64)
    for k in range(len(q)):
        outcome[k] = solve(q[k], pressures[k], c, tol)
    return q, outcome


@njit(cache=True)
def energies(q: NDArray, p: NDArray, c: Constants) -> NDArray:
    """U(q; p) per row ``(n,)``; rows of zero pressure give U_mech."""
    out = np.empty(len(q))
    for k in range(len(q)):
        out[k] = energy(q[k], p[k], c)
    return out


@njit(cache=True)
def gradients(q: NDArray, p: NDArray, c: Constants) -> NDArray:
    """∇_q U(q; p) per row ``(n, 3)``."""
    out = np.empty((len(q), 3))
    for k in range(len(q)):
        gradient(q[k], p[k], c, out[k])
    return out


@njit(cache=True)
def input_matrices(q: NDArray, c: Constants) -> NDArray:
    """B(q) per row ``(n, 3, 3)``."""
    out = np.empty((len(q), 3, 3))
    for k in range(len(q)):
        input_matrix(q[k], c, out[k])
    return out


@njit(cache=True)
def all_shape_functions(u: NDArray) -> NDArray:
    """:func:`shape_functions` of every entry of a flat ``u`` ``(n,)``: ``(n, 6)``."""
    out = np.empty((len(u), 6))
    for k in range(len(u)):
        for i, value in enumerate(shape_functions(u[k])):
            out[k, i] = value
    return out
