"""Shared test settings (a headless matplotlib backend) and fixtures."""

import os
import shutil

os.environ.setdefault("MPLBACKEND", "Agg")

import pytest

from pdmap.acquisition import babbling, session
from pdmap.hardware.rig import SimulatedRig
from pdmap.physics.robot import SimulatedSegment


@pytest.fixture(scope="session")
def small_recording(tmp_path_factory):
    """A 12-sample planar session recorded from the simulated rig (folder path)."""
    folder = tmp_path_factory.mktemp("raw") / "small"
    times, commands = babbling.planar_babbling(12, 2.0, 100.0)
    segment = SimulatedSegment.with_fabrication_errors(1)
    session.record(
        lambda camera: SimulatedRig(segment, record_to=camera),
        folder,
        times,
        commands,
        {"name": "planar_babbling", "n_samples": 12},
        seed=1,
    )
    return folder


@pytest.fixture
def recording_copy(small_recording, tmp_path):
    """A fresh copy of the small recording that a test may damage."""
    target = tmp_path / "copy"
    shutil.copytree(small_recording, target)
    return target


@pytest.fixture(scope="session")
def foreign_arm_dataset(tmp_path_factory):
    """An imported CSV of a robot unlike pdmap's (tests/foreign_robot.py): three chambers
    logged in bar, a tip position in m, a clock in ms, twelve trials of 40 samples, imported
    with import_csv into the schema [p1_kpa, p2_kpa, p3_kpa, tip_x_mm, tip_y_mm] (path)."""
    import foreign_robot

    folder = tmp_path_factory.mktemp("foreign_arm")
    log = foreign_robot.write_log(folder / "arm_log.csv")
    return foreign_robot.import_log(log, folder / "arm_dataset.csv")
