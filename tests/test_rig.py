"""The simulated rig and the lab configuration."""

import json

import numpy as np
import pytest

from pdmap.hardware.rig import SimulatedRig, load_lab_config
from pdmap.physics.dynamics import Dynamics
from pdmap.physics.robot import SimulatedSegment

GOOD = {
    "valves": {
        "part_number": "VPPE-3-1-1/8-2-010-E1",
        "outputs": [{"serial": 527000, "channel": c} for c in range(3)],
        "inputs": [{"serial": 527100, "channel": c, "hub_port": 2} for c in range(3)],
    },
    "robot": {"max_pressure_kpa": 120},
    "camera": {"serial": "843112070000"},
    "calibration": {"base_px": [320, 60], "tangent": [0, 1], "normal": [-1, 0]},
    "failsafe_ms": 800,
}


def test_simulated_rig_settles_at_the_steady_state_and_reports_valve_pressures():
    segment = SimulatedSegment.with_fabrication_errors(4)
    with SimulatedRig(segment) as rig:
        sent = rig.command([150.0, -5.0, 40.0])  # clamped to [0, 120]
        np.testing.assert_allclose(sent, [120.0, 0.0, 40.0])
        rig.advance(30.0)  # ≫ valve and creep time constants
        capture = rig.capture()
    np.testing.assert_allclose(capture.actual_kpa, sent, atol=1e-6)
    # hysteresis leaves the effective pressure one half-width behind on the way up
    h = Dynamics().hysteresis_half_width_kpa
    q = segment.equilibrium(np.clip(sent - h, 0, None))
    assert capture.truth["lambda_mm"] == pytest.approx(q[0], rel=1e-6)
    assert capture.truth["kappa_per_mm"] == pytest.approx(-q[1], rel=1e-5)
    assert capture.frames.color_bgr.shape == (480, 640, 3)


@pytest.mark.parametrize("exit_by", [None, RuntimeError, KeyboardInterrupt])
def test_simulated_rig_vents_on_every_exit_path(exit_by):
    rig = SimulatedRig()
    try:
        with rig:
            rig.command([80.0, 80.0, 80.0])
            if exit_by:
                raise exit_by("stop")
    except (RuntimeError, KeyboardInterrupt):
        pass
    np.testing.assert_array_equal(rig._command, 0.0)
    rig.advance(20.0)
    assert rig._p_valve.max() < 1e-6  # chambers exhausted


def write(tmp_path, content):
    path = tmp_path / "lab.json"
    path.write_text(json.dumps(content) if isinstance(content, dict) else content)
    return path


def test_a_good_lab_configuration_loads(tmp_path):
    config = load_lab_config(write(tmp_path, GOOD))
    assert config.full_scale_kpa == 200.0
    assert config.max_pressure_kpa == 120.0
    assert [c.channel for c in config.outputs] == [0, 1, 2]
    assert config.inputs[0].hub_port == 2
    assert config.calibration.base_px == (320.0, 60.0)
    assert config.failsafe_ms == 800


@pytest.mark.parametrize("n", [1, 2, 4, 8])
@pytest.mark.parametrize("with_inputs", [False, True])
def test_a_lab_configuration_of_1_to_8_chambers_loads(tmp_path, n, with_inputs):
    config = json.loads(json.dumps(GOOD))
    config["valves"]["outputs"] = [{"serial": 527000, "channel": c} for c in range(n)]
    config["valves"]["inputs"] = (
        [{"serial": 527100, "channel": c, "hub_port": 2} for c in range(n)] if with_inputs else []
    )
    loaded = load_lab_config(write(tmp_path, config))
    assert loaded.n_chambers == n
    assert [c.channel for c in loaded.outputs] == list(range(n))
    assert len(loaded.inputs) == (n if with_inputs else 0)
    assert loaded.source == tmp_path / "lab.json"
    assert loaded.require_chambers(n, "anything") is loaded
    if n != 3:
        with pytest.raises(ValueError, match=rf"lab\.json: valves\.outputs: .* has {n} chamber"):
            loaded.require_chambers(3, "the planar babbling drives 3 chambers")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda c: c.pop("robot"), "robot: missing"),
        (lambda c: c["valves"].update(outputs=[]), r"valves.outputs: need 1 to 8 channels .*got 0"),
        (
            lambda c: c["valves"].update(
                outputs=[{"serial": 527000, "channel": k} for k in range(9)], inputs=[]
            ),
            r"valves.outputs: need 1 to 8 channels \(one per chamber\), got 9",
        ),
        (
            lambda c: c["valves"]["outputs"].pop(),
            r"valves.inputs: need none or one per output \(2\), got 3",
        ),
        (lambda c: c["valves"]["outputs"][1].pop("serial"), r"valves.outputs\[1\].serial: missing"),
        (
            lambda c: c["robot"].update(max_pressure_kpa=-1),
            "robot.max_pressure_kpa: must be positive",
        ),
        (lambda c: c["robot"].update(max_pressure_kpa=300), "exceeds the valve's 200.0 kPa"),
        (lambda c: c["valves"].update(part_number="VPPE-9"), "valves.part_number: unknown Festo"),
        (lambda c: c["calibration"].update(normal=[1, 1]), "calibration: .*orthogonal"),
    ],
)
def test_a_bad_lab_configuration_names_the_file_and_the_key(tmp_path, edit, message):
    config = json.loads(json.dumps(GOOD))
    edit(config)
    with pytest.raises(ValueError, match=message) as error:
        load_lab_config(write(tmp_path, config))
    assert "lab.json" in str(error.value)


def test_unreadable_lab_configurations(tmp_path):
    with pytest.raises(ValueError, match="not valid JSON"):
        load_lab_config(write(tmp_path, "{valves: "))
    with pytest.raises(FileNotFoundError, match=r"nowhere\.json"):
        load_lab_config(tmp_path / "nowhere.json")


def test_the_toml_template_loads_as_its_json_equivalent(tmp_path):
    from pdmap._repo import paths

    template = load_lab_config(paths.DATA / "templates" / "lab_config.toml")
    assert template.failsafe_ms == 1000
    assert [c.channel for c in template.inputs] == [0, 1, 2]
    assert template.inputs[2].hub_port == 2
    assert template.camera_serial == "843112070000"
    equivalent = json.loads(json.dumps(GOOD))
    equivalent["failsafe_ms"] = 1000
    equivalent["vision"] = {"marker_green_margin": 80}
    equivalent["calibration"]["body_diameter_mm"] = 30
    equivalent["calibration"]["marker_diameter_mm"] = 14
    assert load_lab_config(write(tmp_path, equivalent)) == template


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("failsafe_ms = 1000\n[valves\n", r"lab\.toml: \(file\): not valid TOML"),
        (
            "[robot]\nmax_presure_kpa = 1\n",
            r"lab\.toml: robot\.max_presure_kpa: unknown key; did you mean 'robot\.max_pressure_kpa'",
        ),
        (
            "[valves]\nbase_px = [1, 2]\n",
            r"valves\.base_px: misplaced: this key belongs under 'calibration'",
        ),
        ("robot = 5\n", r"lab\.toml: robot: must be an object with keys \['max_pressure_kpa'\]"),
    ],
)
def test_a_bad_toml_configuration_names_the_file_and_the_key(tmp_path, text, message):
    path = tmp_path / "lab.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_lab_config(path)


def test_a_folder_or_a_binary_file_is_not_a_configuration(tmp_path):
    with pytest.raises(ValueError, match="is a folder, not a lab configuration"):
        load_lab_config(tmp_path)
    (tmp_path / "lab.json").write_bytes(b"\xff\xfe{}")
    with pytest.raises(ValueError, match=r"lab\.json: not a text \(UTF-8\) file"):
        load_lab_config(tmp_path / "lab.json")


def test_a_key_given_twice_in_json_is_refused(tmp_path):
    text = json.dumps(GOOD)[:-1] + ', "robot": {"max_pressure_kpa": 190}}'
    with pytest.raises(ValueError, match=r"lab\.json: \(file\): key 'robot' is given twice"):
        load_lab_config(write(tmp_path, text))


@pytest.mark.parametrize(
    ("camera", "match"),
    [
        ("width = 1920\nheight = 1080", "not a colour \\+ depth mode of a RealSense D400"),
        ("width = 1280\nheight = 720\nfps = 60", "60 fps is not a rate of the 1280x720 mode"),
        ("width = 424\nheight = 240", "base_px: \\(320, 260\\) lies outside the 424x240 image"),
    ],
)
def test_the_camera_mode_is_one_the_camera_streams(tmp_path, camera, match):
    path = tmp_path / "lab.toml"
    path.write_text(_lab_toml(camera, base_px="[320, 260]"))
    with pytest.raises(ValueError, match=match):
        load_lab_config(path)


def test_the_camera_mode_reaches_the_rig(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text(_lab_toml("width = 848\nheight = 480\nfps = 15", base_px="[400, 60]"))
    config = load_lab_config(path)
    assert (config.camera_width, config.camera_height, config.camera_fps) == (848, 480, 15)
    assert config.valve_part_number == "VPPE-3-1-1/4-2-010-E1"  # as Festo writes it
    assert config.valve.port == "1/4"
    default = tmp_path / "default.toml"
    default.write_text(_lab_toml("", base_px="[320, 60]"))
    loaded = load_lab_config(default)
    assert (loaded.camera_width, loaded.camera_height, loaded.camera_fps) == (640, 480, 30)


def _lab_toml(camera: str, base_px: str) -> str:
    return f"""
[valves]
part_number = "vppe-3-1-1/4-2-010-e1"
outputs = [{{ serial = 1, channel = 0 }}, {{ serial = 1, channel = 1 }}, {{ serial = 1, channel = 2 }}]

[robot]
max_pressure_kpa = 100

[camera]
{camera}

[calibration]
base_px = {base_px}
"""
