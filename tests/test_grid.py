"""Lattices of any dimension: positions, neighbours, the Gaussian of equation 6, and a 3-D map."""

import numpy as np
import pytest

from pdmap import SOM, SPATIAL
from pdmap.analysis.recalibration import dynamic_som_update
from pdmap.som.grid import Lattice
from pdmap.som.kernels import batch_epoch, online_epoch, online_epoch_nd


def test_positions_neighbours_and_adjacency_of_a_2x2x2_lattice():
    cube = Lattice((2, 2, 2))
    assert cube.n_nodes == 8
    np.testing.assert_array_equal(cube.position(5), [1, 0, 1])
    assert cube.neighbours(0) == [1, 2, 4]  # one step along each axis
    assert cube.neighbours(0, diagonal=True) == [1, 2, 3, 4, 5, 6, 7]
    assert cube.adjacent(0, 7)  # a corner's diagonal is one step on every axis
    assert not Lattice((1, 3)).adjacent(0, 2)
    with pytest.raises(ValueError, match="at least 2 nodes"):
        Lattice((1, 1, 1))
    with pytest.raises(ValueError, match="a sequence of sides"):
        Lattice(5)


def test_the_neighbourhood_is_the_product_of_one_gaussian_per_axis():
    lattice = Lattice((3, 4, 2))
    h = lattice.neighbourhood(winner=13, sigma=0.8).reshape(3, 4, 2)
    r = lattice.position(13)
    separable = np.einsum("i,j,k->ijk", *(lattice.gaussian(a, 0.8)[r[a]] for a in range(3)))
    np.testing.assert_allclose(h, separable, rtol=1e-15)


def test_one_online_update_by_hand_on_a_2x2x2_lattice():
    # one feature; node j at r^j has weight j / 7; the sample 1.0 is nearest node 7 at (1,1,1)
    weights_t = (np.arange(8.0) / 7)[None, :].copy()
    sigma, gamma = online_epoch_nd(
        weights_t, np.array([2, 2, 2]), np.array([[1.0]]), np.array([0]), 1.0, 0.5, 0.2, 0.1, 4.0
    )
    # h = exp(-d²/2) with d² the number of axes on which node j differs from (1,1,1)
    distance_sq = np.array([3, 2, 2, 1, 2, 1, 1, 0])
    w = np.arange(8.0) / 7
    expected = w - 0.5 * np.exp(-distance_sq / 2.0) * (w - 1.0)
    np.testing.assert_allclose(weights_t[0], expected, rtol=1e-14)
    assert (sigma, gamma) == pytest.approx((0.8, 0.4))


def test_the_n_dimensional_kernel_equals_the_2d_one_on_a_2d_lattice():
    rng = np.random.default_rng(0)
    data = rng.uniform(size=(50, 4))
    start = rng.uniform(size=(4, 6 * 7))
    a, b = start.copy(), start.copy()
    order = rng.permutation(50)
    out_a = online_epoch(a, 7, data, order, 2.0, 0.3, 0.3, 0.01, 40.0)
    out_b = online_epoch_nd(b, np.array([6, 7]), data, order, 2.0, 0.3, 0.3, 0.01, 40.0)
    assert np.array_equal(a, b)
    assert out_a == out_b


def test_batch_smoothing_on_a_3d_lattice_is_the_weighted_mean():
    rng = np.random.default_rng(2)
    data = rng.uniform(size=(30, 2))
    weights = rng.uniform(size=(2, 3, 2, 2))
    lattice = Lattice((2, 3, 2))
    out = batch_epoch(weights, data, sigma=0.7)
    winners = np.argmin(((data[:, None, :] - weights.reshape(-1, 2)[None]) ** 2).sum(-1), axis=1)
    for j in range(lattice.n_nodes):
        h = np.array([lattice.neighbourhood(i, 0.7)[j] for i in winners])
        np.testing.assert_allclose(out.reshape(-1, 2)[j], h @ data / h.sum(), rtol=1e-12)


def three_chamber_dataset(n=600, seed=0):
    """A smooth three-pressure -> (λ, κx, κy) relation (not the simulator)."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 100, (n, 3))
    angles = np.deg2rad([0.0, 120.0, 240.0])
    lam = 120 + 0.12 * p.sum(axis=1)
    kx = -8e-5 * (p * np.cos(angles)).sum(axis=1)
    ky = -8e-5 * (p * np.sin(angles)).sum(axis=1)
    return SPATIAL.vector(p, np.column_stack([lam, kx, ky]))


def test_a_three_chamber_map_on_a_3d_lattice_end_to_end(tmp_path):
    X = three_chamber_dataset()
    assert SPATIAL.check(X, "three chambers") == []  # the units are plausible
    som = SOM(shape=(6, 6, 6), seed=0).fit(X, epochs=20, feature_names=list(SPATIAL.names))
    assert som.weights_.shape == (6, 6, 6, 6)
    assert som.umatrix().shape == (6, 6, 6)
    assert som.hits(X).sum() == len(X)
    assert som.topographic_error(X) < 0.05
    # pressures for held-out shapes, by name
    held = three_chamber_dataset(50, seed=1)
    query = SPATIAL.query(**{n: SPATIAL.take(held, n) for n in SPATIAL.shape})
    predicted = SPATIAL.take(som.complete(query, on_outside="ignore"), SPATIAL.pressures)
    rms_pct = 100 * np.sqrt(np.mean((predicted - SPATIAL.take(held, SPATIAL.pressures)) ** 2)) / 100
    assert rms_pct < 3.0  # 1.4 % when written; an unordered lattice gives several times more
    back = SOM.load(som.save(tmp_path / "spatial"))
    assert back.lattice.shape == (6, 6, 6)
    assert back.feature_names == list(SPATIAL.names)
    np.testing.assert_array_equal(
        back.complete(query, on_outside="ignore"), som.complete(query, on_outside="ignore")
    )
    np.testing.assert_array_equal(back.umatrix(), som.umatrix())


def test_a_3d_map_trains_in_batch_mode_and_adapts_dynamically():
    X = three_chamber_dataset(300)
    som = SOM(shape=(4, 4, 4), seed=1).fit(X, mode="batch", epochs=10)
    before = som.quantization_error(X)
    moved = X + np.array([5.0, 0, 0, 2.0, 0, 0])
    dynamic_som_update(som, moved, epochs=2)
    assert som.quantization_error(moved) < before * 3
    assert np.isfinite(som.weights_).all()
