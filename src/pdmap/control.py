"""Reaching a target shape: feedforward pressures from the map, then closed-loop correction from vision.

The paper says its lattice "facilitates the computation of controls" and
announces nodes with "local Jacobian-like transformations". The controller
here uses both, through the rig interface only (so clamps, the failsafe and
venting apply, on the simulated rig and the lab rig alike):

1. feedforward: p₀ from the map's partial-vector prediction of the target
   q̄ = (λ̄, κ̄), ``SOM.complete([NaN, NaN, λ̄, κ̄])``;
2. apply p_k (p2 = p3 = p23), let the robot settle, measure q_k with vision;
3. stop when every coordinate of e_k = q̄ − q_k is within the tolerance
   (percent of its range), or when the error stops shrinking;
4. correct with the map's local Jacobian J = ∂q/∂p at p_k
   (``SOM.jacobian``), by a damped least-squares step in the map's scaled
   units, Δp = (JᵀJ + ρ I)⁻¹ Jᵀ e (ρ = ``damping``) (e averaged over a few frames, so that camera
   noise is not chased), limited to ``max_step_kpa`` and clamped to
   [0, the rig's maximum pressure]; go to 2.

:class:`ModelController` does the same with the true model of a simulated
segment (its exact inverse), the reference a map cannot beat.

**Two schemas** (:data:`SCHEMAS`): the paper's planar x = [p1, p23, λ, κ], and three
independent chambers x = [p1, p2, p3, λ, κx, κy] (:data:`pdmap.acquisition.schema.SPATIAL`,
notebook 08), measured in 3-D by :mod:`pdmap.vision3d` on a rig with a
:class:`~pdmap.vision3d.SpatialCalibration` (:class:`~pdmap.hardware.rig.SpatialSimulatedRig`).
A :class:`MapController` takes its schema from the map's feature names; the steps above
are the same in both, with three pressures and three shape coordinates in 3-D (J is then
3x3). A map, a target or a rig of the other schema is refused, saying which.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.acquisition.schema import PLANAR, SPATIAL, Schema
from pdmap.hardware import live
from pdmap.hardware.rig import Rig
from pdmap.physics.robot import SimulatedSegment
from pdmap.som import SOM
from pdmap.vision3d import SpatialCalibration

if TYPE_CHECKING:
    from pdmap.analysis.play_map import PlayMap

#: How a reach ended.
STATUSES = ("converged", "no progress", "unreachable", "iteration limit", "not measured")
#: The schemas a controller drives: the paper's planar one, and three independent chambers.
SCHEMAS = (PLANAR, SPATIAL)
#: What each schema's shape is, in words (for messages).
_SHAPE_WORDS = {
    "planar": "(λ, κ) [mm, 1/mm]",
    "spatial": "(λ, κx, κy) [mm, 1/mm, 1/mm], the curvature vector κ (cos ψ, sin ψ)",
}


def _shape_words(schema: Schema) -> str:
    return _SHAPE_WORDS[schema.name]


def controlled_schema(feature_names: Sequence[str] | None, width: int) -> Schema:
    """The schema of :data:`SCHEMAS` a map with these column names (any order) holds.

    An unnamed map of the planar width is taken as the paper's [p1, p23, λ, κ] (as
    before); any other unnamed map is refused: name its columns when fitting it."""
    if feature_names is None:
        if width == len(PLANAR):
            return PLANAR
        raise ValueError(
            f"the map's {width} columns are not named: fit it with "
            f"feature_names=list(SPATIAL.names) ({list(SPATIAL.names)}), so that the controller "
            "knows which columns are pressures and which the shape"
        )
    names = list(feature_names)
    for schema in SCHEMAS:
        if len(names) == len(schema) and sorted(names) == sorted(schema.names):
            return schema
    raise ValueError(
        f"the map must hold the planar columns {list(PLANAR.names)} or the spatial columns "
        f"{list(SPATIAL.names)} (any order, named by fit(feature_names=...)), it holds {names}"
        + (
            ": ψ is circular; the map needs the curvature vector (κx, κy)"
            if any("psi" in n for n in names)
            else ""
        )
    )


def rig_schema(rig: Rig) -> Schema:
    """The schema a rig's camera measures: spatial where its calibration is a
    :class:`~pdmap.vision3d.SpatialCalibration` (3-D vision), else planar."""
    return SPATIAL if isinstance(getattr(rig, "calibration", None), SpatialCalibration) else PLANAR


def step_jacobian(
    som: SOM, rows: ArrayLike, pressures: Sequence[int], shape: Sequence[int]
) -> NDArray[np.float64]:
    """The map's local Jacobian ∂q/∂p at each row, ``(n, len(shape), len(pressures))``, in
    physical units, rows and columns in the order of the map's column indices ``shape``
    and ``pressures`` (:meth:`SOM.jacobian` orders them as the map does). ``rows``: the
    map's columns, the pressures given and the shape NaN."""
    jac = som.jacobian(rows)
    unknown, known = sorted(shape), sorted(pressures)
    return jac[:, [unknown.index(i) for i in shape]][:, :, [known.index(i) for i in pressures]]


def damped_step(j_scaled: NDArray, e_scaled: NDArray, damping: float) -> NDArray[np.float64]:
    """The damped least-squares step Δp = (JᵀJ + ρI)⁻¹ Jᵀ e for one Jacobian ``(k, m)`` and
    shape error ``(k,)``, in the map's scaled units (ρ = ``damping``): the correction of
    :class:`MapController`, for any number of pressures m and shape coordinates k."""
    return np.linalg.solve(
        j_scaled.T @ j_scaled + damping * np.eye(j_scaled.shape[1]), j_scaled.T @ e_scaled
    )


@dataclass
class Step:
    """One iteration: the pressures applied, the shape measured (and the simulator's truth)."""

    pressures_kpa: NDArray[np.float64]  # (2,) p1, p23; spatial (3,) p1, p2, p3
    measured: NDArray[np.float64]  # (2,) λ, κ; spatial (3,) λ, κx, κy
    true: NDArray[np.float64] | None  # the simulator's shape, as measured; None on the lab rig
    error_pct: NDArray[np.float64]  # |q̄ - q| / range, measured, per shape coordinate


@dataclass
class Reach:
    """The outcome of :meth:`Controller.reach`: the status, the best step and every step."""

    target: NDArray[np.float64]
    status: str
    steps: list[Step] = field(default_factory=list)

    @property
    def best(self) -> Step:
        return min(self.steps, key=lambda s: float(np.max(s.error_pct)))

    @property
    def corrections(self) -> int:
        """Closed-loop iterations after the feedforward step."""
        return max(0, len(self.steps) - 1)


class Controller:
    """Feedforward plus closed-loop correction of the shape on a rig: planar (λ, κ), or
    (λ, κx, κy) in 3-D with ``schema=SPATIAL`` (three pressures, a rig with 3-D vision).

    Settings: ``tolerance_pct`` per coordinate (% of ``span``, the ranges of the shape
    coordinates: λ and κ, or λ, κx and κy), at most ``max_corrections`` corrections after
    the feedforward, ``settle_s`` between applying pressures and measuring (default 5 s: more
    than twice the creep time constant of the simulated segment; on a real
    robot, measure it with a step as in notebook 01), ``frames_per_step``
    averaged measurements, and ``gain`` g in (0, 1] on each correction (default 0.7):
    an overshoot must be undone through the hysteresis band (2h of dead
    pressure on every reversal), so an under-relaxed step converges in fewer
    iterations than a full Newton step.
    """

    def __init__(
        self,
        rig: Rig,
        span: ArrayLike,
        tolerance_pct: float = 0.5,
        max_corrections: int = 5,
        settle_s: float = 5.0,
        max_step_kpa: float = 25.0,
        damping: float = 1e-3,
        frames_per_step: int = 3,
        gain: float = 0.7,
        noise_seed: int | None = 0,
        schema: Schema = PLANAR,
    ) -> None:
        if not any(schema is s for s in SCHEMAS):
            raise ValueError(
                f"schema must be one of {[s.name for s in SCHEMAS]} (pdmap.PLANAR, pdmap.SPATIAL), "
                f"got {getattr(schema, 'name', schema)!r}"
            )
        self.schema = schema
        width = len(schema.shape)
        try:
            span = np.asarray(span, dtype=float)
        except (TypeError, ValueError) as error:
            raise ValueError(f"span must be {width} positive ranges, got {span!r}") from error
        if span.shape != (width,) or np.any(~np.isfinite(span)) or np.any(span <= 0):
            what = (
                "(λ, κ)" if schema is PLANAR else f"the {schema.name} shape {_shape_words(schema)}"
            )
            raise ValueError(f"span must be the positive ranges of {what}, got {span}")
        self.tolerance_pct = checks.positive("tolerance_pct", tolerance_pct)
        self.settle_s = checks.positive("settle_s", settle_s)
        self.max_step_kpa = checks.positive("max_step_kpa", max_step_kpa)
        self.damping = checks.positive("damping", damping)
        self.max_corrections = checks.integer("max_corrections", max_corrections, 0)
        self.frames_per_step = checks.integer("frames_per_step", frames_per_step, 1)
        self.gain = checks.positive("gain", gain)
        if self.gain > 1:
            raise ValueError(f"gain must lie in (0, 1], got {gain}")
        measured = rig_schema(rig)
        if measured is not schema:
            raise ValueError(
                f"a {schema.name} controller needs a rig whose camera measures "
                f"{_shape_words(schema)}; this rig's measures {_shape_words(measured)}"
                + (
                    ": use pdmap.hardware.rig.SpatialSimulatedRig (or a rig with a "
                    "pdmap.vision3d.SpatialCalibration)"
                    if schema is SPATIAL
                    else ""
                )
            )
        rig.require_chambers(3, f"the {schema.name} schema drives three chambers")
        self.rig, self.span = rig, span
        self.last_sample: live.Sample | None = None  # the newest camera sample, for logging
        self.measure = live.frame_measurer(rig, noise_seed)

    def check_target(self, target: NDArray) -> None:
        """Refuse a target that cannot be meant in pdmap's units (the default accepts all)."""

    def _target(self, target: ArrayLike) -> NDArray[np.float64]:
        """The target as a finite array of the schema's shape width, or a clear error."""
        try:
            values = np.asarray(target, dtype=float)
        except (TypeError, ValueError) as error:
            raise ValueError(f"target must be numbers, got {target!r}") from error
        if self.schema is PLANAR:
            if values.shape != (2,) or not np.all(np.isfinite(values)):
                raise ValueError(f"target must be a finite (λ, κ) pair, got {values}")
            return values
        width = len(self.schema.shape)
        if values.shape != (width,):
            hint = (
                ": a planar (λ, κ) target? In 3-D give κx = κ cos ψ, κy = κ sin ψ"
                if values.shape == (2,)
                else ""
            )
            raise ValueError(
                f"target must be {width} numbers {_shape_words(self.schema)}, got shape "
                f"{values.shape}{hint}"
            )
        if not np.all(np.isfinite(values)):
            raise ValueError(f"target must be finite {_shape_words(self.schema)}, got {values}")
        return values

    def _start(self, start_kpa: ArrayLike) -> NDArray[np.float64]:
        """Starting pressures, one per pressure column of the schema, finite [kPa]."""
        names = self.schema.pressures
        try:
            values = np.asarray(start_kpa, dtype=float)
        except (TypeError, ValueError) as error:
            raise ValueError(f"start_kpa must be numbers, got {start_kpa!r}") from error
        if values.shape != (len(names),) or not np.all(np.isfinite(values)):
            raise ValueError(
                f"start_kpa must be {len(names)} finite pressures {list(names)} [kPa], got {values}"
            )
        return values

    # what a controller knows about the robot
    def feedforward(self, target: NDArray) -> NDArray[np.float64]:
        raise NotImplementedError

    def correction(
        self, pressures: NDArray, measured: NDArray, target: NDArray
    ) -> NDArray[np.float64]:
        raise NotImplementedError

    def next_pressures(
        self, pressures: NDArray, measured: NDArray, target: NDArray
    ) -> NDArray[np.float64]:
        """p_{k+1} = p_k + g Δp, the step limited to ``max_step_kpa`` (before the clamp)."""
        return pressures + self._limited(self.gain * self.correction(pressures, measured, target))

    def _limited(self, delta: NDArray) -> NDArray[np.float64]:
        norm = np.linalg.norm(delta)
        return delta * (self.max_step_kpa / norm) if norm > self.max_step_kpa else delta

    def _clamp(self, pressures: NDArray) -> NDArray[np.float64]:
        return np.clip(pressures, 0.0, self.rig.max_pressure_kpa)

    def _apply(self, pressures: NDArray, target: NDArray) -> Step | None:
        """Apply, settle, then average ``frames_per_step`` measurements 0.1 s apart."""
        command = self.schema.chamber_command(pressures)[0]  # planar: p2 = p3 = p23
        taken = [live.sample(self.rig, command, self.settle_s, self.measure)]
        taken += [
            live.sample(self.rig, command, 0.1, self.measure)
            for _ in range(self.frames_per_step - 1)
        ]
        found = [t for t in taken if t.found]
        if not found:
            return None
        measured = np.mean([t.q for t in found], axis=0)
        truth = found[-1].capture.truth
        true = np.array([truth[name] for name in self.schema.shape]) if truth else None
        error = 100.0 * np.abs(target - measured) / self.span
        self.last_sample = found[-1]
        return Step(np.asarray(pressures, dtype=float).copy(), measured, true, error)

    def reach(
        self,
        target: ArrayLike,
        start_kpa: ArrayLike | None = None,
        on_step: Callable[[Step, live.Sample], None] | None = None,
    ) -> Reach:
        """Drive the robot to ``target`` = (λ mm, κ 1/mm), or (λ mm, κx 1/mm, κy 1/mm) in 3-D;
        ``start_kpa`` (the schema's pressures, (p1, p23) or (p1, p2, p3) [kPa]) replaces the
        feedforward; ``on_step(step, sample)`` sees every iteration (its last camera sample),
        e.g. to log it.

        Ends ``"converged"`` (within tolerance), ``"unreachable"`` (the error stopped
        shrinking with a pressure at its limit: the robot is left at the best shape
        found, the nearest it can reach), ``"no progress"`` (stopped shrinking
        inside the limits), ``"iteration limit"``, or ``"not measured"`` (vision
        lost the robot). The best pressures found are applied last.
        """
        target = self._target(target)
        self.check_target(target)
        pressures = self._clamp(
            self.feedforward(target) if start_kpa is None else self._start(start_kpa)
        )
        result = Reach(target, "iteration limit")
        stalled = 0
        for k in range(self.max_corrections + 1):
            step = self._apply(pressures, target)
            if step is None:
                result.status = "not measured"
                break
            result.steps.append(step)
            if on_step is not None:
                on_step(step, self.last_sample)
            if np.all(step.error_pct <= self.tolerance_pct):
                result.status = "converged"
                break
            if k > 0 and np.max(step.error_pct) > 0.95 * np.max(result.steps[-2].error_pct):
                stalled += 1
            else:
                stalled = 0
            if stalled >= 2:
                at_limit = np.any((pressures <= 0.0) | (pressures >= self.rig.max_pressure_kpa))
                result.status = "unreachable" if at_limit else "no progress"
                break
            if k == self.max_corrections:
                break
            pressures = self._clamp(self.next_pressures(pressures, step.measured, target))
        if result.steps and result.status != "converged" and result.best is not result.steps[-1]:
            self._apply(result.best.pressures_kpa, target)  # end at the best shape found
        return result


class MapController(Controller):
    """Feedforward from ``SOM.complete``, corrections from the map's local Jacobians."""

    def __init__(self, som: SOM, rig: Rig, span: ArrayLike, **options) -> None:
        if "schema" in options:
            raise TypeError("a MapController takes its schema from the map's feature names")
        if not isinstance(som, SOM):
            raise TypeError(f"som must be a fitted pdmap.SOM, got {type(som).__name__}")
        width = som.check_fitted().shape[-1]
        schema = controlled_schema(som.feature_names, width)
        super().__init__(rig, span, schema=schema, **options)
        names = list(som.feature_names or PLANAR.names)
        self.som = som
        self._p = [names.index(n) for n in schema.pressures]  # where the map keeps each
        self._q = [names.index(n) for n in schema.shape]
        learned = som.scale_[self._q]  # the ranges of the shape coordinates the map was trained on
        ratio = self.span / learned
        if np.any((ratio < 0.05) | (ratio > 20.0)):
            words = "(λ [mm], κ [1/mm])" if schema is PLANAR else _shape_words(schema)
            raise ValueError(
                f"span {self.span.tolist()} is not the ranges of {words} the map "
                f"learned, {learned.tolist()}: swapped, or in other units?"
            )

    def check_target(self, target: NDArray) -> None:
        """A target more than 10 of the map's ranges from every shape it learned is in other
        units (κ in 1/m, λ in cm), not merely unreachable: refused, naming the coordinate."""
        low, span = self.som.offset_[self._q], self.som.scale_[self._q]
        away = np.maximum(low - target, target - (low + span)) / span
        if np.any(away > 10.0):
            k = int(np.argmax(away))
            hint = (
                " (the curvature vector in 1/mm: κx = κ cos ψ, κy = κ sin ψ, not κ and ψ, nor 1/m)"
                if self.schema is SPATIAL
                else ""
            )
            raise ValueError(
                f"target {self.schema.shape[k]} = {target[k]:g} lies {away[k]:.0f} of the map's "
                f"ranges from the shapes it learned ({low[k]:g} .. {low[k] + span[k]:g}): "
                f"other units?{hint}"
            )

    def _row(self, pressures: ArrayLike | None, shape: ArrayLike | None) -> NDArray:
        """One row in the map's column order, NaN where not given."""
        row = np.full(len(self._p) + len(self._q), np.nan)
        if pressures is not None:
            row[self._p] = pressures
        if shape is not None:
            row[self._q] = shape
        return row[None, :]

    def feedforward(self, target: NDArray) -> NDArray[np.float64]:
        return self.som.complete(self._row(None, target), on_outside="ignore")[0, self._p]

    def correction(
        self, pressures: NDArray, measured: NDArray, target: NDArray
    ) -> NDArray[np.float64]:
        # ∂q/∂p: rows the shape (λ, κ) or (λ, κx, κy), columns the pressures
        jac = step_jacobian(self.som, self._row(pressures, None), self._p, self._q)[0]
        p_scale, q_scale = self.som.scale_[self._p], self.som.scale_[self._q]
        j_scaled = jac * p_scale[None, :] / q_scale[:, None]
        e_scaled = (target - measured) / q_scale
        return damped_step(j_scaled, e_scaled, self.damping) * p_scale


class MemoryController(MapController):
    """A :class:`MapController` with memory: the map of a :class:`~pdmap.analysis.play_map.PlayMap`
    works in effective pressures y, its Prandtl-Ishlinskii compensation turns them into commands.

    The controller keeps every pressure it applied (from ``past_kpa``, by default the
    vented robot), on the compensation's clock (each command held for ``settle_s``), so
    it knows the play and creep states: the feedforward asks the map for the u* of the
    target and commands the compensation's inverse of it for a step held ``settle_s``;
    a correction is the map's damped least-squares step in u (the map's local Jacobian
    ∂q/∂u, times the gain, limited to ``max_step_kpa``), commanded the same way. A
    reversal then crosses the hysteresis band in one step instead of in several.
    """

    def __init__(
        self,
        play_map: PlayMap,
        rig: Rig,
        span: ArrayLike,
        past_kpa: ArrayLike | None = None,
        **options,
    ) -> None:
        if not hasattr(play_map, "compensation_"):
            raise TypeError(
                f"a MemoryController needs a fitted PlayMap (its PI compensation), got {play_map!r}"
            )
        if play_map.som_ is None:
            raise ValueError("the PlayMap must be fitted, with pdmap's SOM as its map")
        super().__init__(play_map.som_, rig, span, **options)
        self.compensation = play_map.compensation_
        m = len(self.schema.pressures)
        past = np.zeros((1, m)) if past_kpa is None else np.array(past_kpa, dtype=float)
        if past.ndim != 2 or past.shape[1] != m or not len(past):
            names = (
                "(p1, p23)" if self.schema is PLANAR else f"({', '.join(self.schema.pressures)})"
            )
            raise ValueError(f"past_kpa must be {names} rows (n >= 1, {m}) [kPa], got {past.shape}")
        bad = ~np.isfinite(past).all(axis=1) | (past < -1.0).any(axis=1)
        bad |= (past > rig.max_pressure_kpa + 1.0).any(axis=1)
        if bad.any():
            row = int(np.argmax(bad))
            raise ValueError(
                f"past_kpa row {row} ({past[row]}) is not a pressure the rig can have had: "
                f"0 .. {rig.max_pressure_kpa:g} kPa"
            )
        self.history = list(np.clip(past, 0.0, rig.max_pressure_kpa))
        # the compensation's clock: a command is held for settle_s, as that many samples
        self._held_samples = max(1, round(self.settle_s / self.compensation.dt_s))

    def _step(self, start: NDArray, end: NDArray) -> NDArray:  # noqa: ARG002 (a step has no path)
        """How this controller moves the robot: a step to ``end``, held for ``settle_s``."""
        return np.repeat(np.asarray(end, dtype=float)[None, :], self._held_samples, axis=0)

    def _apply(self, pressures: NDArray, target: NDArray) -> Step | None:
        self.history.extend(self._step(self.history[-1], pressures))
        return super()._apply(pressures, target)

    def feedforward(self, target: NDArray) -> NDArray[np.float64]:
        wanted = super().feedforward(target)
        return self.compensation.command(np.array(self.history), wanted, self._step)

    def next_pressures(
        self,
        pressures: NDArray,  # noqa: ARG002 (the last of the history)
        measured: NDArray,
        target: NDArray,
    ) -> NDArray[np.float64]:
        history = np.array(self.history)
        u = self.compensation.effective(history)[-1]
        step = self._limited(self.gain * self.correction(u, measured, target))
        return self.compensation.command(history, u + step, self._step)


class ModelController(Controller):
    """The reference: a controller that knows the simulated segment exactly (its inverse p = f(q)).

    Planar (p1, p23) from :meth:`SimulatedSegment.planar_pressures`, or in 3-D on a rig with
    3-D vision (its schema, :func:`rig_schema`) (p1, p2, p3) from
    :meth:`SimulatedSegment.pressures`.
    """

    def __init__(self, segment: SimulatedSegment, rig: Rig, span: ArrayLike, **options) -> None:
        options.setdefault("schema", rig_schema(rig))
        super().__init__(rig, span, **options)
        self.segment = segment

    def _inverse(self, shape: NDArray) -> NDArray[np.float64]:
        if self.schema is SPATIAL:
            return np.asarray(self.segment.pressures(shape), dtype=float)
        return np.array(self.segment.planar_pressures(*shape))

    def feedforward(self, target: NDArray) -> NDArray[np.float64]:
        return self._inverse(target)

    def correction(
        self,
        pressures: NDArray,  # noqa: ARG002 (the exact model needs no current pressures)
        measured: NDArray,
        target: NDArray,
    ) -> NDArray[np.float64]:
        return self._inverse(target) - self._inverse(measured)
