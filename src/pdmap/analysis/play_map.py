"""A map with memory in play operators: the pressures a static map sees are compensated first.

The memory of a rate-independent hysteresis is the state of its plays: a
Prandtl-Ishlinskii model (:mod:`pdmap.prandtl_ishlinskii`) fitted to
the babbling turns each run of commanded pressures p into effective pressures
y = Σ_i w_i F_{r_i}[p], and the map is trained on [y, shape] instead of
[p, shape]: one shape per y again, a static map's question. Forward, the shape
along a run is the map's completion of [PI[p], NaN]; inverse, the map's y* for
a target shape is turned into the command that reaches it from the robot's
present state by the PI model's analytical inverse (Kuhnen's), continued from
the play states the robot's past left: no search, and the move is consistent
with the history by construction (the plays are rate-independent, so the
ramp's speed does not matter).

With the static map a tuned polynomial (``predictor=tuned(POLYNOMIAL)``) this
is the classical compensation of piezo and pneumatic actuators; with pdmap's
SOM it keeps what the map gives (U-matrix, :meth:`~pdmap.SOM.outside`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks, prandtl_ishlinskii
from pdmap.acquisition.schema import PLANAR, Schema
from pdmap.analysis.baselines import Predictor
from pdmap.analysis.memory import Inversion, MapWithMemory, Move, fit_predictor, lattice_shape
from pdmap.som import SOM


class PlayMap(MapWithMemory):
    """A map of [effective pressures y, shape] behind a fitted Prandtl-Ishlinskii compensation.

    ``predictor``: any predictor of :mod:`pdmap.analysis.baselines`, by default
    ``SOM(shape=shape)`` with its local read-out (then :attr:`som_` is the fitted
    map); ``thresholds_kpa``: the plays of the PI model; ``move``: how the robot is
    moved to a command (its rows are sampled at ``move.sample_rate_hz``), which the
    creep of the compensation needs to know.
    """

    def __init__(
        self,
        predictor: Predictor | None = None,
        schema: Schema = PLANAR,
        shape: tuple[int, ...] = (60, 60),
        thresholds_kpa: Sequence[float] = prandtl_ishlinskii.THRESHOLDS_KPA,
        move: Move | None = None,
    ) -> None:
        self.predictor, self.schema, self.shape = predictor, schema, lattice_shape(shape)
        self.thresholds_kpa = tuple(
            checks.distinct(thresholds_kpa, "threshold", lambda r: checks.number("threshold", r))
        )
        self.move = move or Move()
        self.pressure_columns = schema.index(schema.pressures)
        self.shape_columns = schema.index(schema.shape)
        self.som_: SOM | None = None

    def fit(self, X: ArrayLike, series: ArrayLike | None = None, seed: int = 0) -> PlayMap:
        """Fit the PI model and the map on the rows X ``(n, d)``, one run per ``series`` id
        (each from the vented robot)."""
        X, _ = self._training(X, series)
        p = X[:, self.pressure_columns]
        self.compensation_ = prandtl_ishlinskii.fit(
            p,
            X[:, self.shape_columns],
            series,
            self.thresholds_kpa,
            dt_s=1.0 / self.move.sample_rate_hz,
        )
        rows = X.copy()
        rows[:, self.pressure_columns] = self._effective(p, series)
        self.som_, self._complete = fit_predictor(rows, self.predictor, self.shape, seed)
        return self

    def effective(self, pressures_kpa: ArrayLike, series: ArrayLike | None = None) -> NDArray:
        """The effective pressures y ``(n, c)`` of runs of pressures ``(n, c)``, each from rest."""
        return self._effective(self._pressure_run(pressures_kpa), series)

    def _effective(self, p: NDArray, series: ArrayLike | None) -> NDArray:
        return self.compensation_.effective_runs(p, series)

    def forward(self, pressures_kpa: ArrayLike, series: ArrayLike | None = None) -> NDArray:
        """The shape ``(n, k)`` at every sample of runs of pressures ``(n, c)`` (from rest)."""
        y = self.effective(pressures_kpa, series)
        rows = np.full((len(y), len(self.schema)), np.nan)
        rows[:, self.pressure_columns] = y
        return self._complete(rows)[:, self.shape_columns]

    def inverse(self, shapes: ArrayLike, past_kpa: ArrayLike) -> Inversion:
        """The pressures ``(m, c)`` to command for each target shape ``(m, k)``, given each
        robot's run so far ``past_kpa`` ``(m, L, c)`` from the vented robot (pad a shorter
        run at its front with zeros). Clamped to the training range of the pressures."""
        self._check_fitted()
        targets = self._targets(shapes)
        past = self._pasts(past_kpa, len(targets))
        rows = np.full((len(targets), len(self.schema)), np.nan)
        rows[:, self.shape_columns] = targets
        wanted = self._complete(rows)[:, self.pressure_columns]
        commands = np.vstack(
            [
                self.compensation_.command(run, y, self.move.samples)
                for run, y in zip(past, wanted, strict=True)
            ]
        )
        n = len(targets)
        return Inversion(
            np.clip(commands, *self.pressure_range_),
            np.zeros(n, int),
            np.ones(n, bool),
            self._outside(rows),
        )
