"""Control in 3-D: the controller on the spatial schema through 3-D vision, the ψ circle,
and its Rerun log; the planar controller's results unchanged."""

import json

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from pdmap import PLANAR, SOM, SPATIAL
from pdmap._repo import paths
from pdmap.acquisition import babbling
from pdmap.acquisition.session import load_dataset
from pdmap.analysis import evaluation, spatial, spatial_control
from pdmap.analysis.metrics import training_span
from pdmap.control import MapController, ModelController, step_jacobian
from pdmap.drawing.rerun_log import SpatialControlLog, depth_points
from pdmap.hardware import live
from pdmap.hardware.rig import SimulatedRig, SpatialSimulatedRig
from pdmap.physics.dynamics import Dynamics
from pdmap.physics.robot import SimulatedSegment
from pdmap.som.prediction import PREVIOUS_RIDGE
from pdmap.vision3d import tube_distances


@pytest.fixture(scope="module")
def spatial_map():
    """A small map of simulated babbling in three pressures (valve lag, hysteresis and
    creep on; the true shapes with vision-sized noise, not rendered: fast), with pdmap's
    default read-out (its memory included, as notebook 08's map: without it, two of the
    three targets below stop at "no progress" near 1 %), its segment and the training
    ranges of (λ, κx, κy)."""
    segment = SimulatedSegment.with_fabrication_errors(1)
    times, commands = babbling.spatial_babbling(800, 4.0, 100.0, 24.0, 0.5, seed=0)
    _, valve_kpa, truth = spatial.record(segment, times, commands, Dynamics())
    seen = truth + np.random.default_rng(0).normal(0.0, [0.1, 1e-5, 1e-5], truth.shape)
    X = SPATIAL.vector(valve_kpa, seen)
    som = SOM.for_data(X, seed=0).fit(X, progress=False, feature_names=list(SPATIAL.names))
    return som, segment, training_span(X)[spatial.Q]


def test_the_map_controller_reaches_shapes_in_3d_through_depth_vision(spatial_map):
    som, segment, span = spatial_map
    pressures = np.array([[60.0, 20.0, 40.0], [20.0, 70.0, 30.0], [45.0, 40.0, 80.0]])
    targets = segment.equilibrium(pressures)
    with SpatialSimulatedRig(segment) as rig:  # dynamics and camera noise on
        controller = MapController(som, rig, span)
        assert controller.schema is SPATIAL
        results = [controller.reach(t) for t in targets]
        jac = step_jacobian(som, spatial.forward_query(pressures[:1]), controller._p, controller._q)
    assert jac.shape == (1, 3, 3)  # ∂(λ, κx, κy)/∂(p1, p2, p3)
    finals = []
    for r in results:
        assert r.steps[0].pressures_kpa.shape == (3,)
        assert r.steps[0].measured.shape == r.steps[0].true.shape == (3,)
        final = evaluation.shape_error_pct(r.best.true, r.target, span)
        first = evaluation.shape_error_pct(r.steps[0].true, r.target, span)
        assert final <= 1.5, (r.status, final)
        assert final < 0.5 * first  # the closed loop at least halves the feedforward's error
        assert r.corrections <= 5
        finals.append(final)
    assert np.median(finals) <= 1.0  # the target, on the simulator's true shapes
    assert sum(r.status == "converged" for r in results) >= 2


def test_the_true_model_reaches_a_3d_target_in_one_step_without_rig_effects(spatial_map):
    """Hand case: no lag, hysteresis or creep and no camera noise: the exact inverse's
    pressures hold the target, so the feedforward alone is within vision's accuracy."""
    _, segment, span = spatial_map
    target = segment.equilibrium(np.array([30.0, 70.0, 10.0]))
    with SpatialSimulatedRig(segment, Dynamics.off()) as rig:
        controller = ModelController(segment, rig, span, noise_seed=None, settle_s=0.5)
        reach = controller.reach(target)
    assert controller.schema is SPATIAL
    np.testing.assert_allclose(reach.steps[0].pressures_kpa, [30.0, 70.0, 10.0], atol=1e-6)
    assert reach.status == "converged"
    assert reach.corrections == 0


def test_a_target_of_the_wrong_width_or_units_is_refused(spatial_map):
    som, segment, span = spatial_map
    good = segment.equilibrium(np.array([40.0, 40.0, 40.0]))
    with SpatialSimulatedRig(segment) as rig:
        controller = MapController(som, rig, span)
        with pytest.raises(ValueError, match=r"3 numbers .*shape \(2,\): a planar \(λ, κ\) target"):
            controller.reach(good[:2])
        with pytest.raises(ValueError, match="target must be finite"):
            controller.reach([good[0], np.nan, 0.0])
        with pytest.raises(ValueError, match=r"kappa_x_per_mm = 3 .* other units\?.* nor 1/m"):
            controller.reach([good[0], 3.0, 0.0])  # κx = 3 1/m given as 3 1/mm
        with pytest.raises(ValueError, match=r"kappa_y_per_mm = 1\.2 .*not κ and ψ"):
            controller.reach([good[0], 0.003, 1.2])  # (λ, κ, ψ) instead of (λ, κx, κy)
        with pytest.raises(ValueError, match=r"start_kpa must be 3 finite pressures"):
            controller.reach(good, start_kpa=[40.0, 40.0])
        with pytest.raises(ValueError, match=r"span must be the positive ranges of the spatial"):
            MapController(som, rig, span[:2])
        with pytest.raises(ValueError, match="swapped, or in other units"):
            MapController(som, rig, span * [1.0, 1e3, 1e3])  # κ ranges in 1/m
        with pytest.raises(TypeError, match="takes its schema from the map"):
            MapController(som, rig, span, schema=PLANAR)
    with (
        SimulatedRig(segment) as planar_rig,
        pytest.raises(ValueError, match="SpatialSimulatedRig"),
    ):
        MapController(som, planar_rig, span)  # a planar camera cannot measure κy


def test_maps_of_other_columns_are_refused_naming_them(spatial_map):
    som, segment, span = spatial_map
    X = som.codebook.reshape(-1, len(SPATIAL))
    unnamed = SOM(4, 4, seed=0, memory=None).fit(X, epochs=1, progress=False)
    names = [*SPATIAL.names[:4], "kappa_per_mm", "psi_rad"]
    with_psi = SOM(4, 4, seed=0, memory=None).fit(X, epochs=1, progress=False, feature_names=names)
    planar_X = load_dataset(paths.PROCESSED / "babbling_planar.csv").X
    planar = SOM(4, 4, seed=0, memory=None).fit(
        planar_X, epochs=1, feature_names=list(PLANAR.names)
    )
    with SpatialSimulatedRig(segment) as rig:
        with pytest.raises(ValueError, match=r"6 columns are not named: .*feature_names"):
            MapController(unnamed, rig, span)
        with pytest.raises(ValueError, match="ψ is circular"):
            MapController(with_psi, rig, span)
        with pytest.raises(ValueError, match="needs a rig whose camera measures"):
            MapController(planar, rig, evaluation.training_span(planar_X)[2:])


def test_the_planar_controller_gives_the_results_it_gave_before_3d():
    """The planar controller of commit 5662d41 (before 3-D control), run on this map (read
    out with the ridge of its time and without the memory, whose fit has changed since),
    rig and targets, gave these pressures; the present controller must give them too
    (rtol 1e-8)."""
    X = load_dataset(paths.PROCESSED / "babbling_planar.csv").X
    rig = json.loads((paths.RAW / "babbling_planar" / "recording.json").read_text())["rig"]
    segment = SimulatedSegment.from_description(rig)
    som = SOM(12, 12, seed=0, ridge=PREVIOUS_RIDGE, memory=None).fit(
        X, epochs=10, progress=False, feature_names=list(PLANAR.names)
    )
    span = evaluation.training_span(X)[2:]
    targets = [np.array(segment.planar_equilibrium(a, b)) for a, b in ((60.0, 10.0), (20.0, 60.0))]
    with SimulatedRig(segment) as rig:
        reaches = [MapController(som, rig, span, settle_s=2.0).reach(t) for t in targets]
        reaches.append(ModelController(segment, rig, span, settle_s=2.0).reach(targets[1]))
    before = [
        (
            "no progress",
            [
                [60.8245108064, 9.3264573052],
                [65.0210712484, 12.7749941229],
                [64.3620630724, 13.1383594331],
                [63.2825006471, 13.2110426392],
            ],
        ),
        ("converged", [[18.3060275427, 60.5479245389], [15.8401202167, 64.7297758086]]),
        (
            "converged",
            [
                [20.0, 60.0],
                [20.1999383651, 58.7853865377],
                [20.7478814297, 57.4022523556],
                [21.1328069214, 56.682328716],
            ],
        ),
    ]
    for r, (status, pressures) in zip(reaches, before, strict=True):
        assert r.status == status
        np.testing.assert_allclose([s.pressures_kpa for s in r.steps], pressures, rtol=1e-8)
    np.testing.assert_allclose(
        reaches[1].steps[-1].measured, [131.59962512058078, -0.0034096775779920412], rtol=1e-8
    )
    assert reaches[0].steps[0].true.shape == (2,)  # planar truth: (λ, κ)


def test_live_samples_of_a_spatial_rig_are_3d_and_babble_refuses_them():
    segment = SimulatedSegment()
    with SpatialSimulatedRig(segment, Dynamics.off()) as rig:
        taken = live.sample(rig, [0.0, 60.0, 0.0], 0.5, live.frame_measurer(rig, noise_seed=None))
        assert taken.found
        truth = taken.capture.truth
        true = [truth["lambda_mm"], truth["kappa_x_per_mm"], truth["kappa_y_per_mm"]]
        assert taken.q.shape == (3,)  # (λ, κx, κy) measured in 3-D, not (λ, |κ|)
        assert np.all(np.abs(taken.q - true) <= [1.0, 3e-4, 3e-4])
        with pytest.raises(TypeError, match=r"live.babble gives planar vectors"):
            live.babble(rig, [0.0, 1.0], [[0.0, 0.0, 0.0], [10.0, 10.0, 10.0]])


def test_a_psi_circle_and_the_length_that_holds_it():
    circle = spatial_control.psi_circle(128.0, 0.003, 8)
    np.testing.assert_allclose(circle[:, 0], 128.0)
    np.testing.assert_allclose(np.hypot(circle[:, 1], circle[:, 2]), 0.003)
    np.testing.assert_allclose(
        np.rad2deg(np.mod(np.arctan2(circle[:, 2], circle[:, 1]), 2 * np.pi)), np.arange(0, 360, 45)
    )
    segment = SimulatedSegment.with_fabrication_errors(1)
    length = spatial_control.circle_length(segment, 0.003, 100.0, margin_kpa=5.0)
    held = segment.pressures(spatial_control.psi_circle(length, 0.003, 72))
    assert held.min() == pytest.approx(5.0, abs=0.01)  # the least pressure round it: the margin
    assert held.max() < 95.0
    shorter = segment.pressures(spatial_control.psi_circle(length - 1.0, 0.003, 72))
    assert shorter.min() < 5.0  # a millimetre shorter, some chamber drops below the margin
    with pytest.raises(ValueError, match="take a smaller κ"):
        spatial_control.circle_length(segment, 0.006, 100.0)
    with pytest.raises(ValueError, match="curvature in 1/m"):
        spatial_control.psi_circle(128.0, 3.0, 8)
    with pytest.raises(ValueError, match="in cm or m"):
        spatial_control.psi_circle(0.128, 0.003, 8)
    with pytest.raises(ValueError, match=">= 0"):
        spatial_control.psi_circle(128.0, -0.003, 8)
    with pytest.raises(ValueError, match=">= 0"):
        spatial_control.psi_circle(128.0, np.nan, 8)
    with pytest.raises(ValueError, match="at least 3"):
        spatial_control.psi_circle(128.0, 0.003, 2)
    with pytest.raises(ValueError, match="exceeds the segment's maximum"):
        spatial_control.circle_length(segment, 0.003, 1000.0)  # in 0.1 kPa?


def test_a_psi_circle_is_tracked_and_logged_to_rerun(spatial_map, tmp_path):
    """Six waypoints round ψ at κ = 3 1/m, each from the previous one's pressures, logged:
    the file reads back with one row per iteration of every entity, the pressures and the
    BMU as the controller had them, and depth points on the true body's surface."""
    som, segment, span = spatial_map
    length = spatial_control.circle_length(segment, 0.003, 100.0)
    circle = spatial_control.psi_circle(length, 0.003, 6)
    path = tmp_path / "08_control.rrd"
    with SpatialSimulatedRig(segment) as rig:
        calibration = rig.calibration
        with SpatialControlLog(path, "08-control-test", som, calibration) as log:
            controller = MapController(som, rig, span, max_corrections=3)
            frames = []
            on_step_for = log.step_logger

            def keep(target):
                logged = on_step_for(target)

                def on_step(step, sample):
                    frames.append((sample.capture.frames, step.true))
                    logged(step, sample)

                return on_step

            tracked = spatial_control.track(controller, circle, on_step_for=keep)
    final = spatial_control.final_errors(tracked, span)
    errors = spatial_control.circle_errors(tracked)
    assert np.max(final) <= 1.5, final
    assert np.sqrt(np.mean(errors["psi_deg"] ** 2)) <= 3.0
    assert np.max(np.abs(errors["lambda_mm"])) <= 0.5
    # the log read back
    steps = [s for r in tracked for s in r.steps]
    rows, tables = {}, {}
    for chunk in RrdReader(str(path)).store().stream().to_chunks():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
        table = pa.Table.from_batches([chunk.to_record_batch()])
        tables.setdefault(chunk.entity_path, []).append(table)
    for entity in (
        "/camera/image",
        "/robot/depth",
        "/robot/target",
        "/robot/reached",
        "/lattice/bmu",
    ):
        assert rows[entity] == len(steps), entity
    assert rows["/lattice/nodes"] == 1  # static: every node at once
    nodes = pa.concat_tables(tables["/lattice/nodes"]).column("Points3D:positions").to_pylist()[0]
    assert len(nodes) == som.lattice.n_nodes
    logged = pa.concat_tables([t for t in tables["/pressure"] if "step" in t.column_names])
    logged = logged.sort_by("step").column("Scalars:scalars").to_pylist()
    np.testing.assert_allclose(logged, [s.pressures_kpa for s in steps])
    targets = pa.concat_tables(tables["/robot/target"]).column("target").to_pylist()
    assert sorted(set(targets)) == list(range(len(circle)))
    bmu = pa.concat_tables(tables["/lattice/bmu"]).sort_by("step")
    first = steps[0]
    row = SPATIAL.vector(first.pressures_kpa[None, :], first.measured[None, :])
    expected = som.lattice_position(som.bmu(row))[0]
    np.testing.assert_allclose(bmu.column("Points3D:positions").to_pylist()[0][0], expected)
    # depth points lie on the surface of the true body (radius 15 mm round its backbone)
    capture, true = frames[0]
    points, colours = depth_points(capture, calibration, max_points=2000)
    assert 200 < len(points) <= 2000
    assert colours.shape == (len(points), 3)
    _, distance = tube_distances(points, *true, calibration.body_radius_mm)
    body = distance < 10.0  # the marker's points lie beyond the tip, off the tube
    assert body.mean() > 0.8
    assert np.median(np.abs(distance[body])) < 2.0


def test_the_3d_log_and_the_tracking_refuse_bad_input(spatial_map, tmp_path):
    som, segment, span = spatial_map
    with SpatialSimulatedRig(segment) as rig:
        calibration = rig.calibration
        with SimulatedRig() as planar_rig, pytest.raises(TypeError, match="SpatialCalibration"):
            SpatialControlLog(tmp_path / "a.rrd", "x", som, planar_rig.calibration)
        planar_X = load_dataset(paths.PROCESSED / "babbling_planar.csv").X
        planar = SOM(4, 4, seed=0, memory=None).fit(
            planar_X, epochs=1, feature_names=list(PLANAR.names)
        )
        with pytest.raises(ValueError, match="must hold the spatial columns"):
            SpatialControlLog(tmp_path / "b.rrd", "x", planar, calibration)
        sample = live.sample(rig, [70.0, 0.0, 10.0], 0.5, live.frame_measurer(rig))
        good = sample.q
        with SpatialControlLog(tmp_path / "c.rrd", "x", som, calibration) as log:
            frames = sample.capture.frames
            with pytest.raises(ValueError, match=r"target must be 3 finite numbers"):
                log.log_step(frames, good[:2], good, [40, 40, 40], [0, 0, 0])
            with pytest.raises(ValueError, match=r"in 1/m\?"):
                log.log_step(frames, good * [1, 1e3, 1e3], good, [40, 40, 40], [0, 0, 0])
            with pytest.raises(ValueError, match=r"pressures_kpa must be 3 finite"):
                log.log_step(frames, good, good, [40, np.nan, 40], [0, 0, 0])
            log.log_step(frames, good, good, [40, 40, 40], [0, 0, 0])
        controller = MapController(som, rig, span)
        with pytest.raises(ValueError, match=r"targets must be \(n >= 1, 3\) rows"):
            spatial_control.track(controller, np.zeros((4, 2)))
        with pytest.raises(ValueError, match="row 1 is not finite"):
            spatial_control.track(controller, [good, [np.nan, 0.0, 0.0]])
    with pytest.raises(TypeError, match="non-empty sequence"):
        spatial_control.reach_row("map", [], span, 5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.rrd"]  # refused logs leave no file
