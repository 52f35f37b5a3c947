"""Week 2, worked solution: the paper's online SOM rule (section 2.2, equations 5-8).

Conventions, as in notebook 03 and pdmap.SOM:

* the map works in scaled units: each column of the data mapped to [0, 1] by its
  training range (a constant column is divided by 1);
* node j sits at the integer lattice position r^j, nodes numbered row by row;
* weights are a ``(n_nodes, d)`` array, one row per node;
* σ and γ decay once per presented sample (one "update").
"""

import numpy as np


def scale_columns(X):
    """Column scaling to [0, 1]: offset = min_k x^k, scale = max_k x^k - min_k x^k.

    A column whose range is 0 gets scale 1. Returns (scaled, offset, scale) with
    scaled = (X - offset) / scale.
    """
    X = np.asarray(X, dtype=float)
    offset = X.min(axis=0)
    scale = X.max(axis=0) - offset
    scale[scale == 0.0] = 1.0
    return (X - offset) / scale, offset, scale


def lattice_positions(shape):
    """r^j of every node of a ``shape`` lattice, ``(n_nodes, len(shape))``, row by row.

    For shape (2, 3): (0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2).
    """
    grids = np.meshgrid(*[np.arange(side) for side in shape], indexing="ij")
    return np.column_stack([g.ravel() for g in grids])


def winner(weights, x):
    """Equation 5: i = argmin_j ||w^j - x||; on a tie the lowest index j."""
    distances = np.sum((weights - x) ** 2, axis=1)
    return int(np.argmin(distances))  # argmin returns the first of equal minima


def neighbourhood(positions, winner_index, sigma):
    """Equation 6: h^ij = exp(-||r^i - r^j||² / (2 σ²)) for every node j, winner i."""
    squared = np.sum((positions - positions[winner_index]) ** 2, axis=1)
    return np.exp(-squared / (2.0 * sigma**2))


def update(weights, x, h, gamma):
    """Equation 7: w^j ← w^j - γ h^ij (w^j - x) for every node j (a new array)."""
    return weights - gamma * h[:, np.newaxis] * (weights - x)


def decay(value, final, eta):
    """Equation 8: v_{t+1} = v_t - (v_t - ṽ) / η (the same rule for σ and γ)."""
    return value - (value - final) / eta


def time_constant_for(n_steps, final_gap=0.01):
    """η such that after the last update only ``final_gap`` of the way is left.

    Equation 8 gives v_t - ṽ = (v_0 - ṽ)(1 - 1/η)^t. The value used at the last
    update, t = n_steps - 1, should be ṽ + final_gap (v_0 - ṽ):
    (1 - 1/η)^(n_steps - 1) = final_gap, so η = 1 / (1 - final_gap^(1/(n_steps - 1))).
    With fewer than 2 steps there is nothing to decay: η = 1.
    """
    if n_steps < 2:
        return 1.0
    return 1.0 / (1.0 - final_gap ** (1.0 / (n_steps - 1)))


def train_online(
    scaled, weights, shape, epochs, sigma, sigma_final, gamma, gamma_final, eta=None, rng=None
):
    """Train with equations 5-8; returns (weights, σ, γ) after the last update.

    ``scaled`` ``(n, d)`` and ``weights`` ``(n_nodes, d)`` are in scaled units.
    Each epoch presents every sample once: in the data's order, or, when ``rng``
    (a numpy Generator) is given, in the order ``rng.permutation(n)`` drawn anew
    each epoch. For each sample x: the winner i (eq. 5), h^ij with the current
    σ (eq. 6), the update with the current γ (eq. 7), then σ and γ decay (eq. 8).
    ``eta`` None means time_constant_for(epochs * n).
    """
    scaled = np.asarray(scaled, dtype=float)
    w = np.array(weights, dtype=float)
    positions = lattice_positions(shape)
    if eta is None:
        eta = time_constant_for(epochs * len(scaled))
    for _ in range(epochs):
        order = np.arange(len(scaled)) if rng is None else rng.permutation(len(scaled))
        for k in order:
            x = scaled[k]
            h = neighbourhood(positions, winner(w, x), sigma)
            w = update(w, x, h, gamma)
            sigma = decay(sigma, sigma_final, eta)
            gamma = decay(gamma, gamma_final, eta)
    return w, sigma, gamma
