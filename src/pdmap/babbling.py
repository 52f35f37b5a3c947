"""Pressure schedules for motor babbling: slow ramps, as in section 3.2 of the paper."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def piecewise_linear(
    knot_times_s: ArrayLike, knot_pressures_kpa: ArrayLike, dt_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sample straight ramps between knots every ``dt_s``.

    ``knot_pressures_kpa`` is ``(n_knots,)`` or ``(n_knots, n_channels)``;
    returns times ``(n,)`` and pressures ``(n, n_channels)`` from the first
    knot to the last.
    """
    knots_t = np.asarray(knot_times_s, dtype=float)
    knots_p = np.asarray(knot_pressures_kpa, dtype=float)
    if knots_p.ndim == 1:
        knots_p = knots_p[:, None]
    if knots_t.ndim != 1 or len(knots_t) != len(knots_p) or np.any(np.diff(knots_t) < 0):
        raise ValueError("knot times must be one non-decreasing value per knot")
    t = np.arange(knots_t[0], knots_t[-1] + 0.5 * dt_s, dt_s)
    p = np.column_stack([np.interp(t, knots_t, col) for col in knots_p.T])
    return t, p
