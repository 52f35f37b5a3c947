"""What happens to a robot after its map was trained: a blocked chamber, a stiffer body, a payload."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pdmap import checks
from pdmap.physics.robot import Fabrication, SimulatedSegment

#: The changes of notebook 06, by name: what happens to the robot after training.
CHANGES = {
    "chamber 1 blocked by 15 %": {"chamber1_area_factor": 0.85},
    "elastomer 20 % stiffer": {"stiffness_factor": 1.2},
    "30 g payload at the tip": {"tip_mass_g": 30.0},
}


def changed_segment(
    segment: SimulatedSegment,
    chamber1_area_factor: float = 1.0,
    stiffness_factor: float = 1.0,
    tip_mass_g: float | None = None,
) -> SimulatedSegment:
    """The same segment (same fabrication errors) after a change.

    ``chamber1_area_factor`` scales chamber 1's effective area A_1 (its
    pneumatic work p_1 A_1 l_1), ``stiffness_factor`` the elastomer's Young's
    modulus, ``tip_mass_g`` replaces the mass at the tip.
    """
    checks.positive("chamber1_area_factor", chamber1_area_factor)
    checks.positive("stiffness_factor", stiffness_factor)
    if tip_mass_g is not None and not (
        checks.number("tip_mass_g", tip_mass_g) >= 0 and np.isfinite(tip_mass_g)
    ):
        raise ValueError(f"tip_mass_g must be non-negative, got {tip_mass_g}")
    params = replace(
        segment.params,
        youngs_modulus_kpa=segment.params.youngs_modulus_kpa * stiffness_factor,
        tip_mass_g=segment.params.tip_mass_g if tip_mass_g is None else tip_mass_g,
    )
    fab = segment.fabrication
    areas = fab.areas_mm2.copy()
    areas[0] *= chamber1_area_factor
    return SimulatedSegment(
        params, Fabrication(areas, fab.offsets_mm, fab.angles_rad, fab.rest_curvature_per_mm)
    )
