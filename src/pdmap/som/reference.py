"""The paper's online rule, equations 5-8, in plain NumPy: what :meth:`pdmap.SOM.fit` computes.

A map of N nodes holds a weight vector w^j (a row of ``weights``, ``(N, d)``)
and a lattice position r^j (a row of ``positions``, ``(N, ndim)``). One
sample x^k moves the map in three steps, and the schedule then shrinks:

* equation 5, the winner: i = argmin_j ‖w^j − x^k‖ (the first node on ties);
* equation 6, the neighbourhood: h^ij = exp(−‖r^i − r^j‖² / 2σ_t²);
* equation 7, the update: w^j ← w^j − γ_t h^ij (w^j − x^k), every node at once;
* equation 8, the schedule: σ_{t+1} = σ_t − (σ_t − σ̃)/η and
  γ_{t+1} = γ_t − (γ_t − γ̃)/η, once per sample.

This module loops over samples in Python, a few microseconds of NumPy each,
and is written to be read (notebook 03 shows it). :mod:`pdmap.som.kernels`
computes the same in compiled code, about a hundred times faster; the tests
check that both give the same weights to 1e-12.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray


def update(
    weights: NDArray, positions: NDArray, x: NDArray, sigma: float, gamma: float
) -> tuple[NDArray[np.float64], int]:
    """One sample ``x`` ``(d,)`` presented to the map (equations 5-7): the new weights
    ``(N, d)`` and the winner i."""
    winner = int(np.argmin(np.sum((weights - x) ** 2, axis=1)))  # eq. 5
    lattice_distance_sq = np.sum((positions - positions[winner]) ** 2, axis=1)
    h = np.exp(-lattice_distance_sq / (2.0 * sigma**2))  # eq. 6
    return weights - gamma * h[:, None] * (weights - x), winner  # eq. 7


def decay(value: float, final: float, eta: float) -> float:
    """Equation 8: one step of ``value`` towards ``final`` with time constant ``eta``."""
    return value - (value - final) / eta


def train_online(
    weights: NDArray,
    positions: NDArray,
    samples: NDArray,
    orders: Iterable[NDArray],
    schedule: tuple[float, float, float, float, float],
) -> tuple[NDArray[np.float64], float, float]:
    """Equations 5-8 over epochs: each entry of ``orders`` is one epoch's sample order
    (indices into ``samples`` ``(n, d)``). ``schedule`` = (σ_0, γ_0, σ̃, γ̃, η).

    Returns the trained weights ``(N, d)`` and σ, γ after the last update.
    """
    sigma, gamma, sigma_final, gamma_final, eta = schedule
    weights = np.array(weights, dtype=float)
    for order in orders:
        for k in order:
            weights, _ = update(weights, positions, samples[k], sigma, gamma)
            sigma = decay(sigma, sigma_final, eta)
            gamma = decay(gamma, gamma_final, eta)
    return weights, sigma, gamma


def epoch_orders(n_samples: int, epochs: int, seed: int) -> list[NDArray[np.int64]]:
    """The sample orders :meth:`pdmap.SOM.fit` presents with ``shuffle=True`` and a
    PCA or given start: one permutation per epoch, drawn in turn from
    ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    return [rng.permutation(n_samples) for _ in range(epochs)]
