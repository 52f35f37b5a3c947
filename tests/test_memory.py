"""Maps with memory: moves, the history a move makes, forward and inverse prediction, and their evaluation."""

import numpy as np
import pytest

import pdmap
from pdmap.acquisition import babbling
from pdmap.acquisition.history import with_history
from pdmap.analysis import memory_evaluation as me
from pdmap.analysis.memory import MemoryMap, Move
from pdmap.analysis.play_map import PlayMap
from pdmap.errors import UnitsWarning


def test_ramp_by_hand():
    # 0 -> (10, 4) at 5 kPa/s sampled at 2 Hz: the larger move (10 kPa) takes 2 s = 4 samples
    samples = babbling.ramp([0.0, 0.0], [10.0, 4.0], 2.0, 5.0, hold_s=1.0)
    np.testing.assert_allclose(samples[:, 0], [2.5, 5.0, 7.5, 10.0, 10.0, 10.0])
    np.testing.assert_allclose(samples[:, 1], [1.0, 2.0, 3.0, 4.0, 4.0, 4.0])
    assert len(babbling.ramp([3.0], [3.0], 4.0)) == 1  # no move: one sample at the end


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"start_kpa": [0.0, 1.0], "end_kpa": [1.0]}, "one shape"),
        ({"start_kpa": [0.0], "end_kpa": [np.nan]}, "finite"),
        ({"start_kpa": [0.0], "end_kpa": [1.0], "hold_s": -1.0}, "zero or more"),
        ({"start_kpa": [0.0], "end_kpa": [1.0], "sample_rate_hz": 0.0}, "positive"),
    ],
)
def test_ramp_refuses_bad_moves(kwargs, message):
    kwargs = {"sample_rate_hz": 4.0, **kwargs}
    with pytest.raises(ValueError, match=message):
        babbling.ramp(**kwargs)


def test_waypoint_babbling_is_slow_seeded_and_inside_the_box():
    times, p = babbling.waypoint_babbling(400, 4.0, 100.0, seed=3)
    assert p.shape == (400, 2)
    assert np.all(p >= 0)
    assert np.all(p <= 100)
    np.testing.assert_allclose(times[1] - times[0], 0.25)
    assert np.abs(np.diff(p, axis=0)).max() <= babbling.SLOW_RATE_KPA_PER_S / 4.0 + 1e-9
    np.testing.assert_array_equal(p, babbling.waypoint_babbling(400, 4.0, 100.0, seed=3)[1])
    assert not np.array_equal(p, babbling.waypoint_babbling(400, 4.0, 100.0, seed=4)[1])
    # every waypoint is reached from below and from above somewhere: both directions occur
    steps = np.diff(p[:, 0])
    assert (steps > 0).sum() > 50
    assert (steps < 0).sum() > 50


def test_move_history_equals_with_history_of_the_sequence_it_makes():
    """The history a Move assumes is exactly what with_history finds on past + the move."""
    move = Move(sample_rate_hz=4.0, rate_kpa_per_s=8.0, hold_s=1.0)
    lags = (1, 4, 9, 30)
    rng = np.random.default_rng(1)
    past = np.cumsum(rng.uniform(-2, 2, (3, 12, 2)), axis=1) + 50.0
    ends = np.array([[60.0, 40.0], [50.5, 51.0], [20.0, 90.0]])
    history = move.history(past, past[:, -1], ends, lags)
    for i in range(3):
        # the robot at rest on its first pressures before the past: lag 30 reaches there
        sequence = np.vstack(
            [
                np.repeat(past[i, :1], 40, 0),
                past[i],
                babbling.ramp(past[i, -1], ends[i], 4.0, 8.0, 1.0),
            ]
        )
        expected = with_history(sequence, lags, [0, 1])[-1, 2:]
        np.testing.assert_allclose(history[i], expected)


def _hysteretic_rows(n_runs: int, seed: int = 0):
    """A toy robot with memory: shape = (y1 + y2, y1 - y2) of a play of half-width 8 kPa per chamber."""
    from pdmap import prandtl_ishlinskii as pi

    rows, ids = [], []
    for run in range(n_runs):
        _, p = babbling.waypoint_babbling(500, seed=seed * 10 + run)
        y = np.column_stack([pi.play(p[:, c], [8.0], initial=[0.0])[:, 0] for c in range(2)])
        rows.append(
            np.column_stack([p, 100 + 0.2 * (y[:, 0] + y[:, 1]), 1e-4 * (y[:, 0] - y[:, 1])])
        )
        ids.append(np.full(500, run))
    return np.vstack(rows), np.concatenate(ids)


def test_memory_maps_tell_the_branches_apart_where_a_static_map_averages_them():
    from pdmap import SOM

    X, series = _hysteretic_rows(3)
    test, _ = _hysteretic_rows(1, seed=7)
    span = X.max(axis=0) - X.min(axis=0)
    query = test.copy()
    query[:, 2:] = np.nan
    static = SOM(30, 30, seed=0).fit(X).complete(query, on_outside="ignore")[:, 2:]
    errors = {"static": np.sqrt(np.mean(((static - test[:, 2:]) / span[2:]) ** 2))}
    for name, model in (("lags", MemoryMap(shape=(30, 30))), ("play", PlayMap(shape=(30, 30)))):
        forward = model.fit(X, series).forward(test[:, :2])
        errors[name] = np.sqrt(np.mean(((forward - test[:, 2:]) / span[2:]) ** 2))
    # branches 16 kPa apart on a 100 kPa range: a static map is off by about 4 % of the range
    assert errors["static"] > 0.03
    assert errors["play"] < 0.3 * errors["static"]
    assert errors["lags"] < errors["static"]


def test_inverse_with_memory_commands_the_branch_the_move_arrives_on():
    """Approached from below, a play of half-width 8 needs 8 kPa more than from above."""
    X, series = _hysteretic_rows(3)
    wanted_y = np.array([[50.0, 50.0], [50.0, 50.0]])
    shapes = np.column_stack(
        [100 + 0.2 * wanted_y.sum(1), 1e-4 * (wanted_y[:, 0] - wanted_y[:, 1])]
    )
    # robot 0 comes from below (held at 20 kPa after a rise), robot 1 from above (at 90, after a rise)
    past = np.stack(
        [np.linspace([0.0, 0.0], [20.0, 20.0], 40), np.linspace([0.0, 0.0], [90.0, 90.0], 40)]
    )
    for model in (PlayMap(shape=(30, 30)).fit(X, series), MemoryMap(shape=(30, 30)).fit(X, series)):
        answer = model.inverse(shapes, past)
        below, above = answer.pressures_kpa
        # true commands: 58 from below, 42 from above (±8); a static map would say 50 for both
        assert below.mean() == pytest.approx(58.0, abs=3.5), type(model).__name__
        assert above.mean() == pytest.approx(42.0, abs=3.5), type(model).__name__
        assert answer.iterations.max() <= 30


def test_memory_maps_refuse_bad_input():
    X, series = _hysteretic_rows(1)
    model = MemoryMap(shape=(10, 10))
    with pytest.raises(RuntimeError, match="not fitted"):
        model.forward(X[:, :2])
    with pytest.raises(ValueError, match="at least 1"):
        MemoryMap(lags=(0,))
    with pytest.raises(TypeError, match="integer"):
        MemoryMap(lags=(1.5,))
    broken = X.copy()
    broken[7, 2] = np.nan
    with pytest.raises(ValueError, match="training row 7"):
        model.fit(broken, series)
    model.fit(X, series)
    with pytest.raises(ValueError, match=r"pressures must be \(n >= 1, 2\)"):
        model.forward(X[:, :3])
    with pytest.raises(ValueError, match="past_kpa"):
        model.inverse(X[:2, 2:], np.zeros((3, 2)))
    with pytest.raises(ValueError, match="shapes must be"):
        model.inverse(X[:2, :1], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="series has"):
        PlayMap(shape=(10, 10)).fit(X, series[:-1])
    with pytest.raises(ValueError, match=r"past_kpa must be each robot.s run so far"):
        PlayMap(shape=(10, 10)).fit(X, series).inverse(X[:2, 2:], np.zeros((2, 2)))


def test_approached_targets_start_where_they_say_and_hold_a_branch():
    robot = me.hysteretic_robot()
    move = Move()
    below = me.approach_targets(robot, "below", 4, move, seed=2)
    above = me.approach_targets(robot, "above", 4, move, seed=2)
    np.testing.assert_allclose(below.start_kpa, below.pressures_kpa - me.APPROACH_KPA)
    np.testing.assert_allclose(above.start_kpa, above.pressures_kpa + me.APPROACH_KPA)
    assert (below.start_kpa >= 0).all()
    assert (above.start_kpa <= robot.segment.params.max_pressure_kpa).all()
    # the robot's logged past ends at its start pressures (the valve has settled there)
    np.testing.assert_allclose(below.past_kpa[:, -1], below.start_kpa, atol=0.05)
    # reaching the targets' own pressures again gives back the targets' shapes
    np.testing.assert_allclose(me.reached_after(below, below.pressures_kpa, move), below.shapes)
    with pytest.raises(ValueError, match="approach must be one of"):
        me.approach_targets(robot, "sideways", 4, move)


def test_drift_alarms_with_memory_stay_off_on_the_unchanged_robot_and_flag_each_change():
    rows = me.drift_with_memory(me.hysteretic_robot(), n_runs=2, n_unchanged=2, n_samples=500)
    memory = [row for row in rows if row["map"] == "map with play memory"]
    unchanged = [row for row in memory if row["run"].startswith("unchanged")]
    changed = [row for row in memory if not row["run"].startswith("unchanged")]
    assert len(unchanged) == 2
    assert len(changed) == 3
    assert all(row["alarm_samples"] == 0 for row in unchanged)
    assert all(0 <= row["first_alarm"] < 250 for row in changed)


def test_a_lag_longer_than_every_run_is_refused_but_a_memory_map_takes_short_runs():
    X, series = _hysteretic_rows(2)
    with pytest.raises(ValueError, match="lag 600 is as long as the longest run"):
        with_history(X, [600], [0], series)
    model = MemoryMap(shape=(10, 10)).fit(X, series)
    assert model.forward(X[:3, :2]).shape == (3, 2)  # a run shorter than the lags


def test_on_the_hysteretic_robot_memory_reaches_targets_a_static_map_misses():
    robot = me.hysteretic_robot()
    methods = (me.METHODS[0], me.METHODS[1])  # static, play memory
    rows = me.evaluate(robot, methods, n_runs=2, n_samples=734, n_targets=12, seed=0)
    pooled = {row["method"]: row for row in rows if row["approach"] == "all"}
    static, memory = (pooled[m.name] for m in methods)
    assert memory["reached_rms"] < 0.5 * static["reached_rms"]
    assert memory["forward_rms"] < 0.5 * static["forward_rms"]


def test_a_target_in_other_units_is_flagged_outside_and_bad_pressures_are_named():
    X, series = _hysteretic_rows(2)
    past = np.zeros((2, 1, 2))
    good = X[[100, 300], 2:]
    wrong_units = good * [1.0, 1000.0]  # κ given in 1/m
    for model in (PlayMap(shape=(10, 10)).fit(X, series), MemoryMap(shape=(10, 10)).fit(X, series)):
        assert not model.inverse(good, past).outside.any()
        assert model.inverse(wrong_units, past).outside.all()
        broken = X[:20, :2].copy()
        broken[3, 1] = np.nan
        with pytest.raises(ValueError, match="pressures row 3 is not finite"):
            model.forward(broken)
        with pytest.raises(ValueError, match="target shape row 1 is not finite"):
            model.inverse(np.array([[130.0, 0.0], [np.nan, 0.0]]), past)
        with pytest.warns(UnitsWarning, match="far outside the training range"):
            model.forward(X[:20, :2] * 1000.0)  # Pa for kPa


def test_memory_maps_name_what_is_wrong_with_their_arguments():
    X, series = _hysteretic_rows(1)
    with pytest.raises(RuntimeError, match="PlayMap is not fitted"):
        PlayMap().forward(X[:5, :2])
    with pytest.raises(TypeError, match="lags must be a list"):
        MemoryMap(lags=4)
    with pytest.raises(ValueError, match="lags repeat"):
        MemoryMap(lags=(4, 4))
    with pytest.raises(TypeError, match="shape must be the lattice's sides"):
        PlayMap(shape=8)
    with pytest.raises(ValueError, match="lag 600 is as long as the longest training run"):
        MemoryMap(lags=(600,)).fit(X, series)
    with pytest.raises(ValueError, match="series has"):
        MemoryMap(shape=(5, 5)).fit(X, series[:-1])
    with pytest.warns(UnitsWarning, match="bar or Pa"):
        babbling.waypoint_babbling(50, max_pressure_kpa=1.2)
    with pytest.raises(ValueError, match="units"):
        babbling.ramp([0.0], [1e5], 4.0, 0.001)


def test_a_hold_of_half_a_sample_rounds_up_in_the_ramp_and_in_the_history_it_makes():
    assert len(babbling.ramp([0.0], [8.0], 4.0, 8.0, hold_s=0.125)) == 4 + 1
    move = Move(sample_rate_hz=4.0, rate_kpa_per_s=8.0, hold_s=0.125)
    past = np.zeros((1, 1, 1))
    sequence = np.vstack([np.zeros((20, 1)), move.samples([0.0], [8.0])])
    np.testing.assert_allclose(
        move.history(past, np.zeros((1, 1)), np.array([[8.0]]), [1, 2, 3]),
        pdmap.with_history(sequence, [1, 2, 3], [0])[-1:, 1:],
    )


def test_every_map_of_notebook_09s_experiments_has_the_side_it_is_given(monkeypatch):
    """map_side reaches each pdmap map evaluate, the lag sweep and the drift check train
    (the static SOM, the play map's and the lag map's), and none of the baselines."""
    sides = []
    real_fit = pdmap.SOM.fit

    def recording_fit(self, *args, **kwargs):
        sides.append(self.lattice.shape)
        return real_fit(self, *args, **kwargs)

    monkeypatch.setattr(pdmap.SOM, "fit", recording_fit)
    robot = me.hysteretic_robot()
    me.evaluate(robot, n_runs=1, n_samples=200, n_targets=2, map_side=7)
    assert sides == [(7, 7)] * 3  # static, play and lag maps; the two polynomials train none
    clean, X, series = me.babbling_runs(robot, 2, 200, seed=0)
    sides.clear()
    me.lag_sweep(X[series == 0], series[series == 0], clean[series == 1], (2,), (1, 2), map_side=5)
    assert sides == [(5, 5)] * 2
    sides.clear()
    me.drift_with_memory(robot, n_runs=1, n_unchanged=1, n_samples=200, map_side=6)
    assert sides == [(6, 6)] * 2
