"""Memory for a static map: history columns of past samples appended to each training vector.

A pressure-deformation map as the paper defines it (equation 4) is static:
one shape per pressure vector. A hysteretic or creeping segment's shape also
depends on where its pressures came from; appending the values of earlier
samples lets the same SOM tell the up branch from the down branch.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.errors import UnitsWarning


def series_starts(series: ArrayLike) -> NDArray[np.int64]:
    """For each row, the index of the first row of its series ``(n,)``.

    A series is a block of consecutive rows with the same id; an id that comes
    back after another one is an error (two runs under one id would be joined).
    """
    ids = np.asarray(series)
    if ids.ndim != 1:
        raise ValueError(f"series must be one id per row, got shape {ids.shape}")
    if ids.dtype.kind == "f" and not np.isfinite(ids).all():
        raise ValueError(f"series id of row {int(np.argmin(np.isfinite(ids)))} is not finite")
    n = len(ids)
    new = np.ones(n, dtype=bool)
    new[1:] = ids[1:] != ids[:-1]
    firsts = np.flatnonzero(new)
    if len(np.unique(ids[firsts])) != len(firsts):
        values, counts = np.unique(ids[firsts], return_counts=True)
        raise ValueError(
            f"series id {values[counts > 1][0]!r} comes back after another id: "
            "give each run its own id (pdmap.acquisition.datasets run ids change at every gap)"
        )
    return firsts[np.cumsum(new) - 1]


def _table(
    X: ArrayLike, columns: Sequence[int], series: ArrayLike | None
) -> tuple[NDArray[np.float64], list[int], NDArray[np.int64]]:
    """The checked rows, history columns and each row's series start of a history call."""
    data = np.asarray(X, dtype=float)
    if data.ndim != 2:
        raise ValueError(f"X must be a 2-D array (samples x columns), got shape {data.shape}")
    if not len(data):
        raise ValueError("X has no rows")
    columns = checks.distinct(columns, "column", lambda c: checks.integer("column", c, 0))
    if max(columns) >= data.shape[1]:
        raise ValueError(f"column {max(columns)} does not exist: X has {data.shape[1]} columns")
    starts = np.zeros(len(data), dtype=np.int64) if series is None else series_starts(series)
    if len(starts) != len(data):
        raise ValueError(f"series has {len(starts)} ids for {len(data)} rows")
    return data, columns, starts


def with_history(
    X: ArrayLike,
    lags: Sequence[int],
    columns: Sequence[int],
    series: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """X with history columns: for each lag l and each listed column c, row t - l's value of c.

    Columns are appended lag by lag, in the order of ``lags`` and, within a lag,
    of ``columns``: ``with_history(X, [1, 3], [0, 1])`` appends x_{t-1,0},
    x_{t-1,1}, x_{t-3,0}, x_{t-3,1}. ``series`` (one id per row, e.g. a
    dataset's ``run_id``) keeps runs apart: row t - l is taken from t's own
    series, and rows before a series' start take the series' first value (the
    robot at rest before the run). Without ``series`` the rows are one run. A lag
    as long as the longest run is an error (it would hold no history at all).

    Returns an array ``(n, d + len(lags) * len(columns))``.
    """
    data, columns, starts = _table(X, columns, series)
    lags = checks.distinct(lags, "lag", lambda lag: checks.integer("lag", lag, 1))
    n = len(data)
    longest = int(np.max(np.bincount(starts)))
    if max(lags) >= longest:
        raise ValueError(
            f"lag {max(lags)} is as long as the longest run ({longest} rows): every row "
            "would take its run's first value; give lags shorter than the runs"
        )
    rows = np.arange(n)
    history = [data[np.maximum(rows - lag, starts)][:, columns] for lag in lags]
    return np.hstack([data, *history])


#: A step between two rows of a run longer than this many times the run's median step is
#: reported as a gap (:func:`with_history_s`): the history across it is interpolated over
#: time the rig did not record.
GAP_FACTOR = 5.0


def with_history_s(
    X: ArrayLike,
    time_s: ArrayLike,
    lags_s: Sequence[float],
    columns: Sequence[int],
    series: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """X with history columns on a recording's own clock: for each lag L [s] and listed
    column c, c's value at time t - L, linearly interpolated between the run's rows.

    The same lags mean the same on any rig rate (``with_history`` counts samples).
    The order and the run semantics are :func:`with_history`'s: times before a run's
    first row take its first value. ``time_s`` must increase within each run (an error
    names the row); a step more than :data:`GAP_FACTOR` times the run's median step
    gets a warning naming the row. Returns ``(n, d + len(lags_s) * len(columns))``.
    """
    data, columns, starts = _table(X, columns, series)
    n = len(data)
    if np.asarray(time_s).dtype.kind in "mM":
        raise TypeError(
            "time_s must be seconds as numbers, not datetimes: subtract the start, divide by 1 s"
        )
    times = np.asarray(time_s, dtype=float)
    if times.shape != (n,):
        raise ValueError(f"time_s must hold one time per row ({n}), got shape {times.shape}")
    if not np.isfinite(times).all():
        raise ValueError(f"time_s of row {int(np.argmin(np.isfinite(times)))} is not finite")
    lags = checks.distinct(lags_s, "lag_s", lambda lag: checks.positive("lag_s", lag))
    durations = [np.ptp(times[starts == first]) for first in np.unique(starts)]
    if max(lags) >= max(durations):
        raise ValueError(
            f"lag_s {max(lags):g} is as long as the longest run ({max(durations):g} s): "
            "every row would take its run's first value; give lags shorter than the runs"
        )
    out = [np.empty((n, len(columns))) for _ in lags]
    for first in np.unique(starts):
        rows = np.flatnonzero(starts == first)
        t = times[rows]
        steps = np.diff(t)
        if (steps <= 0).any():
            bad = rows[int(np.argmax(steps <= 0)) + 1]
            raise ValueError(
                f"time_s must increase within a run: row {bad} ({times[bad]:g} s) "
                f"does not come after row {bad - 1} ({times[bad - 1]:g} s)"
            )
        if len(steps) and min(lags) < np.median(steps):
            warnings.warn(
                f"lag_s {min(lags):g} is shorter than the run's median step "
                f"({np.median(steps):g} s, from row {rows[0]}): time_s in another unit?",
                UnitsWarning,
                stacklevel=2,
            )
        if len(steps) and (steps > GAP_FACTOR * np.median(steps)).any():
            gap = rows[int(np.argmax(steps > GAP_FACTOR * np.median(steps))) + 1]
            warnings.warn(
                f"a gap of {times[gap] - times[gap - 1]:g} s before row {gap} "
                f"(the run's median step is {np.median(steps):g} s): the history across "
                "it is interpolated; give the rows after it their own run id",
                stacklevel=2,
            )
        for k, lag in enumerate(lags):
            for j, c in enumerate(columns):
                out[k][rows, j] = np.interp(t - lag, t, data[rows, c])
    return np.hstack([data, *out])
