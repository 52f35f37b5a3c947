"""Week 2 assignment: the paper's online SOM rule (section 2.2, equations 5-8, notebook 03).

Implement every function below with NumPy only (do not import pdmap), then check your
work from the repository root:

    .venv/bin/python course/check.py week2 course/assignments/week2_som_training.py

Your ``train_online`` must give the same weights as ``pdmap.SOM(...).fit(X, epochs=...)``
to 1e-12. The conventions that make that possible (they are also pdmap's):

* the map works in scaled units: each column of the data mapped to [0, 1] by its
  training range (a constant column is divided by 1, not by 0);
* node j sits at the integer lattice position r^j; nodes are numbered row by row
  (node 4 of a 2x3 lattice is at (1, 1));
* weights are an ``(n_nodes, d)`` array, one row per node;
* σ and γ decay once per presented sample (one "update"), after that sample's update.
"""

import numpy as np  # noqa: F401 (yours to use)


def scale_columns(X):
    """Column scaling to [0, 1]: offset = min_k x^k, scale = max_k x^k - min_k x^k per column.

    A column whose range is 0 gets scale 1. Return the tuple (scaled, offset, scale),
    scaled = (X - offset) / scale.
    """
    raise NotImplementedError


def lattice_positions(shape):
    """r^j of every node of a lattice of ``shape`` (any number of axes), row by row.

    Return an integer array ``(n_nodes, len(shape))``; for shape (2, 3) the rows are
    (0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2).
    """
    raise NotImplementedError


def winner(weights, x):
    """Equation 5: the best-matching unit i = argmin_j ||w^j - x||, as an int.

    On a tie (two nodes exactly as near) return the lowest index j.
    """
    raise NotImplementedError


def neighbourhood(positions, winner_index, sigma):
    """Equation 6: h^ij = exp(-||r^i - r^j||² / (2 σ²)) for every node j, winner i.

    ``positions`` is the ``(n_nodes, n_axes)`` array of :func:`lattice_positions`; return
    ``(n_nodes,)``. The distance is measured on the lattice, not between weights.
    """
    raise NotImplementedError


def update(weights, x, h, gamma):
    """Equation 7: w^j ← w^j - γ h^ij (w^j - x) for every node j.

    ``weights`` ``(n_nodes, d)``, ``x`` ``(d,)``, ``h`` ``(n_nodes,)``; return the new weights.
    """
    raise NotImplementedError


def decay(value, final, eta):
    """Equation 8: v_{t+1} = v_t - (v_t - ṽ) / η, the same rule for σ (ṽ = σ̃) and γ (ṽ = γ̃)."""
    raise NotImplementedError


def time_constant_for(n_steps, final_gap=0.01):
    """η such that, at the last of ``n_steps`` updates, only ``final_gap`` of the way is left.

    Equation 8 gives v_t - ṽ = (v_0 - ṽ)(1 - 1/η)^t. The value used at the last update,
    t = n_steps - 1, must be ṽ + final_gap (v_0 - ṽ). Solve for η. With fewer than 2
    steps return η = 1.
    """
    raise NotImplementedError


def train_online(
    scaled, weights, shape, epochs, sigma, sigma_final, gamma, gamma_final, eta=None, rng=None
):
    """Train with equations 5-8; return the tuple (weights, σ, γ) after the last update.

    ``scaled`` ``(n, d)``: the samples; ``weights`` ``(n_nodes, d)``: the initial weights,
    both in scaled units; ``shape``: the lattice. Each of the ``epochs`` passes presents
    every sample once, in the data's order, or, when ``rng`` (a numpy Generator) is given,
    in the order ``rng.permutation(n)`` drawn anew at the start of each epoch. For each
    sample x^k:

    1. i = argmin_j ||w^j - x^k||                         (eq. 5)
    2. h^ij = exp(-||r^i - r^j||² / (2 σ_t²))             (eq. 6)
    3. w^j ← w^j - γ_t h^ij (w^j - x^k)                   (eq. 7)
    4. σ_{t+1} = σ_t - (σ_t - σ̃)/η, γ_{t+1} = γ_t - (γ_t - γ̃)/η   (eq. 8)

    ``eta`` None means time_constant_for(epochs * n): the schedule covers 99 % of its way
    over the whole run. Do not change the caller's ``weights`` array.
    """
    raise NotImplementedError
