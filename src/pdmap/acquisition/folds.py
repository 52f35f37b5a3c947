"""Folds of recorded samples for validation: contiguous blocks in time order.

Babbling samples come in slow ramps, so a sample and the next are nearly the
same point; a random split would leak the answer into the training folds.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from pdmap import checks


def contiguous_folds(n_samples: int, n_folds: int) -> list[NDArray[np.bool_]]:
    """Test masks ``(n_samples,)`` of ``n_folds`` contiguous blocks of nearly equal length,
    in time order; every sample is tested exactly once."""
    checks.integer("n_folds", n_folds, 2)
    if checks.integer("n_samples", n_samples, 1) < 2 * n_folds:
        raise ValueError(f"{n_folds} folds need at least {2 * n_folds} samples, got {n_samples}")
    edges = np.linspace(0, n_samples, n_folds + 1).round().astype(int)
    folds = []
    for start, stop in itertools.pairwise(edges):
        mask = np.zeros(n_samples, dtype=bool)
        mask[start:stop] = True
        folds.append(mask)
    return folds
