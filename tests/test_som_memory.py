"""The default read-out's memory (pdmap.som.memory): steady states from hysteretic babbling."""

from __future__ import annotations

import numpy as np
import pytest

from pdmap import SOM
from pdmap.acquisition.schema import PLANAR
from pdmap.analysis.robots import UnseenRobot, held_out_targets, measured, simulate_babbling
from pdmap.kept import Kept
from pdmap.physics.dynamics import Dynamics
from pdmap.physics.robot import SimulatedSegment
from pdmap.som import memory

NAMES = list(PLANAR.names)
SIDE = 20  # small maps: the effect is the same, the tests fast


def _babbling(dynamics: Dynamics, n: int = 500) -> tuple[UnseenRobot, np.ndarray]:
    robot = UnseenRobot("test", SimulatedSegment.with_fabrication_errors(3), dynamics)
    return robot, measured(robot, simulate_babbling(robot, n), seed=0)


@pytest.fixture(scope="module")
def hysteretic() -> tuple[UnseenRobot, np.ndarray]:
    return _babbling(Dynamics(hysteresis_half_width_kpa=4.0, creep_fraction=0.15))


def _pressure_rms_pct(som: SOM, robot: UnseenRobot) -> float:
    pressures, states = held_out_targets(robot.segment, 200, seed=1)
    query = np.column_stack([np.full((len(states), 2), np.nan), states])
    predicted = som.complete(query, on_outside="ignore")[:, :2]
    return float(np.sqrt(np.mean((predicted - pressures) ** 2)))  # % of the 100 kPa range


def test_the_memory_reads_hysteretic_babbling_out_as_steady_states(hysteretic) -> None:
    robot, X = hysteretic
    remembering = SOM(SIDE, SIDE, seed=0).fit(X, feature_names=NAMES)
    as_recorded = SOM(SIDE, SIDE, seed=0, memory=None).fit(X, feature_names=NAMES)
    assert remembering.compensation_ is not None
    assert not remembering.compensation_.is_identity
    with_memory, without = (
        _pressure_rms_pct(remembering, robot),
        _pressure_rms_pct(as_recorded, robot),
    )
    assert with_memory < 0.6 * without, (with_memory, without)
    # the plays found carry about the robot's play half-width of 4 kPa: mean threshold > 1 kPa
    model = remembering.compensation_.models[0]
    assert np.dot(model.thresholds, model.weights) > 1.0
    # training is the paper's, untouched: the weights, the hits and the nearest node
    np.testing.assert_array_equal(remembering.weights_, as_recorded.weights_)
    np.testing.assert_array_equal(remembering.hits_, as_recorded.hits_)
    query = np.column_stack([np.full((5, 2), np.nan), X[:5, 2:]])
    np.testing.assert_array_equal(
        remembering.complete(query, method="bmu"), as_recorded.complete(query, method="bmu")
    )


def test_a_robot_without_hysteresis_or_creep_loses_nothing() -> None:
    _, X = _babbling(Dynamics.off())
    remembering = SOM(SIDE, SIDE, seed=0).fit(X, feature_names=NAMES)
    as_recorded = SOM(SIDE, SIDE, seed=0, memory=None).fit(X, feature_names=NAMES)
    assert remembering.compensation_.is_identity
    assert remembering.readout_offsets_ is None
    query = np.column_stack([np.full((20, 2), np.nan), X[::25, 2:]])
    np.testing.assert_array_equal(
        remembering.complete(query, on_outside="ignore"),
        as_recorded.complete(query, on_outside="ignore"),
    )


def test_unnamed_columns_or_an_unsmoothed_read_out_have_no_memory(hysteretic) -> None:
    _, X = hysteretic
    assert SOM(SIDE, SIDE, seed=0).fit(X).compensation_ is None
    unsmoothed = SOM(SIDE, SIDE, seed=0, smoothing=None).fit(X, feature_names=NAMES)
    assert unsmoothed.compensation_ is None
    assert unsmoothed.readout_offsets_ is None


def test_node_offsets_are_the_mean_offset_of_the_samples_each_node_won() -> None:
    winners = np.array([0, 0, 2])
    offsets = np.array([[1.0, 0.0], [3.0, 0.0], [-1.0, 0.0]])
    np.testing.assert_allclose(
        memory.node_offsets(winners, offsets, 3), [[2.0, 0.0], [0.0, 0.0], [-1.0, 0.0]]
    )
    # merged with earlier samples: node 0 had 2 hits at mean 5 -> (2*5 + 1 + 3) / 4 = 3.5
    before = (np.array([2.0, 1.0, 0.0]), np.array([[5.0, 0.0], [7.0, 0.0], [0.0, 0.0]]))
    np.testing.assert_allclose(
        memory.node_offsets(winners, offsets, 3, before), [[3.5, 0.0], [7.0, 0.0], [-1.0, 0.0]]
    )


def test_a_saved_map_reads_out_with_its_memory(hysteretic, tmp_path) -> None:
    _, X = hysteretic
    som = SOM(SIDE, SIDE, seed=0).fit(X, feature_names=NAMES)
    loaded = SOM.load(som.save(tmp_path / "map"))
    assert loaded.compensation_ == som.compensation_
    np.testing.assert_array_equal(loaded.readout_offsets_, som.readout_offsets_)
    query = np.column_stack([np.full((10, 2), np.nan), X[::50, 2:]])
    np.testing.assert_array_equal(
        loaded.complete(query, on_outside="ignore"), som.complete(query, on_outside="ignore")
    )


def test_partial_fit_merges_the_new_run_into_the_memory(hysteretic) -> None:
    _, X = hysteretic
    som = SOM(SIDE, SIDE, seed=0).fit(X[:300], feature_names=NAMES)
    before = som.readout_offsets_.copy()
    som.partial_fit(X[300:], epochs=2)
    assert som.readout_offsets_.shape == before.shape
    assert np.isfinite(som.readout_offsets_).all()
    assert not np.array_equal(som.readout_offsets_, before)
    # the pressure columns carry the offsets, the shape columns none
    assert np.all(som.readout_offsets_[:, 2:] == 0)
    assert np.any(som.readout_offsets_[:, :2] != 0)


def test_bad_memory_options_are_refused_clearly(hysteretic) -> None:
    _, X = hysteretic
    with pytest.raises(ValueError, match="memory must be 'auto' or None"):
        SOM(4, 4, memory="yes")
    with pytest.raises(ValueError, match="series must hold one id per row"):
        SOM(4, 4).fit(X, epochs=1, feature_names=NAMES, series=np.zeros(3))
    with pytest.raises(ValueError, match="sample_interval_s"):
        SOM(4, 4).fit(X, epochs=1, feature_names=NAMES, sample_interval_s=0.0)
    with pytest.raises(ValueError, match="comes back after another"):
        SOM(4, 4).fit(X, epochs=1, feature_names=NAMES, series=np.arange(len(X)) % 2)
    state = SOM(SIDE, SIDE, seed=0).fit(X, feature_names=NAMES).state()
    with pytest.raises(ValueError, match="without the compensation_"):
        SOM.from_state(state | {"compensation_": None})
    with pytest.raises(ValueError, match="readout_offsets_ must be finite"):
        SOM.from_state(state | {"readout_offsets_": state["readout_offsets_"][:-1]})


def test_effective_pressures_close_the_hysteresis_loop(hysteretic) -> None:
    _, X = hysteretic
    som = SOM(SIDE, SIDE, seed=0).fit(X, feature_names=NAMES)
    U = som.effective(X)
    np.testing.assert_array_equal(U[:, 2:], X[:, 2:])

    def residual_rms(pressures: np.ndarray) -> float:  # shape from pressures, cubic fit
        p = pressures / 100.0
        design = np.column_stack(
            [p[:, 0] ** i * p[:, 1] ** j for i in range(4) for j in range(4 - i)]
        )
        shapes = (X[:, 2:] - X[:, 2:].mean(0)) / X[:, 2:].std(0)
        fit, *_ = np.linalg.lstsq(design, shapes, rcond=None)
        return float(np.sqrt(np.mean((design @ fit - shapes) ** 2)))

    assert residual_rms(U[:, :2]) < 0.7 * residual_rms(X[:, :2])
    as_recorded = SOM(SIDE, SIDE, seed=0, memory=None).fit(X, feature_names=NAMES)
    np.testing.assert_array_equal(as_recorded.effective(X), X)
    with pytest.raises(ValueError, match="expected 4 columns"):
        som.effective(X[:, :3])


def test_the_default_beats_a_tuned_polynomial_on_hysteretic_babbling(hysteretic) -> None:
    """What the memory is for (issue: the default must win): held-out steady states."""
    from pdmap.analysis.baselines import POLYNOMIAL, tuned

    robot, X = hysteretic
    pressures, states = held_out_targets(robot.segment, 200, seed=1)
    query = np.column_stack([np.full((len(states), 2), np.nan), states])
    polynomial = tuned(POLYNOMIAL)(X, 0)(query)[:, :2]
    polynomial_rms = float(np.sqrt(np.mean((polynomial - pressures) ** 2)))
    som = SOM(SIDE, SIDE, seed=0).fit(X, feature_names=NAMES)
    assert _pressure_rms_pct(som, robot) < 0.7 * polynomial_rms


def test_too_few_rows_for_a_hysteresis_model_fit_without_memory(hysteretic) -> None:
    _, X = hysteretic
    som = SOM(3, 3, seed=0).fit(X[:15], epochs=2, feature_names=NAMES)
    assert som.compensation_.is_identity
    assert som.readout_offsets_ is None


def test_a_memory_fitted_to_the_same_rows_again_is_the_kept_one(hysteretic, monkeypatch) -> None:
    _, X = hysteretic
    fitted = []
    real = memory._fit

    def counted(*args):
        fitted.append(args[2])
        return real(*args)

    monkeypatch.setattr(memory, "_FITTED", Kept(4))
    monkeypatch.setattr(memory, "_fit", counted)
    first, offsets = memory.fit(X, (0, 1))
    offsets[:] = 0.0  # a caller's change to its offsets is not the next caller's
    again, offsets_again = memory.fit(X.copy(), (0, 1))
    assert len(fitted) == 1
    assert again is first
    assert np.abs(offsets_again).max() > 0
    memory.fit(X, (0, 1), series=np.repeat([0, 1], [len(X) // 2, len(X) - len(X) // 2]))
    memory.fit(X, (0, 1), sample_interval_s=0.5)
    assert len(fitted) == 3  # two runs, or another interval: fitted anew
    # a map trained on the same rows takes the kept fit, not a new one
    assert SOM(8, 8, seed=0).fit(X, feature_names=list(PLANAR.names)).compensation_ is first
    assert len(fitted) == 3
