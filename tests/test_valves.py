"""Festo VPPE mapping and the Phidget22 valve bank, tested through fakes of the real API."""

import json
import os
import signal
import time

import numpy as np
import pytest
from fake_devices import Board, FakeCamera, StreamingRealSense, phidget_api
from Phidget22.PhidgetException import PhidgetException

from pdmap.acquisition import session
from pdmap.hardware.rig import LabConfig, LabRig
from pdmap.hardware.valves import (
    MAX_CHAMBERS,
    Channel,
    ValveBank,
    ValveError,
    full_scale_kpa,
    pressure_to_voltage,
    valve_model,
    voltage_to_pressure,
)
from pdmap.vision import Calibration

OUTPUTS = [Channel(527000, c) for c in range(3)]
#: Chamber counts every guarantee of the bank is checked for (the paper's robot has 3).
CHAMBERS = (1, 2, 3, 4, MAX_CHAMBERS)


def outputs(n=3):
    return [Channel(527000, c) for c in range(n)]


def inputs(n=3):
    return [Channel(527000, c) for c in range(10, 10 + n)]


def bank(board, n=3, **kwargs):
    kwargs.setdefault("vent_settle_s", 0.0)
    return ValveBank(outputs(n), 200.0, 120.0, api=phidget_api(board), **kwargs)


def volts_sent(board):
    return [args[0] for _, _, method, args in board.calls if method == "setVoltage"]


def test_full_scale_from_the_part_number():
    assert full_scale_kpa("VPPE-3-1-1/8-2-010-E1") == 200.0
    assert full_scale_kpa("VPPE-3-1-1/8-6-010-E1") == 600.0
    assert full_scale_kpa("VPPE-3-1-1/8-10-010-E1") == 1000.0
    with pytest.raises(ValueError, match="0-10 V"):
        full_scale_kpa("VPPE-3-1-1/8-2-420-E1")
    with pytest.raises(ValueError, match="unknown Festo"):
        full_scale_kpa("VPPE-3-1-1")


@pytest.mark.parametrize(
    ("part_number", "full_scale", "port", "setpoint", "actual"),
    [
        ("VPPE-3-1-1/8-2-010-E1", 200.0, "1/8", (0.0, 10.0), (0.0, 10.0)),
        ("vppe-3-1-1/4-6-010-e1", 600.0, "1/4", (0.0, 10.0), (0.0, 10.0)),
        (" VPPE-3-1-1/8-10-005-F1A ", 1000.0, "1/8", (0.0, 5.0), (1.0, 5.0)),
    ],
)
def test_every_voltage_variant_of_the_data_sheet_is_understood(
    part_number, full_scale, port, setpoint, actual
):
    model = valve_model(part_number)
    assert model.part_number == part_number.strip().upper()
    assert (model.full_scale_kpa, model.port) == (full_scale, port)
    assert (model.setpoint_v, model.actual_v) == (setpoint, actual)
    # half the full scale is half the setpoint range, and reads back as half
    np.testing.assert_allclose(model.to_setpoint([full_scale / 2], full_scale), [setpoint[1] / 2])
    np.testing.assert_allclose(model.from_actual([(actual[0] + actual[1]) / 2]), [full_scale / 2])


def test_a_0_5_v_valve_bank_sends_half_the_volts_and_reads_1_5_v_back():
    board = Board(actual_volts=3.0)  # mid-range of the 1-5 V actual value
    valves = ValveBank(
        OUTPUTS,
        valve_model("VPPE-3-1-1/8-6-005-F1A"),
        300.0,
        inputs=[Channel(527000, c) for c in range(3, 6)],
        api=phidget_api(board),
        vent_settle_s=0.0,
    )
    np.testing.assert_allclose(valves.set_pressures([150.0, 600.0, 0.0]), [1.25, 2.5, 0.0])
    np.testing.assert_allclose(valves.actual_pressures(), [300.0] * 3)
    valves.vent()


def test_a_current_loop_valve_is_refused_saying_why():
    with pytest.raises(ValueError, match="current-loop output"):
        valve_model("VPPE-3-1-1/8-2-420-E1")
    with pytest.raises(ValueError, match="unknown Festo VPPE part number"):
        valve_model("VPPE-3-1-3/8-2-010-E1")


def test_pressure_is_clamped_before_it_becomes_a_voltage():
    # 2-bar valve (200 kPa = 10 V), robot limited to 120 kPa: V_safe = 6.0 V
    v = pressure_to_voltage([100.0, 150.0, -30.0], full_scale=200.0, max_pressure_kpa=120.0)
    np.testing.assert_allclose(v, [5.0, 6.0, 0.0])
    np.testing.assert_allclose(pressure_to_voltage([np.nan, np.inf, 50], 200.0, 120.0), [0, 6, 2.5])
    np.testing.assert_allclose(voltage_to_pressure([0.0, 5.0, 10.0], 200.0), [0.0, 100.0, 200.0])


@pytest.mark.parametrize("n", CHAMBERS)
def test_no_command_ever_sends_a_negative_or_unsafe_voltage(n):
    board = Board()
    valves = bank(board, n)
    rng = np.random.default_rng(0)
    for p in rng.uniform(-500, 500, (200, n)):
        valves.set_pressures(p)
    valves.set_pressures([np.nan] * n)  # NaN vents: 0 V, never a setpoint
    assert all(ch.voltage == 0.0 for ch in board.channels)
    valves.set_pressures([np.inf] * n)  # clamped to the robot's limit
    assert all(ch.voltage == pytest.approx(6.0) for ch in board.channels)
    valves.vent()
    sent = volts_sent(board)
    assert len(sent) > 200 * n
    assert min(sent) >= 0.0
    assert max(sent) == pytest.approx(6.0)
    assert len(board.channels) == n  # one output per chamber, nothing else opened


@pytest.mark.parametrize("n", CHAMBERS)
def test_a_command_must_give_one_pressure_per_chamber(n):
    board = Board()
    valves = bank(board, n)
    for wrong in ([10.0] * (n + 1), [10.0] * (n - 1), np.full((1, n), 10.0)):
        with pytest.raises(ValueError, match=f"expected {n} pressures? \\(one per chamber\\)"):
            valves.set_pressures(wrong)
    assert volts_sent(board) == [0.0] * n  # only the 0 V of opening: nothing was sent
    valves.vent()
    assert valves.vented


def test_a_bank_needs_an_output_and_none_or_one_input_per_output():
    board = Board()
    with pytest.raises(ValueError, match="at least one output channel"):
        ValveBank([], 200.0, 120.0, api=phidget_api(board))
    with pytest.raises(
        ValueError, match=r"one actual-value input per output \(4\), or none; got 3"
    ):
        ValveBank(outputs(4), 200.0, 120.0, inputs=inputs(3), api=phidget_api(board))
    assert not board.channels  # refused before any channel opened


@pytest.mark.parametrize("n", CHAMBERS)
def test_failsafe_is_enabled_on_every_output_and_refreshed(n):
    board = Board()
    valves = bank(board, n, failsafe_ms=500)
    enabled = [(s, c) for s, c, m, a in board.calls if m == "enableFailsafe" and a == (500,)]
    assert sorted(enabled) == [(527000, c) for c in range(n)]
    assert valves.hardware_failsafe
    valves.refresh()
    assert sum(m == "resetFailsafe" for _, _, m, _ in board.calls) == n
    valves.vent()


@pytest.mark.parametrize("n", [1, 3, MAX_CHAMBERS])
def test_a_board_without_failsafe_gets_a_software_watchdog_that_vents(n):
    board = Board(failsafe=False)
    valves = bank(board, n, failsafe_ms=60)
    assert not valves.hardware_failsafe
    valves.set_pressures([80.0] * n)
    time.sleep(0.3)  # the control loop goes silent
    assert all(not ch.is_open for ch in board.channels)
    assert volts_sent(board)[-n:] == [0.0] * n
    with pytest.raises(ValveError, match="vented"):
        valves.set_pressures([10.0] * n)


@pytest.mark.parametrize("n", CHAMBERS)
def test_vent_sets_zero_then_disables_then_closes(n):
    board = Board()
    valves = bank(board, n)
    valves.set_pressures(np.linspace(50.0, 70.0, n))
    valves.vent()
    valves.vent()  # idempotent
    for ch in board.channels:
        calls = [m for s, c, m, _ in board.calls if (s, c) == (ch.serial, ch.channel)]
        last_zero = max(i for i, m in enumerate(calls) if m == "setVoltage")
        assert calls[last_zero + 1 :] == ["setEnabled", "close"]
        assert ch.voltage == 0.0
        assert not ch.enabled
    assert len(board.channels) == n
    assert valves.vented


def test_a_missing_board_fails_on_open_and_vents_what_was_opened():
    board = Board(serials=(527000,))
    outputs = [Channel(527000, 0), Channel(527000, 1), Channel(999999, 2)]
    with pytest.raises(PhidgetException) as error:
        ValveBank(outputs, 200.0, 120.0, api=phidget_api(board), vent_settle_s=0.0)
    assert error.value.code == 3  # EPHIDGET_TIMEOUT
    assert all(not ch.is_open for ch in board.channels)


@pytest.mark.parametrize("n", CHAMBERS)
def test_actual_value_inputs_are_read_as_pressures(n):
    board = Board(actual_volts=2.5)
    valves = bank(board, n, inputs=inputs(n))
    np.testing.assert_allclose(valves.actual_pressures(), [50.0] * n)  # one per chamber
    valves.vent()
    assert all(not ch.is_open for ch in board.channels)  # inputs closed too
    # a 0-5 V input behind a 2:1 divider reads half the valve's voltage
    halved = bank(Board(actual_volts=2.5), n, inputs=inputs(n), input_gain=2.0)
    np.testing.assert_allclose(halved.actual_pressures(), [100.0] * n)
    halved.vent()


@pytest.mark.parametrize("n", CHAMBERS)
def test_a_tripped_failsafe_stops_the_control_loop(n):
    board = Board()
    valves = bank(board, n)
    valves.set_pressures([40.0] * n)
    board.channels[n - 1].trip_failsafe()
    with pytest.raises(ValveError, match=f"failsafe tripped on serial 527000 channel {n - 1}"):
        valves.set_pressures([40.0] * n)
    valves.vent()
    assert all(not ch.is_open for ch in board.channels)


# -- the lab rig on fakes ---------------------------------------------------------------
def lab_config(failsafe_ms=1000, n=3, with_inputs=False):
    """A lab configuration built in code: ``n`` chambers on board 527000 (channels 0..n-1),
    their actual-value inputs on channels 10.. if ``with_inputs``."""
    return LabConfig(
        "VPPE-3-1-1/8-2-010-E1",
        tuple(outputs(n)),
        120.0,
        Calibration(base_px=(320.0, 60.0)),
        inputs=tuple(inputs(n)) if with_inputs else (),
        failsafe_ms=failsafe_ms,
    )


def lab_rig(board, camera=None, **kwargs):
    rig = LabRig(lab_config(**kwargs), valve_api=phidget_api(board), camera=camera or FakeCamera())
    rig._valves.vent_settle_s = 0.0
    return rig


@pytest.mark.parametrize("n", CHAMBERS)
@pytest.mark.parametrize("exit_by", ["normal", "exception", "keyboard"])
def test_lab_rig_vents_on_every_exit_path(exit_by, n):
    board, camera = Board(), FakeCamera()
    raised = {"normal": None, "exception": RuntimeError, "keyboard": KeyboardInterrupt}[exit_by]
    try:
        with lab_rig(board, camera, n=n) as rig:
            assert rig.n_chambers == n
            np.testing.assert_allclose(
                rig.command([150.0] + [40.0] * (n - 1)), [120.0] + [40.0] * (n - 1)
            )
            if raised:
                raise raised("stop")
    except (RuntimeError, KeyboardInterrupt):
        pass
    assert len(board.channels) == n
    assert all(ch.voltage == 0.0 and not ch.is_open for ch in board.channels)
    assert camera.closed


@pytest.mark.parametrize("n", CHAMBERS)
def test_sigterm_vents_the_lab_rig(n):
    board, camera = Board(), FakeCamera()
    rig = lab_rig(board, camera, n=n)
    rig.command([90.0] * n)
    with pytest.raises(SystemExit), rig:
        os.kill(os.getpid(), signal.SIGTERM)
    assert all(ch.voltage == 0.0 and not ch.is_open for ch in board.channels)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored


@pytest.mark.parametrize("n", CHAMBERS)
def test_the_lab_rig_reads_one_actual_pressure_per_chamber(n):
    board = Board(actual_volts=2.0)  # 40 kPa on a 2-bar 0-10 V valve
    with lab_rig(board, n=n, with_inputs=True) as rig:
        rig.command([30.0] * n)
        rig.advance(0.01)
        capture = rig.capture()
    np.testing.assert_allclose(capture.actual_kpa, [40.0] * n)
    assert rig.describe()["outputs"] == [
        {"serial": 527000, "channel": c, "hub_port": -1} for c in range(n)
    ]
    assert all(not ch.is_open for ch in board.channels)  # outputs and inputs closed


LAB_TOML = """
[valves]
part_number = "VPPE-3-1-1/8-2-010-E1"
outputs = [{outputs}]

[robot]
max_pressure_kpa = 100

[calibration]
base_px = [320, 60]
"""


def lab_file(tmp_path, n):
    path = tmp_path / f"lab{n}.toml"
    channels = ", ".join(f"{{ serial = 527000, channel = {c} }}" for c in range(n))
    path.write_text(LAB_TOML.replace("{outputs}", channels))
    return path


@pytest.mark.parametrize("n", [1, 2, 4, MAX_CHAMBERS])
def test_babbling_a_robot_of_another_number_of_chambers_is_refused_naming_the_file(tmp_path, n):
    """The planar babbling drives the paper's 3 chambers (p2 = p3): on a lab rig with n != 3
    the recording is refused before the first command, in one line naming the configuration
    file, the key and the problem (not a NumPy shape deep in the valve bank); the valves are
    vented and no session folder is left behind. The same rig jogs, holds and vents."""
    from pdmap.acquisition import babbling
    from pdmap.hardware.rig import load_lab_config

    config = load_lab_config(lab_file(tmp_path, n))
    with pytest.raises(ValueError, match="planar babbling drives 3 chambers") as error:
        config.require_chambers(3, babbling.why_three_chambers("planar_babbling"))
    assert str(error.value).startswith(f"{tmp_path / f'lab{n}.toml'}: valves.outputs: ")
    assert f"this configuration has {n} chamber" in str(error.value)
    board = Board()

    def rig_for(_camera_file):
        rig = LabRig(config, valve_api=phidget_api(board), camera=FakeCamera())
        rig._valves.vent_settle_s = 0.0
        return rig

    times, commands = babbling.planar_babbling(4, 2.0, 100.0)
    with pytest.raises(
        ValueError, match=r"lab\d\.toml: valves\.outputs: the planar babbling"
    ) as error:
        session.record(rig_for, tmp_path / "s", times, commands, {"name": "planar_babbling"})
    assert "p2 = p3" in str(error.value)
    assert not (tmp_path / "s").exists()  # the failed start left nothing
    assert volts_sent(board) == [0.0] * n * 2  # 0 V at opening, 0 V at venting: nothing else
    assert all(not ch.is_open for ch in board.channels)
    times, commands = babbling.spatial_babbling(1200, 4.0, 100.0)
    with pytest.raises(ValueError, match=r"spatial babbling drives 3 chambers \(p1, p2, p3"):
        session.record(rig_for, tmp_path / "s", times, commands, {"name": "spatial_babbling"})
    # a 3-pressure command (a controller's, live.babble's) is refused the same way
    with rig_for(None) as rig:
        with pytest.raises(ValueError, match=r"lab\d\.toml: valves\.outputs: a command of 3"):
            rig.command([10.0, 20.0, 20.0])
        rig.command(np.full(n, 10.0))  # its own number is fine
        rig.advance(0.01)
    assert rig.vented


def test_lab_rig_refreshes_the_failsafe_while_waiting():
    board = Board()
    with lab_rig(board, failsafe_ms=500) as rig:  # the board's shortest failsafe time
        rig.command([10.0, 10.0, 10.0])
        start = len(board.calls)
        rig.advance(1.25)
        resets = sum(m == "resetFailsafe" for _, _, m, _ in board.calls[start:])
    # 1.25 s is 2.5 failsafe periods: at least 3 refreshes of each of the three channels
    # (it aims at one every failsafe/4)
    assert resets >= 3 * 3


def test_a_detach_mid_recording_stops_safely_and_keeps_the_samples(tmp_path):
    board = Board()
    rig = lab_rig(board)
    times = np.arange(10) * 0.01
    commands = np.full((10, 3), 30.0)

    def unplug_after_four(k, _capture):
        if k == 3:
            board.channels[1].unplug()

    with pytest.raises(ValveError, match="detached"):
        session.record(
            lambda _camera_file: rig,
            tmp_path / "s",
            times,
            commands,
            {"name": "test"},
            on_sample=unplug_after_four,
        )
    rows = (tmp_path / "s" / session.LOG_FILE).read_text().splitlines()
    assert len(rows) == 1 + 4  # header + the four samples taken
    meta = json.loads((tmp_path / "s" / session.META_FILE).read_text())
    assert meta["complete"] is False
    assert meta["rig"]["kind"] == "lab"
    # the channels still attached are vented and closed; the unplugged one cannot be
    # reached (a VPPE whose setpoint cable is cut exhausts by itself, Festo manual)
    still_attached = [ch for i, ch in enumerate(board.channels) if i != 1]
    assert all(ch.voltage == 0.0 and not ch.is_open for ch in still_attached)


def test_a_lab_session_with_a_recording_camera_reloads_complete(tmp_path):
    """The lab path end to end: LabRig on fake valves, its camera a LiveCamera on a fake
    RealSense that streams 30 framesets a second whether read or not (librealsense's own
    recorder would keep them all). The session reloads as complete, with one colour +
    depth pair per logged sample, and replays every logged frame under its number."""
    from test_camera import INTRINSICS, images

    from pdmap.hardware.camera import LiveCamera, recorded_frame_counts

    board = Board()
    realsense = StreamingRealSense(lambda k: images(k % 40), INTRINSICS)

    def rig_for(camera_file):
        camera = LiveCamera(width=320, height=240, record_to=camera_file, api=realsense)
        rig = LabRig(lab_config(), valve_api=phidget_api(board), camera=camera)
        rig._valves.vent_settle_s = 0.0
        return rig

    times = np.arange(4) * 0.1
    commands = np.array([[0.0, 0, 0], [20, 0, 0], [40, 10, 10], [0, 30, 30]])
    folder = session.record(rig_for, tmp_path / "lab", times, commands, {"name": "test"})
    assert realsense.streamed >= 3 * 4  # the camera streamed ~3 framesets per sample
    assert realsense.recorded_to is None  # not librealsense's every-frame recorder
    recording = session.load_recording(folder)
    assert recording.complete
    assert len(recording) == 4
    assert recorded_frame_counts(folder / session.CAMERA_FILE) == {"color": 4, "depth": 4}
    np.testing.assert_array_equal(recording.log["frame_number"], [1, 2, 3, 4])
    np.testing.assert_allclose(recording.log["p1_cmd_kpa"], commands[:, 0])
    replayed = list(recording.framesets())
    assert [f.frame_number for f in replayed] == [1, 2, 3, 4]
    assert all(f.color_bgr.shape == (240, 320, 3) for f in replayed)
    assert all(ch.voltage == 0.0 for ch in board.channels if hasattr(ch, "enabled"))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"failsafe_ms": -100}, ValueError, "failsafe_ms"),
        ({"failsafe_ms": 10**9}, ValueError, "failsafe_ms must lie in 50-30000"),
        ({"failsafe_ms": 1000.0}, TypeError, "failsafe_ms must be an integer"),
        ({"max_pressure_kpa": 500.0}, ValueError, "exceeds the valve's full scale"),
        ({"max_pressure_kpa": float("nan")}, ValueError, "max_pressure_kpa must be positive"),
        ({"input_gain": 0.0}, ValueError, "input_gain"),
        ({"vent_settle_s": -1.0}, ValueError, "vent_settle_s"),
    ],
)
def test_a_valve_bank_built_in_code_gets_the_checks_of_the_configuration_file(kwargs, error, match):
    board = Board()
    args = {"max_pressure_kpa": 120.0, **kwargs}
    with pytest.raises(error, match=match):
        ValveBank(OUTPUTS, 200.0, api=phidget_api(board), **args)
    assert not board.channels  # refused before any channel opened


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"failsafe_ms": -100}, "failsafe_ms must lie in 500-30000"),
        ({"max_pressure_kpa": 500.0}, "exceeds the VPPE-3-1-1/8-2-010-E1's full scale of 200"),
        ({"outputs": ()}, "need 1 to 8 output channels"),
        ({"outputs": tuple(outputs(MAX_CHAMBERS + 1))}, "need 1 to 8 output channels"),
        ({"inputs": tuple(inputs(2))}, "none or one input channel per output, got 3 and 2"),
    ],
)
def test_a_lab_config_built_in_code_is_checked(kwargs, match):
    args = {
        "valve_part_number": "VPPE-3-1-1/8-2-010-E1",
        "outputs": tuple(OUTPUTS),
        "max_pressure_kpa": 120.0,
        "calibration": Calibration(base_px=(320.0, 60.0)),
        **kwargs,
    }
    with pytest.raises(ValueError, match=match):
        LabConfig(**args)


def test_the_lab_rig_is_vented_only_once_every_channel_confirmed():
    board = Board()
    rig = lab_rig(board)
    rig.command([90.0, 40.0, 40.0])
    board.channels[2].attached = False  # refuses 0 V
    rig.vent()
    assert not rig.vented
    board.channels[2].attached = True
    rig.vent()  # a retry through the rig reaches the valve
    assert rig.vented
    assert board.channels[2].voltage == 0.0
