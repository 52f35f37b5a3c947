"""Fault injection: every fault class a hostile user or a bad day in the lab produces.

Each case injects one fault and asserts its outcome: a clear error naming the
file, row, key or argument; a warning; or a documented safe result; and that
nothing recorded before is lost. The classes:

1. venting interrupted (Ctrl-C, any BaseException, a dead channel);
2. power cut while recording (torn rows, frames never written);
3. model files and failed fits (atomic saves, untouched maps);
4. vision fooled (extra green, marker off the tip, wrong depth scale, sizes);
5. wrong units and ranges (κ in 1/m, λ in m, pressures in Pa or bar, negative);
6. lab configuration (unknown, misplaced, mistyped keys, ranges, duplicates);
7. bad arguments to public functions (sizes, σ, γ, η, seeds, methods);
8. concurrent runs writing the same figure, table, dataset or Rerun log;
9. shipped data overwritten by accident, relative paths;
10. schedule and tie-breaking details of the map.

``python tests/test_faults.py`` rewrites ``results/tables/fault_injection.md``
from the cases below; a test checks that the committed table is current.
"""

from __future__ import annotations

import errno
import functools
import json
import multiprocessing
import signal
import sys
import warnings

import numpy as np
import pytest
from fake_devices import Board, FakeCamera, phidget_api

from pdmap import (
    SOM,
    babbling,
    evaluation,
    figures,
    kinematics,
    lattice,
    paths,
    recalibration,
    render,
    session,
    tables,
    units,
    vision,
)
from pdmap.control import MapController
from pdmap.hardware.camera import Frameset
from pdmap.hardware.rig import LabRig, SimulatedRig, load_lab_config
from pdmap.hardware.valves import Channel, ValveBank, ValveError
from pdmap.physics.robot import SimulatedSegment
from pdmap.som import OutsideMapWarning

CASES: list = []  # pytest.param(class, fault, outcome, check), in the order of the table


def case(kind: str, fault: str, outcome: str):
    """Declare the function it decorates as a fault case: its class, the fault and the outcome."""

    def register(check):
        CASES.append(pytest.param(kind, fault, outcome, check, id=f"{kind}: {fault}"))
        return check

    return register


# -- 1. venting ------------------------------------------------------------------------------
class Interrupting(Board):
    """A board whose channel ``k`` raises ``error`` the first time it is set to 0 V while venting."""

    def __init__(self, k, error=KeyboardInterrupt):
        super().__init__()
        self.k, self.error, self.armed = k, error, False


#: Chamber counts each venting case runs for (a lab's robot may have 1 to 8).
CHAMBERS = (3, 1, 2, 4, 8)


def _bank(board, n=3, **kwargs):
    kwargs.setdefault("vent_settle_s", 0.0)
    bank = ValveBank(
        [Channel(527000, c) for c in range(n)], 200.0, 120.0, api=phidget_api(board), **kwargs
    )
    if isinstance(board, Interrupting):
        ch = board.channels[board.k]
        original = ch.setVoltage

        def set_voltage(volts, original=original):
            if board.armed and volts == 0.0:
                board.armed = False
                raise board.error()
            original(volts)

        ch.setVoltage = set_voltage
    return bank


def _interrupt_on_channel(k, error=KeyboardInterrupt):
    def check():
        for n in (n for n in CHAMBERS if k < n):  # ``k`` counts from the last channel if < 0
            _interrupt_on(k % n, n, error)

    return check


def _interrupt_on(k, n, error):
    board = Interrupting(k, error)
    bank = _bank(board, n)
    bank.set_pressures(np.linspace(80.0, 40.0, n))
    board.armed = True
    with pytest.raises(error):
        bank.vent()
    others = [ch for i, ch in enumerate(board.channels) if i != k]
    assert all(ch.voltage == 0.0 for ch in others), "the other channels were vented"
    assert board.channels[k].voltage > 0.0
    assert not bank.vented
    with pytest.raises(ValveError):
        bank.set_pressures([10.0] * n)  # no new setpoints once venting started
    bank.vent()  # a later vent() finishes the job
    assert all(ch.voltage == 0.0 and not ch.is_open for ch in board.channels)
    assert bank.vented


for _k in range(3):
    case(
        "1 venting",
        f"Ctrl-C while channel {_k} is set to 0 V (banks of 1-8 chambers)",
        "others vented; a later vent() vents it",
    )(_interrupt_on_channel(_k))
case(
    "1 venting",
    "Ctrl-C while the last channel is set to 0 V (banks of 1-8 chambers)",
    "others vented; a later vent() vents it",
)(_interrupt_on_channel(-1))
case(
    "1 venting",
    "SystemExit while channel 1 is set to 0 V (banks of 2-8 chambers)",
    "others vented; re-raised after; vent() again vents it",
)(_interrupt_on_channel(1, SystemExit))


@case(
    "1 venting",
    "SIGINT arrives during vent() (banks of 1-8 chambers)",
    "held back, delivered after every channel is at 0 V",
)
def _sigint_deferred():
    # a shell's background jobs (CI) start with SIGINT ignored; a user's Ctrl-C reaches
    # Python's own handler, which is what this case is about
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        for n in CHAMBERS:
            _vent_under_sigint(n)
    finally:
        signal.signal(signal.SIGINT, previous)


def _vent_under_sigint(n):
    board = Board()
    bank = _bank(board, n)
    bank.set_pressures([50.0] * n)
    ch = board.channels[0]
    original = ch.setVoltage

    def set_voltage(volts):
        if volts == 0.0:
            signal.raise_signal(signal.SIGINT)
        original(volts)

    ch.setVoltage = set_voltage
    with pytest.raises(KeyboardInterrupt):
        bank.vent()
    assert all(c.voltage == 0.0 for c in board.channels)
    assert bank.vented


@case(
    "1 venting",
    "a channel rejects 0 V (PhidgetException; banks of 1-8 chambers)",
    "logged, others vented, retried by the next vent()",
)
def _channel_refuses():
    for n in CHAMBERS:
        board = Board()
        bank = _bank(board, n)
        bank.set_pressures([50.0] * n)
        board.channels[-1].attached = False  # setVoltage raises EPHIDGET_NOTATTACHED
        bank.vent()
        assert not bank.vented
        assert all(ch.voltage == 0.0 for ch in board.channels[:-1])
        board.channels[-1].attached = True
        bank.vent()
        assert bank.vented
        assert board.channels[-1].voltage == 0.0


@case(
    "1 venting",
    "the control loop dies on a board without failsafe (banks of 1-8 chambers)",
    "software watchdog vents",
)
def _watchdog():
    import time

    for n in CHAMBERS:
        board = Board(failsafe=False)
        bank = _bank(board, n, failsafe_ms=60)
        bank.set_pressures([50.0] * n)
        deadline = time.monotonic() + 3.0
        while not bank.vented and time.monotonic() < deadline:
            time.sleep(0.02)
        assert bank.vented
        assert all(ch.voltage == 0.0 for ch in board.channels)


@case(
    "1 venting",
    "a failsafe time the board does not allow",
    "ValueError naming the limits; nothing stays pressurised",
)
def _failsafe_range():
    board = Board()
    with pytest.raises(ValueError, match="outside the 500-30000 ms this board allows"):
        _bank(board, failsafe_ms=100)
    assert all(ch.voltage == 0.0 for ch in board.channels)


# -- 2. power cut ------------------------------------------------------------------------------
@pytest.fixture
def cut(recording_copy):
    """A fresh copy of the suite's 12-sample recording, marked incomplete as a crash leaves it."""
    meta = json.loads((recording_copy / session.META_FILE).read_text())
    meta["complete"] = False
    (recording_copy / session.META_FILE).write_text(json.dumps(meta))
    return recording_copy


def _torn_at(fraction):
    def check(cut):
        folder = cut
        log = folder / session.LOG_FILE
        text = log.read_bytes()
        last = text.rstrip(b"\r\n").rfind(b"\n") + 1
        cut = last + max(1, int(fraction * (len(text) - last - 2)))
        log.write_bytes(text[:cut])
        with pytest.warns(session.RecordingWarning, match=r"pressures\.csv, row 13: torn last row"):
            rec = session.load_recording(folder)
        assert len(rec) == 11, "every whole row kept"

    return check


for _f in (0.05, 0.3, 0.6, 0.95):
    case(
        "2 power cut",
        f"last log row cut at {_f:.0%} of its length",
        "loads with every whole row and a warning naming the row",
    )(_torn_at(_f))


@case(
    "2 power cut", "a row in the middle of the log cut short", "error naming the file and the row"
)
def _torn_middle(cut):
    folder = cut
    log = folder / session.LOG_FILE
    lines = log.read_text().splitlines(keepends=True)
    lines[3] = lines[3][:10] + "\n"
    log.write_text("".join(lines))
    with pytest.raises(session.RecordingError, match=r"pressures\.csv, row 4: .*fields"):
        session.load_recording(folder)


@case(
    "2 power cut",
    "torn last row in a recording marked complete",
    "error (a complete recording has no torn tail)",
)
def _torn_complete(cut):
    folder = cut
    meta = json.loads((folder / session.META_FILE).read_text())
    meta["complete"] = True
    (folder / session.META_FILE).write_text(json.dumps(meta))
    log = folder / session.LOG_FILE
    log.write_bytes(log.read_bytes()[:-9])
    with pytest.raises(session.RecordingError, match=r"pressures\.csv"):
        session.load_recording(folder, verify_checksums=False)


@case(
    "2 power cut",
    "logged samples whose frames never reached camera.db3",
    "left out with a warning naming the file and frames",
)
def _frames_missing(cut):
    folder = cut
    log = folder / session.LOG_FILE
    lines = log.read_text().splitlines(keepends=True)
    extra = lines[-1].split(",")
    extra[0], extra[1], extra[2] = "12", "99.0", "999"  # a sample logged, its frame never written
    log.write_text("".join(lines) + ",".join(extra))
    rec = session.load_recording(folder)
    with pytest.warns(
        session.RecordingWarning, match=r"camera\.db3: 1 logged samples have no frame"
    ):
        dataset, _ = session.extract_dataset(rec, lambda f: vision.measure(f, rec.calibration))
    assert len(dataset.X) == 12


@case(
    "2 power cut",
    "the recording loop is interrupted",
    "every sample taken is on disk, fsynced as it was logged",
)
def _fsync_each(tmp_path, monkeypatch):
    import os

    synced = []
    real = os.fsync

    def fsync(fd):
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    times, commands = babbling.planar_babbling(4, 2.0, 100.0)

    def stop(k, _capture):
        if k == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        session.record(
            lambda camera: SimulatedRig(SimulatedSegment(), record_to=camera),
            tmp_path / "s",
            times,
            commands,
            {"name": "t"},
            on_sample=stop,
        )
    log_syncs = [name for name in synced if name.endswith(session.LOG_FILE)]
    assert len(log_syncs) == 3, synced  # one per sample taken (recording.json is synced apart)
    assert len((tmp_path / "s" / session.LOG_FILE).read_text().splitlines()) == 1 + 3


# -- 3. model files ----------------------------------------------------------------------------
def _trained():
    X = np.random.default_rng(0).uniform(0, 1, (80, 4))
    return SOM(5, 5, seed=0).fit(X, epochs=3), X


@case(
    "3 models",
    "disk full while saving over a saved map",
    "the previous file is intact, no temporary left",
)
def _disk_full(tmp_path, monkeypatch):
    som, _ = _trained()
    path = som.save(tmp_path / "m")
    before = path.read_bytes()

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez", full)
    with pytest.raises(OSError, match="No space"):
        som.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]


@case("3 models", "Ctrl-C while saving", "the previous file is intact, no temporary left")
def _interrupt_save(tmp_path, monkeypatch):
    som, _ = _trained()
    path = som.save(tmp_path / "m")
    before = path.read_bytes()

    def interrupted(*_args, **_kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", interrupted)
    with pytest.raises(KeyboardInterrupt):
        som.save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]


def _fit_fails(bad, match):
    def check():
        som, X = _trained()
        weights = som.weights_.copy()
        with pytest.raises((ValueError, TypeError), match=match):
            bad(som, X)
        np.testing.assert_array_equal(som.weights_, weights)

    return check


for _name, _bad, _match in (
    ("a NaN in the data", lambda s, X: s.fit(np.vstack([X, [np.nan] * 4])), "not finite"),
    ("a 1-D array", lambda s, X: s.fit(X[:, 0]), "2-D"),
    ("one sample", lambda s, X: s.fit(X[:1]), "at least 2"),
    ("an unknown mode", lambda s, X: s.fit(X, mode="fast"), "mode"),
    ("zero epochs", lambda s, X: s.fit(X, epochs=0), "epochs"),
    (
        "feature names of the wrong length",
        lambda s, X: s.fit(X, feature_names=["a"]),
        "feature names",
    ),
    ("partial_fit with the wrong width", lambda s, X: s.partial_fit(X[:, :3]), "columns"),
):
    case("3 models", f"fit on {_name}", "clear error; the trained map is untouched")(
        _fit_fails(_bad, _match)
    )


@case("3 models", "a damaged map file", "error naming the file")
def _damaged(tmp_path):
    som, _ = _trained()
    path = som.save(tmp_path / "m")
    path.write_bytes(path.read_bytes()[:300])
    with pytest.raises(ValueError, match=r"m\.npz"):
        SOM.load(path)


# -- 4. vision ---------------------------------------------------------------------------------
SCENE = render.Scene()
CAL = vision.Calibration(base_px=SCENE.base_pixel)


def _frame(length=130.0, kappa=0.004):
    _, k, psi = kinematics.planar_to_spatial(length, kappa)
    color, depth = render.render(SCENE, kinematics.backbone(length, k, psi, 80))
    return Frameset(1, 0.0, color, depth, SCENE.intrinsics)


def _refused(edit, reason):
    def check():
        assert vision.measure(_frame(), CAL).found  # the unedited frame is measured
        frames = edit(_frame())
        m = vision.measure(frames, CAL)
        assert not m.found
        assert np.isnan(m.lambda_mm)
        assert np.isnan(m.kappa_per_mm)
        assert reason in m.reason, m.reason

    return check


def _paint(frames, x, y, bgr, r=8):
    import cv2

    cv2.circle(frames.color_bgr, (x, y), r, bgr, -1)
    return frames


def _no_marker(frames):
    mask = vision.marker_mask(frames.color_bgr)
    frames.color_bgr[mask] = render.BODY_BGR
    return frames


for _name, _edit, _reason in (
    (
        "a second green object beside the robot",
        lambda f: _paint(f, 560, 400, render.MARKER_BGR),
        "green regions",
    ),
    (
        "a green patch on the body (and the marker)",
        lambda f: _paint(f, 320, 120, render.MARKER_BGR, 5),
        "green regions",
    ),
    (
        "the marker painted on the body, none at the tip",
        lambda f: _paint(_no_marker(f), 321, 110, render.MARKER_BGR, 5),
        "past the green marker",
    ),
    (
        "a depth scale 10x too large",
        lambda f: setattr(f, "depth_scale_m", 0.01) or f,
        "outside the workspace",
    ),
    (
        "a depth scale 10x too small",
        lambda f: setattr(f, "depth_scale_m", 0.0001) or f,
        "outside the workspace",
    ),
    (
        "depth of another size than colour",
        lambda f: setattr(f, "depth_raw", f.depth_raw[::2, ::2].copy()) or f,
        "differ in size",
    ),
    ("no marker at all", _no_marker, "tip marker not found"),
    (
        "no robot in the frame",
        lambda f: setattr(f, "color_bgr", np.full_like(f.color_bgr, 215)) or f,
        "body not found",
    ),
):
    case("4 vision", _name, "found = False with a reason; no λ, κ")(_refused(_edit, _reason))


@case(
    "4 vision",
    "the base calibrated in the wrong place",
    "found = False: the body does not start at the base",
)
def _wrong_base():
    cal = vision.Calibration(base_px=(320.0, 400.0))
    m = vision.measure(_frame(), cal)
    assert not m.found


@case(
    "4 vision",
    "a colour rule that matches nothing (another robot's colours)",
    "found = False; mask_overlay shows the masks",
)
def _other_colours():
    rules = vision.Segmentation(body_red_min=255)
    cal = vision.Calibration(base_px=SCENE.base_pixel, segmentation=rules)
    assert not vision.measure(_frame(), cal).found
    overlay = vision.mask_overlay(_frame().color_bgr)
    assert overlay.shape == (*_frame().color_bgr.shape[:2], 3)
    with pytest.raises(ValueError, match="body_red_min"):
        vision.Segmentation(body_red_min=300)


# -- 5. units ----------------------------------------------------------------------------------
GOOD_X = np.column_stack(
    [
        np.linspace(0, 100, 20),
        np.linspace(100, 0, 20),
        np.linspace(120, 140, 20),
        np.linspace(-0.005, 0.005, 20),
    ]
)


def _units(edit, match):
    def check(tmp_path):
        X = GOOD_X.copy()
        edit(X)
        path = tmp_path / "d.csv"
        session.write_dataset(path, session.Dataset(X, np.arange(len(X))))
        with pytest.warns(units.UnitsWarning, match=match):
            loaded = session.load_dataset(path)
        np.testing.assert_allclose(loaded.X, X, atol=1e-4)  # warned, never changed

    return check


for _name, _edit, _match in (
    ("κ in 1/m", lambda X: X.__setitem__((slice(None), 3), X[:, 3] * 1e3), "kappa_per_mm .* 1/m"),
    ("λ in m", lambda X: X.__setitem__((slice(None), 2), X[:, 2] / 1e3), "lambda_mm .* in m"),
    ("negative pressures", lambda X: X.__setitem__((3, 0), -20.0), "p1_kpa .* not negative"),
    (
        "pressures in Pa",
        lambda X: X.__setitem__((slice(None), 1), X[:, 1] * 1e3),
        "p23_kpa .* in Pa",
    ),
    (
        "pressures in bar",
        lambda X: X.__setitem__((slice(None), slice(0, 2)), X[:, :2] / 100),
        "in bar or MPa",
    ),
):
    case(
        "5 units",
        f"a dataset with {_name}",
        "warning naming the column, the value and the likely cause",
    )(_units(_edit, _match))


@case("5 units", "pressures above the configured maximum", "warning naming the maximum")
def _above_max():
    with pytest.warns(units.UnitsWarning, match="above the configured maximum 80"):
        units.check_planar(GOOD_X, "x", max_pressure_kpa=80.0)


@case("5 units", "fitting a map on κ in 1/m with the dataset's column names", "warning")
def _fit_units():
    X = GOOD_X.copy()
    X[:, 3] *= 1e3
    with pytest.warns(units.UnitsWarning, match="kappa_per_mm"):
        SOM(4, 4).fit(X, epochs=1, feature_names=list(session.DATASET_COLUMNS))


@case(
    "5 units",
    "a target far outside what the map learned",
    "flagged row by row, warned, never silently guessed",
)
def _outside():
    som = SOM(6, 6, seed=0).fit(GOOD_X, epochs=5)
    far = [[np.nan, np.nan, 400.0, 0.5], [np.nan, np.nan, 130.0, 0.0]]
    np.testing.assert_array_equal(som.outside(far), [True, False])
    with pytest.warns(OutsideMapWarning, match="rows 0"):
        som.complete(far)


# -- 6. configuration --------------------------------------------------------------------------
GOOD_CONFIG = {
    "valves": {
        "part_number": "VPPE-3-1-1/8-2-010-E1",
        "outputs": [{"serial": 527000, "channel": c} for c in range(3)],
    },
    "robot": {"max_pressure_kpa": 120},
    "calibration": {"base_px": [320, 60]},
    "failsafe_ms": 1000,
}


def _config(edit, match):
    def check(tmp_path):
        config = json.loads(json.dumps(GOOD_CONFIG))
        load_lab_config(_write(tmp_path, config))  # the unedited one loads
        edit(config)
        with pytest.raises(ValueError, match=match) as error:
            load_lab_config(_write(tmp_path, config))
        assert "lab.json" in str(error.value)

    return check


def _write(tmp_path, config):
    path = tmp_path / "lab.json"
    path.write_text(json.dumps(config))
    return path


for _name, _edit, _match in (
    (
        "a misspelt top-level key",
        lambda c: c.update(failsafe_msec=1000),
        "failsafe_msec: unknown key; did you mean 'failsafe_ms'",
    ),
    (
        "a misspelt key in a section",
        lambda c: c["robot"].update(max_presure_kpa=1),
        "robot.max_presure_kpa: unknown key; did you mean",
    ),
    (
        "a key in the wrong section",
        lambda c: c["valves"].update(base_px=[1, 2]),
        "valves.base_px: misplaced: this key belongs under 'calibration'",
    ),
    (
        "an unknown channel key",
        lambda c: c["valves"]["outputs"][0].update(port=1),
        r"valves.outputs\[0\].port: unknown key",
    ),
    (
        "a failsafe time below the board's minimum",
        lambda c: c.update(failsafe_ms=10),
        "failsafe_ms: must lie in 500",
    ),
    (
        "a failsafe time above the board's maximum",
        lambda c: c.update(failsafe_ms=60000),
        "failsafe_ms: must lie in 500 .. 30000",
    ),
    (
        "a failsafe time as text",
        lambda c: c.update(failsafe_ms="1000"),
        "failsafe_ms: must be an integer",
    ),
    (
        "a serial as a float",
        lambda c: c["valves"]["outputs"][0].update(serial=527000.5),
        r"outputs\[0\].serial: must be an integer",
    ),
    (
        "a channel as text",
        lambda c: c["valves"]["outputs"][1].update(channel="1"),
        r"outputs\[1\].channel: must be an integer",
    ),
    (
        "the same channel twice",
        lambda c: c["valves"]["outputs"][2].update(channel=0),
        r"valves.outputs\[2\]: same serial",
    ),
    (
        "a NaN in the calibration",
        lambda c: c["calibration"].update(base_px=[float("nan"), 60]),
        r"calibration.base_px\[0\]: must be a finite number",
    ),
    (
        "a negative input gain",
        lambda c: c["valves"].update(input_gain=-2),
        "valves.input_gain: must be positive",
    ),
    (
        "a camera serial as a number",
        lambda c: c.update(camera={"serial": 843112070000}),
        "camera.serial: must be a string",
    ),
    (
        "a colour threshold out of range",
        lambda c: c.update(vision={"marker_green_min": 400}),
        "vision.marker_green_min: must lie in -255 .. 255",
    ),
    (
        "a section that is not an object",
        lambda c: c.update(robot=[120]),
        "robot: must be an object",
    ),
    (
        "no output channel",
        lambda c: c["valves"].update(outputs=[]),
        r"valves.outputs: need 1 to 8 channels \(one per chamber\), got 0",
    ),
    (
        "nine output channels",
        lambda c: c["valves"].update(outputs=[{"serial": 1, "channel": k} for k in range(9)]),
        r"valves.outputs: need 1 to 8 channels \(one per chamber\), got 9",
    ),
    (
        "actual-value inputs that are not one per output",
        lambda c: c["valves"].update(inputs=[{"serial": 527100, "channel": 0}]),
        r"valves.inputs: need none or one per output \(3\), got 1",
    ),
):
    case("6 configuration", _name, "ValueError naming the file and the key")(_config(_edit, _match))


@case(
    "6 configuration",
    "a robot of 1, 2 or 4 chambers given the planar babbling",
    "ValueError naming the file before the first command; vented, no folder left",
)
def _babbling_other_chambers(tmp_path):
    for n in (1, 2, 4):
        config = json.loads(json.dumps(GOOD_CONFIG))
        config["valves"]["outputs"] = [{"serial": 527000, "channel": c} for c in range(n)]
        loaded = load_lab_config(_write(tmp_path, config))
        board = Board()
        rig = LabRig(loaded, valve_api=phidget_api(board), camera=FakeCamera())
        rig._valves.vent_settle_s = 0.0
        times, commands = babbling.planar_babbling(4, 2.0, 100.0)
        with pytest.raises(ValueError, match=r"lab\.json: valves\.outputs: the planar babbling"):
            session.record(
                lambda _c, rig=rig: rig,
                tmp_path / "s",
                times,
                commands,
                {"name": "planar_babbling"},
            )
        assert not (tmp_path / "s").exists()
        assert rig.vented
        assert all(ch.voltage == 0.0 and not ch.is_open for ch in board.channels)
        assert not any(m == "setVoltage" and a[0] > 0 for _, _, m, a in board.calls)


@case(
    "6 configuration",
    "the vision section of a robot with other colours",
    "accepted and used by the calibration",
)
def _vision_section(tmp_path):
    config = json.loads(json.dumps(GOOD_CONFIG))
    config["vision"] = {"marker_green_margin": 50, "body_channels": [1, 0, 2]}
    loaded = load_lab_config(_write(tmp_path, config))
    assert loaded.calibration.segmentation.marker_green_margin == 50


# -- 7. bad arguments --------------------------------------------------------------------------
def _rejects(call, error, match):
    def check():
        with pytest.raises(error, match=match):
            call()

    return check


_X = np.random.default_rng(1).uniform(0, 1, (40, 4))


@functools.cache
def _som() -> SOM:
    """A small trained map for the argument cases, trained when the first case runs."""
    return SOM(4, 4, seed=0).fit(_X, epochs=2)


for _name, _call, _error, _match in (
    ("SOM(0, 5)", lambda: SOM(0, 5), ValueError, "at least 2 nodes"),
    ("sigma given as text", lambda: SOM(4, 4, sigma="1"), TypeError, "sigma must be a number"),
    (
        "a controller's settle time as text",
        lambda: MapController(_som(), None, [1.0, 1.0], settle_s="5"),
        TypeError,
        "settle_s must be a number",
    ),
    ("SOM(1, 1)", lambda: SOM(1, 1), ValueError, "at least 2 nodes"),
    ("SOM(2.5, 3)", lambda: SOM(2.5, 3), TypeError, "rows must be an integer"),
    ("SOM(4, 4, seed=-1)", lambda: SOM(4, 4, seed=-1), ValueError, "seed"),
    ("SOM(4, 4, seed='a')", lambda: SOM(4, 4, seed="a"), TypeError, "seed"),
    ("sigma = 0", lambda: SOM(4, 4, sigma=0), ValueError, "sigma"),
    ("sigma_final < 0", lambda: SOM(4, 4, sigma_final=-1), ValueError, "sigma_final"),
    ("sigma = NaN", lambda: SOM(4, 4, sigma=float("nan")), ValueError, "sigma"),
    ("gamma = 1.5", lambda: SOM(4, 4, gamma=1.5), ValueError, "gamma"),
    ("gamma_final = 0", lambda: SOM(4, 4, gamma_final=0), ValueError, "gamma_final"),
    ("eta = 0.5 (equation 8 overshoots)", lambda: SOM(4, 4, eta=0.5), ValueError, "eta"),
    ("init = 'linear'", lambda: SOM(4, 4, init="linear"), ValueError, "init"),
    (
        "complete(method='nearest')",
        lambda: _som().complete([[0.5, 0.5, np.nan, np.nan]], method="nearest"),
        ValueError,
        "available",
    ),
    (
        "complete(neighbours=0)",
        lambda: _som().complete([[0.5, 0.5, np.nan, np.nan]], neighbours=0),
        ValueError,
        "neighbours",
    ),
    ("a row with no known value", lambda: _som().complete([[np.nan] * 4]), ValueError, "row 0"),
    ("partial_fit(sigma=0)", lambda: _som().partial_fit(_X, sigma=0), ValueError, "sigma"),
    ("partial_fit(eta=0.2)", lambda: _som().partial_fit(_X, eta=0.2), ValueError, "eta"),
    ("umatrix(neighbourhood=6)", lambda: _som().umatrix(6), ValueError, "'edges', 'all', 4, 8"),
    (
        "an unknown recalibration method",
        lambda: recalibration.recalibrate(_som(), _X, "retrain"),
        ValueError,
        "available",
    ),
    (
        "DriftDetector(window=0)",
        lambda: recalibration.DriftDetector(_som(), window=0),
        ValueError,
        "window",
    ),
    (
        "a changed segment with a zero area factor",
        lambda: recalibration.changed_segment(SimulatedSegment(), chamber1_area_factor=0),
        ValueError,
        "chamber1_area_factor",
    ),
    (
        "deformation_labels(bend_fraction=2)",
        lambda: lattice.deformation_labels(_som(), 2.0),
        ValueError,
        "bend_fraction",
    ),
    (
        "held_out_targets(n_targets=0)",
        lambda: evaluation.held_out_targets(SimulatedSegment(), 0),
        ValueError,
        "n_targets",
    ),
    (
        "an unknown babbling motion",
        lambda: babbling.planar_motion_rows(np.arange(10.0), "twist"),
        ValueError,
        "available",
    ),
    (
        "a controller with a negative tolerance",
        lambda: MapController(SOM(4, 4).fit(_X, epochs=1), None, [1.0, 1.0], tolerance_pct=-1),
        ValueError,
        "tolerance_pct",
    ),
    ("an empty table", lambda: tables.write([], "/tmp/x"), ValueError, "no rows"),
):
    case("7 arguments", _name, f"{_error.__name__} naming the argument")(
        _rejects(_call, _error, _match)
    )


def _notebook_rejects(notebook, parameters, match):
    def check(tmp_path):
        import papermill as pm

        with pytest.raises(pm.PapermillExecutionError, match=match):
            pm.execute_notebook(
                paths.ROOT / "notebooks" / notebook,
                tmp_path / notebook,
                parameters={**parameters, "results_dir": str(tmp_path)},
                kernel_name="python3",
                progress_bar=False,
            )

    return check


for _notebook, _parameters, _match in (
    ("04_umatrix_and_clusters.ipynb", {"map_sizes": []}, "map_sizes needs four lattice sides"),
    (
        "03_som_training.ipynb",
        {"map_sizes": [0, 10]},
        "map_sizes needs lattice sides of at least 2",
    ),
    ("01_kinematics.ipynb", {"dt_s": 0.0}, "dt_s > 0"),
    ("05_prediction_error.ipynb", {"cases_dir": "README.md"}, "is a file; it must be a folder"),
    ("09_hysteresis_and_memory.ipynb", {"map_side": 1}, "map_side must be a whole number of at least 2"),
):
    case(
        "7 arguments",
        f"notebook {_notebook[:2]} with {_parameters}",
        "the notebook stops with a ValueError saying what it needs",
    )(_notebook_rejects(_notebook, _parameters, _match))


# -- 8. concurrent runs ------------------------------------------------------------------------
def _writer(kind, path, seed):
    import matplotlib as mpl

    mpl.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(seed)
    for _ in range(15):
        if kind == "figure":
            fig, ax = plt.subplots()
            ax.plot(rng.standard_normal(50))
            figures.save(fig, path)
        elif kind == "dataset":
            session.write_dataset(
                path, session.Dataset(GOOD_X + rng.uniform(0, 1e-3, GOOD_X.shape), np.arange(20))
            )
        elif kind == "table":
            tables.write([{"a": float(rng.uniform()), "b": 1}] * 50, path)


def _concurrent(kind, name, read):
    def check(tmp_path):
        path = tmp_path / name
        context = multiprocessing.get_context("spawn")
        workers = [context.Process(target=_writer, args=(kind, path, s)) for s in (1, 2)]
        for w in workers:
            w.start()
        for w in workers:
            w.join(120)
        assert all(w.exitcode == 0 for w in workers)
        read(path)
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "temporary files left"

    return check


def _read_png(path):
    import matplotlib.image

    assert matplotlib.image.imread(path).ndim == 3


case(
    "8 concurrency", "two runs writing the same figure", "each write is whole: the PNG reads back"
)(_concurrent("figure", "f.png", _read_png))
case("8 concurrency", "two runs writing the same dataset", "the dataset and its sidecar read back")(
    _concurrent(
        "dataset", "d.csv", lambda p: len(session.load_dataset(p).X) == 20 or pytest.fail("rows")
    )
)
case("8 concurrency", "two runs writing the same table", "the table reads back whole")(
    _concurrent(
        "table", "t.csv", lambda p: len(p.read_text().splitlines()) == 51 or pytest.fail("rows")
    )
)


@case(
    "8 concurrency",
    "two Rerun logs written to the same path",
    "the .rrd reads back with every sample of one run",
)
def _rrd_twice(tmp_path):
    from rerun.chunk import RrdReader

    from pdmap.drawing.rerun_log import LatticeLog

    u = np.random.default_rng(0).uniform(size=(6, 6))
    layers = {"clusters": (np.zeros((6, 6), int), ("L",), ("#000000",))}
    logs = [LatticeLog(tmp_path / "x.rrd", f"r{k}", u, layers) for k in range(2)]
    for step in range(5):
        for log in logs:
            log.log_sample(step, 0.25 * step, np.array([1, 2]), 130.0, 0.001)
    for log in logs:
        log.close()
    rows = sum(
        c.num_rows
        for c in RrdReader(str(tmp_path / "x.rrd")).store().stream().to_chunks()
        if c.entity_path == "/lattice/bmu"
    )
    assert rows == 5


# -- 9. shipped data, paths --------------------------------------------------------------------
@case(
    "9 shipped data",
    "a replay with another camera-noise seed",
    "writes <recording>_noise<k>.csv, never the shipped dataset",
)
def _noise_name():
    assert session.dataset_file_name("babbling_planar", 0) == "babbling_planar.csv"
    assert session.dataset_file_name("babbling_planar", 3) == "babbling_planar_noise3.csv"


@case(
    "9 shipped data",
    "a relative path given to a notebook running in notebooks/",
    "resolved against the repository root",
)
def _relative(tmp_path):
    assert (
        paths.resolve("data/processed/babbling_planar.csv")
        == paths.PROCESSED / "babbling_planar.csv"
    )
    assert paths.resolve(tmp_path) == tmp_path


@case(
    "9 shipped data",
    "recording into a session folder that exists",
    "refused: nothing recorded is overwritten",
)
def _existing_session(tmp_path):
    (tmp_path / "s").mkdir()
    times, commands = babbling.planar_babbling(3, 2.0, 100.0)
    with pytest.raises(FileExistsError):
        session.record(
            lambda camera: SimulatedRig(record_to=camera),
            tmp_path / "s",
            times,
            commands,
            {"name": "t"},
        )


# -- 10. the map's details ---------------------------------------------------------------------
@case("10 map", "partial_fit on a map built with an explicit η", "that η is kept, not recomputed")
def _eta_kept():
    som = SOM(4, 4, seed=0, eta=50.0, sigma=2.0).fit(_X, epochs=2)
    sigma = som.sigma_
    som.partial_fit(_X, epochs=1)
    assert som.sigma_ == pytest.approx(1 / 3 + (sigma - 1 / 3) * (1 - 1 / 50.0) ** len(_X))


@case(
    "10 map",
    "two nodes exactly as near as each other",
    "bmu picks the lower index, as training does",
)
def _ties():
    som = SOM(1, 4, seed=0)
    som.weights_ = np.array([[[0.0], [1.0], [1.0], [2.0]]])[..., :1].reshape(1, 4, 1)
    som.offset_, som.scale_ = np.zeros(1), np.ones(1)
    som.weights_ = np.array([[[3.0], [1.0], [1.0], [3.0]]])
    assert som.bmu([[1.0]])[0] == 1
    som.weights_ = np.array([[[0.0], [2.0], [0.0], [2.0]]])
    assert som.bmu([[1.0]])[0] == 0


# -- running the cases -------------------------------------------------------------------------
def _fixtures(check, request):
    import inspect

    names = inspect.signature(check).parameters
    return {name: request.getfixturevalue(name) for name in names}


@pytest.mark.parametrize(("kind", "fault", "outcome", "check"), CASES)
def test_fault(kind, fault, outcome, check, request):  # noqa: ARG001 (ids and the table)
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        check(**_fixtures(check, request))


def table() -> str:
    """The committed table: counts by class, then every case with its asserted outcome."""
    rows = [c.values for c in CASES]
    counts: dict[str, int] = {}
    for kind, *_ in rows:
        counts[kind] = counts.get(kind, 0) + 1
    lines = [
        "# Fault injection",
        "",
        (
            f"{len(rows)} cases in {len(counts)} classes, run by `tests/test_faults.py` "
            "(regenerate this table with `.venv/bin/python tests/test_faults.py`). Beside them, "
            "`tests/test_signal_storm.py` sends bursts of SIGINT and SIGTERM at every call of "
            "the lab rig's exit path and at random moments while it runs (every output at 0 V "
            "at the end of every trial), and `tests/test_hostile.py` throws generated bad "
            "inputs (Hypothesis, the same on every run) at every loader and entry point: a "
            "correct result, a warning or a pdmap error naming the file or argument, never a "
            "bare library exception."
        ),
        "",
        "| class | cases |",
        "|---|---|",
        *(f"| {kind} | {n} |" for kind, n in counts.items()),
        "",
        "| class | fault | outcome, asserted |",
        "|---|---|---|",
    ]
    lines += [f"| {kind} | {fault} | {outcome} |" for kind, fault, outcome, _ in rows]
    return "\n".join(lines) + "\n"


def test_there_are_enough_cases_and_the_committed_table_is_current():
    assert len(CASES) >= 60
    assert (paths.RESULTS / "tables" / "fault_injection.md").read_text() == table()


if __name__ == "__main__":
    (paths.RESULTS / "tables" / "fault_injection.md").write_text(table())
    print(f"wrote {len(CASES)} cases", file=sys.stderr)
