"""Prediction with memory: shapes from pressure histories, and pressures for a shape given the past.

A static map answers "which pressures hold this shape?" with one answer per
shape; a hysteretic segment holds it at pressures up to 2h apart depending on
the branch it arrived on. A map trained on history-augmented vectors
(:func:`pdmap.with_history`: the pressures of ``lags`` samples before each
row appended to it) knows the branch from the history, and answers both
questions:

* **forward**, x̂_shape(t) = complete([p(t), NaN, Δ₁(t), ..., Δ_k(t)]) with
  Δ_j(t) = p(t) - p(t - l_j): the shape along a run of pressures;
* **inverse**, which pressures p to command for a target shape s*, given the
  pressures the robot has had. The history in the query has to be the one the
  move itself will make: the robot's past followed by a ramp from its present
  pressures p₀ to p at the babbling rate and a settle hold (:class:`Move`). p
  is the fixed point of

      p_{k+1} = complete([NaN, s*, Δ(p₀ → p_k)])_p

  started from the answer with the history unknown (NaN), iterated for all
  targets at once until the pressures change by less than ``tol_kpa``.

The history enters as differences Δ, not as the past pressures themselves: on a
ramp p(t) ≈ p(t - l) + l·rate, so absolute past pressures predict the present
one by themselves, and in the inverse every guess would be its own fixed point
(tried: the inverse missed by 20 % RMS of the range). Differences say which way
and how far the pressures came, which is what a hysteresis branch depends on.

Any predictor of :mod:`pdmap.analysis.baselines` (``predictor(X, seed) ->
complete``) works on the same history columns; by default a ``SOM(60, 60)``
with its local read-out, whose :meth:`~pdmap.SOM.outside` flags queries with a
history the map never saw.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.acquisition.babbling import SLOW_RATE_KPA_PER_S, hold_samples, ramp
from pdmap.acquisition.history import series_starts, with_history
from pdmap.acquisition.schema import PLANAR, Schema
from pdmap.analysis.baselines import Predictor
from pdmap.errors import UnitsWarning
from pdmap.som import SOM

#: History lags of a map with memory, in samples at 4 Hz (1, 2 and 3 s): the pressures of
#: the last 24 kPa of a ramp at the babbling rate, twice the largest play half-width the
#: robots are drawn with. Set from that reasoning before any robot was scored; notebook 09
#: sweeps the alternatives.
DEFAULT_LAGS = (4, 8, 12)


@dataclass(frozen=True)
class Move:
    """How the robot is moved to a commanded pressure: a ramp at ``rate_kpa_per_s`` (the
    channel that moves most sets its length; :func:`pdmap.acquisition.babbling.ramp`)
    sampled at ``sample_rate_hz``, then ``hold_s`` at the end before the shape counts."""

    sample_rate_hz: float = 4.0
    rate_kpa_per_s: float = SLOW_RATE_KPA_PER_S
    hold_s: float = 1.0

    def __post_init__(self) -> None:
        checks.positive("sample_rate_hz", self.sample_rate_hz)
        checks.positive("rate_kpa_per_s", self.rate_kpa_per_s)
        if not (np.isfinite(checks.number("hold_s", self.hold_s)) and self.hold_s >= 0):
            raise ValueError(f"hold_s must be zero or more, got {self.hold_s}")

    def samples(self, start_kpa: ArrayLike, end_kpa: ArrayLike) -> NDArray[np.float64]:
        """The commanded samples ``(k, c)`` of the move start -> end (its ramp, then the hold)."""
        return ramp(start_kpa, end_kpa, self.sample_rate_hz, self.rate_kpa_per_s, self.hold_s)

    def history(
        self, past_kpa: NDArray, start_kpa: NDArray, end_kpa: NDArray, lags: Sequence[int]
    ) -> NDArray[np.float64]:
        """The pressures ``(m, len(lags) * c)`` ``lags`` samples before the end of the move
        start -> end, lag by lag (the order of :func:`pdmap.with_history`).

        ``past_kpa`` ``(m, L, c)``: each robot's last L samples before the move (its last
        one is ``start_kpa``); a lag reaching before them takes the first of them. The
        move's samples follow :func:`~pdmap.acquisition.babbling.ramp`: sample k of the
        ramp (k = 1 .. n_ramp) is start + min(k / n_ramp, 1)(end - start), then the hold.
        """
        past_kpa, start_kpa, end_kpa = (
            np.asarray(a, dtype=float) for a in (past_kpa, start_kpa, end_kpa)
        )
        m, _, c = past_kpa.shape if past_kpa.ndim == 3 else (0, 0, 0)
        if past_kpa.ndim != 3 or start_kpa.shape != (m, c) or end_kpa.shape != (m, c):
            raise ValueError(
                f"past (m, L, c), start and end (m, c) expected, got {past_kpa.shape}, "
                f"{start_kpa.shape}, {end_kpa.shape}"
            )
        if not (np.isfinite(start_kpa).all() and np.isfinite(end_kpa).all()):
            raise ValueError("start and end pressures must be finite")
        lags = checks.distinct(lags, "lag", lambda lag: checks.integer("lag", lag, 1))
        distance = np.max(np.abs(end_kpa - start_kpa), axis=1)
        n_ramp = np.maximum(1, np.ceil(distance / self.rate_kpa_per_s * self.sample_rate_hz))
        n_move = n_ramp + hold_samples(self.hold_s, self.sample_rate_hz)
        columns = []
        for lag in lags:
            k = n_move - lag  # the move's sample at this lag (0: the start, before the move)
            fraction = np.clip(k / n_ramp, 0.0, 1.0)[:, None]
            during = start_kpa + fraction * (end_kpa - start_kpa)
            back = np.clip(past_kpa.shape[1] - 1 + k, 0, past_kpa.shape[1] - 1).astype(int)
            before = past_kpa[np.arange(len(past_kpa)), back]
            columns.append(np.where((k >= 0)[:, None], during, before))
        return np.hstack(columns)


def lattice_shape(shape: object) -> tuple[int, ...]:
    if not isinstance(shape, Sequence) or isinstance(shape, str):
        raise TypeError(f"shape must be the lattice's sides, e.g. (60, 60), got {shape!r}")
    return tuple(checks.integer("lattice side", side, 2) for side in shape)


def training_rows(schema: Schema, X: ArrayLike) -> NDArray[np.float64]:
    """X as training rows of ``schema``: its width checked, every entry finite."""
    X = schema.take(X, schema.names)
    if not np.isfinite(X).all():
        row = int(np.argmin(np.isfinite(X).all(axis=1)))
        raise ValueError(f"training row {row} is not finite: {X[row]}")
    return X


def fit_predictor(
    rows: NDArray, predictor: Predictor | None, shape: tuple[int, ...], seed: int
) -> tuple[SOM | None, Callable[[NDArray], NDArray]]:
    """The fitted SOM (None for another predictor) and ``complete`` of a map with memory."""
    if predictor is not None:
        return None, predictor(rows, seed)
    som = SOM(shape=shape, seed=seed).fit(rows)
    return som, lambda query: som.complete(query, on_outside="ignore")


@dataclass
class Inversion:
    """The pressures a map with memory commands for each target, and how the iteration went."""

    pressures_kpa: NDArray[np.float64]  # (m, c)
    iterations: NDArray[np.int64]  # (m,) fixed-point steps taken
    converged: NDArray[np.bool_]  # (m,) the last step moved less than tol_kpa
    outside: NDArray[np.bool_]  # (m,) the final query is outside the map (SOM only; else False)


class MapWithMemory:
    """What the maps with memory share: their columns, checks of what they are given, ``outside``."""

    schema: Schema
    pressure_columns: list[int]
    shape_columns: list[int]
    som_: SOM | None

    def _check_fitted(self) -> None:
        if not hasattr(self, "_complete"):
            name = type(self).__name__
            raise RuntimeError(f"this {name} is not fitted yet: call fit(X, series) first")

    def _training(self, X: ArrayLike, series: ArrayLike | None) -> tuple[NDArray, NDArray]:
        """Training rows checked (width, finite, units: a warning) and each row's run start."""
        X = training_rows(self.schema, X)
        if len(X) < 2:
            raise ValueError(f"training needs at least 2 rows, got {len(X)}")
        self.schema.check(X, "training rows")
        starts = np.zeros(len(X), dtype=np.int64) if series is None else series_starts(series)
        if len(starts) != len(X):
            raise ValueError(f"series has {len(starts)} ids for {len(X)} rows")
        p = X[:, self.pressure_columns]
        self.pressure_range_ = (p.min(axis=0), p.max(axis=0))
        return X, starts

    def _pressure_run(self, pressures_kpa: ArrayLike, name: str = "pressures") -> NDArray:
        """Pressures ``(n, c)``: finite, of the right width; a warning if far outside training."""
        self._check_fitted()
        c = len(self.pressure_columns)
        p = np.asarray(pressures_kpa, dtype=float)
        if p.ndim != 2 or p.shape[1] != c or not len(p):
            raise ValueError(f"{name} must be (n >= 1, {c}) [kPa], got shape {p.shape}")
        if not np.isfinite(p).all():
            raise ValueError(
                f"{name} row {int(np.argmin(np.isfinite(p).all(axis=1)))} is not finite"
            )
        low, high = self.pressure_range_
        span = np.maximum(high - low, 1e-9)
        if ((p < low - span) | (p > high + span)).any():
            warnings.warn(
                f"{name} span {p.min():g} .. {p.max():g} kPa, far outside the training range "
                f"{low.min():g} .. {high.max():g} kPa: in another unit?",
                UnitsWarning,
                stacklevel=3,
            )
        return p

    def _targets(self, shapes: ArrayLike) -> NDArray:
        targets = np.asarray(shapes, dtype=float)
        k = len(self.shape_columns)
        if targets.ndim != 2 or targets.shape[1] != k or not len(targets):
            raise ValueError(f"shapes must be (m >= 1, {k}), got shape {targets.shape}")
        if not np.isfinite(targets).all():
            row = int(np.argmin(np.isfinite(targets).all(axis=1)))
            raise ValueError(f"target shape row {row} is not finite: {targets[row]}")
        return targets

    def _pasts(self, past_kpa: ArrayLike, m: int) -> NDArray:
        """Each robot's pressures so far ``(m, L, c)``, checked as a pressure run."""
        past = np.asarray(past_kpa, dtype=float)
        c = len(self.pressure_columns)
        if past.ndim != 3 or past.shape[0] != m or past.shape[2] != c or not past.shape[1]:
            raise ValueError(
                f"past_kpa must be each robot's run so far, (m={m}, L >= 1, {c}), got {past.shape}"
            )
        self._pressure_run(past.reshape(-1, c), "past_kpa")
        return past

    def _outside(self, query: NDArray) -> NDArray[np.bool_]:
        """Whether each query's known part (pressures unknown) is outside what the SOM learned."""
        if self.som_ is None:
            return np.zeros(len(query), dtype=bool)
        return self.som_.outside(query)


class MemoryMap(MapWithMemory):
    """A map trained on history-augmented vectors, with forward and inverse prediction.

    ``lags`` (samples) of every pressure column of ``schema`` are appended to each
    training row, run by run (``series``). ``predictor`` is any predictor of
    :mod:`pdmap.analysis.baselines`; by default ``SOM(shape=shape)`` and its local
    read-out (then :attr:`som_` is the fitted map).
    """

    def __init__(
        self,
        lags: Sequence[int] = DEFAULT_LAGS,
        move: Move | None = None,
        predictor: Predictor | None = None,
        schema: Schema = PLANAR,
        shape: tuple[int, ...] = (60, 60),
    ) -> None:
        self.lags = tuple(checks.distinct(lags, "lag", lambda lag: checks.integer("lag", lag, 1)))
        self.move = move or Move()
        self.predictor, self.schema, self.shape = predictor, schema, lattice_shape(shape)
        self.pressure_columns = schema.index(schema.pressures)
        self.shape_columns = schema.index(schema.shape)
        self.som_: SOM | None = None

    def augment(self, X: ArrayLike, series: ArrayLike | None = None) -> NDArray[np.float64]:
        """X ``(n, d)`` with this map's history columns, p(t) - p(t - l) lag by lag."""
        X = np.asarray(X, dtype=float)
        ids = np.zeros(len(X), dtype=np.int64) if series is None else np.asarray(series)
        if ids.shape != (len(X),):
            raise ValueError(f"series has {ids.shape} ids for {len(X)} rows")
        series_starts(ids)  # refuses a run id that comes back, before the padding hides it
        pad = max(self.lags)  # the robot at rest before the first run: any run may be short
        padded = np.vstack([np.repeat(X[:1], pad, axis=0), X])
        padded_ids = np.concatenate([np.repeat(ids[:1], pad), ids])
        past = with_history(padded, self.lags, self.pressure_columns, padded_ids)[
            pad:, X.shape[1] :
        ]
        return np.hstack([X, self.relative(X[:, self.pressure_columns], past)])

    def relative(self, pressures_kpa: NDArray, past_kpa: NDArray) -> NDArray[np.float64]:
        """History columns from the present pressures ``(n, c)`` and the past ones ``(n, lags x c)``."""
        return np.tile(pressures_kpa, len(self.lags)) - past_kpa

    def fit(self, X: ArrayLike, series: ArrayLike | None = None, seed: int = 0) -> MemoryMap:
        """Train on the rows X ``(n, d)`` of the schema, one run per ``series`` id."""
        X, starts = self._training(X, series)
        longest = int(np.max(np.bincount(starts)))
        if max(self.lags) >= longest:
            raise ValueError(
                f"lag {max(self.lags)} is as long as the longest training run ({longest} "
                "rows): it would hold no history; give lags shorter than the runs"
            )
        self.som_, self._complete = fit_predictor(
            self.augment(X, series), self.predictor, self.shape, seed
        )
        return self

    def complete(self, rows: ArrayLike) -> NDArray[np.float64]:
        """Fill the NaN entries of history-augmented rows ``(n, d + lags x pressures)``."""
        self._check_fitted()
        return self._complete(np.asarray(rows, dtype=float))

    def forward(self, pressures_kpa: ArrayLike, series: ArrayLike | None = None) -> NDArray:
        """The shape ``(n, k)`` at every sample of runs of pressures ``(n, c)`` (from rest)."""
        p = self._pressure_run(pressures_kpa)
        rows = np.full((len(p), len(self.schema)), np.nan)
        rows[:, self.pressure_columns] = p
        return self.complete(self.augment(rows, series))[:, self.shape_columns]

    def inverse(
        self,
        shapes: ArrayLike,
        past_kpa: ArrayLike,
        tol_kpa: float = 0.05,
        max_iterations: int = 30,
    ) -> Inversion:
        """The pressures ``(m, c)`` to command for each target shape ``(m, k)``.

        ``past_kpa``: each robot's pressures so far, ``(m, L, c)`` (its last L samples,
        the present last; L = 1 for a robot held at its pressures longer than the
        longest lag). The fixed point is iterated from the static answer (history
        unknown); a target that has not converged after ``max_iterations`` gets the
        iterate whose step was smallest (:attr:`Inversion.converged` says which).
        """
        self._check_fitted()
        targets = self._targets(shapes)
        past = self._pasts(past_kpa, len(targets))
        c = len(self.pressure_columns)
        checks.positive("tol_kpa", tol_kpa)
        checks.integer("max_iterations", max_iterations, 1)
        start = past[:, -1]
        rows = np.full((len(targets), len(self.schema) + len(self.lags) * c), np.nan)
        rows[:, self.shape_columns] = targets
        low, high = self.pressure_range_
        pressures = np.clip(self.complete(rows)[:, self.pressure_columns], low, high)
        best, best_step = pressures.copy(), np.full(len(targets), np.inf)
        iterations = np.zeros(len(targets), dtype=np.int64)
        active = np.ones(len(targets), dtype=bool)
        for _ in range(max_iterations):
            index = np.flatnonzero(active)
            if not len(index):
                break
            query = rows[index].copy()
            query[:, len(self.schema) :] = self.relative(
                pressures[index],
                self.move.history(past[index], start[index], pressures[index], self.lags),
            )
            new = np.clip(self.complete(query)[:, self.pressure_columns], low, high)
            step = np.max(np.abs(new - pressures[index]), axis=1)
            better = step < best_step[index]
            best[index[better]], best_step[index[better]] = pressures[index[better]], step[better]
            pressures[index] = new
            iterations[index] += 1
            active[index[step < tol_kpa]] = False
        converged = ~active
        final = np.where(converged[:, None], pressures, best)
        query = rows.copy()  # the target and the history of the move, pressures unknown
        query[:, len(self.schema) :] = self.relative(
            final, self.move.history(past, start, final, self.lags)
        )
        return Inversion(final, iterations, converged, self._outside(query))
