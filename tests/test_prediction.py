"""Partial-vector prediction: the metric, the local linear read-out, outside-the-map flags."""

import warnings
from dataclasses import replace

import numpy as np
import pytest

from pdmap import SOM
from pdmap.analysis import evaluation
from pdmap.som import OutsideMapWarning, local_linear
from pdmap.som.prediction import (
    PREVIOUS_RIDGE,
    RIDGE_AS_MANY_KNOWN,
    RIDGE_MORE_KNOWN,
    resolve_ridge,
)


def smooth_map(n=600, seed=0):
    """Samples of a known smooth, invertible map on [0, 1]²: y = (x0 + 0.3 x1², x1 + 0.2 sin 2x0)."""
    x = np.random.default_rng(seed).uniform(0, 1, (n, 2))
    return np.column_stack([x, truth(x)])


def truth(x):
    return np.column_stack([x[:, 0] + 0.3 * x[:, 1] ** 2, x[:, 1] + 0.2 * np.sin(2 * x[:, 0])])


def test_metric_is_percent_of_each_columns_range_by_hand():
    errors = evaluation.percent_of_range(
        [[1.0, 12.0], [3.0, 10.0]], [[0.0, 10.0], [2.0, 10.0]], np.array([4.0, 20.0])
    )
    np.testing.assert_allclose(errors, [[25.0, 10.0], [25.0, 0.0]])
    stats = evaluation.summarise(errors)
    np.testing.assert_allclose(stats["max"], [25.0, 10.0])
    np.testing.assert_allclose(stats["rms"], [25.0, np.sqrt(50.0)])
    with pytest.raises(ValueError, match="range must be positive"):
        evaluation.percent_of_range([[1.0]], [[1.0]], np.array([0.0]))
    with pytest.raises(ValueError, match="shapes differ"):
        evaluation.percent_of_range([[1.0, 2.0]], [[1.0]], np.array([1.0]))


def test_local_linear_is_exact_on_an_affine_codebook():
    grid = np.stack(np.meshgrid(np.linspace(0, 1, 15), np.linspace(0, 1, 15)), -1).reshape(-1, 2)
    codebook = np.column_stack([grid, 0.3 + 2 * grid[:, 0] - grid[:, 1]])
    query = np.array([[0.31, 0.77, np.nan], [0.5, np.nan, 0.3 + 1.0 - 0.2]])
    out = local_linear.local_linear(codebook, query, neighbours=12, ridge=1e-8)
    assert out[0, 2] == pytest.approx(0.3 + 0.62 - 0.77, abs=1e-6)
    assert out[1, 1] == pytest.approx(0.2, abs=1e-6)  # mixed pattern: x0 and y known, x1 unknown
    nearest = local_linear.nearest_node(codebook, query[:1])
    node = np.argmin(((grid - query[0, :2]) ** 2).sum(1))
    assert nearest[0, 2] == codebook[node, 2]


@pytest.mark.parametrize(("method", "tolerance"), [("local", 0.02), ("bmu", 0.05)])
def test_each_method_recovers_a_known_smooth_map(method, tolerance):
    X = smooth_map()
    som = SOM(20, 20, seed=1).fit(X, epochs=60)
    x = np.random.default_rng(5).uniform(0.1, 0.9, (200, 2))
    query = np.column_stack([x, np.full((200, 2), np.nan)])
    predicted = som.complete(query, method=method)[:, 2:]
    rms = np.sqrt(np.mean((predicted - truth(x)) ** 2, axis=0))
    assert np.all(rms < tolerance), rms


def test_local_linear_beats_the_nearest_node_on_the_inverse():
    X = smooth_map(800, seed=2)
    som = SOM(25, 25, seed=0).fit(X, epochs=60)
    x = np.random.default_rng(3).uniform(0.15, 0.85, (200, 2))
    query = np.column_stack([np.full((200, 2), np.nan), truth(x)])
    err = {
        m: np.abs(som.complete(query, method=m, on_outside="ignore")[:, :2] - x).mean()
        for m in ("local", "bmu")
    }
    assert err["local"] < 0.7 * err["bmu"], err


def test_mixed_known_columns_per_row_in_one_call():
    X = smooth_map()
    som = SOM(20, 20, seed=1).fit(X, epochs=60)
    x = np.array([[0.4, 0.6], [0.7, 0.2], [0.5, 0.5]])
    y = truth(x)
    rows = np.array(
        [
            [x[0, 0], x[0, 1], np.nan, np.nan],  # forward
            [np.nan, x[1, 1], y[1, 0], np.nan],  # x1 and y0 known
            [x[2, 0], x[2, 1], y[2, 0], y[2, 1]],  # complete: unchanged
        ]
    )
    out = som.complete(rows)
    np.testing.assert_allclose(out[0, 2:], y[0], atol=0.03)
    np.testing.assert_allclose(out[1, [0, 3]], [x[1, 0], y[1, 1]], atol=0.05)
    np.testing.assert_array_equal(out[2], rows[2])
    np.testing.assert_array_equal(out[~np.isnan(rows)], rows[~np.isnan(rows)])


def test_targets_far_from_the_map_are_flagged_and_training_samples_never_are():
    X = smooth_map()
    som = SOM(15, 15, seed=0).fit(X, epochs=40)
    train_query = X.copy()
    train_query[:, 2:] = np.nan
    assert not som.outside(train_query).any()
    far = np.array([[np.nan, np.nan, 5.0, 3.0], [np.nan, np.nan, 0.7, 0.75]])
    np.testing.assert_array_equal(som.outside(far), [True, False])
    with pytest.warns(OutsideMapWarning, match="rows 0"):
        som.complete(far)
    assert np.isnan(som.complete(far, on_outside="nan")[0, :2]).all()
    with pytest.raises(ValueError, match="outside what the map learned"):
        som.complete(far, on_outside="raise")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        som.complete(far, on_outside="ignore")


def test_outside_flags_survive_save_and_load(tmp_path):
    X = smooth_map()
    som = SOM(10, 10, seed=0).fit(X, epochs=20)
    far = np.array([[np.nan, np.nan, 5.0, 3.0]])
    again = SOM.load(som.save(tmp_path / "m"))
    np.testing.assert_array_equal(again.outside(far), som.outside(far))
    np.testing.assert_array_equal(
        again.complete(far, on_outside="ignore"), som.complete(far, on_outside="ignore")
    )


def test_bad_completion_arguments_fail_clearly():
    som = SOM(6, 6, seed=0).fit(smooth_map(100), epochs=5)
    query = np.array([[0.5, 0.5, np.nan, np.nan]])
    with pytest.raises(ValueError, match="available"):
        som.complete(query, method="nearest")
    with pytest.raises(ValueError, match="neighbours"):
        som.complete(query, neighbours=0)
    with pytest.raises(ValueError, match="on_outside"):
        som.complete(query, on_outside="maybe")
    with pytest.raises(ValueError, match="row 0 has no known value"):
        som.complete([[np.nan] * 4])


def test_vectorised_completion_of_many_queries_on_a_60x60_map():
    X = smooth_map(2000)
    som = SOM(60, 60, seed=0).fit(X, mode="batch", epochs=10)
    query = np.column_stack(
        [np.full((10_000, 2), np.nan), truth(np.random.default_rng(0).uniform(0, 1, (10_000, 2)))]
    )
    out = som.complete(query, on_outside="ignore")
    assert out.shape == (10_000, 4)
    assert np.isfinite(out).all()


def test_default_map_nearest_node_is_no_worse_than_minisom_at_its_defaults_held_out():
    """The paper's nearest node on pdmap's map against MiniSom's, both at their own defaults
    (MiniSom: σ = 1, learning rate 0.5, 20 passes): 60x60, a full babbling run, held-out
    targets. (Tuned by cross-validation, MiniSom does better: notebook 05's table.)"""
    robot = evaluation.unseen_robots()[0]
    X = evaluation.measured(robot, evaluation.simulate_babbling(robot), seed=0)
    pressures, states = evaluation.held_out_targets(robot.segment, 100, 100.0, seed=1)
    at_defaults = replace(
        evaluation.minisom_baseline(),
        grid=({"sigma": 1.0, "learning_rate": 0.5, "rows": 60, "epochs": 20},),
    )
    ours = evaluation.score(
        evaluation.predictor_for(evaluation.METHOD_NAMES[1]), X, pressures, states
    )
    theirs = evaluation.score(evaluation.tuned(at_defaults), X, pressures, states)
    assert ours.heldout_pressure["rms"].mean() <= theirs.heldout_pressure["rms"].mean()
    assert ours.heldout_pressure["max"].max() <= theirs.heldout_pressure["max"].max()


def test_aggregate_over_seeds_and_the_held_out_split_by_hand():
    rows = [
        {"method": "a", "seed": 0, "err": 1.0},
        {"method": "a", "seed": 1, "err": 3.0},
        {"method": "b", "seed": 0, "err": 5.0},
    ]
    table = evaluation.aggregate(rows, ("method",), ("err",))
    assert [r["method"] for r in table] == ["a", "b"]
    assert table[0]["err"] == 2.0
    assert table[0]["err_sd"] == 1.0  # population sd of 1 and 3
    assert table[0]["seeds"] == 2
    assert np.isnan(table[1]["err_sd"])  # one seed: no spread


def test_held_out_samples_are_whole_runs_or_one_contiguous_block():
    X = np.arange(400.0).reshape(100, 4)
    train, pressures, states = evaluation.split_held_out(X, 0.2, seed=0)
    held = np.column_stack([pressures, states])
    assert len(train) == 80
    assert len(held) == 20
    rows = (held[:, 0] / 4).astype(int)
    np.testing.assert_array_equal(rows, np.arange(rows[0], rows[0] + 20))  # one block
    assert {tuple(r) for r in held} | {tuple(r) for r in train} == {tuple(r) for r in X}
    runs = np.repeat(np.arange(10), 10)
    train, pressures, _ = evaluation.split_held_out(X, 0.2, seed=3, run_id=runs)
    held_runs = set(runs[(pressures[:, 0] / 4).astype(int)])
    assert len(pressures) == 10 * len(held_runs) >= 20  # whole runs, at least a fifth
    assert not held_runs & set(runs[(train[:, 0] / 4).astype(int)])
    with pytest.raises(ValueError, match="one run per row"):
        evaluation.split_held_out(X, 0.2, run_id=runs[:-1])
    with pytest.raises(ValueError, match="too few"):
        evaluation.split_held_out(X[:6], 0.2)


def test_auto_ridge_shrinks_no_slope_where_every_known_direction_is_spread():
    """A 3-D map of an almost affine robot (three pressures → three shape columns): with as
    many known columns as lattice dimensions, ``ridge="auto"`` (1e-3) leaves the local slopes
    whole, where pdmap's earlier 1e-2 shrank them and missed the pressures over twice as far."""
    rng = np.random.default_rng(0)
    p = rng.uniform(0.0, 1.0, (1500, 3))
    A = np.array([[1.0, 0.3, -0.2], [0.1, 0.8, 0.4], [-0.3, 0.2, 1.1]])
    som = SOM(shape=(8, 8, 8), seed=0).fit(
        np.column_stack([p, p @ A.T + 0.05 * np.sin(3 * p)]), progress=False
    )
    assert som.readout_neighbours() == 7**3
    truth = rng.uniform(0.1, 0.9, (200, 3))
    query = np.column_stack([np.full((200, 3), np.nan), truth @ A.T + 0.05 * np.sin(3 * truth)])
    rms = {
        r: np.sqrt(np.mean((som.complete(query, ridge=r, on_outside="ignore")[:, :3] - truth) ** 2))
        for r in ("auto", PREVIOUS_RIDGE)
    }
    assert rms["auto"] < 0.01  # 1 % of the pressure range
    assert rms["auto"] < 0.5 * rms[PREVIOUS_RIDGE]


def test_the_ridge_is_resolved_per_pattern_and_checked():
    assert resolve_ridge("auto", 2, 2) == RIDGE_AS_MANY_KNOWN == 1e-3
    assert resolve_ridge("auto", 3, 2) == RIDGE_MORE_KNOWN == 1e-2
    assert resolve_ridge("auto", 3, 3) == 1e-3
    assert resolve_ridge(0.5, 5, 2) == 0.5
    assert SOM(4, 4).readout_neighbours() == 49
    for bad, error in (
        ("AUTO", ValueError),
        (0.0, ValueError),
        (True, TypeError),
        (2e6, ValueError),
    ):
        with pytest.raises(error, match="ridge"):
            SOM(4, 4, ridge=bad)
