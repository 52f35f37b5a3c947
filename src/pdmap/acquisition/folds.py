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


def held_out_runs(
    n_rows: int, share: float, seed: int, run_id: NDArray | None = None
) -> NDArray[np.bool_]:
    """Which of ``n_rows`` rows to hold out ``(n_rows,)``: whole runs (``run_id``, one per
    row; seeded, the runs in a random order until ``share`` of the rows is reached, never
    all of them), or, for a single run, one seeded contiguous block of ``share`` of the
    rows: the neighbours of a held-out sample on its ramp are nearly the same point, and a
    random split would leak them into training."""
    if not 0 < share < 1:
        raise ValueError(f"share must lie in (0, 1), got {share}")
    runs = np.zeros(n_rows, dtype=np.int64) if run_id is None else np.asarray(run_id)
    if runs.shape != (n_rows,):
        raise ValueError(f"run_id must give one run per row ({n_rows},), got {runs.shape}")
    rng = np.random.default_rng(seed)
    labels = np.unique(runs)
    held = np.zeros(n_rows, dtype=bool)
    if len(labels) >= 2:
        for label in rng.permutation(labels):
            if held.mean() >= share or (held | (runs == label)).all():
                break
            held |= runs == label
        return held
    folds = round(1 / share)
    if n_rows < 2 * folds:
        raise ValueError(f"{n_rows} samples are too few to hold out {share:.0%} as a block")
    return contiguous_folds(n_rows, folds)[int(rng.integers(folds))]
