"""Plausibility of planar training data for its declared units (kPa, mm, 1/mm).

A dataset whose numbers are right for another unit is the commonest silent
error: κ in 1/m is 1000 times too large, λ in m 1000 times too small,
pressures in bar or MPa 100 or 1000 times too small. The checks live with the
column schema (:meth:`pdmap.acquisition.schema.Schema.check`), which knows every column's
unit; :func:`check_planar` is that check for the paper's four columns.
"""

from __future__ import annotations

from numpy.typing import ArrayLike

from pdmap.acquisition.schema import PLANAR, UnitsWarning

#: The planar dataset's columns (the CSV header), units in the names.
PLANAR_COLUMNS = PLANAR.names

__all__ = ["PLANAR_COLUMNS", "UnitsWarning", "check_planar"]


def check_planar(
    X: ArrayLike, source: str = "data", max_pressure_kpa: float | None = None
) -> list[str]:
    """Warn (:class:`UnitsWarning`) about values of [p1, p23, λ, κ] rows implausible for
    kPa, mm and 1/mm; returns the messages. A table that is not four columns wide is
    a ``ValueError`` (check it with its own schema). ``max_pressure_kpa``: the rig's limit."""
    return PLANAR.check(X, source, max_pressure_kpa)
