"""Robots to judge a map on: the simulated segments of notebook 05, their babbling and targets.

Training data come from babbling through the segment's valve, hysteresis and
creep models, measured with the noise of the vision step; held-out targets are
steady states of the segment at random pressures, p ~ U([0, p_max]²).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.acquisition import babbling
from pdmap.acquisition.folds import held_out_runs
from pdmap.acquisition.schema import PLANAR
from pdmap.physics import kinematics
from pdmap.physics.dynamics import Dynamics, SegmentSimulation
from pdmap.physics.robot import Fabrication, SegmentParameters, SimulatedSegment

#: Where the planar pressures (p1, p23) and shapes (λ, κ) are in a training vector, by name.
P, Q = PLANAR.index(PLANAR.pressures), PLANAR.index(PLANAR.shape)

#: Vision noise of the shipped replay against the simulator's truth (results/tables/02_vision_errors.csv).
VISION_NOISE_SD = {"lambda_mm": 0.11, "kappa_per_mm": 0.0092e-3}


@dataclass(frozen=True)
class UnseenRobot:
    """A simulated segment with its rig effects and measurement noise: one robot to judge a map on."""

    name: str
    segment: SimulatedSegment
    dynamics: Dynamics = field(default_factory=Dynamics)
    noise_scale: float = 1.0  # times the vision noise of the shipped replay
    description: str = ""


def unseen_robots() -> list[UnseenRobot]:
    """Six segments unlike the shipped one, each with its own fabrication errors.

    Stiffer and softer elastomer, strongly unbalanced chambers, four times the
    hysteresis, five times the measurement noise, and a horizontal mount (gravity
    in the bending plane). None of them was used to choose a default.
    """
    base = SegmentParameters()
    return [
        UnseenRobot(
            "stiffer",
            SimulatedSegment.with_fabrication_errors(11, replace(base, youngs_modulus_kpa=320.0)),
            description="E = 320 kPa",
        ),
        UnseenRobot(
            "softer",
            SimulatedSegment.with_fabrication_errors(
                12, replace(base, youngs_modulus_kpa=130.0, stretch_limit=1.8)
            ),
            description="E = 130 kPa, braid locks at 1.8",
        ),
        UnseenRobot(
            "asymmetric",
            SimulatedSegment.with_fabrication_errors(
                13,
                base,
                area_error=0.12,
                offset_error=0.06,
                angle_error_deg=6.0,
                rest_curvature_per_mm=1.5e-3,
            ),
            description="chamber areas ±12 %, rest curvature 1.5 1/m",
        ),
        UnseenRobot(
            "hysteretic",
            SimulatedSegment.with_fabrication_errors(14, base),
            Dynamics(hysteresis_half_width_kpa=12.0, creep_fraction=0.3),
            description="play half-width 12 kPa, creep 30 %",
        ),
        UnseenRobot(
            "noisy",
            SimulatedSegment.with_fabrication_errors(15, base),
            noise_scale=5.0,
            description="5x the vision noise",
        ),
        UnseenRobot(
            "horizontal",
            SimulatedSegment.with_fabrication_errors(
                16, replace(base, mount="horizontal", tip_mass_g=20.0)
            ),
            description="horizontal mount, 20 g at the tip",
        ),
    ]


#: The distribution :func:`draw_robots` samples from: (low, high) of a uniform draw, or, for
#: the keys ending in ``_log``, of a log-uniform one. Hysteresis goes up to the shipped
#: robot's 3 kPa (larger belongs to maps with memory); the noise from half to five times
#: the shipped replay's vision noise.
ROBOT_DISTRIBUTION: dict[str, tuple[float, float]] = {
    "youngs_modulus_kpa_log": (100.0, 400.0),
    "stretch_limit": (1.4, 2.0),
    "rest_length_mm": (90.0, 150.0),
    "outer_radius_mm": (13.0, 17.0),
    "chamber_radius_mm": (3.5, 5.0),
    "chamber_offset_fraction": (0.45, 0.65),  # r / R, kept so that a + r < R - 1 mm
    "area_error": (0.0, 0.12),
    "offset_error": (0.0, 0.06),
    "angle_error_deg": (0.0, 6.0),
    "rest_curvature_per_mm": (0.0, 1.5e-3),
    "tip_mass_g": (0.0, 30.0),
    "noise_scale_log": (0.5, 5.0),
    "hysteresis_half_width_kpa": (0.0, 3.0),
    "creep_fraction": (0.0, 0.15),
    "creep_time_constant_s": (1.0, 4.0),
    "valve_time_constant_s": (0.05, 0.2),
}


#: The share of drawn robots mounted horizontally (gravity in the bending plane); the rest hang.
HORIZONTAL_MOUNT_PROBABILITY = 0.35


def draw_robots(
    n_robots: int, seed: int, distribution: dict[str, tuple[float, float]] | None = None
) -> list[UnseenRobot]:
    """``n_robots`` segments drawn at random from ``distribution`` (seeded; by default
    :data:`ROBOT_DISTRIBUTION`, which must hold the same keys).

    Each robot draws its elastomer (stiffness, braid lock), its geometry (length,
    body and chamber radii, chamber offset), its fabrication errors (chamber areas,
    offsets, angles, rest curvature), its mount (hanging, or horizontal so that
    gravity acts in the bending plane) and tip mass, its measurement noise, and its
    rig effects (hysteresis, creep, valve lag). Robot ``k`` of seed ``s`` is the
    same whatever ``n_robots`` is. pdmap's defaults were chosen on seed 1; the
    reported table uses seed 2020, which no default was chosen on.
    """
    checks.integer("n_robots", n_robots, 1)
    checks.integer("seed", seed, 0)
    d = ROBOT_DISTRIBUTION if distribution is None else distribution
    if set(d) != set(ROBOT_DISTRIBUTION):
        raise ValueError(
            f"distribution must give (low, high) for exactly {sorted(ROBOT_DISTRIBUTION)}"
        )
    return [
        _drawn_robot(np.random.default_rng([seed, k]), f"drawn-{seed}-{k:02d}", d)
        for k in range(n_robots)
    ]


def _drawn_robot(
    rng: np.random.Generator, name: str, d: dict[str, tuple[float, float]]
) -> UnseenRobot:

    def draw(key: str) -> float:
        low, high = d[key]
        if key.endswith("_log"):
            return float(np.exp(rng.uniform(np.log(low), np.log(high))))
        return float(rng.uniform(low, high))

    outer = draw("outer_radius_mm")
    chamber = min(draw("chamber_radius_mm"), 0.3 * outer)
    offset = min(draw("chamber_offset_fraction") * outer, outer - chamber - 1.0)
    horizontal = rng.uniform() < HORIZONTAL_MOUNT_PROBABILITY
    params = SegmentParameters(
        rest_length_mm=draw("rest_length_mm"),
        outer_radius_mm=outer,
        chamber_radius_mm=chamber,
        chamber_offset_mm=offset,
        youngs_modulus_kpa=draw("youngs_modulus_kpa_log"),
        stretch_limit=draw("stretch_limit"),
        tip_mass_g=draw("tip_mass_g"),
        mount="horizontal" if horizontal else "hanging",
    )
    fabrication = Fabrication.draw(
        params,
        int(rng.integers(2**31)),
        area_error=draw("area_error"),
        offset_error=draw("offset_error"),
        angle_error_deg=draw("angle_error_deg"),
        rest_curvature_per_mm=draw("rest_curvature_per_mm"),
    )
    dynamics = Dynamics(
        hysteresis_half_width_kpa=draw("hysteresis_half_width_kpa"),
        creep_fraction=draw("creep_fraction"),
        creep_time_constant_s=draw("creep_time_constant_s"),
        valve_time_constant_s=draw("valve_time_constant_s"),
    )
    noise = draw("noise_scale_log")
    description = (
        f"E {params.youngs_modulus_kpa:.0f} kPa, lock {params.stretch_limit:.2f}, "
        f"L {params.rest_length_mm:.0f} mm, {params.mount}, tip {params.tip_mass_g:.0f} g, "
        f"hysteresis {dynamics.hysteresis_half_width_kpa:.1f} kPa, noise {noise:.1f}x"
    )
    return UnseenRobot(name, SimulatedSegment(params, fabrication), dynamics, noise, description)


def simulate_babbling(
    robot: UnseenRobot,
    n_samples: int = 734,
    sample_rate_hz: float = 4.0,
    max_pressure_kpa: float = 100.0,
) -> NDArray[np.float64]:
    """Noise-free training vectors [p1, p23, λ, κ] of the planar babbling schedule on ``robot``.

    The rig's path without the camera: commanded ramps through the valve,
    hysteresis and creep models, sampled at ``sample_rate_hz``; pressures are
    those at the valves (what a rig logs), deformations the segment's. Add
    measurement noise with :func:`measured`.
    """
    _, commands = babbling.planar_babbling(n_samples, sample_rate_hz, max_pressure_kpa)
    return simulate_schedule(robot, commands, sample_rate_hz)


def simulate_schedule(
    robot: UnseenRobot, commands_kpa: NDArray, sample_rate_hz: float
) -> NDArray[np.float64]:
    """Noise-free training vectors [p1, p23, λ, κ] of a run of commanded chamber pressures
    ``(n, 3)`` (or planar (p1, p23) pairs ``(n, 2)``) on ``robot``, from the vented robot:
    through its valve, hysteresis and creep models, the valves' pressures as a rig logs them."""
    commands = np.asarray(commands_kpa, dtype=float)
    if commands.ndim == 2 and commands.shape[1] == len(PLANAR.pressures):
        commands = PLANAR.chamber_command(commands)
    ran = SegmentSimulation(robot.segment, robot.dynamics).run(commands, 1.0 / sample_rate_hz)
    return PLANAR.vector(ran["p_valve_kpa"], np.column_stack(kinematics.planar_state(ran["q"])))


def measured(robot: UnseenRobot, clean: NDArray, seed: int) -> NDArray[np.float64]:
    """``clean`` training vectors with seeded Gaussian measurement noise on λ and κ."""
    rng = np.random.default_rng(seed)
    noisy = np.array(clean, dtype=float)
    for column, sd in ((2, VISION_NOISE_SD["lambda_mm"]), (3, VISION_NOISE_SD["kappa_per_mm"])):
        noisy[:, column] += robot.noise_scale * sd * rng.standard_normal(len(noisy))
    return noisy


def held_out_targets(
    segment: SimulatedSegment, n_targets: int = 300, max_pressure_kpa: float = 100.0, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Random pressures ``(n, 2)`` in [0, max]² and the steady states ``(n, 2)`` [λ, κ] they hold."""
    if n_targets < 1:
        raise ValueError(f"n_targets must be at least 1, got {n_targets}")
    pressures = np.random.default_rng(seed).uniform(0.0, max_pressure_kpa, (n_targets, 2))
    return pressures, np.column_stack(segment.planar_equilibrium(pressures[:, 0], pressures[:, 1]))


def reached(
    segment: SimulatedSegment, pressures_kpa: NDArray, near: NDArray | None = None
) -> NDArray[np.float64]:
    """Steady states [λ, κ] ``(n, 2)`` under predicted pressures, clamped to the robot's range
    as a rig would clamp them (NaN rows stay NaN). ``near`` (optional, (n, 2) [λ, κ]):
    states each solve starts from, e.g. the targets the pressures were predicted for (the
    answer is the same; it comes in fewer Newton steps)."""
    p = np.clip(np.asarray(pressures_kpa, dtype=float), 0.0, segment.params.max_pressure_kpa)
    out = np.full((len(p), 2), np.nan)
    ok = np.isfinite(p).all(axis=1)
    start = None
    if near is not None:  # κ_planar = -κx
        start = np.column_stack([near[ok, 0], -near[ok, 1], np.zeros(ok.sum())])
    q = segment.equilibrium(np.column_stack([p[ok, 0], p[ok, 1], p[ok, 1]]), start=start)
    out[ok] = np.column_stack(kinematics.planar_state(q))
    return out


def split_held_out(
    X: NDArray, share: float = 0.2, seed: int = 0, run_id: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """For a robot without a simulator behind it: held-out samples that a map trained on
    the rest has not seen nearby (whole runs, or one contiguous block of a single run:
    :func:`pdmap.acquisition.folds.held_out_runs`). Returns the training rows and the
    held-out pressures ``(m, 2)`` and shapes ``(m, 2)``, the measured ones standing in
    for the truth."""
    X = np.asarray(X, dtype=float)
    held = held_out_runs(len(X), share, seed, run_id)
    return X[~held], X[np.ix_(held, P)], X[np.ix_(held, Q)]
