"""The pdmap command: preview, jog, calibrate (planar and 3-D rigs), import, reproduce; and pdmap
installed outside a checkout."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from fake_devices import Board, FakeCamera, RenderingCamera, phidget_api

from pdmap import cli, optional
from pdmap._repo import paths
from pdmap.hardware import render
from pdmap.hardware.camera import Frameset
from pdmap.hardware.valves import Channel, ValveBank
from pdmap.physics import kinematics
from pdmap.physics.robot import SimulatedSegment

ROOT = Path(__file__).resolve().parents[1]
CONFIG = """
[valves]
part_number = "VPPE-3-1-1/8-2-010-E1"
outputs = [{ serial = 527000, channel = 0 }, { serial = 527000, channel = 1 },
           { serial = 527000, channel = 2 }]
{inputs}
[robot]
max_pressure_kpa = 100

[calibration]
base_px = [320, 60]
"""
INPUTS = """inputs = [{ serial = 527000, channel = 3 }, { serial = 527000, channel = 4 },
          { serial = 527000, channel = 5 }]"""


@pytest.fixture
def config_file(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text(CONFIG.replace("{inputs}", INPUTS))
    return path


def test_preview_writes_the_frame_with_its_arc_and_prints_the_measured_shape(
    config_file, tmp_path, capsys
):
    """The fake camera films a simulated segment at the pressures the fake valves hold
    (chamber 1 at 40 kPa): the preview measures its λ and κ back within 1 mm and 0.3 1/m."""
    board = Board(actual_volts=0.0)
    segment = SimulatedSegment.with_fabrication_errors(1)
    bank = ValveBank([Channel(527000, c) for c in range(3)], 200.0, 100.0, api=phidget_api(board))
    try:
        bank.set_pressures([40.0, 0.0, 0.0])
        out = tmp_path / "check" / "preview.png"
        argv = ["preview", "--config", str(config_file), "--out", str(out)]
        assert cli.main(argv, camera=RenderingCamera(board, segment)) == 0
    finally:
        bank.vent()
    printed = capsys.readouterr().out
    image = cv2.imread(str(out))
    assert image.shape == (480, 640, 3)
    assert (image == cli.ARC_BGR).all(axis=2).sum() > 50  # the arc is drawn
    lam, kx, _ = segment.equilibrium([40.0, 0.0, 0.0])
    measured_lambda = float(printed.split("λ = ")[1].split(" mm")[0])
    measured_kappa = float(printed.split("κ = ")[1].split(" 1/m")[0])
    assert measured_lambda == pytest.approx(lam, abs=1.0)
    assert measured_kappa == pytest.approx(-1e3 * kx, abs=0.3)  # pdmap's κ_planar = -κx
    assert measured_kappa > 2.0  # a real bend, not a straight robot


def test_preview_says_why_a_frame_was_not_measured(config_file, tmp_path, capsys):
    out = tmp_path / "preview.png"
    assert (
        cli.main(["preview", "--config", str(config_file), "--out", str(out)], camera=FakeCamera())
        == 0
    )
    assert "not measured" in capsys.readouterr().out
    assert out.is_file()


def test_jog_sets_one_chamber_reads_it_back_and_vents(config_file, capsys):
    board = Board(actual_volts=1.5)
    argv = [
        "jog",
        "--config",
        str(config_file),
        "--chamber",
        "2",
        "--kpa",
        "30",
        "--hold-s",
        "0.05",
    ]
    assert cli.main(argv, valve_api=phidget_api(board)) == 0
    outputs = board.channels[:3]
    volts = [(ch, args[0]) for ch, _, method, args in board.calls if method == "setVoltage"]
    assert max(v for _, v in volts) == pytest.approx(10.0 * 30.0 / 200.0)  # VPPE 2 bar, 0-10 V
    assert all(ch.voltage == 0.0 for ch in outputs)  # vented
    printed = capsys.readouterr().out
    assert "sent 30 kPa" in printed
    assert "read back p1 30.0, p2 30.0, p3 30.0 kPa" in printed  # 1.5 V on every input


def test_jog_clamps_and_refuses_what_it_cannot_do(config_file, capsys):
    board = Board()
    argv = ["jog", "--config", str(config_file), "--chamber", "1", "--kpa", "500", "--hold-s", "0"]
    assert cli.main(argv, valve_api=phidget_api(board)) == 0
    assert "sent 100 kPa (clamped to max_pressure_kpa = 100)" in capsys.readouterr().out
    for chamber, kpa, message in [
        ("4", "10", "chamber must be 1-3"),
        ("1", "-5", ">= 0 kPa"),
        ("1", "nan", ">= 0 kPa"),
    ]:
        argv = ["jog", "--config", str(config_file), "--chamber", chamber, "--kpa", kpa]
        assert cli.main(argv, valve_api=phidget_api(Board())) == 1
        assert message in capsys.readouterr().err
    assert cli.main(["jog", "--config", "missing.toml", "--chamber", "1", "--kpa", "1"]) == 1
    assert "lab configuration not found" in capsys.readouterr().err


def _config_of(tmp_path, n, with_inputs):
    """A lab configuration of ``n`` chambers (outputs on channels 0.., inputs on 10..)."""
    outputs = ", ".join(f"{{ serial = 527000, channel = {c} }}" for c in range(n))
    inputs = ", ".join(f"{{ serial = 527000, channel = {10 + c} }}" for c in range(n))
    text = CONFIG.replace(
        "outputs = [{ serial = 527000, channel = 0 }, { serial = 527000, channel = 1 },\n"
        "           { serial = 527000, channel = 2 }]",
        f"outputs = [{outputs}]",
    ).replace("{inputs}", f"inputs = [{inputs}]" if with_inputs else "")
    path = tmp_path / f"lab{n}.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("n", [1, 2, 4, 8])
def test_jog_and_preview_work_for_any_number_of_chambers(tmp_path, capsys, n):
    """A robot of 1, 2, 4 or 8 chambers: jog sets the last chamber only (clamped), reads one
    pressure back per chamber and vents every valve; a chamber beyond the file's outputs is
    refused naming the file; preview (no valves) works on the same file."""
    config = _config_of(tmp_path, n, with_inputs=True)
    board = Board(actual_volts=1.0)  # 20 kPa on every 2-bar 0-10 V input
    argv = ["jog", "--config", str(config), "--chamber", str(n), "--kpa", "500", "--hold-s", "0.05"]
    assert cli.main(argv, valve_api=phidget_api(board)) == 0
    outputs = [ch for ch in board.channels if hasattr(ch, "enabled")]
    assert len(outputs) == n
    first = {}  # the first non-zero setpoint of each output
    for _, channel, method, args in board.calls:
        if method == "setVoltage" and args[0] > 0:
            first.setdefault(channel, args[0])
    assert first == {n - 1: pytest.approx(10.0 * 100.0 / 200.0)}  # clamped to 100 kPa
    assert all(ch.voltage == 0.0 and not ch.is_open for ch in outputs)  # vented
    printed = capsys.readouterr().out
    assert (
        f"chamber {n}: asked 500 kPa, sent 100 kPa (clamped to max_pressure_kpa = 100)" in printed
    )
    readings = ", ".join(f"p{i + 1} 20.0" for i in range(n))
    assert f"the valves read back {readings} kPa" in printed
    argv = ["jog", "--config", str(config), "--chamber", str(n + 1), "--kpa", "10"]
    assert cli.main(argv, valve_api=phidget_api(Board())) == 1
    err = capsys.readouterr().err
    assert f"chamber must be 1-{n} ({config}: valves.outputs has {n}), got {n + 1}" in err
    (tmp_path / "no_inputs").mkdir()
    without = _config_of(tmp_path / "no_inputs", n, with_inputs=False)
    argv = ["jog", "--config", str(without), "--chamber", "1", "--kpa", "10", "--hold-s", "0"]
    assert cli.main(argv, valve_api=phidget_api(Board())) == 0
    assert "no actual-value inputs configured; vented" in capsys.readouterr().out
    out = tmp_path / "preview.png"
    argv = ["preview", "--config", str(config), "--out", str(out)]
    assert cli.main(argv, camera=FakeCamera()) == 0
    assert "not measured" in capsys.readouterr().out
    assert out.is_file()


def test_every_command_has_help_and_a_wrong_command_line_exits_2(capsys):
    for command in (["--help"], ["preview", "--help"], ["jog", "--help"], ["import", "--help"]):
        with pytest.raises(SystemExit) as exit_:
            cli.main(command)
        assert exit_.value.code == 0
        assert "usage: pdmap" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_:
        cli.main(["jog", "--chamber", "1"])
    assert exit_.value.code == 2


def test_reproduce_outside_a_checkout_says_what_it_needs(monkeypatch, capsys):
    monkeypatch.setattr(paths, "IS_CHECKOUT", False)
    assert cli.main(["reproduce"]) == 1
    assert "not a pdmap checkout" in capsys.readouterr().err


def test_a_missing_driver_names_the_extra_that_installs_it(monkeypatch):
    from pdmap.hardware.camera import LiveCamera

    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(
        ImportError,
        match=r"the RealSense camera needs pyrealsense2, which is not installed: pip install 'pdmap\[lab\]'",
    ):
        LiveCamera()
    monkeypatch.setitem(sys.modules, "rerun", None)
    monkeypatch.setitem(sys.modules, "rerun.blueprint", None)
    with pytest.raises(ImportError, match=r"pdmap\[viewer\]"):
        optional.require("rerun.blueprint", "Rerun logging")


def test_pdmap_installed_outside_the_checkout_keeps_data_where_it_runs(tmp_path):
    """pip install of the built wheel into a folder of its own: the package imports from
    there, its data and results live under the working directory (or $PDMAP_HOME), the
    `pdmap` command is declared, and reproduce says it needs a checkout."""
    wheels = tmp_path / "wheels"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(
        [*pip, "wheel", "--no-deps", "-w", str(wheels), str(ROOT)], check=True, timeout=600
    )
    (wheel,) = wheels.glob("pdmap-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        entry_points = next(n for n in archive.namelist() if n.endswith("entry_points.txt"))
        assert "pdmap = pdmap.cli:main" in archive.read(entry_points).decode()
    site = tmp_path / "site"
    subprocess.run(
        [*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True, timeout=600
    )
    elsewhere = tmp_path / "lab"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    env.pop("PDMAP_HOME", None)
    code = "import pdmap; from pdmap._repo import paths; print(pdmap.__file__); print(paths.ROOT); print(paths.IS_CHECKOUT)"
    run = subprocess.run(
        [sys.executable, "-c", code],
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    where, root, checkout = run.stdout.split("\n")[:3]
    assert Path(where).is_relative_to(site)
    assert Path(root) == elsewhere.resolve()
    assert checkout == "False"
    home = tmp_path / "home"
    run = subprocess.run(
        [sys.executable, "-c", code],
        cwd=elsewhere,
        env={**env, "PDMAP_HOME": str(home)},
        capture_output=True,
        text=True,
        check=True,
    )
    assert Path(run.stdout.split("\n")[1]) == home.resolve()
    run = subprocess.run(
        [sys.executable, "-m", "pdmap", "reproduce"],
        check=False,
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
    )
    assert run.returncode == 1
    assert "not a pdmap checkout" in run.stderr


def test_calibrate_finds_the_view_from_two_frames_on_the_rig_and_vents(config_file, capsys):
    """Wrong base and normal in the file; the fake rig films the simulated segment at the
    pressures its valves hold: calibrate prints the rendered rig's base (320, 60) px,
    tangent (0, 1) and normal (-1, 0), and leaves every valve at 0 V."""
    text = config_file.read_text().replace(
        "base_px = [320, 60]", "base_px = [300, 80]\nnormal = [1, 0]"
    )
    config_file.write_text(text)
    board = Board(actual_volts=0.0)
    camera = RenderingCamera(board, SimulatedSegment())
    argv = ["calibrate", "--config", str(config_file), "--kpa", "40", "--settle-s", "0"]
    assert cli.main(argv, camera=camera, valve_api=phidget_api(board)) == 0
    printed = capsys.readouterr().out

    def pair(key):
        line = next(x for x in printed.splitlines() if x.startswith(f"{key} = "))
        return [float(v) for v in line.split("[")[1].split("]")[0].split(",")]

    np.testing.assert_allclose(pair("base_px"), [320.0, 60.0], atol=1.5)
    np.testing.assert_allclose(pair("tangent"), [0.0, 1.0], atol=0.02)
    np.testing.assert_allclose(pair("normal"), [-1.0, 0.0], atol=0.02)
    assert "# was [300.0, 80.0]" in printed
    assert all(ch.voltage == 0.0 for ch in board.channels[:3])


# -- a 3-D rig: a [spatial] section ------------------------------------------------------------
SPATIAL_SCENE = render.SpatialScene()  # the simulated 3-D camera, 640x480


@pytest.fixture
def spatial_config_file(tmp_path):
    """The three-chamber configuration with the simulated 3-D camera's pose in ``[spatial]``."""
    pose = SPATIAL_SCENE.pose
    rows = ", ".join(f"[{', '.join(repr(v) for v in row)}]" for row in pose.rotation)
    spatial = f"""
[spatial]
rotation = [{rows}]
translation_mm = [{", ".join(repr(v) for v in pose.translation_mm)}]
body_radius_mm = {SPATIAL_SCENE.body_radius_mm}
marker_radius_mm = {SPATIAL_SCENE.marker_radius_mm}
"""
    path = tmp_path / "lab3d.toml"
    path.write_text(CONFIG.replace("{inputs}", "") + spatial)
    return path


class FramesCamera(FakeCamera):
    """A camera whose grab() returns one given frameset."""

    def __init__(self, frames):
        super().__init__()
        self.frames = frames

    def grab(self, timeout_ms=5000):  # noqa: ARG002 (the real signature)
        return self.frames


def spatial_frames(length_mm, kappa_x_per_mm, kappa_y_per_mm):
    """The simulated 3-D camera's frameset of the arc (λ, κx, κy)."""
    centreline = kinematics.backbone(
        length_mm,
        np.hypot(kappa_x_per_mm, kappa_y_per_mm),
        np.arctan2(kappa_y_per_mm, kappa_x_per_mm),
        80,
    )
    color, depth = render.render_spatial(SPATIAL_SCENE, centreline)
    return Frameset(1, 0.0, color, depth, SPATIAL_SCENE.intrinsics), centreline


def pixel(point_mm):
    """Where the simulated 3-D camera sees a base-frame point: u = ppx + fx X/Z, v = ppy + fy Y/Z."""
    k = SPATIAL_SCENE.intrinsics
    x, y, z = SPATIAL_SCENE.pose.to_camera(np.asarray([point_mm]))[0]
    return np.array([k.ppx + k.fx * x / z, k.ppy + k.fy * y / z])


def test_preview_of_a_3d_rig_measures_lambda_and_both_curvatures_and_draws_them(
    spatial_config_file, tmp_path, capsys
):
    """A frame of the simulated segment bent by p = (60, 10, 30) kPa, seen by the simulated
    3-D camera: preview prints λ, κx and κy within 1 mm and 0.3 1/m, and draws the base
    cross on the projected base, the arc along the projected backbone and the tip on it."""
    lam, kx, ky = SimulatedSegment().equilibrium([[60.0, 10.0, 30.0]])[0]
    frames, centreline = spatial_frames(lam, kx, ky)
    out = tmp_path / "check" / "preview3d.png"
    argv = ["preview", "--config", str(spatial_config_file), "--out", str(out)]
    assert cli.main(argv, camera=FramesCamera(frames)) == 0
    printed = capsys.readouterr().out

    def value(name, unit):
        return float(printed.split(f"{name} = ")[1].split(f" {unit}")[0])

    assert value("λ", "mm") == pytest.approx(lam, abs=1.0)
    assert value("κx", "1/m") == pytest.approx(1e3 * kx, abs=0.3)
    assert value("κy", "1/m") == pytest.approx(1e3 * ky, abs=0.3)
    assert 1e3 * np.hypot(kx, ky) > 2.0  # a real bend, in a direction of its own
    magnitude = float(printed.split("(|κ| ")[1].split(" 1/m")[0])
    assert magnitude == pytest.approx(1e3 * np.hypot(kx, ky), abs=0.3)
    psi_deg = float(printed.split("ψ ")[1].split("°")[0])
    assert psi_deg == pytest.approx(np.degrees(np.arctan2(ky, kx)), abs=3.0)
    image = cv2.imread(str(out))
    assert image.shape == (480, 640, 3)
    arc = np.argwhere((image == cli.ARC_BGR).all(axis=2))[:, ::-1]  # (u, v)
    assert len(arc) > 50
    assert np.linalg.norm(arc - pixel(centreline[-1]), axis=1).min() < 3.0  # up to the tip
    tip = np.argwhere((image == cli.TIP_BGR).all(axis=2))[:, ::-1]
    assert np.linalg.norm(tip - pixel(centreline[-1]), axis=1).max() < 9.0  # a 6 px ring on it
    base = np.argwhere((image == cli.BASE_BGR).all(axis=2))[:, ::-1]
    off_base = np.linalg.norm(base - pixel([0.0, 0.0, 0.0]), axis=1)
    assert off_base.min() < 1.5  # a 16 px cross on the base (the arc covers its lower arm)
    assert off_base.max() < 9.5


def test_preview_of_a_3d_rig_says_why_a_frame_was_not_measured(
    spatial_config_file, tmp_path, capsys
):
    """Bent 75° straight away from the camera, the tip marker sinks behind the body."""
    kappa = np.deg2rad(75.0) / 140.0
    frames, _ = spatial_frames(140.0, 0.0, -kappa)
    out = tmp_path / "preview3d.png"
    argv = ["preview", "--config", str(spatial_config_file), "--out", str(out)]
    assert cli.main(argv, camera=FramesCamera(frames)) == 0
    printed = capsys.readouterr().out
    assert printed.startswith(f"{out}: not measured: ")
    assert "hidden" in printed or "not found" in printed
    image = cv2.imread(str(out))
    assert not (image == cli.ARC_BGR).all(axis=2).any()  # no arc drawn


def test_calibrate_refuses_a_3d_configuration_naming_the_file(spatial_config_file, capsys):
    """Before the camera opens or a valve moves: the 3-D pose is set in [spatial]."""
    board = Board()
    argv = ["calibrate", "--config", str(spatial_config_file), "--kpa", "40", "--settle-s", "0"]
    assert cli.main(argv, camera=None, valve_api=phidget_api(board)) == 1
    err = capsys.readouterr().err
    assert f"pdmap calibrate: error: {spatial_config_file}: this is a 3-D configuration" in err
    for named in ("[spatial]", "CameraPose.look_at", "docs/lab.md"):
        assert named in err
    assert board.calls == []  # no valve was opened
