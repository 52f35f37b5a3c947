"""Bringing a lab's own data in: CSVs with other names and units, and a foreign session."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from pdmap import units, vision
from pdmap._repo import paths
from pdmap.acquisition import importers, session


def test_the_template_is_a_valid_dataset():
    data = session.load_dataset(paths.DATA / "templates" / "dataset_template.csv")
    assert data.X.shape == (3, 4)
    assert data.X[1, 3] > 0 > data.X[2, 3]  # p1 alone bends right (κ > 0), p23 alone left


def test_a_csv_with_other_names_and_units_round_trips(tmp_path):
    X = np.array(
        [[0.0, 0.0, 120.5, 0.0002], [60.0, 10.0, 128.4, 0.0075], [5.0, 70.0, 136.2, -0.0074]]
    )
    path = tmp_path / "lab.csv"
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["t", "P1 [bar]", "P2 [bar]", "P3 [bar]", "length_m", "curv_per_m"])
        for k, (p1, p23, lam, kap) in enumerate(X):
            writer.writerow([k, p1 / 100, p23 / 100, p23 / 100, lam / 1000, kap * 1000])
    data = importers.import_csv(
        path,
        {
            "p1_kpa": "P1 [bar]",
            "p23_kpa": ["P2 [bar]", "P3 [bar]"],
            "lambda_mm": "length_m",
            "kappa_per_mm": "curv_per_m",
        },
        {"p1_kpa": "bar", "p23_kpa": "bar", "lambda_mm": "m", "kappa_per_mm": "1/m"},
    )
    np.testing.assert_allclose(data.X, X, rtol=1e-12, atol=1e-12)


def test_a_csv_given_in_the_wrong_unit_warns_and_a_bad_cell_names_its_row(tmp_path):
    path = tmp_path / "lab.csv"
    path.write_text("a,b,c,d\n10,20,130,4.0\n20,30,131,5.0\n")
    mapping = {"p1_kpa": "a", "p23_kpa": "b", "lambda_mm": "c", "kappa_per_mm": "d"}
    with pytest.warns(units.UnitsWarning, match="kappa_per_mm .* 1/m"):
        importers.import_csv(path, mapping)  # κ of 4-5 given as 1/mm: really 1/m
    path.write_text("a,b,c,d\n10,20,130,0.004\n20,x,131,0.005\n")
    with pytest.raises(ValueError, match=r"lab\.csv, row 3, column 'b': 'x' is not a number"):
        importers.import_csv(path, mapping)
    with pytest.raises(ValueError, match="unknown unit 'furlong'"):
        importers.import_csv(path, mapping, {"lambda_mm": "furlong"})
    with pytest.raises(ValueError, match="need at least one pressure"):
        importers.import_csv(path, {"p1_kpa": "a"})


def foreign_log(rec, path, offset_s=0.0):
    """The recording's pressures as another program would log them: ms, bar, its own names."""
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["timestamp_ms", "valve_A_bar", "valve_B_bar", "valve_C_bar", "supply_bar"])
        for t, p in zip(rec.log["time_s"], rec.pressures_kpa, strict=True):
            writer.writerow([f"{1e3 * (t - offset_s):.3f}", *(f"{v / 100:.8f}" for v in p), "6.0"])


def test_a_recording_from_elsewhere_becomes_a_session_that_replays_to_the_same_dataset(
    small_recording, tmp_path
):
    """End to end: a simulated-rig session passed through the importer as if it came from elsewhere."""
    original = session.load_recording(small_recording)
    log = tmp_path / "valves.csv"
    foreign_log(original, log, offset_s=2.0)  # the valve software's clock started 2 s later
    calibration = original.meta["rig"]["calibration"]
    folder = importers.import_session(
        small_recording / session.CAMERA_FILE,
        log,
        tmp_path / "imported",
        time_column="timestamp_ms",
        time_unit="ms",
        time_offset_s=2.0,
        pressure_columns=["valve_A_bar", "valve_B_bar", "valve_C_bar"],
        pressure_unit="bar",
        calibration={k: calibration[k] for k in ("base_px", "tangent", "normal")},
        description="test: the simulated rig's session, imported",
    )
    imported = session.load_recording(folder)
    assert imported.complete
    assert len(imported) == len(original)
    np.testing.assert_allclose(imported.pressures_kpa, original.pressures_kpa, atol=1e-5)
    meta = json.loads((folder / session.META_FILE).read_text())
    assert meta["source"]["pressure_log_sha256"] == session.sha256(log)
    assert meta["rig"]["kind"] == "imported"
    measure = session.noisy_measure(imported.calibration, 0)
    new, _ = session.extract_dataset(imported, measure)
    old, _ = session.extract_dataset(original, session.noisy_measure(original.calibration, 0))
    np.testing.assert_allclose(new.X, old.X, atol=1e-5)


def test_the_command_line_imports_and_refuses_clearly(small_recording, tmp_path):
    original = session.load_recording(small_recording)
    log = tmp_path / "valves.csv"
    foreign_log(original, log)
    base = ",".join(str(v) for v in original.meta["rig"]["calibration"]["base_px"])
    command = [
        sys.executable,
        "-m",
        "pdmap.acquisition.importers",
        str(small_recording / session.CAMERA_FILE),
        str(log),
        str(tmp_path / "cli"),
        "--time-column",
        "timestamp_ms",
        "--time-unit",
        "ms",
        "--pressure-unit",
        "bar",
        "--pressure-columns",
        "valve_A_bar,valve_B_bar,valve_C_bar",
        "--base-px",
        base,
    ]
    done = subprocess.run(command, capture_output=True, text=True, check=False, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{len(original)} samples" in done.stdout
    again = subprocess.run(command, capture_output=True, text=True, check=False, timeout=300)
    assert again.returncode != 0
    assert "exists" in again.stderr
    wrong = [*command[:-2], "--base-px", "320"]
    wrong[5] = str(tmp_path / "cli2")
    bad = subprocess.run(wrong, capture_output=True, text=True, check=False, timeout=300)
    assert "--base-px must be two numbers" in bad.stderr


def test_a_lab_colour_rule_travels_with_the_session(tmp_path):
    rules = vision.Segmentation(marker_green_margin=50, body_channels=(1, 0, 2))
    cal = vision.Calibration(base_px=(320.0, 60.0), segmentation=rules)
    meta = {
        "rig": {
            "calibration": json.loads(
                json.dumps(__import__("dataclasses").asdict(cal), default=list)
            )
        }
    }
    rec = session.Recording(tmp_path, meta, {})
    assert rec.calibration.segmentation == rules


def test_a_failed_import_leaves_nothing_and_the_corrected_one_succeeds(small_recording, tmp_path):
    original = session.load_recording(small_recording)
    log = tmp_path / "valves.csv"
    foreign_log(original, log)
    options = {
        "time_column": "timestamp_ms",
        "pressure_columns": ["valve_A_bar", "valve_B_bar", "valve_C_bar"],
        "pressure_unit": "bar",
        "calibration": {"base_px": original.meta["rig"]["calibration"]["base_px"]},
    }
    target = tmp_path / "raw" / "imported"
    target.parent.mkdir()
    with pytest.raises(ValueError, match=r"the clocks disagree 1e\+03-fold \(is the time unit 's'"):
        importers.import_session(  # the log's ms read as seconds
            small_recording / session.CAMERA_FILE, log, target, **options
        )
    assert not target.exists()
    assert list((tmp_path / "raw").iterdir()) == []  # no half-built folder beside it either
    folder = importers.import_session(
        small_recording / session.CAMERA_FILE, log, target, time_unit="ms", **options
    )
    assert session.load_recording(folder).complete
    with pytest.raises(FileExistsError, match="already exists"):
        importers.import_session(
            small_recording / session.CAMERA_FILE, log, target, time_unit="ms", **options
        )


def test_an_import_never_interpolates_across_a_gap_and_warns_about_a_unit(
    small_recording, tmp_path
):
    original = session.load_recording(small_recording)
    log = tmp_path / "valves.csv"
    foreign_log(original, log)
    lines = log.read_text().splitlines(keepends=True)
    del lines[5:9]  # four samples lost: a gap of about 1 s in the log
    log.write_text("".join(lines))
    options = {
        "time_column": "timestamp_ms",
        "time_unit": "ms",
        "pressure_columns": ["valve_A_bar", "valve_B_bar", "valve_C_bar"],
        "calibration": {"base_px": original.meta["rig"]["calibration"]["base_px"]},
    }
    with (
        pytest.warns(units.UnitsWarning, match="never exceeds .* kPa: pressures in bar"),
        pytest.warns(session.RecordingWarning, match="in a gap of the log"),
    ):
        folder = importers.import_session(  # bar values declared as kPa
            small_recording / session.CAMERA_FILE,
            log,
            tmp_path / "gap",
            pressure_unit="kPa",
            **options,
        )
    imported = session.load_recording(folder)  # loads although frames were left out
    assert len(imported) < len(original)
    assert len(imported.meta["frames_without_log"]) == len(original) - len(imported)


def test_a_foreign_robot_three_inputs_a_tip_position_bar_and_ms_goes_end_to_end(tmp_path):
    """The README's bring-your-own-robot path on a robot unlike pdmap's: three independent
    chambers in bar, a tip position in metres, a clock in ms and trial labels. The import
    keeps every column in pdmap's units under a schema of its own, the dataset file round
    trips, and a map trained on some trials predicts the tip of the held-out ones from
    their pressures far better than the mean tip does."""
    from pdmap import SOM
    from pdmap.acquisition.datasets import load_dataset, write_dataset
    from pdmap.analysis.robots import split_held_out
    from pdmap.physics import kinematics
    from pdmap.physics.robot import SimulatedSegment

    segment = SimulatedSegment.with_fabrication_errors(3)
    rng = np.random.default_rng(0)
    trials, per_trial = 12, 40
    walk = np.clip(np.cumsum(rng.normal(0, 0.06, (trials * per_trial, 3)), axis=0) % 2.0, 0, 2)
    p_bar = np.abs(walk - 1.0)  # a slow walk inside the 0-1 bar cube
    tips = []
    for p in p_bar:
        lam, kx, ky = segment.equilibrium(100.0 * p)
        tip = kinematics.backbone(lam, np.hypot(kx, ky), np.arctan2(ky, kx), n_points=2)[-1]
        tips.append(tip[:2] / 1e3 + rng.normal(0, 2e-4, 2))  # metres, 0.2 mm of noise
    path = tmp_path / "arm.csv"
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["t [ms]", "trial", "P1 (bar)", "P2 (bar)", "P3 (bar)", "tip x", "tip y"])
        for k, (p, tip) in enumerate(zip(p_bar, tips, strict=True)):
            writer.writerow([80 * k, f"T{k // per_trial}", *p, *tip])
    names = {"p1_kpa": "P1 (bar)", "p2_kpa": "P2 (bar)", "p3_kpa": "P3 (bar)"}
    names |= {"tip_x_mm": "tip x", "tip_y_mm": "tip y"}
    units_of = {"p1_kpa": "bar", "p2_kpa": "bar", "p3_kpa": "bar", "tip_x_mm": "m", "tip_y_mm": "m"}
    data = importers.import_csv(path, names, units_of, time="t [ms]", time_unit="ms", run="trial")
    assert data.schema.names == tuple(names)
    assert data.schema.pressures == ("p1_kpa", "p2_kpa", "p3_kpa")
    assert [data.schema[n].chambers for n in data.schema.pressures] == [(0,), (1,), (2,)]
    np.testing.assert_allclose(data.X[:, :3], 100.0 * p_bar, rtol=1e-12)
    np.testing.assert_allclose(data.X[:, 3:], 1e3 * np.array(tips), rtol=1e-12)
    np.testing.assert_allclose(data.time_s[:3], [0.0, 0.08, 0.16])
    np.testing.assert_array_equal(np.unique(data.run_id), np.arange(trials))
    again = load_dataset(write_dataset(tmp_path / "arm_dataset.csv", data))
    assert again.schema.names == data.schema.names
    np.testing.assert_allclose(again.X, data.X, rtol=0, atol=5.1e-5)  # 4 decimals: kPa, mm
    np.testing.assert_array_equal(again.run_id, data.run_id)
    # predict the tip of held-out trials from their pressures
    train, _, _ = split_held_out(data.X, 0.25, seed=1, run_id=data.run_id)
    held = np.array([r for r in data.X if not (train == r).all(axis=1).any()])
    som = SOM(20, 20, seed=0).fit(train, feature_names=list(data.schema.names))
    query = data.schema.query(**{n: held[:, j] for j, n in enumerate(data.schema.pressures)})
    predicted = som.complete(query, on_outside="ignore")[:, 3:]
    error = np.sqrt(np.mean((predicted - held[:, 3:]) ** 2))
    baseline = np.sqrt(np.mean((train[:, 3:].mean(axis=0) - held[:, 3:]) ** 2))
    assert error < 0.2 * baseline, (error, baseline)


def test_an_import_without_a_pressure_or_a_shape_says_what_it_needs(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("a,b\n1,2\n3,4\n")
    for columns in ({"p1_kpa": "a", "p2_kpa": "b"}, {"tip_x_mm": "a"}):
        with pytest.raises(ValueError, match="need at least one pressure"):
            importers.import_csv(path, columns)
    with pytest.raises(ValueError, match="units_of names columns that columns does not map"):
        importers.import_csv(path, {"p1_kpa": "a", "tip_mm": "b"}, {"tip_x_mm": "m"})
    with pytest.raises(ValueError, match="no pdmap unit to convert 'V' to"):
        importers.import_csv(path, {"p1_kpa": "a", "tip_mm": "b", "count": "a"}, {"count": "V"})
