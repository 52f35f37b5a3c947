"""Plausibility of planar training data for its declared units (kPa, mm, 1/mm).

A dataset whose numbers are right for another unit is the commonest silent
error: κ in 1/m is 1000 times too large, λ in m 1000 times too small,
pressures in bar or MPa 100 or 1000 times too small. :func:`check_planar`
warns with the column, the value and the likely cause; it never changes data.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import ArrayLike

#: The planar dataset's columns (the CSV header), units in the names.
PLANAR_COLUMNS = ("p1_kpa", "p23_kpa", "lambda_mm", "kappa_per_mm")
#: What a soft continuum segment's data look like in pdmap's units.
PLAUSIBLE = {
    "pressure_kpa": (-1.0, 1000.0),  # gauge pressure; 10 bar is far above any elastomer segment
    "lambda_mm": (5.0, 2000.0),
    "abs_kappa_per_mm": 0.2,  # a 5 mm bend radius
}


class UnitsWarning(UserWarning):
    """Values implausible for their declared unit."""


def check_planar(
    X: ArrayLike, source: str = "data", max_pressure_kpa: float | None = None
) -> list[str]:
    """Warn (:class:`UnitsWarning`) about values of [p1, p23, λ, κ] rows implausible for
    kPa, mm and 1/mm; returns the messages. ``max_pressure_kpa``: the rig's limit, if known."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != 4:
        return []
    messages = []
    names = ("p1_kpa", "p23_kpa")
    lo_p, hi_p = PLAUSIBLE["pressure_kpa"]
    for c, name in enumerate(names):
        column = X[:, c]
        low, high = float(np.nanmin(column)), float(np.nanmax(column))
        if low < lo_p:
            messages.append(
                f"{source}: {name} has {low:g} kPa: gauge pressures are not negative (a sensor offset, or vacuum?)"
            )
        if high > hi_p:
            messages.append(
                f"{source}: {name} reaches {high:g} kPa: pressures in Pa? (1 kPa = 1000 Pa)"
            )
        elif 0 < high < 5.0:
            messages.append(
                f"{source}: {name} never exceeds {high:g} kPa: pressures in bar or MPa? (1 bar = 100 kPa)"
            )
        if max_pressure_kpa is not None and high > max_pressure_kpa * 1.02:
            messages.append(
                f"{source}: {name} reaches {high:g} kPa, above the configured maximum {max_pressure_kpa:g} kPa"
            )
    lam = X[:, 2]
    lo_l, hi_l = PLAUSIBLE["lambda_mm"]
    if np.nanmax(lam) < lo_l:
        messages.append(
            f"{source}: lambda_mm never exceeds {np.nanmax(lam):g}: lengths in m or cm? (λ is in mm)"
        )
    elif np.nanmax(lam) > hi_l:
        messages.append(
            f"{source}: lambda_mm reaches {np.nanmax(lam):g}: lengths in µm or px? (λ is in mm)"
        )
    if np.nanmin(lam) <= 0:
        messages.append(
            f"{source}: lambda_mm has {np.nanmin(lam):g}: a backbone length must be positive"
        )
    kappa = np.nanmax(np.abs(X[:, 3]))
    if kappa > PLAUSIBLE["abs_kappa_per_mm"]:
        messages.append(
            f"{source}: kappa_per_mm reaches {kappa:g}: curvature in 1/m? (κ is in 1/mm; 1/m = 0.001 1/mm)"
        )
    for message in messages:
        warnings.warn(message, UnitsWarning, stacklevel=2)
    return messages
