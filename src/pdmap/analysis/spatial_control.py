"""Control in 3-D (notebook 08): reaching shapes (λ, κx, κy) with three pressures, and a
circle of bending directions ψ tracked at constant κ and λ.

The controller is notebook 07's (:class:`pdmap.control.MapController`: feedforward from
``SOM.complete``, corrections Δp = g (JᵀJ + ρI)⁻¹ Jᵀ e from the map's local Jacobian),
with J = ∂(λ, κx, κy)/∂(p1, p2, p3) a 3x3 matrix, measured through the depth camera
(:mod:`pdmap.vision3d`). This module holds what the notebook computes around it:

* :func:`psi_circle`: targets (λ, κ cos ψ, κ sin ψ) once round ψ;
* :func:`circle_length`: the shortest λ at which a circle of curvature κ is held by
  pressures within a margin of [0, p_max] all round (the segment's exact inverse);
* :func:`track`: targets one after the other, each starting from the previous one's
  best pressures (a slow motion, as notebook 07's κ sweep);
* :func:`final_errors`, :func:`iteration_errors`, :func:`reach_row` and
  :func:`circle_errors`: the scores.

Errors are in % of each shape coordinate's training range (``span``), the worse
coordinate of a target (:func:`pdmap.analysis.metrics.shape_error_pct`), scored on the
simulator's true shape where there is one, else on what vision measured.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.acquisition.schema import LAMBDA
from pdmap.control import Controller, Reach
from pdmap.physics.robot import SimulatedSegment

#: A curvature above this is not in 1/mm (a 5 mm bend radius): 1/m, most likely.
_MAX_KAPPA_PER_MM = 0.2


def _kappa(kappa_per_mm: object) -> float:
    kappa = checks.number("kappa_per_mm", kappa_per_mm)
    if not np.isfinite(kappa) or kappa < 0:
        raise ValueError(f"kappa_per_mm must be a finite curvature magnitude >= 0, got {kappa}")
    if kappa > _MAX_KAPPA_PER_MM:
        raise ValueError(
            f"kappa_per_mm = {kappa:g} is a bend radius of {1 / kappa:.1f} mm: curvature in 1/m? "
            "(kappa_per_mm is in 1/mm; 1/m = 0.001 1/mm)"
        )
    return kappa


def psi_circle(lambda_mm: float, kappa_per_mm: float, n_points: int) -> NDArray[np.float64]:
    """Targets ``(n_points, 3)`` (λ, κx, κy) = (λ, κ cos ψ_k, κ sin ψ_k), ψ_k = 360° k / n,
    k = 0 .. n − 1: once round the bending directions at constant length and curvature."""
    length = checks.number("lambda_mm", lambda_mm)
    lo, hi = LAMBDA.plausible
    if not (np.isfinite(length) and lo <= length <= hi):
        raise ValueError(
            f"lambda_mm must be a backbone length in mm ({lo:g} .. {hi:g}), got {lambda_mm}: "
            "in cm or m?"
        )
    kappa = _kappa(kappa_per_mm)
    n = checks.integer("n_points", n_points, 3)
    psi = 2.0 * np.pi * np.arange(n) / n
    return np.column_stack([np.full(n, length), kappa * np.cos(psi), kappa * np.sin(psi)])


def circle_length(
    segment: SimulatedSegment,
    kappa_per_mm: float,
    p_max: float,
    margin_kpa: float = 5.0,
    n_check: int = 72,
) -> float:
    """The shortest λ [mm] whose ψ circle of curvature ``kappa_per_mm`` the segment holds
    with every chamber's pressure in [``margin_kpa``, ``p_max`` − ``margin_kpa``] all round
    (its exact inverse :meth:`SimulatedSegment.pressures` at ``n_check`` directions).

    A longer backbone needs more pressure in every chamber, so the least pressure round the
    circle rises with λ: bisection between the rest length and the length under p_max in
    all three. A curvature that needs more than the margin allows is refused, saying the
    largest the pressures reach."""
    if not isinstance(segment, SimulatedSegment):
        raise TypeError(f"segment must be a SimulatedSegment, got {type(segment).__name__}")
    kappa = _kappa(kappa_per_mm)
    p_max = checks.positive("p_max", p_max)
    if p_max > segment.params.max_pressure_kpa:
        raise ValueError(
            f"p_max = {p_max:g} kPa exceeds the segment's maximum "
            f"{segment.params.max_pressure_kpa:g} kPa: pressures in other units?"
        )
    margin = checks.number("margin_kpa", margin_kpa)
    if not (np.isfinite(margin) and 0 <= margin < p_max / 2):
        raise ValueError(f"margin_kpa must lie in [0, p_max / 2), got {margin_kpa}")
    n = checks.integer("n_check", n_check, 3)

    def pressures(length: float) -> NDArray[np.float64]:
        return np.atleast_2d(segment.pressures(psi_circle(length, kappa, n)))

    short = float(segment.params.rest_length_mm)
    long = float(segment.equilibrium(np.full(3, p_max))[0])
    if pressures(long).min() < margin:
        raise ValueError(
            f"a ψ circle of κ = {1e3 * kappa:.2f} 1/m needs more than p_max = {p_max:g} kPa "
            f"less the margin {margin:g} kPa in some chamber: take a smaller κ"
        )
    if pressures(short).min() >= margin:
        long = short
    for _ in range(50):
        if long - short < 1e-3:
            break
        middle = 0.5 * (short + long)
        if pressures(middle).min() >= margin:
            long = middle
        else:
            short = middle
    if pressures(long).max() > p_max - margin:
        raise ValueError(
            f"a ψ circle of κ = {1e3 * kappa:.2f} 1/m needs a chamber above p_max − margin = "
            f"{p_max - margin:g} kPa at λ = {long:.1f} mm: take a smaller κ"
        )
    return long


def _targets(targets: ArrayLike, width: int) -> NDArray[np.float64]:
    try:
        rows = np.asarray(targets, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"targets must be rows of {width} numbers, got {targets!r}") from error
    if rows.ndim != 2 or rows.shape[1] != width or not len(rows):
        raise ValueError(f"targets must be (n >= 1, {width}) rows, got shape {rows.shape}")
    if not np.isfinite(rows).all():
        raise ValueError(
            f"targets row {int(np.argmax(~np.isfinite(rows).all(axis=1)))} is not finite"
        )
    return rows


def track(
    controller: Controller,
    targets: ArrayLike,
    on_step_for: Callable[[NDArray], Callable] | None = None,
    start_kpa: ArrayLike | None = None,
) -> list[Reach]:
    """Reach ``targets`` ``(n, k)`` in order, each from the previous one's best pressures
    (the first from ``start_kpa``, or the map's feedforward), as a slow motion is tracked.
    ``on_step_for(target)`` gives each reach its ``on_step`` callback (e.g.
    :meth:`pdmap.drawing.rerun_log.SpatialControlLog.step_logger`)."""
    if not isinstance(controller, Controller):
        raise TypeError(f"controller must be a pdmap.control.Controller, got {controller!r}")
    rows = _targets(targets, len(controller.schema.shape))
    reaches, previous = [], start_kpa
    for target in rows:
        on_step = on_step_for(target) if on_step_for is not None else None
        reach = controller.reach(target, start_kpa=previous, on_step=on_step)
        reaches.append(reach)
        if reach.steps:
            previous = reach.best.pressures_kpa
    return reaches


def _reaches(reaches: Sequence[Reach]) -> list[Reach]:
    reaches = list(reaches)
    if not reaches or not all(isinstance(r, Reach) for r in reaches):
        raise TypeError("reaches must be a non-empty sequence of pdmap.control.Reach")
    return reaches


def _span(span: ArrayLike, width: int) -> NDArray[np.float64]:
    values = np.asarray(span, dtype=float)
    if values.shape != (width,) or not np.isfinite(values).all() or np.any(values <= 0):
        raise ValueError(f"span must be the {width} positive ranges of the shape, got {values}")
    return values


def final_errors(
    reaches: Sequence[Reach], span: ArrayLike, first: bool = False
) -> NDArray[np.float64]:
    """Each reach's error, the worse shape coordinate in % of ``span``: of its best step
    (the shape it ends at), or of its first (the feedforward alone) with ``first``; on the
    simulator's truth where the step has one, else as measured; NaN where nothing was measured."""
    reaches = _reaches(reaches)
    span = _span(span, len(reaches[0].target))
    out = np.full(len(reaches), np.nan)
    for i, r in enumerate(reaches):
        if r.steps:
            step = r.steps[0] if first else r.best
            shape = step.true if step.true is not None else step.measured
            out[i] = float(np.max(100.0 * np.abs(shape - r.target) / span))
    return out


def iteration_errors(
    reaches: Sequence[Reach], span: ArrayLike, n_steps: int
) -> NDArray[np.float64]:
    """The error after each iteration ``(n, n_steps)`` (0: the feedforward), the worse shape
    coordinate in % of ``span``, on the simulator's truth where there is one, else measured;
    a reach that ended early keeps its last error (the robot stays there), NaN for one that
    measured nothing."""
    reaches = _reaches(reaches)
    span = _span(span, len(reaches[0].target))
    n_steps = checks.integer("n_steps", n_steps, 1)
    out = np.full((len(reaches), n_steps), np.nan)
    for i, r in enumerate(reaches):
        errors = [
            float(
                np.max(
                    100.0 * np.abs((s.true if s.true is not None else s.measured) - r.target) / span
                )
            )
            for s in r.steps[:n_steps]
        ]
        if errors:
            out[i, : len(errors)] = errors
            out[i, len(errors) :] = errors[-1]
    return out


def reach_row(
    name: str, reaches: Sequence[Reach], span: ArrayLike, max_corrections: int
) -> dict[str, object]:
    """One table row of a controller over many targets: the median, 90th percentile and
    worst final error [% of range], how many converged (within the tolerance, measured) in
    at most ``max_corrections`` corrections, how many ended within 1 %, the median and
    largest number of corrections, and the feedforward's median error."""
    reaches = _reaches(reaches)
    limit = checks.integer("max_corrections", max_corrections, 0)
    final = final_errors(reaches, span)
    corrections = np.array([r.corrections for r in reaches])
    truth = all(s.true is not None for r in reaches for s in r.steps)
    return {
        "controller": name,
        "targets": len(reaches),
        "median_final_error_pct": float(np.nanmedian(final)),
        "p90_final_error_pct": float(np.nanquantile(final, 0.9)),
        "worst_final_error_pct": float(np.nanmax(final)),
        "within_1pct": int(np.sum(final <= 1.0)),
        "converged": int(sum(r.status == "converged" and r.corrections <= limit for r in reaches)),
        "not_measured": int(sum(r.status == "not measured" for r in reaches)),
        "median_corrections": float(np.median(corrections)),
        "max_corrections": int(corrections.max()),
        "feedforward_median_error_pct": float(np.nanmedian(final_errors(reaches, span, True))),
        "scored_on": "simulator's truth" if truth else "vision",
    }


def circle_errors(reaches: Sequence[Reach]) -> dict[str, NDArray[np.float64]]:
    """Per waypoint of a tracked ψ circle (targets (λ, κx, κy)), the reached shape's (truth
    where there is one, else measured) error of λ [mm], of κ = ‖(κx, κy)‖ [1/m] and of
    ψ [°] (wrapped to ±180°), and the target's and reached ψ [°]; NaN where not measured."""
    reaches = _reaches(reaches)
    if len(reaches[0].target) != 3:
        raise ValueError("circle_errors needs spatial targets (λ, κx, κy)")
    target = np.array([r.target for r in reaches])
    reached = np.full(target.shape, np.nan)
    for i, r in enumerate(reaches):
        if r.steps:
            reached[i] = r.best.true if r.best.true is not None else r.best.measured
    psi_t = np.arctan2(target[:, 2], target[:, 1])
    psi_r = np.arctan2(reached[:, 2], reached[:, 1])
    return {
        "lambda_mm": reached[:, 0] - target[:, 0],
        "kappa_per_m": 1e3 * (np.hypot(reached[:, 1], reached[:, 2]) - np.hypot(*target[:, 1:].T)),
        "psi_deg": np.rad2deg(np.angle(np.exp(1j * (psi_r - psi_t)))),
        "target_psi_deg": np.rad2deg(np.mod(psi_t, 2 * np.pi)),
        "reached_psi_deg": np.rad2deg(np.mod(psi_r, 2 * np.pi)),
    }
