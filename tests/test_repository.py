"""The repository's own rules: pinned environment, clean notebooks, deterministic figures, lint."""

import hashlib
import json
import re
import subprocess
import sys

import matplotlib.pyplot as plt
import numpy as np
import papermill as pm
import pytest

from pdmap._repo import paths
from pdmap.drawing import figures

NOTEBOOKS = sorted((paths.ROOT / "notebooks").glob("*.ipynb"))


def test_environment_pins_every_requirement_exactly():
    lines = [
        line.split(";")[0].strip()
        for line in (paths.ROOT / "environment.txt").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    assert lines
    for line in lines:
        assert re.fullmatch(r"[A-Za-z0-9_.\-\[\]]+==[0-9][A-Za-z0-9.]*", line), line
    names = {line.split("==")[0].split("[")[0].lower() for line in lines}
    required = {
        "numpy",
        "scipy",
        "matplotlib",
        "jupyterlab",
        "papermill",
        "pytest",
        "opencv-python-headless",
        "pyrealsense2",
        "phidget22",
        "rerun-sdk",
    }
    assert required <= names
    assert "rerun-sdk==0.41.0" in lines


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_is_stored_clean_with_a_tagged_parameters_cell(notebook):
    nb = json.loads(notebook.read_text())
    assert nb["metadata"]["kernelspec"]["name"] == "python3"
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert all(not c["outputs"] and c["execution_count"] is None for c in code)
    assert "parameters" in code[0]["metadata"].get("tags", [])
    assert nb["cells"][0]["cell_type"] == "markdown", "a notebook opens with its explanation"
    params = "".join(code[0]["source"])
    random_free = {"00_overview"}  # draws diagrams only: nothing to seed
    for name in ("results_dir", "seed") if notebook.stem not in random_free else ("results_dir",):
        assert re.search(rf"^{name}: \w+ = ", params, re.MULTILINE), (
            f"{name} is not a typed parameter"
        )
    assert not any("def " in "".join(c["source"]) for c in code), "logic belongs in src/pdmap"
    # papermill must parse every parameter (a comment with '=' or ')' can hide one)
    declared = re.findall(r"^(\w+): \w+ = ", params, re.MULTILINE)
    assert sorted(pm.inspect_notebook(str(notebook))) == sorted(declared)
    # teaching material: every notebook ends with take-aways and exercises
    text = " ".join(
        "".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown"
    ).lower()
    assert "take-aways" in text, "no take-aways"
    assert "try this" in text, "no 'try this' exercises"


def test_saved_figures_are_byte_for_byte_reproducible(tmp_path):
    digests = []
    for run in range(2):
        figures.use_style()
        fig, ax = plt.subplots()
        ax.plot(np.linspace(0, 1, 50) ** 2)
        path = figures.save(fig, tmp_path / f"run{run}" / "figure")
        digests.append(hashlib.sha256(path.read_bytes()).hexdigest())
    assert digests[0] == digests[1]
    assert b"Software" not in path.read_bytes()[:200]


def test_results_dir_defaults_to_the_repository(tmp_path):
    assert paths.results_dir(tmp_path / "r") == tmp_path / "r"
    assert (tmp_path / "r" / "figures").is_dir()
    assert (paths.ROOT / "pyproject.toml").is_file()


def test_ruff_is_clean():
    result = subprocess.run(
        [sys.executable, "-m", "ruff", "check", str(paths.ROOT)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_repo_review_reports_no_failures():
    result = subprocess.run(
        [sys.executable, "-m", "repo_review", str(paths.ROOT), "--format", "json"],
        capture_output=True,
        text=True,
        check=False,
    )
    checks = json.loads(result.stdout)["checks"]
    failed = {name: c["description"] for name, c in checks.items() if c["result"] is False}
    assert not failed


def test_a_killed_writers_temporary_is_removed_by_the_next_write_and_no_other(tmp_path):
    import os
    import signal

    from pdmap import atomic

    target = tmp_path / "map.npz"
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    child.send_signal(signal.SIGKILL)
    child.wait()
    orphan = tmp_path / f".map.npz.{child.pid}.abc123.tmp"  # what the killed writer left
    orphan.write_bytes(b"half a map")
    alive = tmp_path / f".map.npz.{os.getpid()}.def456.tmp"  # a write under way in this process
    alive.write_bytes(b"being written")
    atomic.write_text(target, "the map")
    assert target.read_text() == "the map"
    assert not orphan.exists()
    assert alive.exists()
    assert oct(target.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask():
    import os

    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def test_every_import_path_of_the_last_release_is_the_moved_module():
    import importlib
    import re

    moved = 0
    for shim in sorted((paths.ROOT / "src" / "pdmap").glob("*.py")):
        match = re.search(r"Moved to :mod:`(pdmap\.[\w.]+)`", shim.read_text())
        if not match:
            continue
        old = importlib.import_module(f"pdmap.{shim.stem}")
        assert old is importlib.import_module(match[1]), shim.name
        moved += 1
    assert moved == 25
