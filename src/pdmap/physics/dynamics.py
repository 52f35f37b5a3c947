"""What makes a real rig differ from the steady-state map: valve lag, hysteresis, creep.

The chain for each chamber, stepped at a fixed time step::

    commanded p ──valve (first-order lag τ_v, slew limit)──> p_valve
                ──play operator (half-width h)──────────────> p_effective
    q*(p_effective) ──creep (fraction β relaxes with τ_c)──> q

* Valve: p_valve follows the command as a first-order lag, its rate capped
  by the slew limit (a Festo VPPE answers a step in about 0.1 s).
* Hysteresis: a rate-independent play (backlash) operator per chamber,
  y ← clip(y, x - h, x + h). On a slow up-ramp the effective pressure lags
  the valve's by h, on the down-ramp it leads by h: the two branches are
  2h apart, whatever the ramp speed.
* Creep: q = (1 - β) q* + β z with dz/dt = (q* - z)/τ_c, so a step settles
  (1 - β) at once and the rest with time constant τ_c. In steady state q = q*.

Every effect is switched and parameterised in :class:`Dynamics`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap.physics.robot import SimulatedSegment


@dataclass(frozen=True)
class Dynamics:
    """Rate effects of a pneumatic rig; each one can be switched off."""

    valve_lag: bool = True
    valve_time_constant_s: float = 0.1
    valve_slew_kpa_per_s: float = 400.0
    hysteresis: bool = True
    hysteresis_half_width_kpa: float = 3.0
    creep: bool = True
    creep_fraction: float = 0.15  # β: share of a step that settles slowly
    creep_time_constant_s: float = 2.0

    @classmethod
    def off(cls) -> Dynamics:
        """No lag, no hysteresis, no creep: the robot is always at q*(p_commanded)."""
        return cls(valve_lag=False, hysteresis=False, creep=False)


class Valve:
    """First-order lag with a slew limit, per chamber: the valve's output pressure [kPa]."""

    def __init__(self, time_constant_s: float, slew_kpa_per_s: float, n_chambers: int = 3) -> None:
        self.time_constant_s = time_constant_s
        self.slew_kpa_per_s = slew_kpa_per_s
        self.output_kpa = np.zeros(n_chambers)

    def step(self, command_kpa: ArrayLike, dt_s: float) -> NDArray[np.float64]:
        target = np.asarray(command_kpa, dtype=float)
        lagged = target + (self.output_kpa - target) * np.exp(-dt_s / self.time_constant_s)
        limit = self.slew_kpa_per_s * dt_s
        self.output_kpa = self.output_kpa + np.clip(lagged - self.output_kpa, -limit, limit)
        return self.output_kpa.copy()


class PlayOperator:
    """Rate-independent hysteresis: y ← clip(y, x - h, x + h), per chamber."""

    def __init__(self, half_width: float, n_chambers: int = 3) -> None:
        self.half_width = half_width
        self.output = np.zeros(n_chambers)

    def step(self, x: ArrayLike) -> NDArray[np.float64]:
        x = np.asarray(x, dtype=float)
        self.output = np.clip(self.output, x - self.half_width, x + self.half_width)
        return self.output.copy()


class SegmentSimulation:
    """The simulated segment driven in time: p_commanded(t) -> (p_valve, p_effective, q).

    ``step`` advances by ``dt_s``; the segment starts vented and at rest.
    """

    def __init__(self, segment: SimulatedSegment, dynamics: Dynamics | None = None) -> None:
        self.segment = segment
        self.dynamics = dynamics or Dynamics()
        d = self.dynamics
        self.valve = Valve(d.valve_time_constant_s, d.valve_slew_kpa_per_s) if d.valve_lag else None
        self.play = PlayOperator(d.hysteresis_half_width_kpa) if d.hysteresis else None
        self._q_static = segment.equilibrium(np.zeros(3))
        self._q_slow = self._q_static.copy()

    def step(self, command_kpa: ArrayLike, dt_s: float) -> tuple[NDArray, NDArray, NDArray]:
        """Advance by dt_s under the commanded pressures; returns (p_valve, p_effective, q)."""
        ran = self.run(np.reshape(command_kpa, (1, -1)), dt_s)
        return ran["p_valve_kpa"][0], ran["p_effective_kpa"][0], ran["q"][0]

    def run(self, commands_kpa: ArrayLike, dt_s: float) -> dict[str, NDArray]:
        """Step through a whole schedule ``(n, 3)``, one command per ``dt_s``; arrays of
        p_valve, p_effective and q, and the times from this call's start.

        The valve and the play operator are stepped in order (they are cheap); the
        steady states q*(p_effective) of every step are then solved at once, each
        started from the state before the schedule, and creep filters them in order.
        """
        commands = np.clip(np.atleast_2d(np.asarray(commands_kpa, dtype=float)), 0.0, None)
        p_valve, p_eff = np.empty_like(commands), np.empty_like(commands)
        for i, command in enumerate(commands):
            p_valve[i] = self.valve.step(command, dt_s) if self.valve else command
            p_eff[i] = self.play.step(p_valve[i]) if self.play else p_valve[i]
        q_static = self.segment.equilibrium(p_eff, start=self._q_static)
        self._q_static = q_static[-1].copy()
        q = q_static.copy()
        if self.dynamics.creep:
            decay = np.exp(-dt_s / self.dynamics.creep_time_constant_s)
            beta = self.dynamics.creep_fraction
            for i, target in enumerate(q_static):
                self._q_slow = target + (self._q_slow - target) * decay
                q[i] = (1 - beta) * target + beta * self._q_slow
        return {
            "time_s": dt_s * np.arange(1, len(commands) + 1),
            "p_valve_kpa": p_valve,
            "p_effective_kpa": p_eff,
            "q": q,
        }
