"""The NumPy reference of equations 5-8 (pdmap.som.reference) against SOM.fit's compiled kernels."""

import numpy as np
import pytest

from pdmap import SOM
from pdmap.som import reference, snapshots, time_constant_for
from pdmap.som.grid import Lattice
from pdmap.som.init import principal_plane


def _reference_fit(som: SOM, X: np.ndarray, epochs: int, shuffle: bool) -> tuple:
    """Weights (scaled units, flat), σ and γ that the reference computes for
    ``som.fit(X, epochs=epochs, shuffle=shuffle)`` from the PCA start."""
    lo, hi = X.min(axis=0), X.max(axis=0)
    scaled = (X - lo) / (hi - lo)
    lattice = som.lattice
    weights = principal_plane(lattice, scaled)  # SOM's default start
    orders = (
        reference.epoch_orders(len(X), epochs, som.seed)
        if shuffle
        else [np.arange(len(X))] * epochs
    )
    schedule = (
        som.initial_sigma(),
        som.gamma,
        som.sigma_final,
        som.gamma_final,
        time_constant_for(epochs * len(X)),
    )
    trained, sigma, gamma = reference.train_online(
        weights.reshape(-1, X.shape[1]), lattice.positions, scaled, orders, schedule
    )
    return trained, sigma, gamma


@pytest.mark.parametrize(("shape", "shuffle"), [((3, 1), False), ((5, 4), True), ((3, 3, 2), True)])
def test_the_reference_gives_the_weights_of_fit_to_1e_12(shape, shuffle):
    X = np.random.default_rng(3).random((40, 4)) * [100.0, 100.0, 30.0, 0.01]
    som = SOM(shape=shape, seed=2, smoothing=None)
    fitted = som.fit(X, epochs=6, shuffle=shuffle)
    weights, sigma, gamma = _reference_fit(som, X, 6, shuffle)
    np.testing.assert_allclose(weights, fitted.weights_.reshape(-1, 4), rtol=0, atol=1e-12)
    assert sigma == pytest.approx(fitted.sigma_, abs=1e-12)
    assert gamma == pytest.approx(fitted.gamma_, abs=1e-12)


def test_one_reference_update_by_hand_on_a_three_node_map():
    """Nodes at 0, 1, 2 on a line, weights 0, 0.5, 1 (d = 1), sample 0.9, σ = 1, γ = 0.5:
    node 2 wins (|1 - 0.9| is the least); h = exp(-(2 - j)²/2) = e^-2, e^-1/2, 1."""
    weights = np.array([[0.0], [0.5], [1.0]])
    positions = np.array([[0], [1], [2]])
    new, winner = reference.update(weights, positions, np.array([0.9]), 1.0, 0.5)
    h = np.exp([-2.0, -0.5, 0.0])
    assert winner == 2
    np.testing.assert_allclose(new[:, 0], [0.0, 0.5, 1.0] - 0.5 * h * np.array([-0.9, -0.4, 0.1]))
    assert reference.decay(1.0, 0.2, 4.0) == pytest.approx(0.8)


def test_a_wrong_neighbourhood_width_does_not_match_fit():
    """The comparison can fail: a reference run at twice the σ differs from fit by far more than 1e-12."""
    X = np.random.default_rng(4).random((30, 2))
    som = SOM(4, 4, seed=0, smoothing=None)
    fitted = som.fit(X, epochs=3, shuffle=False)
    lattice = Lattice((4, 4))
    scaled = (X - X.min(0)) / (X.max(0) - X.min(0))
    schedule = (2.0, som.gamma, som.sigma_final, som.gamma_final, time_constant_for(90))
    wrong, _, _ = reference.train_online(
        principal_plane(lattice, scaled).reshape(-1, 2),
        lattice.positions,
        scaled,
        [np.arange(30)] * 3,
        schedule,
    )
    assert np.abs(wrong - fitted.weights_.reshape(-1, 2)).max() > 1e-3


def test_snapshots_start_where_fit_starts_and_end_where_it_ends():
    X = np.random.default_rng(5).random((50, 3)) * [100.0, 100.0, 20.0]
    som = SOM(6, 5, seed=1, init="random", smoothing=None)
    taken = snapshots(som, X, [3, 0, 1])
    assert sorted(taken) == [0, 1, 3]
    # a random start is the seeded samples themselves
    start = taken[0].reshape(-1, 3)
    assert all(np.isclose(X, node).all(axis=1).any() for node in start)
    np.testing.assert_allclose(taken[3], som.fit(X, epochs=3).codebook, rtol=0, atol=1e-12)
    assert np.abs(taken[1] - taken[0]).max() > 1.0  # the first epoch moved the nodes
    np.testing.assert_allclose(som.initial_codebook(X), taken[0], rtol=0, atol=0)


def test_snapshots_refuse_epochs_that_cannot_be_taken():
    X = np.random.default_rng(6).random((20, 2))
    som = SOM(3, 3, smoothing=None)
    with pytest.raises(TypeError, match="epochs must be a list"):
        snapshots(som, X, 5)
    with pytest.raises(ValueError, match="epoch"):
        snapshots(som, X, [-1])
    with pytest.raises(TypeError, match="epoch"):
        snapshots(som, X, [1.5])
    with pytest.raises(ValueError, match="at least 2 samples"):
        som.initial_codebook(X[:1])
