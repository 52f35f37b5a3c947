"""The read-out's thin-plate smoothing over the lattice: the energy, the solve, λ by cross-validation."""

import numpy as np
import pytest

from pdmap import SOM
from pdmap.som import smoothing


def lattice_points(shape):
    axes = np.meshgrid(*[np.arange(s, dtype=float) for s in shape], indexing="ij")
    return np.stack(axes, axis=-1).reshape(-1, len(shape))


@pytest.mark.parametrize("shape", [(7,), (6, 5), (4, 3, 3)])
def test_thin_plate_energy_is_zero_for_affine_maps(shape):
    energy = smoothing.thin_plate_energy(shape)
    u = lattice_points(shape)
    affine = u @ np.arange(1.0, len(shape) + 1) + 3.0
    assert affine @ energy @ affine == pytest.approx(0.0, abs=1e-9)


def test_thin_plate_energy_by_hand():
    # 1-D, f = u² on 5 nodes: second differences 2 at the 3 inner nodes, energy 3 · 2² = 12
    u = np.arange(5.0)
    assert (u**2) @ smoothing.thin_plate_energy((5,)) @ (u**2) == pytest.approx(12.0)
    # 2-D, f = u·v on 3x3: no second differences along an axis, mixed difference 1 in each
    # of the 4 cells, counted twice: energy 2 · 4 · 1² = 8
    uv = np.prod(lattice_points((3, 3)), axis=1)
    assert uv @ smoothing.thin_plate_energy((3, 3)) @ uv == pytest.approx(8.0)


def test_smooth_fills_an_unvisited_node_by_thin_plate_interpolation():
    """Nodes 0, 1, 3, 4 of a 1-D lattice won samples lying on a line; node 2 won none and
    sits off the line: the smoothed map puts it back on the line, and keeps the others."""
    weights = np.array([[0.0], [1.0], [5.0], [3.0], [4.0]])
    hits = np.array([3.0, 3.0, 0.0, 3.0, 3.0])
    smoothed = smoothing.smooth(weights, hits, (5,), smoothing=1.0)
    assert smoothed[:, 0] == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0], abs=1e-4)


def test_smooth_tends_to_the_affine_least_squares_fit_and_to_the_weights():
    rng = np.random.default_rng(0)
    shape = (6, 5)
    u = lattice_points(shape)
    weights = np.column_stack([u @ [0.3, -0.2] + 0.1 * rng.standard_normal(len(u)), u[:, 0] ** 2])
    hits = rng.integers(0, 4, len(u)).astype(float)
    stiff = smoothing.smooth(weights, hits, shape, smoothing=1e9)
    design = np.column_stack([np.ones(len(u)), u]) * np.sqrt(hits)[:, None]
    coef = np.linalg.lstsq(design, weights * np.sqrt(hits)[:, None], rcond=None)[0]
    assert stiff == pytest.approx(np.column_stack([np.ones(len(u)), u]) @ coef, rel=1e-5, abs=1e-5)
    loose = smoothing.smooth(weights, np.full(len(u), 2.0), shape, smoothing=1e-9)
    assert loose == pytest.approx(weights, abs=1e-7)


def ramps_and_gaps(noise, seed=0):
    """Samples along the edges and diagonals of the unit square (the babbling's pattern) of a
    curved surface, noisy on the outputs; targets fill the square between the ramps."""
    t = np.linspace(0, 1, 120)
    lines = [(t, 0 * t), (1 + 0 * t, t), (t[::-1], 1 + 0 * t), (0 * t, t[::-1]), (t, t), (t, 1 - t)]
    x = np.vstack([np.column_stack(line) for line in lines])
    rng = np.random.default_rng(seed)

    def surface(x):
        return np.column_stack([np.sin(2.0 * x[:, 0]) + x[:, 1] ** 2, x[:, 0] * x[:, 1]])

    X = np.column_stack([x, surface(x) + noise * rng.standard_normal((len(x), 2))])
    targets = rng.uniform(0.05, 0.95, (200, 2))
    return X, targets, surface(targets)


def forward_error(som, targets, truth):
    query = np.column_stack([targets, np.full((len(targets), 2), np.nan)])
    return np.sqrt(np.mean((som.complete(query, on_outside="ignore")[:, 2:] - truth) ** 2))


def test_smoothing_reads_a_curved_map_better_between_the_ramps():
    X, targets, truth = ramps_and_gaps(noise=0.02)
    smoothed = SOM(30, 30, seed=0).fit(X, epochs=30)
    raw = SOM(30, 30, seed=0, smoothing=None).fit(X, epochs=30)
    assert np.array_equal(smoothed.weights_, raw.weights_)  # training is the same
    assert smoothed.smoothing_ > 0
    assert raw.smoothing_ == 0
    assert forward_error(smoothed, targets, truth) < 0.6 * forward_error(raw, targets, truth)


def test_cross_validation_smooths_noisy_data_more():
    chosen = []
    for noise in (0.0, 0.1):
        X, _, _ = ramps_and_gaps(noise)
        som = SOM(30, 30, seed=0, smoothing=None).fit(X, epochs=30)
        level, errors = smoothing.choose_smoothing(
            som.weights_.reshape(-1, 4), som.to_scaled(X), (30, 30)
        )
        assert level == min(errors, key=errors.get)
        chosen.append(level)
    assert chosen[0] < chosen[1]


def test_a_choice_made_before_is_recalled_and_anything_it_reads_makes_a_new_one(monkeypatch):
    X, _, _ = ramps_and_gaps(0.05)
    som = SOM(12, 12, seed=0, smoothing=None).fit(X, epochs=10)
    weights, scaled = som.weights_.reshape(-1, 4), som.to_scaled(X)
    smoothing._CHOSEN.clear()
    level, errors = smoothing.choose_smoothing(weights, scaled, (12, 12))
    assert errors  # a search was made
    searches = []
    real = smoothing._cross_validate
    monkeypatch.setattr(smoothing, "_cross_validate", lambda *a: searches.append(a) or real(*a))
    expected = dict(errors)
    errors[level] = -1.0  # the caller's copy: the kept errors stay as they were
    assert smoothing.choose_smoothing(weights, scaled, (12, 12)) == (level, expected)
    assert searches == []
    shifted = scaled.copy()
    shifted[0, 2] += 1e-9
    for args, options in (
        ((weights, shifted, (12, 12)), {}),
        ((weights, scaled, (12, 12)), {"ridge": 1e-3}),
        ((weights, scaled, (12, 12)), {"n_folds": 4}),
        ((weights, scaled, (12, 12)), {"read_as": scaled + 1e-3}),
    ):
        smoothing.choose_smoothing(*args, **options)
    assert len(searches) == 4


def test_hits_count_every_sample_fitted_and_adapted_to():
    X, _, _ = ramps_and_gaps(0.01)
    som = SOM(8, 8, seed=0).fit(X, epochs=5)
    assert som.hits_.sum() == len(X)
    assert np.array_equal(som.hits_.reshape(8, 8), som.hits(X))
    som.partial_fit(X[:50], epochs=2)
    assert som.hits_.sum() == len(X) + 50


@pytest.mark.parametrize("bad", ["auto", -1.0, float("inf"), float("nan"), True, [1.0]])
def test_smoothing_parameter_refuses_what_is_not_a_level(bad):
    with pytest.raises((TypeError, ValueError), match="smoothing"):
        SOM(5, 5, smoothing=bad)


def test_a_fixed_smoothing_is_used_as_given_and_survives_saving(tmp_path):
    X, targets, _ = ramps_and_gaps(0.01)
    som = SOM(10, 10, seed=0, smoothing=30.0).fit(X, epochs=5)
    assert som.smoothing_ == 30.0
    again = SOM.load(som.save(tmp_path / "map"))
    assert again.smoothing_ == 30.0
    assert np.array_equal(again.hits_, som.hits_)
    query = np.column_stack([targets, np.full((len(targets), 2), np.nan)])
    assert np.array_equal(
        again.complete(query, on_outside="ignore"), som.complete(query, on_outside="ignore")
    )
