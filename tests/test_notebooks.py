"""Every notebook runs headless through papermill, with small parameters, into a temporary folder."""

import json
from pathlib import Path

import papermill as pm
import pytest

from pdmap import paths

NOTEBOOKS = sorted((paths.ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))

#: Small sizes per notebook so that the suite stays fast; results_dir is added per test.
SMALL = {
    "01_kinematics": {"grid_points": 7, "ramp_time_s": 4.0, "hold_time_s": 2.0, "dt_s": 0.1},
}


def test_every_notebook_has_small_parameters():
    assert NOTEBOOKS, "no notebooks found"
    assert {nb.stem for nb in NOTEBOOKS} == set(SMALL)


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_and_writes_its_figures(notebook: Path, tmp_path: Path):
    parameters = {**SMALL[notebook.stem], "results_dir": str(tmp_path / "results")}
    executed = tmp_path / notebook.name
    pm.execute_notebook(
        notebook,
        executed,
        parameters=parameters,
        kernel_name="python3",
        cwd=notebook.parent,
        execution_timeout=600,
        progress_bar=False,
    )
    prefix = notebook.stem[:2]
    written = sorted(p.name for p in (tmp_path / "results" / "figures").glob(f"{prefix}_*.png"))
    committed = sorted(p.name for p in (paths.RESULTS / "figures").glob(f"{prefix}_*.png"))
    assert written, "the notebook wrote no figures"
    assert written == committed, "figures written differ from those committed under results/"
    # the source notebook is untouched: still without outputs
    source = json.loads(notebook.read_text())
    assert all(not c.get("outputs") for c in source["cells"] if c["cell_type"] == "code")
