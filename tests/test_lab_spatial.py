"""The lab rig in 3-D: the ``[spatial]`` section of the lab configuration, a spatial LabRig,
and the spatial babbling recorded on it through fakes of the valves and the camera.

The camera is a :class:`pdmap.hardware.camera.LiveCamera` on a fake RealSense whose frames
are the simulated segment rendered in 3-D at the pressures the fake valve board holds, so
the recording is replayed and measured through :mod:`pdmap.vision3d` as a lab's would be.
"""

import copy
import json
import warnings

import numpy as np
import pytest
from fake_devices import Board, StreamingRealSense, phidget_api

from pdmap.acquisition import babbling, session
from pdmap.errors import UnitsWarning
from pdmap.hardware import render
from pdmap.hardware.camera import LiveCamera
from pdmap.hardware.lab_config import LabConfig, load_lab_config
from pdmap.hardware.rig import LabRig
from pdmap.hardware.valves import Channel
from pdmap.physics import kinematics
from pdmap.physics.robot import SimulatedSegment
from pdmap.vision import Calibration, Segmentation
from pdmap.vision3d import CameraPose, SpatialCalibration

#: The simulated 3-D camera (500 mm from the segment, 40° below it), at a small image size.
SCENE = render.SpatialScene(intrinsics=session.SPATIAL_BABBLING_INTRINSICS)
POSE = SCENE.pose
SEGMENT = SimulatedSegment()
MAX_KPA = 80.0  # the configuration's maximum; the babbling below asks 100 kPa
PLANAR = {
    "valves": {
        "part_number": "VPPE-3-1-1/8-2-010-E1",
        "outputs": [{"serial": 527000, "channel": c} for c in range(3)],
    },
    "robot": {"max_pressure_kpa": MAX_KPA},
    "camera": {"width": 424, "height": 240},
    "calibration": {"base_px": [184, 20]},
    "vision": {"marker_green_margin": 70},
}
SPATIAL = {
    **PLANAR,
    "spatial": {
        "rotation": [list(row) for row in POSE.rotation],
        "translation_mm": list(POSE.translation_mm),
        "body_radius_mm": SCENE.body_radius_mm,
        "marker_radius_mm": SCENE.marker_radius_mm,
    },
}
#: A short spatial babbling: fast ramps, no holds, a ring of 3 directions (30 samples, 1.5 s).
SCHEDULE = {
    "n_samples": 30,
    "sample_rate_hz": 20.0,
    "max_pressure_kpa": 100.0,
    "rate_kpa_per_s": 1e4,
    "hold_s": 0.0,
    "ring_points": 3,
    "seed": 1,
}


def write(tmp_path, content, name="lab.json"):
    path = tmp_path / name
    path.write_text(json.dumps(content) if isinstance(content, dict) else content)
    return path


def with_spatial(**changes):
    """SPATIAL with the ``[spatial]`` keys changed (None: the key removed)."""
    config = copy.deepcopy(SPATIAL)
    for key, value in changes.items():
        if value is None:
            del config["spatial"][key]
        else:
            config["spatial"][key] = value
    return config


# -- the [spatial] section --------------------------------------------------------------------
def test_a_spatial_section_gives_the_exact_pose_radii_workspace_and_colours_back(tmp_path):
    config = with_spatial(lambda_range_mm=[40, 300], max_abs_kappa_per_mm=0.02)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a plausible section loads without a warning
        loaded = load_lab_config(write(tmp_path, config))
    assert loaded.spatial == SpatialCalibration(
        POSE,
        body_radius_mm=15.0,
        marker_radius_mm=7.0,
        lambda_range_mm=(40.0, 300.0),
        max_abs_kappa_per_mm=0.02,
        segmentation=Segmentation(marker_green_margin=70),
    )
    assert loaded.spatial.pose.rotation == POSE.rotation  # bit for bit
    assert loaded.spatial.pose.translation_mm == POSE.translation_mm
    assert loaded.calibration.base_px == (184.0, 20.0)  # the planar one stays
    # the workspace has the vision's defaults when not given
    assert load_lab_config(write(tmp_path, SPATIAL)).spatial.lambda_range_mm == (30.0, 500.0)
    assert load_lab_config(write(tmp_path, PLANAR)).spatial is None


def test_a_rotation_typed_to_three_decimals_becomes_the_nearest_rotation(tmp_path):
    typed = np.round(np.asarray(POSE.rotation), 3)
    assert np.abs(typed.T @ typed - np.eye(3)).max() > 1e-4  # CameraPose itself refuses it
    with pytest.raises(ValueError, match="orthonormal"):
        CameraPose(typed, POSE.translation_mm)
    text = write(tmp_path, with_spatial(rotation=typed.tolist()))
    r = np.asarray(load_lab_config(text).spatial.pose.rotation)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(r, POSE.rotation, atol=1e-3)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)


def test_a_toml_spatial_section_loads_the_pose_it_writes(tmp_path):
    text = """
[valves]
part_number = "VPPE-3-1-1/8-2-010-E1"
outputs = [{serial = 527000, channel = 0}, {serial = 527000, channel = 1},
           {serial = 527000, channel = 2}]

[robot]
max_pressure_kpa = 80

[camera]
width = 424
height = 240

[calibration]
base_px = [184, 20]

[vision]
marker_green_margin = 70

[spatial]  # the simulated rig's camera: 500 mm away, 40 degrees below the segment
rotation = [[1, 0, 0], [0, -0.642788, 0.766044], [0, -0.766044, -0.642788]]
translation_mm = [0, -57.453, 548.209]
body_radius_mm = 15
marker_radius_mm = 7
"""
    toml = load_lab_config(write(tmp_path, text, "lab.toml"))
    np.testing.assert_allclose(toml.spatial.pose.rotation, POSE.rotation, atol=1e-6)
    np.testing.assert_allclose(toml.spatial.pose.translation_mm, POSE.translation_mm, atol=1e-3)
    assert toml.spatial.body_radius_mm == 15.0
    assert toml.spatial.marker_radius_mm == 7.0


def test_the_templates_commented_spatial_example_is_the_simulated_camera(tmp_path):
    from pdmap._repo import paths

    template = (paths.DATA / "templates" / "lab_config.toml").read_text()
    assert load_lab_config(paths.DATA / "templates" / "lab_config.toml").spatial is None
    example = template[template.index("# [spatial]") :].splitlines()
    keys = ("[spatial]", *SPATIAL["spatial"], "lambda_range_mm", "max_abs_kappa_per_mm")
    uncommented = [line[2:] for line in example if line[2:].startswith(keys)]
    assert len(uncommented) == 7
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loaded = load_lab_config(write(tmp_path, template + "\n".join(uncommented), "lab.toml"))
    np.testing.assert_allclose(loaded.spatial.pose.rotation, POSE.rotation, atol=1e-4)
    np.testing.assert_allclose(loaded.spatial.pose.translation_mm, POSE.translation_mm, atol=0.01)
    spatial = loaded.spatial
    assert (spatial.body_radius_mm, spatial.marker_radius_mm) == (15.0, 7.0)
    assert (spatial.lambda_range_mm, spatial.max_abs_kappa_per_mm) == ((30.0, 500.0), 0.05)


MIRRORED = [[-v for v in POSE.rotation[0]], *map(list, POSE.rotation[1:])]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}, r"spatial\.rotation: not a rotation"),
        ({"rotation": [[1, 0, 0], [0, 0.8, 0], [0, 0, 1]]}, r"differs from I by up to 0\.36"),
        ({"rotation": MIRRORED}, r"spatial\.rotation: det R = -1: a mirror image"),
        ({"rotation": [[1, 0, 0], [0, 1, 0]]}, r"spatial\.rotation: must be 3 rows of 3"),
        (
            {"rotation": [[1, 0, 0], [0, 1], [0, 0, 1]]},
            r"spatial\.rotation\[1\]: must be a list of 3",
        ),
        ({"rotation": None}, r"spatial\.rotation: missing"),
        ({"translation_mm": [0, 550]}, r"spatial\.translation_mm: must be a list of 3 numbers"),
        ({"translation_mm": "0, 0, 550"}, r"spatial\.translation_mm: must be a list of 3 numbers"),
        ({"translation_mm": [0, 0, "550"]}, r"spatial\.translation_mm\[2\]: must be a finite"),
        ({"translation_mm": None}, r"spatial\.translation_mm: missing"),
        ({"body_radius_mm": 0}, r"spatial\.body_radius_mm: must be positive, got 0"),
        ({"marker_radius_mm": -7}, r"spatial\.marker_radius_mm: must be positive, got -7"),
        ({"marker_radius_mm": None}, r"spatial\.marker_radius_mm: missing"),
        ({"lambda_range_mm": [300, 40]}, r"spatial\.lambda_range_mm: must be \(low, high\)"),
        ({"max_abs_kappa_per_mm": 0}, r"spatial\.max_abs_kappa_per_mm: must be positive"),
        ({"translation": [0, 0, 550]}, r"did you mean 'spatial\.translation_mm'"),
    ],
)
def test_bad_spatial_values_are_refused_naming_the_file_and_the_key(tmp_path, changes, message):
    with pytest.raises(ValueError, match=r"^.*lab\.json: .*" + message):
        load_lab_config(write(tmp_path, with_spatial(**changes)))


@pytest.mark.parametrize("n", [1, 2, 4])
def test_a_spatial_section_needs_three_outputs(tmp_path, n):
    config = copy.deepcopy(SPATIAL)
    config["valves"]["outputs"] = [{"serial": 527000, "channel": c} for c in range(n)]
    with pytest.raises(
        ValueError,
        match=r"lab\.json: spatial: 3-D babbling drives three "
        rf"independent chambers .* valves\.outputs has {n}",
    ):
        load_lab_config(write(tmp_path, config))
    del config["spatial"]
    assert load_lab_config(write(tmp_path, config)).n_chambers == n  # planar: any number


def test_a_configuration_built_in_code_gets_the_checks_of_the_section():
    args = {
        "valve_part_number": "VPPE-3-1-1/8-2-010-E1",
        "max_pressure_kpa": 80.0,
        "calibration": Calibration(base_px=(184.0, 20.0)),
    }
    four = tuple(Channel(527000, c) for c in range(4))
    with pytest.raises(ValueError, match="3-D babbling drives three independent chambers"):
        LabConfig(outputs=four, spatial=SCENE.calibration(), **args)
    with pytest.raises(TypeError, match="spatial must be a SpatialCalibration"):
        LabConfig(outputs=four[:3], spatial=POSE, **args)
    assert LabConfig(outputs=four[:3], spatial=SCENE.calibration(), **args).spatial.pose == POSE


@pytest.mark.parametrize(
    ("changes", "key", "why"),
    [
        ({"translation_mm": [0, -0.0575, 0.548]}, "translation_mm", "in metres"),
        ({"translation_mm": [0, 0, 6000]}, "translation_mm", "over 5 m"),
        ({"body_radius_mm": 0.015}, "body_radius_mm", "in metres"),
        ({"marker_radius_mm": 0.007}, "marker_radius_mm", "in metres"),
        ({"lambda_range_mm": [0.03, 0.5]}, "lambda_range_mm", "in metres"),
        ({"max_abs_kappa_per_mm": 50}, "max_abs_kappa_per_mm", "1/m"),
    ],
)
def test_implausible_spatial_values_load_with_a_units_warning_naming_the_key(
    tmp_path, changes, key, why
):
    with pytest.warns(UnitsWarning) as caught:
        loaded = load_lab_config(write(tmp_path, with_spatial(**changes)))
    assert len(caught) == 1
    message = str(caught[0].message)
    assert message.startswith(f"{tmp_path / 'lab.json'}: spatial.{key} = ")
    assert why in message
    given = changes[key]
    assert getattr(loaded.spatial.pose if key == "translation_mm" else loaded.spatial, key) == (
        tuple(given) if isinstance(given, list) else given
    )  # loaded as given: the warning asks, it does not convert


# -- the spatial lab rig --------------------------------------------------------------------
def rendering_camera(board, camera_file, fail_at=None):
    """A LiveCamera on a fake RealSense filming the simulated segment at the pressures the
    fake board's outputs hold (VPPE 2 bar: p = V / 10 V x 200 kPa), rendered in 3-D from
    SCENE; its ``fail_at``-th frame raises ``fail_at[1]`` instead."""
    grabbed = 0

    def images(_frame):
        nonlocal grabbed
        grabbed += 1
        if fail_at is not None and grabbed == fail_at[0]:
            raise fail_at[1]
        outputs = [ch for ch in board.channels if hasattr(ch, "enabled")]
        lam, kx, ky = SEGMENT.equilibrium(np.array([ch.voltage * 20.0 for ch in outputs]))
        backbone = kinematics.backbone(lam, np.hypot(kx, ky), np.arctan2(ky, kx), n_points=80)
        return render.render_spatial(SCENE, backbone)

    k = SCENE.intrinsics
    realsense = StreamingRealSense(images, k, fps=60.0)
    return LiveCamera(width=k.width, height=k.height, record_to=camera_file, api=realsense)


def rig_factory(board, fail_at=None):
    def build(config, camera_file):
        rig = LabRig(
            config,
            valve_api=phidget_api(board),
            camera=rendering_camera(board, camera_file, fail_at),
        )
        rig._valves.vent_settle_s = 0.0
        return rig

    return build


def assert_vented(board):
    outputs = [ch for ch in board.channels if hasattr(ch, "enabled")]
    assert len(outputs) == 3
    assert [ch.voltage for ch in outputs] == [0.0, 0.0, 0.0]
    assert not any(ch.is_open for ch in outputs)
    last = {}
    for serial, channel, method, args in board.calls:
        if method == "setVoltage":
            last[serial, channel] = args[0]
    assert last == {(527000, c): 0.0 for c in range(3)}


def test_a_lab_rig_with_a_spatial_section_is_spatial_and_describes_its_3d_calibration(tmp_path):
    from fake_devices import FakeCamera

    config = load_lab_config(write(tmp_path, SPATIAL))
    board = Board()
    with LabRig(config, valve_api=phidget_api(board), camera=FakeCamera()) as rig:
        rig._valves.vent_settle_s = 0.0
        assert rig.spatial is True
        assert rig.calibration is config.spatial
        # clamped to [0, 80] kPa before it becomes a voltage: 0-10 V for 0-200 kPa
        np.testing.assert_allclose(rig.command([150.0, -5.0, 40.0]), [80.0, 0.0, 40.0])
        np.testing.assert_allclose([ch.voltage for ch in board.channels], [4.0, 0.0, 2.0])
        described = json.loads(json.dumps(rig.describe()))  # as recording.json holds it
    assert_vented(board)
    assert described["kind"] == "lab"
    assert described["vision"] == "pdmap.vision3d"
    assert described["calibration"]["pose"]["translation_mm"] == list(POSE.translation_mm)
    assert session.spatial_calibration_from(described["calibration"]) == config.spatial
    assert session.calibration_from(described["planar_calibration"]) == config.calibration

    planar = load_lab_config(write(tmp_path, PLANAR))
    with LabRig(planar, valve_api=phidget_api(Board()), camera=FakeCamera()) as rig:
        rig._valves.vent_settle_s = 0.0
        assert rig.spatial is False
        assert rig.calibration is planar.calibration
        assert "vision" not in rig.describe()


def test_the_spatial_babbling_on_a_lab_rig_records_format_2_and_replays_through_vision3d(
    tmp_path,
):
    path = write(tmp_path, SPATIAL)
    board = Board()
    with pytest.warns(UserWarning, match="clamps every command at 80 kPa"):
        folder = session.record_spatial_babbling_on(
            path, tmp_path / "spatial", rig_factory=rig_factory(board), **SCHEDULE
        )
    assert_vented(board)
    meta = json.loads((folder / session.META_FILE).read_text())
    assert meta["format_version"] == session.SPATIAL_FORMAT_VERSION == 2
    assert meta["complete"] is True
    assert meta["n_samples"] == 30
    assert meta["protocol"]["name"] == "spatial_babbling"
    assert meta["protocol"]["lab_config"] == str(path)
    assert meta["max_commanded_kpa"] == MAX_KPA

    recording = session.load_recording(folder)
    assert recording.spatial
    assert recording.calibration == load_lab_config(path).spatial
    # three pressures, one per chamber, as the schedule commanded them, clamped at 80 kPa
    _, commands = babbling.spatial_babbling(**SCHEDULE)
    logged = np.column_stack([recording.log[f"p{i}_cmd_kpa"] for i in (1, 2, 3)])
    np.testing.assert_allclose(logged, np.minimum(commands, MAX_KPA), atol=1e-6)
    assert commands.max() == 100.0
    assert logged.max() == MAX_KPA
    assert np.abs(logged[:, 1] - logged[:, 2]).max() >= 40.0  # p2 ≠ p3: not the planar babbling
    for i in range(3):  # each chamber alone at the maximum
        alone = np.isclose(logged[:, i], MAX_KPA) & (np.delete(logged, i, axis=1) == 0).all(axis=1)
        assert alone.any()
    assert np.isnan([recording.log[f"p{i}_actual_kpa"] for i in (1, 2, 3)]).all()  # no inputs

    dataset, flagged = session.extract_dataset(recording, recording.frame_measurer(0))
    assert dataset.schema.name == "spatial"
    assert flagged == []
    assert len(dataset.X) == 30
    np.testing.assert_allclose(dataset.X[:, :3], logged)
    truth = np.array([SEGMENT.equilibrium(p) for p in logged])
    assert np.abs(truth[:, 1:]).max() > 4e-3  # bent up to a 250 mm radius, in every direction
    assert np.abs(dataset.X[:, 3] - truth[:, 0]).max() < 0.5  # λ [mm]
    assert np.abs(dataset.X[:, 4:] - truth[:, 1:]).max() < 1e-4  # κx, κy [1/mm]


@pytest.mark.parametrize(
    "fault", [KeyboardInterrupt(), SystemExit(143), RuntimeError("camera lost")]
)  # Ctrl-C, SIGTERM (as a handler raises it), a failure
def test_an_interrupted_spatial_babbling_vents_and_keeps_the_samples_taken(tmp_path, fault):
    board = Board()
    schedule = {**SCHEDULE, "max_pressure_kpa": MAX_KPA}  # up to the rig's maximum
    with pytest.raises(type(fault)):
        session.record_spatial_babbling_on(
            write(tmp_path, SPATIAL),
            tmp_path / "spatial",
            rig_factory=rig_factory(board, fail_at=(7, fault)),
            **schedule,
        )
    assert_vented(board)
    recording = session.load_recording(tmp_path / "spatial")
    assert not recording.complete
    assert recording.spatial
    assert len(recording) == 6  # the frames before the seventh
    _, commands = babbling.spatial_babbling(**schedule)
    logged = np.column_stack([recording.log[f"p{i}_cmd_kpa"] for i in (1, 2, 3)])
    np.testing.assert_allclose(logged, commands[:6], atol=1e-6)
    assert logged.max() == MAX_KPA
    dataset, flagged = session.extract_dataset(recording, recording.frame_measurer(0))
    assert (len(dataset.X), flagged) == (6, [])


def test_the_spatial_babbling_refuses_a_planar_or_four_chamber_configuration(tmp_path):
    def never(*_args):
        raise AssertionError("no rig may be built")

    planar = write(tmp_path, PLANAR)
    with pytest.raises(ValueError, match=rf"^{planar}: spatial: missing: the spatial babbling"):
        session.record_spatial_babbling_on(planar, tmp_path / "s", rig_factory=never, **SCHEDULE)
    four = copy.deepcopy(PLANAR)
    four["valves"]["outputs"] = [{"serial": 527000, "channel": c} for c in range(4)]
    four_path = write(tmp_path, four, "four.json")
    with pytest.raises(
        ValueError,
        match=rf"^{four_path}: valves\.outputs: the spatial babbling drives 3 chambers",
    ):
        session.record_spatial_babbling_on(four_path, tmp_path / "s", rig_factory=never, **SCHEDULE)
    assert not (tmp_path / "s").exists()
