"""The controller: feedforward from the map, closed loop from vision, on both rigs."""

import json

import numpy as np
import pytest
from fake_devices import Board, RenderingCamera, phidget_api

from pdmap import PLANAR, SOM
from pdmap._repo import paths
from pdmap.acquisition.session import load_dataset
from pdmap.analysis import evaluation
from pdmap.control import STATUSES, MapController, ModelController
from pdmap.errors import UnitsWarning
from pdmap.hardware.rig import LabConfig, LabRig, SimulatedRig
from pdmap.hardware.valves import Channel
from pdmap.physics.dynamics import Dynamics
from pdmap.physics.robot import SimulatedSegment
from pdmap.vision import Calibration


@pytest.fixture(scope="module")
def shipped():
    X = load_dataset(paths.PROCESSED / "babbling_planar.csv").X
    rig = json.loads((paths.RAW / "babbling_planar" / "recording.json").read_text())["rig"]
    segment = SimulatedSegment.from_description(rig)
    return SOM(30, 30, seed=0).fit(X, epochs=40), segment, evaluation.training_span(X)[2:]


def test_the_true_model_reaches_a_target_in_one_step_without_rig_effects(shipped):
    """Hand case: no lag, hysteresis or creep, and no camera noise: the exact inverse's
    pressures hold the target, so feedforward alone is within the vision step's accuracy."""
    _, segment, span = shipped
    target = np.array(segment.planar_equilibrium(40.0, 20.0))
    with SimulatedRig(segment, Dynamics.off()) as rig:
        reach = ModelController(segment, rig, span, noise_seed=None, settle_s=0.5).reach(target)
    np.testing.assert_allclose(reach.steps[0].pressures_kpa, [40.0, 20.0], atol=1e-6)
    assert reach.status == "converged"
    assert reach.corrections == 0


def test_the_map_controller_converges_on_the_simulated_rig(shipped):
    som, segment, span = shipped
    targets = [
        segment.planar_equilibrium(a, b) for a, b in ((60.0, 10.0), (15.0, 70.0), (50.0, 50.0))
    ]
    with SimulatedRig(segment) as rig:  # valve lag, hysteresis, creep and camera noise on
        controller = MapController(som, rig, span)  # tolerance 0.5 % of each range, measured
        results = [controller.reach(np.array(t)) for t in targets]
    for r in results:
        final = evaluation.shape_error_pct(r.best.true, r.target, span)
        first = evaluation.shape_error_pct(r.steps[0].true, r.target, span)
        assert final <= 1.5, (r.status, final)
        assert final < first or first <= 1.0  # the closed loop does not make it worse
        assert r.corrections <= 5


def test_an_unreachable_target_ends_at_the_limit_with_its_status(shipped):
    som, segment, span = shipped
    with SimulatedRig(segment) as rig:
        r = MapController(som, rig, span, settle_s=2.0).reach(
            np.array([170.0, 0.0])
        )  # far beyond the braid
        assert r.status in ("unreachable", "iteration limit")
        assert r.status in STATUSES
        assert np.all(r.best.pressures_kpa <= rig.max_pressure_kpa)
        assert r.best.true[0] < 160.0


def test_the_same_controller_runs_unchanged_on_the_lab_rig_with_its_clamps(shipped):
    """The lab path with fakes: Phidget outputs drive a simulated segment that a fake
    camera films; every voltage passes the valve bank's clamp, and the valves vent."""
    som, segment, span = shipped
    board = Board()
    config = LabConfig(
        "VPPE-3-1-1/8-2-010-E1",
        tuple(Channel(527000, c) for c in range(3)),
        100.0,
        Calibration(base_px=(320.0, 60.0)),
    )
    target = np.array(segment.planar_equilibrium(50.0, 20.0))
    with LabRig(
        config, valve_api=phidget_api(board), camera=RenderingCamera(board, segment)
    ) as rig:
        rig._valves.vent_settle_s = 0.0
        r = MapController(som, rig, span, settle_s=0.01, frames_per_step=1, noise_seed=None).reach(
            target
        )
    assert r.status == "converged", r.status
    assert r.steps[-1].true is None  # the lab rig has no truth: only what vision measured
    volts = [args[0] for _, _, method, args in board.calls if method == "setVoltage"]
    assert max(volts) <= 10.0 * 100.0 / 200.0 + 1e-9  # clamped to the robot's 100 kPa
    assert all(ch.voltage == 0.0 for ch in board.channels[:3])


def test_bad_controller_settings_fail_clearly(shipped):
    som, segment, span = shipped
    with SimulatedRig(segment) as rig:
        with pytest.raises(ValueError, match="span"):
            MapController(som, rig, [1.0])
        with pytest.raises(ValueError, match="gain"):
            MapController(som, rig, span, gain=1.5)
        with pytest.raises(ValueError, match="target"):
            MapController(som, rig, span).reach([130.0, np.nan])


def test_a_span_given_as_kappa_lambda_or_in_other_units_is_refused():
    rng = np.random.default_rng(0)
    X = PLANAR.vector(
        rng.uniform(0, 100, (120, 3)),
        np.column_stack([rng.uniform(120, 140, 120), rng.uniform(-0.005, 0.005, 120)]),
    )
    som = SOM(5, 5, seed=0).fit(X, epochs=2)
    span = evaluation.training_span(X)[evaluation.Q]
    with SimulatedRig() as rig:
        MapController(som, rig, span)  # the map's own ranges are accepted
        with pytest.raises(ValueError, match="swapped, or in other units"):
            MapController(som, rig, span[::-1])
        with pytest.raises(ValueError, match="swapped, or in other units"):
            MapController(som, rig, [span[0], 1e3 * span[1]])  # κ range in 1/m
        controller = MapController(som, rig, span)
        with pytest.raises(ValueError, match=r"target kappa_per_mm = 4 lies .* other units\?"):
            controller.reach([130.0, 4.0])  # κ = 4 1/m given as 4 1/mm


def test_new_samples_in_other_units_warn():
    rng = np.random.default_rng(0)
    X = PLANAR.vector(
        rng.uniform(0, 100, (120, 3)),
        np.column_stack([rng.uniform(120, 140, 120), rng.uniform(-0.005, 0.005, 120)]),
    )
    in_per_m = X * [1, 1, 1, 1000]
    named = SOM(5, 5, seed=0).fit(X, epochs=2, feature_names=list(PLANAR.names))
    with pytest.warns(UnitsWarning, match=r"kappa_per_mm (reaches .* curvature in 1/m|lies)"):
        named.partial_fit(in_per_m, epochs=1)
    unnamed = SOM(5, 5, seed=0).fit(X, epochs=2)
    with pytest.warns(UnitsWarning, match="column 3 lies .* training ranges from what the map"):
        unnamed.partial_fit(in_per_m, epochs=1)


def test_memory_controller_lands_its_feedforward_closer_on_a_hysteretic_robot():
    """The play map's feedforward, from the pressures the controller applied, against the
    static map's, on the hysteretic robot: a few targets one after the other."""
    from pdmap.analysis import memory_evaluation as me
    from pdmap.analysis.memory import MemoryMap
    from pdmap.analysis.play_map import PlayMap
    from pdmap.analysis.robots import held_out_targets
    from pdmap.control import MemoryController

    robot = me.hysteretic_robot()
    _, X, series = me.babbling_runs(robot, 2, seed=0)
    span = evaluation.training_span(X)[evaluation.Q]
    play_map = PlayMap().fit(X, series)
    static = SOM(60, 60, seed=0).fit(X)
    _, targets = held_out_targets(robot.segment, 10, 110.0, seed=5)
    first = {}
    for name, make in (
        ("static", lambda rig: MapController(static, rig, span, settle_s=1.0, max_corrections=0)),
        (
            "memory",
            lambda rig: MemoryController(play_map, rig, span, settle_s=1.0, max_corrections=0),
        ),
    ):
        with SimulatedRig(robot.segment, robot.dynamics) as rig:
            controller = make(rig)
            first[name] = [
                evaluation.shape_error_pct(controller.reach(q).steps[0].true, q, span)
                for q in targets
            ]
    assert np.median(first["memory"]) < 0.7 * np.median(first["static"])
    with SimulatedRig(robot.segment, robot.dynamics) as rig:
        with pytest.raises(ValueError, match=r"past_kpa row 1 .* 0 \.\. 120 kPa"):
            MemoryController(play_map, rig, span, past_kpa=[[0.0, 0.0], [50000.0, 0.0]])
        with pytest.raises(TypeError, match="needs a fitted PlayMap"):
            MemoryController(MemoryMap(shape=(5, 5)).fit(X, series), rig, span)
