"""Every notebook runs headless through papermill, with small parameters, into a temporary folder."""

import json
from pathlib import Path

import papermill as pm
import pytest
from rerun.chunk import RrdReader

from pdmap import paths, session

NOTEBOOKS = sorted((paths.ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))

#: Small sizes per notebook so that the suite stays fast.
SMALL = {
    "01_kinematics": {"grid_points": 7, "ramp_time_s": 4.0, "hold_time_s": 2.0, "dt_s": 0.1},
    "02_data_collection": {},  # replays the whole shipped recording (734 frames)
    "03_som_training": {"map_sizes": [4, 8], "epochs": 4, "trace_every": 2},
}


def run(notebook: Path, tmp_path: Path, **parameters) -> Path:
    """Execute a notebook with its writes redirected into tmp_path."""
    known = pm.inspect_notebook(str(notebook))
    redirect = {"results_dir": tmp_path / "results", "dataset_dir": tmp_path / "processed"}
    parameters = {**{k: str(v) for k, v in redirect.items() if k in known}, **parameters}
    executed = tmp_path / notebook.name
    pm.execute_notebook(
        notebook,
        executed,
        parameters=parameters,
        kernel_name="python3",
        cwd=notebook.parent,
        execution_timeout=900,
        progress_bar=False,
    )
    return executed


def test_every_notebook_has_small_parameters():
    assert NOTEBOOKS, "no notebooks found"
    assert {nb.stem for nb in NOTEBOOKS} == set(SMALL)


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_and_writes_its_figures(notebook: Path, tmp_path: Path):
    run(notebook, tmp_path, **SMALL[notebook.stem])
    prefix = notebook.stem[:2]
    written = sorted(p.name for p in (tmp_path / "results" / "figures").glob(f"{prefix}_*.png"))
    committed = sorted(p.name for p in (paths.RESULTS / "figures").glob(f"{prefix}_*.png"))
    assert written, "the notebook wrote no figures"
    assert written == committed, "figures written differ from those committed under results/"
    # datasets a notebook derives in its default mode are the ones committed in data/processed
    for dataset in (tmp_path / "processed").glob("*.csv"):
        assert dataset.read_text() == (paths.PROCESSED / dataset.name).read_text(), dataset.name
    # Rerun logs open and hold one camera image and one backbone per replayed frame
    written = [p for p in (tmp_path / "processed").glob("*.csv") if ".frames" not in p.suffixes]
    datasets = [session.load_dataset(p) for p in written]
    for rrd in (tmp_path / "results" / "rerun").glob("*.rrd"):
        rows: dict[str, int] = {}
        for chunk in RrdReader(str(rrd)).store().stream().to_chunks():
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
        assert rows.get("/camera/image", 0) > 0, rrd.name
        if datasets:  # nothing is flagged in the shipped recording: every frame was measured
            assert rows["/camera/image"] == rows["/robot/backbone"] == len(datasets[0].X)
    # the source notebook is untouched: still without outputs
    source = json.loads(notebook.read_text())
    assert all(not c.get("outputs") for c in source["cells"] if c["cell_type"] == "code")


def test_notebook_02_simulate_mode_records_a_session_that_replays_to_every_sample(tmp_path):
    run(
        paths.ROOT / "notebooks" / "02_data_collection.ipynb",
        tmp_path,
        mode="simulate",
        recording="ci_session",
        raw_dir=str(tmp_path / "raw"),
        n_samples=16,
        sample_rate_hz=2.0,
    )
    rec = session.load_recording(tmp_path / "raw" / "ci_session")
    assert rec.complete
    assert len(rec) == 16
    dataset = session.load_dataset(tmp_path / "processed" / "ci_session.csv")
    assert len(dataset.X) == 16
