"""Shared test settings (a headless matplotlib backend), the order and grouping of tests
for ``make test`` (pytest-xdist), and fixtures."""

import contextlib
import importlib.util
import os
import shutil
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")
# One BLAS thread in each worker and in each notebook kernel it starts (before numpy loads
# OpenBLAS): tests run side by side on every core, and BLAS threads that outnumber the cores
# spin against each other (pdmap._repo.notebooks.blas_threads).
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
# The arithmetic make reproduce's kernels compute in, here too (pdmap._repo.arithmetic: loaded
# by its path, since importing pdmap would load numpy before the pins are set).
_spec = importlib.util.spec_from_file_location(
    "_arithmetic", Path(__file__).parents[1] / "src" / "pdmap" / "_repo" / "arithmetic.py"
)
_arithmetic = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_arithmetic)
for _name, _value in _arithmetic.pins().items():
    os.environ.setdefault(_name, _value)

import pytest

from pdmap.acquisition import babbling, session
from pdmap.hardware.rig import SimulatedRig
from pdmap.physics.robot import SimulatedSegment

# -- make test runs the suite on every core (-n auto: the Makefile; --dist loadgroup: pyproject)
#: Tests that run one notebook each: the longest, and independent of each other, so each
#: goes to whichever worker is free. Every other module runs whole on one worker, so that
#: its module-scoped fixtures (the course site of test_docs, trained maps) are built once.
ONE_BY_ONE = ("test_notebooks.py", "test_exercises.py")
#: Rough seconds on two cores of a unit of work (a module, or a test of ONE_BY_ONE), by the
#: start of its name (the first match counts): the longest start first, so that the run
#: does not end on one long unit while the other cores wait. Only an order: a unit missing
#: here runs all the same (as 1 s), in the collection's order among its equals.
SECONDS = (
    ("test_docs.py", 60),
    ("test_notebooks.py::test_notebook_runs_and_writes_its_figures[05", 45),
    ("test_faults.py", 35),
    ("test_exercises.py::test_every_exercise_runs[05", 30),
    ("test_notebooks.py::test_notebook_runs_and_writes_its_figures[09", 25),
    ("test_exercises.py::test_every_exercise_runs[08", 20),
    ("test_notebooks.py::test_notebook_runs_and_writes_its_figures[08", 19),
    ("test_exercises.py::test_every_exercise_runs[09", 15),
    ("test_notebooks.py::test_", 12),
    ("test_memory.py", 12),
    ("test_signal_storm.py", 11),
    ("test_control.py", 10),
    ("test_exercises.py::test_every_exercise_runs", 8),
    ("test_cli.py", 8),
    ("test_clusters.py", 8),
)


def _unit(item: pytest.Item) -> str:
    """The unit of work ``item`` belongs to: its module, or itself in :data:`ONE_BY_ONE`."""
    module = item.nodeid.split("::")[0].removeprefix("tests/")
    return item.nodeid.removeprefix("tests/") if module in ONE_BY_ONE else module


def pytest_configure(config):
    """Before the workers start (in xdist's controller), compile pdmap's numba kernels once
    (pdmap._repo.warm): workers, kernels and pool processes started together would each
    compile them in a fresh checkout. Then start the server notebook kernels are forked from."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        return
    if getattr(config.option, "numprocesses", None):
        from pdmap._repo.warm import warm_quietly

        warm_quietly()
    # the notebooks' kernels: forks of one server that has loaded pdmap (pdmap._repo.prewarmed),
    # for the workers too (they inherit its address); not for a run of modules that start none
    if _runs_notebooks(config.args):
        from pdmap._repo import prewarmed

        config._prewarmed = contextlib.ExitStack()
        config._prewarmed.enter_context(prewarmed.serving())


def _runs_notebooks(args: list[str]) -> bool:
    """Whether the tests named by pytest's ``args`` may start notebook kernels: a folder or
    nothing named, or a module that calls the runner."""
    files = [Path(arg.split("::")[0]) for arg in args]
    return not files or any(
        not f.is_file() or "notebooks.run" in f.read_text(encoding="utf-8") for f in files
    )


def pytest_unconfigure(config):
    if hasattr(config, "_prewarmed"):
        config._prewarmed.close()


@pytest.hookimpl(tryfirst=True)  # before xdist reads the xdist_group marks
def pytest_collection_modifyitems(items):
    """One xdist_group per module but :data:`ONE_BY_ONE`; the units ordered longest first
    by :data:`SECONDS`. The order is the same in every worker, as xdist requires; without
    xdist only the order changes."""
    first_seen: dict[str, int] = {}
    for item in items:
        unit = _unit(item)
        first_seen.setdefault(unit, len(first_seen))
        if unit.endswith(".py"):
            item.add_marker(pytest.mark.xdist_group(unit))

    def seconds(unit: str) -> float:
        return next((s for start, s in SECONDS if unit.startswith(start)), 1.0)

    items.sort(key=lambda item: (-seconds(_unit(item)), first_seen[_unit(item)]))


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
