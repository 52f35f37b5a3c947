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
from numba import njit
from numpy.typing import ArrayLike, NDArray

from pdmap.physics.robot import SimulatedSegment

#: Pressure chambers of the simulated segment: a command is one pressure for each.
CHAMBERS = 3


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


@njit(cache=True)
def _clip(a: float, low: float, high: float) -> float:
    """``np.clip`` of one float, bit for bit: NaN stays NaN, else ``a > low ? a : low``, then
    ``a < high ? a : high`` (which also decide a zero's sign)."""
    if a == a:  # noqa: PLR0124 (not NaN)
        a = a if a > low else low  # noqa: FURB136 (the comparison decides a zero's sign)
    if a == a:  # noqa: PLR0124
        a = a if a < high else high  # noqa: FURB136
    return a


@njit(cache=True)
def _lag_and_slew(commands, output, lag, limit, out):
    """out[t] = output ← output + clip(c + (output − c) e^(−Δt/τ) − output, ±limit) for each
    row c of ``commands`` (:meth:`Valve.run`), compiled; ``lag`` = e^(−Δt/τ)."""
    for t in range(commands.shape[0]):
        for c in range(commands.shape[1]):
            x, y = commands[t, c], output[c]
            y = y + _clip((x + (y - x) * lag) - y, -limit, limit)
            output[c] = y
            out[t, c] = y


@njit(cache=True)
def _play_rows(x, output, half_width, out):
    """out[t] = output ← clip(output, x_t − h, x_t + h) for each row x_t of ``x``
    (:meth:`PlayOperator.run`), compiled."""
    for t in range(x.shape[0]):
        for c in range(x.shape[1]):
            y = _clip(output[c], x[t, c] - half_width, x[t, c] + half_width)
            output[c] = y
            out[t, c] = y


@njit(cache=True)
def _creep(q_static, slow, decay, beta, q):
    """z ← q* + (z − q*) e^(−Δt/τ_c), q = (1 − β) q* + β z down the rows of ``q_static``,
    compiled; the slow state ``slow`` is updated in place."""
    for i in range(q_static.shape[0]):
        for c in range(q_static.shape[1]):
            target = q_static[i, c]
            z = target + (slow[c] - target) * decay
            slow[c] = z
            q[i, c] = (1.0 - beta) * target + beta * z


def _schedule(values: ArrayLike, n_chambers: int) -> NDArray[np.float64]:
    """Rows ``(n, n_chambers)`` of pressures, one per step, as floats."""
    rows = np.asarray(values, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != n_chambers:
        raise ValueError(f"expected rows of {n_chambers} chamber pressures, got shape {rows.shape}")
    return rows


class Valve:
    """First-order lag with a slew limit, per chamber: the valve's output pressure [kPa]."""

    def __init__(self, time_constant_s: float, slew_kpa_per_s: float, n_chambers: int = 3) -> None:
        self.time_constant_s = time_constant_s
        self.slew_kpa_per_s = slew_kpa_per_s
        self.output_kpa = np.zeros(n_chambers)

    def run(self, commands_kpa: ArrayLike, dt_s: float) -> NDArray[np.float64]:
        """The outputs ``(n, c)`` after each of the commands ``(n, c)``, one per ``dt_s``:
        p ← p + clip(c + (p − c) e^(−Δt/τ) − p, ±slew Δt)."""
        commands = _schedule(commands_kpa, len(self.output_kpa))
        self.output_kpa = np.array(self.output_kpa, dtype=float)  # a state of floats, however set
        out = np.empty_like(commands)
        lag = float(np.exp(-dt_s / self.time_constant_s))
        _lag_and_slew(commands, self.output_kpa, lag, self.slew_kpa_per_s * dt_s, out)
        return out

    def step(self, command_kpa: ArrayLike, dt_s: float) -> NDArray[np.float64]:
        """The output after one command ``(c,)``."""
        return self.run(np.reshape(command_kpa, (1, -1)), dt_s)[0]


class PlayOperator:
    """Rate-independent hysteresis: y ← clip(y, x - h, x + h), per chamber."""

    def __init__(self, half_width: float, n_chambers: int = 3) -> None:
        self.half_width = half_width
        self.output = np.zeros(n_chambers)

    def run(self, x: ArrayLike) -> NDArray[np.float64]:
        """The outputs ``(n, c)`` along the inputs ``(n, c)``."""
        rows = _schedule(x, len(self.output))
        self.output = np.array(self.output, dtype=float)  # a state of floats, however set
        out = np.empty_like(rows)
        _play_rows(rows, self.output, float(self.half_width), out)
        return out

    def step(self, x: ArrayLike) -> NDArray[np.float64]:
        """The output after one input ``(c,)``."""
        return self.run(np.reshape(x, (1, -1)))[0]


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
        self._q_static = segment.equilibrium(np.zeros(CHAMBERS))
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
        commands = _schedule(commands, CHAMBERS)
        p_valve = self.valve.run(commands, dt_s) if self.valve else commands
        p_eff = self.play.run(p_valve) if self.play else p_valve.copy()
        q_static = self.segment.equilibrium(p_eff, start=self._q_static)
        self._q_static = q_static[-1].copy()
        q = q_static.copy()
        if self.dynamics.creep:
            decay = float(np.exp(-dt_s / self.dynamics.creep_time_constant_s))
            beta = self.dynamics.creep_fraction
            _creep(q_static, self._q_slow, decay, beta, q)
        return {
            "time_s": dt_s * np.arange(1, len(commands) + 1),
            "p_valve_kpa": p_valve,
            "p_effective_kpa": p_eff,
            "q": q,
        }
