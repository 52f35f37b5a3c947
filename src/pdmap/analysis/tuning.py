"""Choosing a predictor's hyper-parameters by cross-validation on its training samples only.

Babbling samples come in slow ramps: a sample and its neighbour in time are
nearly the same point, so a random split would leak the answer from the
training fold into the test fold. The folds here are contiguous blocks of the
babbling (:func:`contiguous_folds`); a setting's error is the RMS, over the
test rows of every fold and over the unknown columns, of::

    e_c = 100 · |x̂_c - x_c| / span_c    [% of the training range]

the metric of the paper's section 3.3, and the setting with the lowest error
wins (the first in the grid on a tie, so grids list simpler settings first).
The held-out targets a method is finally scored on never enter.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pdmap.acquisition.folds import contiguous_folds

#: A completer fills the NaN entries of rows in scaled units (any pattern of known columns).
Completer = Callable[[NDArray], NDArray]


@dataclass(frozen=True)
class Tuned:
    """The chosen setting, its cross-validated error and every setting's error."""

    params: dict
    cv_rms_pct: float
    errors_pct: tuple[float, ...]  # one per setting of the grid, in grid order


def cross_validate(
    fit: Callable[..., Completer],
    scaled: NDArray,
    known: NDArray[np.bool_],
    grid: Sequence[dict],
    seed: int = 0,
    n_folds: int = 5,
    cache: dict | None = None,
) -> Tuned:
    """The setting of ``grid`` whose ``fit(training rows, seed, **setting)`` completes the
    unknown columns (``~known``) of the held-out fold best, over contiguous folds.

    ``scaled`` is the training set in scaled units (each column's span 1), so the
    error is in % of range. ``cache`` (optional) keeps fitted completers by
    (setting, fold) across calls, for models that complete any pattern once fitted.
    """
    known = np.asarray(known, dtype=bool)
    if not grid:
        raise ValueError("the grid needs at least one setting")
    if known.all() or not known.any():
        raise ValueError("a pattern needs at least one known and one unknown column")
    cache = {} if cache is None else cache
    errors = []
    for setting in grid:
        squared, count = 0.0, 0
        for f, test in enumerate(contiguous_folds(len(scaled), n_folds)):
            key = (setting_key(setting), f)
            if key not in cache:
                cache[key] = fit(scaled[~test], seed, **setting)
            query = scaled[test].copy()
            query[:, ~known] = np.nan
            miss = cache[key](query)[:, ~known] - scaled[np.ix_(test, ~known)]
            squared += float(np.sum(np.nan_to_num(miss, nan=1.0) ** 2))
            count += miss.size
        errors.append(100.0 * np.sqrt(squared / count))
    best = int(np.argmin(errors))
    return Tuned(dict(grid[best]), errors[best], tuple(errors))


def setting_key(setting: dict) -> tuple:
    """A hashable key of one setting of a grid (its items, sorted by name)."""
    return tuple(sorted(setting.items()))
