"""Robots to judge a map on: the simulated segments of notebook 05, their babbling and targets.

Training data come from babbling through the segment's valve, hysteresis and
creep models, measured with the noise of the vision step; held-out targets are
steady states of the segment at random pressures, p ~ U([0, p_max]²).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from pdmap.acquisition import babbling
from pdmap.acquisition.schema import PLANAR
from pdmap.physics import kinematics
from pdmap.physics.dynamics import Dynamics, SegmentSimulation
from pdmap.physics.robot import SegmentParameters, SimulatedSegment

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
    sim = SegmentSimulation(robot.segment, robot.dynamics)
    dt = 1.0 / sample_rate_hz
    pressures, shapes = [], []
    for command in commands:
        p_valve, _, q = sim.step(command, dt)
        pressures.append(p_valve)
        shapes.append(kinematics.planar_state(q))
    return PLANAR.vector(np.array(pressures), np.array(shapes))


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
    states = np.array([segment.planar_equilibrium(a, b) for a, b in pressures])
    return pressures, states


def reached(segment: SimulatedSegment, pressures_kpa: NDArray) -> NDArray[np.float64]:
    """Steady states [λ, κ] ``(n, 2)`` under predicted pressures, clamped to the robot's range
    as a rig would clamp them (NaN rows stay NaN)."""
    top = segment.params.max_pressure_kpa
    out = np.full((len(pressures_kpa), 2), np.nan)
    for i, (a, b) in enumerate(np.clip(pressures_kpa, 0.0, top)):
        if np.isfinite(a) and np.isfinite(b):
            out[i] = segment.planar_equilibrium(a, b)
    return out


def split_held_out(
    X: NDArray, share: float = 0.2, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """For a robot without a simulator behind it: a seeded random ``share`` of the samples
    held out. Returns the training rows and the held-out pressures ``(m, 2)`` and shapes
    ``(m, 2)``, the measured ones standing in for the truth."""
    if not 0 < share < 1:
        raise ValueError(f"share must lie in (0, 1), got {share}")
    X = np.asarray(X, dtype=float)
    held = np.zeros(len(X), dtype=bool)
    held[
        np.random.default_rng(seed).choice(len(X), max(1, round(share * len(X))), replace=False)
    ] = True
    return X[~held], X[np.ix_(held, P)], X[np.ix_(held, Q)]
