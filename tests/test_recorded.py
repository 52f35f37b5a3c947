"""Notebooks 06 and 07 on a lab's recorded dataset (pdmap.analysis.recorded): the drift alarm over
recorded runs and the control-step checks on held-out runs, for data of any schema."""

import json

import foreign_robot
import numpy as np
import pytest

from pdmap import PLANAR, SOM
from pdmap.acquisition.datasets import Dataset, load_dataset
from pdmap.analysis import recorded
from pdmap.control import damped_step, step_jacobian


@pytest.fixture(scope="module")
def changed_arm(tmp_path_factory):
    """A two-chamber arm (tests/foreign_robot.py, a 2-D workspace a 2-D lattice covers)
    whose last three of twelve trials bend 30 % less for the same pressures."""
    folder = tmp_path_factory.mktemp("changed_arm")
    log = foreign_robot.write_log(folder / "log.csv", chambers=2, changed_from_trial=9)
    return load_dataset(foreign_robot.import_log(log, folder / "arm.csv", chambers=2))


def test_runs_are_split_in_recorded_order_into_training_validation_and_watched():
    runs = np.repeat([5, 2, 9, 0, 7], 20)  # run ids need not be in order: recorded order counts
    roles = recorded.chronological_roles(runs, 0.6, 0.2)
    assert list(recorded.run_order(runs)) == [5, 2, 9, 0, 7]
    by_run = {int(r): set(roles[runs == r]) for r in np.unique(runs)}
    assert by_run == {
        5: {"training"},
        2: {"training"},
        9: {"training"},
        0: {"validation"},
        7: {"watched"},
    }
    # a single run: contiguous blocks of the shares, in order
    single = recorded.chronological_roles(np.zeros(50, int), 0.6, 0.2)
    assert list(single) == ["training"] * 30 + ["validation"] * 10 + ["watched"] * 10
    # three runs, however unequal: one each at least
    assert set(recorded.chronological_roles(np.repeat([0, 1, 2], [100, 5, 5]))) == set(
        recorded.ROLES
    )
    with pytest.raises(ValueError, match="must leave rows to watch"):
        recorded.chronological_roles(runs, 0.8, 0.2)


def test_segments_cut_at_every_run_and_role_and_are_named():
    runs = np.repeat([0, 1], 50)
    pieces = recorded.segments(runs, recorded.chronological_roles(runs))
    assert [(p.label, p.role, len(p)) for p in pieces] == [
        ("run 0", "training", 50),
        ("run 1, rows 50-59", "training", 10),
        ("run 1, rows 60-79", "validation", 20),
        ("run 1, rows 80-99", "watched", 20),
    ]


def test_the_drift_alarm_flags_the_recorded_runs_of_a_changed_robot_and_no_other(changed_arm):
    """Twelve trials of a two-chamber arm, the last three bending 30 % less: a map of the
    first five, the threshold from the next four, and the alarm sounds in every changed
    trial and in no unchanged one."""
    from pdmap.analysis.drift import DriftDetector

    data = changed_arm
    roles = recorded.chronological_roles(data.run_id, 5 / 12, 4 / 12)
    training = data.X[roles == "training"]
    assert len(training) == 200
    som = SOM(12, 12, seed=0).fit(training, feature_names=list(data.schema.names))
    report = recorded.drift_over_runs(som, data.X, data.run_id, roles, window=8, margin=1.5)
    by_run = {r["segment"]: r for r in report.rows}
    assert [by_run[f"run {k}"]["role"] for k in range(12)] == (
        ["training"] * 5 + ["validation"] * 4 + ["watched"] * 3
    )
    assert all(by_run[f"run {k}"]["alarms"] == 0 for k in range(9)), report.rows
    assert all(by_run[f"run {k}"]["alarms"] > 10 for k in (9, 10, 11)), report.rows
    # at rest a stiffer arm looks the same: the alarm waits for the bends
    assert all(8 <= by_run[f"run {k}"]["first_alarm_after"] <= 20 for k in (9, 10, 11))
    assert [r["segment"] for r in report.watched] == ["run 9", "run 10", "run 11"]
    assert report.signal.shape == report.alarm.shape == (len(data.X),)
    assert report.alarm.sum() == sum(r["alarms"] for r in report.rows)
    # the threshold: the margin times the largest windowed signal of a validation run
    detector = DriftDetector(som, window=8, margin=1.5)
    largest = max(
        detector.calibrate(data.X[data.run_id == r])
        for r in np.unique(data.run_id[roles == "validation"])
    )
    assert report.threshold == pytest.approx(largest)


def test_validation_runs_shorter_than_the_window_are_refused_saying_what_to_change():
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (60, 3))
    runs = np.repeat([0, 1, 2], [40, 6, 14])
    roles = recorded.chronological_roles(runs, 0.6, 0.1)
    som = SOM(4, 4, seed=0).fit(X[roles == "training"])
    with pytest.raises(
        ValueError, match="holds 6 samples, fewer than window = 8: lower the window"
    ):
        recorded.drift_over_runs(som, X, runs, roles, window=8)


def test_the_map_s_control_steps_are_checked_against_held_out_runs(foreign_arm_dataset):
    """On the foreign arm (three chambers, a 2-D tip): trained on all but a fifth of its
    trials, the map's forward model predicts held-out tips within a few % of their range,
    its Jacobian predicts how a pressure change moves the tip far better than no step at
    all, and the controller's damped least-squares correction points the robot's own way."""
    data = load_dataset(foreign_arm_dataset)
    held, ranges = recorded.held_out_split(data, 0.2, seed=0)
    assert set(np.unique(data.run_id[held])).isdisjoint(data.run_id[~held])  # whole runs
    som = SOM(12, 12, seed=0).fit(data.X[~held], feature_names=list(data.schema.names))
    steps = recorded.control_steps(som, data.X[held], data.run_id[held], data.schema, ranges)
    rows = {(r["check"].split(":")[0], r["column"]): r for r in steps.rows}
    assert {c for _, c in rows} == set(data.schema.names)
    for column in ("tip_x_mm", "tip_y_mm"):
        assert rows["forward", column]["rms_pct"] < 5.0
        jacobian, none = rows["Jacobian step", column], rows["no step", column]
        assert jacobian["samples"] == none["samples"] > 50
        assert jacobian["median_pct"] < 0.4 * none["median_pct"], (jacobian, none)
    assert steps.direction["redundant"]  # three pressures, two shape coordinates
    assert steps.direction["share_pointing_the_right_way"] > 0.9
    assert steps.direction["median_cosine"] > 0.5
    assert (
        steps.measured_dq.shape
        == steps.jacobian_dq.shape
        == (rows["no step", "tip_x_mm"]["samples"], 2)
    )
    assert steps.feedforward_p.shape == steps.recorded_p.shape == (held.sum(), 3)


def test_a_control_step_never_joins_two_runs_and_small_steps_are_left_out():
    rng = np.random.default_rng(1)
    p = np.linspace(0, 100, 10)[:, None]
    X = np.column_stack([p, 130 + 0.1 * p + rng.normal(0, 0.01, p.shape)])
    schema = PLANAR.from_names(["p1_kpa", "lambda_mm"])
    som = SOM(3, 3, seed=0).fit(np.vstack([X, X + 0.01]), feature_names=list(schema.names))
    runs = np.repeat([0, 1], 5)
    steps = recorded.control_steps(som, X, runs, schema, np.ptp(X, axis=0), step_samples=4)
    assert steps.direction["steps"] == 2  # 0 -> 4 and 5 -> 9, never 1 -> 5 across the runs
    flat = X.copy()
    flat[:, 0] = 50.0  # no pressure change: no control step
    steps = recorded.control_steps(som, flat, runs, schema, np.ptp(X, axis=0), step_samples=1)
    assert steps.direction["steps"] == 0
    assert all(r["samples"] == 0 for r in steps.rows if r["check"].startswith(("Jacobian", "no")))


def test_a_map_of_other_columns_is_refused():
    X = np.random.default_rng(0).uniform(0, 1, (40, 4))
    som = SOM(3, 3, seed=0).fit(X)  # no feature names
    with pytest.raises(ValueError, match="trained on the schema's columns"):
        recorded.control_steps(som, X, np.zeros(40, int), PLANAR, np.ones(4))


def test_the_controller_s_step_is_the_general_one():
    """MapController's correction is damped_step on step_jacobian: the same numbers for any
    number of pressures and shape coordinates (here the planar map's two and two)."""
    rng = np.random.default_rng(2)
    X = PLANAR.vector(
        rng.uniform(0, 100, (200, 3)),
        np.column_stack([rng.uniform(120, 140, 200), rng.uniform(-0.005, 0.005, 200)]),
    )
    som = SOM(6, 6, seed=0).fit(X, epochs=3, feature_names=list(PLANAR.names))
    rows = PLANAR.query(p1_kpa=[30.0, 60.0], p23_kpa=[40.0, 10.0])
    jac = step_jacobian(som, rows, [0, 1], [2, 3])
    np.testing.assert_array_equal(jac, som.jacobian(rows))  # already in the map's order
    swapped = step_jacobian(som, rows, [1, 0], [3, 2])
    np.testing.assert_array_equal(swapped, som.jacobian(rows)[:, ::-1, ::-1])
    j, e = rng.normal(size=(2, 3)), rng.normal(size=2)
    np.testing.assert_allclose(
        damped_step(j, e, 0.1), np.linalg.solve(j.T @ j + 0.1 * np.eye(3), j.T @ e)
    )


def test_what_is_behind_a_dataset_and_the_planar_check(tmp_path, capsys):
    assert recorded.rig_behind(None) == {"kind": "dataset without a recording"}
    (tmp_path / "recording.json").write_text(json.dumps({"rig": {"kind": "lab"}}))
    assert recorded.rig_behind(tmp_path) == {"kind": "lab"}
    with pytest.raises(FileNotFoundError, match=r"nowhere.recording\.json: no recording"):
        recorded.rig_behind(tmp_path / "nowhere")
    (tmp_path / "recording.json").write_text("[]")
    with pytest.raises(ValueError, match=r"recording\.json: no rig description"):
        recorded.rig_behind(tmp_path)
    arm = Dataset(np.zeros((3, 2)), schema=PLANAR.from_names(["p1_kpa", "tip_mm"]))
    with pytest.raises(ValueError, match=r"arm\.csv: changing the robot needs the planar columns"):
        recorded.require_planar(arm, "arm.csv", "changing the robot")
    message = recorded.skip("closed-loop reaching", recorded.NEEDS_ROBOT)
    assert capsys.readouterr().out == message + "\n"
    assert message.startswith(
        "skipped on this dataset: closed-loop reaching: it needs a live robot"
    )
    assert "never scored against pdmap's simulated robot" in message


def test_the_figures_label_their_axes_from_the_dataset_s_schema(foreign_arm_dataset):
    """A lab's own columns read as what they are (tip_x_mm [mm]), and pdmap's curvature in
    1/m, its values scaled to match (pdmap.drawing.figures.axis_label)."""
    import matplotlib.pyplot as plt

    from pdmap.drawing import recorded_plots

    data = load_dataset(foreign_arm_dataset)
    roles = recorded.chronological_roles(data.run_id)
    som = recorded.fit_map(SOM(6, 6, seed=0), data, roles == "training")
    report = recorded.drift_over_runs(som, data.X, data.run_id, roles, window=8)
    fig = recorded_plots.drift_figure(report, data.X, data.schema)
    assert (fig.axes[1].get_xlabel(), fig.axes[1].get_ylabel()) == (
        "tip_x_mm [mm]",
        "tip_y_mm [mm]",
    )
    plt.close(fig)
    held, ranges = recorded.held_out_split(data)
    som = recorded.fit_map(SOM(6, 6, seed=0), data, ~held)
    steps = recorded.control_steps(som, data.X[held], data.run_id[held], data.schema, ranges)
    fig = recorded_plots.control_steps_figure(steps, data.schema, 4)
    labels = [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes]
    assert labels == [
        ("measured change, tip_x_mm [mm]", "J Δp, tip_x_mm [mm]"),
        ("measured change, tip_y_mm [mm]", "J Δp, tip_y_mm [mm]"),
        ("recorded pressure [kPa]", "the map's feedforward [kPa]"),
    ]
    assert [t.get_text() for t in fig.axes[-1].get_legend().get_texts()] == [
        "p1 [kPa]",
        "p2 [kPa]",
        "p3 [kPa]",
    ]
    plt.close(fig)
    # the planar columns: λ in mm, κ drawn in 1/m
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 100, (120, 2))
    X = np.column_stack([p, 120 + 0.2 * p.sum(axis=1), 1e-4 * (p[:, 0] - p[:, 1])])
    planar = Dataset(X, run_id=np.repeat(np.arange(4), 30))
    roles = recorded.chronological_roles(planar.run_id, 0.5, 0.25)
    som = recorded.fit_map(SOM(5, 5, seed=0), planar, roles == "training")
    report = recorded.drift_over_runs(som, X, planar.run_id, roles, window=5)
    fig = recorded_plots.drift_figure(report, X, PLANAR)
    ax = fig.axes[1]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("λ [mm]", "κ [1/m]")
    drawn = ax.collections[0].get_offsets()
    np.testing.assert_allclose(drawn[:, 1], 1e3 * X[:, 3])
    plt.close(fig)
