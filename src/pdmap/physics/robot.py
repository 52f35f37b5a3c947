"""The simulated braided segment: steady state from virtual work (equation 3).

This is the stand-in for the paper's unknown robot. The SOM never sees it,
only what a rig records of it.

State q = (λ, κx, κy) [mm, 1/mm, 1/mm], the curvature-vector form of
(λ, κ, ψ) with κ = ‖(κx, κy)‖, ψ = atan2(κy, κx); it has no singularity
at κ = 0. Chamber lengths are l_i = λ (1 - r_i (κx cos φ_i + κy sin φ_i)),
equation 2 with per-chamber offsets r_i and angles φ_i.

Energy, in µJ (= kPa·mm³ = mN·mm):

    U(q; p) = U_axial(λ) + U_bend(q) + U_gravity(q) - Σ_i p_i A_i l_i(q)

* U_axial = A_m λ0 W(λ/λ0), the Gent law W(s) = -(μ J_m / 2) ln(1 - (I1 - 3)/J_m),
  I1 = s² + 2/s, J_m = s_max² + 2/s_max - 3: neo-Hookean at small stretch,
  stiffening without bound as the braid locks at s_max;
* U_bend = ½ E I λ ‖κ - κ0‖², with a rest curvature κ0 from fabrication;
* U_gravity = -w ĝ·x_com(q) - w_tip ĝ·x_tip(q), the weight w acting at the
  arc's mean point, ĝ the gravity direction in the base frame (the mount);
* the pneumatic term is exactly linear in p (gauge pressure, rigid chamber
  cross-sections A_i).

Equation 3 at equilibrium reads ∇U_mech(q) = B(q) p with
B_ij = A_j ∂l_j/∂q_i: :meth:`SimulatedSegment.equilibrium` solves it for q,
:meth:`SimulatedSegment.pressures` for p, the exact inverse p = f(q).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap.physics import segment_kernels as kernels
from pdmap.physics.kinematics import CHAMBER_ANGLES_RAD, planar_state

#: Gravity direction ĝ in the base frame (z along the base tangent, into the robot).
MOUNT_GRAVITY = {
    "hanging": (0.0, 0.0, 1.0),  # base on top, the robot hangs down along +z
    "upright": (0.0, 0.0, -1.0),  # base below, gravity pushes back along the robot
    "horizontal": (1.0, 0.0, 0.0),  # sags towards chamber 1's side, in the bending plane
    "none": (0.0, 0.0, 0.0),  # weightless (tests, or a robot on a table)
}


@dataclass(frozen=True)
class SegmentParameters:
    """Geometry and material of one segment.

    The defaults are assumptions for an elastomer segment of the paper's kind
    (it gives none): 120 mm long, 30 mm across, three 9 mm chambers 8.5 mm off
    the axis, an effective Young's modulus of 0.2 MPa with the braid included.
    """

    rest_length_mm: float = 120.0
    outer_radius_mm: float = 15.0
    chamber_offset_mm: float = 8.5  # r, backbone-to-chamber distance
    chamber_radius_mm: float = 4.5  # a, so A = π a² = 63.6 mm²
    youngs_modulus_kpa: float = 200.0  # effective, braid included (0.1-0.4 MPa)
    stretch_limit: float = 1.6  # s_max of the Gent law: the braid locks
    density_kg_per_m3: float = 1080.0
    tip_mass_g: float = 0.0
    mount: str = "hanging"  # a key of MOUNT_GRAVITY
    gravity_m_per_s2: float = 9.81
    max_pressure_kpa: float = 120.0  # the robot's safe limit (1.2 bar)

    def __post_init__(self) -> None:
        if self.mount not in MOUNT_GRAVITY:
            raise ValueError(f"mount must be one of {sorted(MOUNT_GRAVITY)}, got {self.mount!r}")
        if not self.chamber_radius_mm + self.chamber_offset_mm < self.outer_radius_mm:
            raise ValueError("chambers must lie inside the body: a + r < R")
        if self.stretch_limit <= 1.0:
            raise ValueError("stretch_limit must exceed 1")

    @property
    def chamber_area_mm2(self) -> float:
        return np.pi * self.chamber_radius_mm**2

    @property
    def body_area_mm2(self) -> float:
        """Elastic cross-section A_m: the disc minus three chambers."""
        return np.pi * (self.outer_radius_mm**2 - 3.0 * self.chamber_radius_mm**2)

    @property
    def second_moment_mm4(self) -> float:
        """I of the disc minus three chambers (parallel axes; Σ cos² φ_i = 3/2 for any bending axis)."""
        a2 = self.chamber_radius_mm**2
        chambers = 3.0 * np.pi * a2 * (a2 / 4.0) + 1.5 * np.pi * a2 * self.chamber_offset_mm**2
        return np.pi * self.outer_radius_mm**4 / 4.0 - chambers

    @property
    def weight_mn(self) -> float:
        mass_kg = self.density_kg_per_m3 * self.body_area_mm2 * self.rest_length_mm * 1e-9
        return mass_kg * self.gravity_m_per_s2 * 1e3

    @property
    def tip_weight_mn(self) -> float:
        return self.tip_mass_g * self.gravity_m_per_s2


@dataclass(frozen=True)
class Fabrication:
    """Per-chamber areas, offsets and angles as built, and the rest curvature vector."""

    areas_mm2: NDArray[np.float64]
    offsets_mm: NDArray[np.float64]
    angles_rad: NDArray[np.float64]
    rest_curvature_per_mm: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))

    @classmethod
    def ideal(cls, params: SegmentParameters) -> Fabrication:
        """Three identical chambers at exactly 0°, 120°, 240° and no rest curvature."""
        return cls(
            areas_mm2=np.full(3, params.chamber_area_mm2),
            offsets_mm=np.full(3, params.chamber_offset_mm),
            angles_rad=CHAMBER_ANGLES_RAD.copy(),
        )

    @classmethod
    def draw(
        cls,
        params: SegmentParameters,
        seed: int,
        area_error: float = 0.03,
        offset_error: float = 0.02,
        angle_error_deg: float = 2.0,
        rest_curvature_per_mm: float = 3e-4,
    ) -> Fabrication:
        """Fabrication errors drawn from ``seed``: relative area and offset errors
        N(0, area_error), N(0, offset_error), angle errors N(0, angle_error_deg) and
        a rest curvature of the given magnitude in a random direction.
        """
        rng = np.random.default_rng(seed)
        direction = rng.uniform(-np.pi, np.pi)
        return cls(
            areas_mm2=params.chamber_area_mm2 * (1.0 + area_error * rng.standard_normal(3)),
            offsets_mm=params.chamber_offset_mm * (1.0 + offset_error * rng.standard_normal(3)),
            angles_rad=CHAMBER_ANGLES_RAD + np.deg2rad(angle_error_deg) * rng.standard_normal(3),
            rest_curvature_per_mm=rest_curvature_per_mm
            * np.array([np.cos(direction), np.sin(direction)]),
        )


def arc_shape_functions(u: ArrayLike) -> tuple[tuple[NDArray, NDArray], ...]:
    """G0, G1, G2 of u = c² (c = κλ, the bend angle [rad]) with their u-derivatives, elementwise.

    G0 = sin c / c, G1 = (1 - cos c)/c², G2 = (c - sin c)/c³, so that for a
    constant-curvature arc, in (across, along) the base tangent,
    tip = (k λ² G1, λ G0) and mean point = (k λ² G2, λ G1).
    Series below c = 0.5 (no cancellation), closed forms above.
    """
    u = np.asarray(u, dtype=float)
    table = kernels.all_shape_functions(u.ravel())
    return tuple(
        (table[:, 2 * g].reshape(u.shape), table[:, 2 * g + 1].reshape(u.shape)) for g in range(3)
    )


def _rows(x: ArrayLike) -> NDArray[np.float64]:
    """Points as rows ``(n, 3)``: one state or pressure vector becomes one row. Anything
    else is refused here (the compiled kernels do not check the lengths they index)."""
    rows = np.atleast_2d(np.asarray(x, dtype=float))
    if rows.ndim != 2 or rows.shape[1] != 3:
        raise ValueError(
            f"expected one point (3,) or points (n, 3) (λ, κx, κy or p1, p2, p3), got shape "
            f"{np.shape(x)}"
        )
    return rows


def _like(result: NDArray, x: ArrayLike) -> NDArray:
    """The per-row ``result`` shaped as the input was: one row back to one point."""
    return result[0] if np.ndim(x) == 1 else result


def _kernel_constants(p: SegmentParameters, f: Fabrication) -> kernels.Constants:
    """What the compiled energy needs, in the units of :mod:`pdmap.physics.segment_kernels`."""
    return kernels.Constants(
        rest_length_mm=float(p.rest_length_mm),
        body_area_mm2=float(p.body_area_mm2),
        shear_modulus_kpa=p.youngs_modulus_kpa / 3.0,
        gent_jm=p.stretch_limit**2 + 2.0 / p.stretch_limit - 3.0,
        bending_stiffness=float(p.youngs_modulus_kpa * p.second_moment_mm4),
        weight_mn=float(p.weight_mn),
        tip_weight_mn=float(p.tip_weight_mn),
        gravity=np.asarray(MOUNT_GRAVITY[p.mount], dtype=float),
        rest_curvature_per_mm=np.asarray(f.rest_curvature_per_mm, dtype=float),
        areas_mm2=np.asarray(f.areas_mm2, dtype=float),
        offsets_mm=np.asarray(f.offsets_mm, dtype=float),
        cos_angles=np.cos(np.asarray(f.angles_rad, dtype=float)),
        sin_angles=np.sin(np.asarray(f.angles_rad, dtype=float)),
    )


class SimulatedSegment:
    """Steady-state physics of one segment, with its fabrication errors.

    ``SimulatedSegment()`` is the ideal, symmetric segment;
    ``SimulatedSegment.with_fabrication_errors(seed)`` draws errors so that pure
    extension bends slightly, as in the paper's Figure 2J.

    Every state and pressure argument is one point ``(3,)`` or many ``(n, 3)``;
    the many go to the compiled kernels in one call (their loop over points is compiled).
    """

    def __init__(
        self, params: SegmentParameters | None = None, fabrication: Fabrication | None = None
    ) -> None:
        self.params = params or SegmentParameters()
        self.fabrication = fabrication or Fabrication.ideal(self.params)
        self._constants = _kernel_constants(self.params, self.fabrication)

    @classmethod
    def with_fabrication_errors(
        cls, seed: int, params: SegmentParameters | None = None, **errors: float
    ) -> SimulatedSegment:
        params = params or SegmentParameters()
        return cls(params, Fabrication.draw(params, seed, **errors))

    @classmethod
    def from_description(cls, described: dict) -> SimulatedSegment:
        """The segment a simulated rig recorded, from its ``describe()`` entry in recording.json."""
        try:
            params = SegmentParameters(**described["segment"])
            fab = described["fabrication"]
            fabrication = Fabrication(**{key: np.asarray(fab[key], dtype=float) for key in fab})
        except (KeyError, TypeError) as error:
            raise ValueError(f"not a simulated rig's description: {error}") from error
        return cls(params, fabrication)

    # -- the energy and its gradient -------------------------------------------------
    def _gent_slope(self, stretch: float) -> float:
        """dW/ds of the Gent law per unit reference volume [kPa]; inf outside its domain."""
        return kernels.gent_slope(float(stretch), self._constants)

    def in_domain(self, q: ArrayLike) -> bool | NDArray[np.bool_]:
        """Whether the Gent energy is finite at q (the braid is not past locking)."""
        inside = np.isfinite(self._mechanical_energy(_rows(q)))
        return bool(inside[0]) if np.ndim(q) == 1 else inside

    def mechanical_energy(self, q: ArrayLike) -> float | NDArray[np.float64]:
        """U_axial + U_bend + U_gravity [µJ]."""
        energy = self._mechanical_energy(_rows(q))
        return float(energy[0]) if np.ndim(q) == 1 else energy

    def _mechanical_energy(self, q: NDArray) -> NDArray[np.float64]:
        return kernels.energies(q, np.zeros_like(q), self._constants)

    def mechanical_gradient(self, q: ArrayLike) -> NDArray[np.float64]:
        """∇_q (U_axial + U_bend + U_gravity): [mN, mN·mm, mN·mm]."""
        rows = _rows(q)  # ∇U with no pressure is ∇U_mech, exactly (B p adds zeros)
        return _like(kernels.gradients(rows, np.zeros_like(rows), self._constants), q)

    def chamber_lengths(self, q: ArrayLike) -> NDArray[np.float64]:
        """l_i = λ (1 - r_i (κx cos φ_i + κy sin φ_i)) [mm]."""
        rows, f = _rows(q), self.fabrication
        bend = np.outer(rows[:, 1], np.cos(f.angles_rad)) + np.outer(
            rows[:, 2], np.sin(f.angles_rad)
        )
        return _like(rows[:, :1] * (1 - f.offsets_mm * bend), q)

    def input_matrix(self, q: ArrayLike) -> NDArray[np.float64]:
        """B(q), B_ij = A_j ∂l_j/∂q_i: the generalised force of unit pressure in chamber j."""
        return _like(kernels.input_matrices(_rows(q), self._constants), q)

    def energy(self, q: ArrayLike, pressures_kpa: ArrayLike) -> float | NDArray[np.float64]:
        """U(q; p) = U_mech(q) - Σ p_i A_i l_i(q) [µJ]."""
        q_rows, p_rows = np.broadcast_arrays(_rows(q), _rows(pressures_kpa))
        energy = kernels.energies(
            np.ascontiguousarray(q_rows), np.ascontiguousarray(p_rows), self._constants
        )
        return float(energy[0]) if np.ndim(q) == 1 else energy

    def gradient(self, q: ArrayLike, pressures_kpa: ArrayLike) -> NDArray[np.float64]:
        """∇_q U(q; p) = ∇U_mech(q) - B(q) p; zero at equilibrium (equation 3)."""
        q_rows, p_rows = np.broadcast_arrays(_rows(q), _rows(pressures_kpa))
        grads = kernels.gradients(
            np.ascontiguousarray(q_rows), np.ascontiguousarray(p_rows), self._constants
        )
        return _like(grads, q)

    # -- forward and inverse maps ----------------------------------------------------
    def equilibrium(
        self, pressures_kpa: ArrayLike, start: ArrayLike | None = None, tol: float = 1e-10
    ) -> NDArray[np.float64]:
        """q*(p) = argmin_q U(q; p) for one pressure vector ``(3,)`` or many ``(n, 3)``.

        Damped Newton on ∇U with the Hessian by central differences and Armijo
        backtracking, compiled, one point after another at microseconds a point
        (:func:`pdmap.physics.segment_kernels.solve`); a point is done when its
        Newton step is below ``tol`` relative to q's scale. ``start`` (the same
        shape as the pressures, or one state for all) warm-starts the search; by
        default the rest shape.
        """
        p = _rows(pressures_kpa)
        rest = np.array([self.params.rest_length_mm, *self.fabrication.rest_curvature_per_mm])
        starts = np.array(np.broadcast_to(rest if start is None else start, p.shape), dtype=float)
        q, outcome = kernels.solve_all(starts, np.ascontiguousarray(p), self._constants, tol)
        if (outcome == kernels.LEFT_DOMAIN).any():
            bad = p[np.argmax(outcome == kernels.LEFT_DOMAIN)]
            raise RuntimeError(f"equilibrium left the material's domain at p={bad}")
        if (outcome == kernels.NOT_CONVERGED).any():
            raise RuntimeError(f"equilibrium did not converge at p={p[np.argmax(outcome != 0)]}")
        return _like(q, pressures_kpa)

    def pressures(self, q: ArrayLike) -> NDArray[np.float64]:
        """Exact inverse p = f(q) = B(q)⁻¹ ∇U_mech(q) of the hysteresis-free model [kPa].

        Valid as a physical pressure only where every p_i ≥ 0.
        """
        rows = _rows(q)
        solved = np.linalg.solve(self.input_matrix(rows), self.mechanical_gradient(rows)[..., None])
        return _like(solved[..., 0], q)

    def planar_equilibrium(
        self, p1_kpa: ArrayLike, p23_kpa: ArrayLike
    ) -> tuple[float, float] | tuple[NDArray, NDArray]:
        """(λ, κ_planar) under p = (p1, p23, p23); κ_planar = -κx, the curvature seen in the x-z plane.

        Scalars give floats; arrays (broadcast together) give arrays of their shape.
        """
        p1, p23 = np.broadcast_arrays(np.asarray(p1_kpa, float), np.asarray(p23_kpa, float))
        q = self.equilibrium(np.column_stack([p1.ravel(), p23.ravel(), p23.ravel()]))
        length, kappa = (np.reshape(v, p1.shape) for v in planar_state(q))
        if p1.ndim == 0:
            return float(length), float(kappa)
        return length, kappa

    def planar_pressures(
        self, length_mm: ArrayLike, planar_curvature_per_mm: ArrayLike
    ) -> tuple[float, float] | tuple[NDArray, NDArray]:
        """Exact planar inverse: (λ, κ_planar) -> (p1, p23) with p2 = p3 = p23.

        The out-of-plane curvature κy that fabrication errors induce is the
        third unknown: for each κy the λ and κx rows of ∇U_mech = B p give
        (p1, p23) linearly, and κy is the root of the remaining row (Newton
        steps on every point at once; the row is nearly linear in κy).
        Scalars give floats; arrays (broadcast together) give arrays of their shape.
        """
        lam, kappa = np.broadcast_arrays(
            np.asarray(length_mm, float), np.asarray(planar_curvature_per_mm, float)
        )

        def solve(ky: NDArray) -> tuple[NDArray, NDArray]:
            q = np.column_stack([lam.ravel(), -kappa.ravel(), ky])
            b = self.input_matrix(q)
            b2 = np.stack([b[:, :, 0], b[:, :, 1] + b[:, :, 2]], axis=-1)  # p2 = p3 = p23
            g = self.mechanical_gradient(q)
            p = np.linalg.solve(b2[:, :2], g[:, :2, None])[..., 0]
            return p, g[:, 2] - np.einsum("nj,nj->n", b2[:, 2], p)

        ky = np.zeros(lam.size)
        p, residual = solve(ky)
        for _ in range(50):  # symmetric chambers stay in plane exactly: no step at all
            moving = residual != 0.0
            if not moving.any():
                break
            slope = (solve(ky + 1e-7)[1] - residual) / 1e-7
            step = np.where(moving, residual / np.where(moving, slope, 1.0), 0.0)
            ky = np.clip(ky - step, -0.02, 0.02)
            p, residual = solve(ky)
            if np.all(np.abs(step) <= 1e-16 + 1e-15 * np.abs(ky)):
                break
        else:
            raise RuntimeError("the planar inverse did not converge in κy")
        p1, p23 = (np.reshape(column, lam.shape) for column in p.T)
        if lam.ndim == 0:
            return float(p1), float(p23)
        return p1, p23


def planar_steady_state_map(
    segment: SimulatedSegment, p1_kpa: ArrayLike, p23_kpa: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """λ and κ_planar over the pressure square, arrays indexed [p23, p1] (one batched solve)."""
    p1, p23 = np.meshgrid(np.asarray(p1_kpa, dtype=float), np.asarray(p23_kpa, dtype=float))
    return segment.planar_equilibrium(p1, p23)


def planar_inverse_map(
    segment: SimulatedSegment, lengths_mm: ArrayLike, planar_curvatures_per_mm: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """p1 and p23 that hold each (λ, κ_planar) of a grid, arrays indexed [κ, λ].

    The exact inverse of the hysteresis-free model; entries are physical only
    where both pressures are non-negative.
    """
    lam, kappa = np.meshgrid(
        np.asarray(lengths_mm, float), np.asarray(planar_curvatures_per_mm, float)
    )
    return segment.planar_pressures(lam, kappa)
