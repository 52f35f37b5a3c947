"""Every notebook runs headless through papermill, with small parameters, into a temporary folder."""

import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import papermill as pm
import pytest
from rerun.chunk import RrdReader

from pdmap import SOM
from pdmap._repo import notebooks, paths
from pdmap.acquisition import session

NOTEBOOKS = sorted((paths.ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))

#: Small sizes per notebook so that the suite stays fast.
SMALL = {
    "00_overview": {},
    "01_kinematics": {"grid_points": 7, "ramp_time_s": 4.0, "hold_time_s": 2.0, "dt_s": 0.1},
    "02_data_collection": {},  # replays the whole shipped recording (734 frames)
    "03_som_training": {
        "map_sizes": [4, 8],
        "epochs": 4,
        "trace_every": 2,
        "organise_side": 6,
        "organise_epochs": 3,
    },
    "04_umatrix_and_clusters": {"map_sizes": [4, 6, 8, 12], "epochs": 5, "symbol_every": 4},
    "05_prediction_error": {
        "n_targets": 30,
        "n_seeds": 2,
        "sweep_seeds": 1,
        "unseen_seeds": 1,
        "unseen_samples": 150,
        "map_side": 12,
        "lattice_sizes": [6, 12],
        "sample_counts": [150, 300],
        "minisom_epochs": 1,
        "n_drawn": 2,
        "workers": 2,
    },
    "06_recalibration": {
        "n_samples": 30,
        "fractions": [0.5, 1.0],
        "map_side": 10,
        "restart_epochs": 3,
        "dsom_epochs": 1,
        "dsom_elasticities": [4.0],
        "n_targets": 20,
        "window": 8,
        "n_validation": 12,
        "n_unchanged_runs": 1,
    },
    "07_control": {"n_targets": 4, "map_side": 16, "sweep_points": 3, "max_corrections": 2},
    "08_3d_motions": {
        "n_samples": 500,
        "rate_kpa_per_s": 40.0,
        "n_targets": 30,
        "map_side": 10,
        "workspace_points": 4,
        "trajectory_points": 8,
        "n_drawn_3d": 1,
        "control_targets": 3,
        "circle_points": 4,
        "max_corrections": 2,
    },
    "09_hysteresis_and_memory": {
        "n_runs": 1,
        "n_samples": 200,
        "n_targets": 5,
        "n_drawn": 2,
        "drawn_targets": 4,
        "n_free": 1,
        "control_targets": 2,
        "lag_spacings": [4],
        "lag_counts": [1, 2],
        "map_side": 20,
        "workers": 1,
    },
}
#: Notebooks whose outputs a second run must reproduce byte for byte (02 replays the
#: shipped recording, and its dataset is compared with the committed one instead).
TWICE = {
    "00_overview",
    "01_kinematics",
    "03_som_training",
    "04_umatrix_and_clusters",
    "05_prediction_error",
    "06_recalibration",
    "07_control",
    "09_hysteresis_and_memory",
}


def redirected(notebook: Path, tmp_path: Path, **parameters) -> tuple[Path, Path, dict]:
    """The notebook, where its executed copy goes and its parameters, with its writes
    redirected into tmp_path."""
    known = pm.inspect_notebook(str(notebook))
    redirect = {
        "results_dir": tmp_path / "results",
        "dataset_dir": tmp_path / "processed",
        "cases_dir": tmp_path / "cases",  # scored anew: a run reuses nothing another one scored
    }
    parameters = {**{k: str(v) for k, v in redirect.items() if k in known}, **parameters}
    return notebook, tmp_path / notebook.name, parameters


def run(notebook: Path, tmp_path: Path, **parameters) -> Path:
    """Execute a notebook with its writes redirected into tmp_path."""
    notebook, executed, parameters = redirected(notebook, tmp_path, **parameters)
    notebooks.run(notebook, executed, parameters, timeout_s=900)
    return executed


def run_side_by_side(notebook: Path, folders: list[Path], **parameters) -> None:
    """The same notebook run into each folder at the same time (one kernel per folder)."""
    with ProcessPoolExecutor(len(folders)) as pool:
        running = [
            pool.submit(notebooks.run, *redirected(notebook, folder, **parameters), 900)
            for folder in folders
        ]
        for done in running:
            done.result()


def test_every_notebook_has_small_parameters():
    assert NOTEBOOKS, "no notebooks found"
    assert {nb.stem for nb in NOTEBOOKS} == set(SMALL)


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_and_writes_its_figures(notebook: Path, tmp_path: Path):
    if notebook.stem not in TWICE:
        run(notebook, tmp_path, **SMALL[notebook.stem])
    else:  # the same inputs give the same bytes: make reproduce leaves git clean
        again = tmp_path / "again"
        again.mkdir()
        run_side_by_side(notebook, [tmp_path, again], **SMALL[notebook.stem])
        for first in sorted((tmp_path / "results").rglob("*")):
            if first.is_file() and first.parent.name in ("figures", "tables"):
                second = again / "results" / first.relative_to(tmp_path / "results")
                assert first.read_bytes() == second.read_bytes(), (
                    f"{first.name} differs between two runs"
                )
    prefix = notebook.stem[:2]
    if prefix == "04":
        check_04_logs_the_best_matching_unit_of_every_sample(tmp_path)
    if "cases_dir" in pm.inspect_notebook(str(notebook)):  # its scored cases went where it was told
        assert list((tmp_path / "cases").rglob("*.json")), "no scored case kept in cases_dir"
    pattern = "fig2*.png" if prefix == "04" else f"{prefix}_*.png"
    written = sorted(p.name for p in (tmp_path / "results" / "figures").glob(pattern))
    committed = sorted(p.name for p in (paths.RESULTS / "figures").glob(pattern))
    assert written, "the notebook wrote no figures"
    assert written == committed, "figures written differ from those committed under results/"
    # datasets a notebook derives in its default mode are the ones committed in data/processed
    for dataset in (tmp_path / "processed").glob("*.csv"):
        assert dataset.read_text() == (paths.PROCESSED / dataset.name).read_text(), dataset.name
    # Rerun logs open and hold one camera image and one backbone per replayed frame
    written = [p for p in (tmp_path / "processed").glob("*.csv") if ".frames" not in p.suffixes]
    datasets = [session.load_dataset(p) for p in written]
    for rrd in (tmp_path / "results" / "rerun").glob("02_*.rrd"):
        rows: dict[str, int] = {}
        for chunk in RrdReader(str(rrd)).store().stream().to_chunks():
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
        assert rows.get("/camera/image", 0) > 0, rrd.name
        if datasets:  # nothing is flagged in the shipped recording: every frame was measured
            assert rows["/camera/image"] == rows["/robot/backbone"] == len(datasets[0].X)
    # the figures show inside the executed notebook, not only as files
    executed = json.loads((tmp_path / notebook.name).read_text())
    shown = sum(
        "image/png" in output.get("data", {})
        for cell in executed["cells"]
        for output in cell.get("outputs", [])
    )
    assert shown >= 1, "no figure is shown inside the executed notebook"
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


def check_04_logs_the_best_matching_unit_of_every_sample(tmp_path: Path) -> None:
    """Notebook 04's run into tmp_path (at SMALL sizes) logged each sample's winner on its
    main map, and wrote every panel of Figure 2 (checked on the notebook test's own run)."""
    parameters = SMALL["04_umatrix_and_clusters"]
    X = session.load_dataset(paths.PROCESSED / "babbling_planar.csv").X
    n = parameters["map_sizes"][-1]
    som = SOM(n, n, seed=0).fit(X, epochs=parameters["epochs"])  # the notebook's main map
    expected = som.lattice_position(som.bmu(X))
    points, frames = [], []
    for chunk in (
        RrdReader(str(tmp_path / "results" / "rerun" / "04_lattice.rrd"))
        .store()
        .stream()
        .to_chunks()
    ):
        if chunk.entity_path != "/lattice/bmu":
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        column = next(c for c in names if c.endswith("Points2D:positions"))
        points += [p[0] for p in batch.column(column).to_pylist()]
        frames += batch.column("frame").to_pylist()
    order = np.argsort(frames)
    assert len(points) == len(X), "one lattice point per sample"
    xy = np.array(points)[order]
    np.testing.assert_array_equal(xy[:, ::-1], expected)  # (x, y) = (column, row)
    committed = sorted(p.name for p in (paths.RESULTS / "figures").glob("fig2*.png"))
    written = sorted(p.name for p in (tmp_path / "results" / "figures").glob("fig2*.png"))
    assert written == committed == ["fig2.png"] + [f"fig2_{c}.png" for c in "abcdefghijkl"]


def test_a_lab_dataset_of_its_own_columns_trains_in_03_and_is_refused_by_04_and_05(tmp_path):
    """A three-input arm with a tip position (the import of tests/test_importers.py):
    notebook 03 trains its maps and draws one component plane per column, labelled from the
    schema; notebooks 04 and 05, which need the planar columns, say so instead of mis-reading it."""
    from papermill.exceptions import PapermillExecutionError

    from pdmap.acquisition.datasets import Dataset, write_dataset
    from pdmap.acquisition.schema import Schema

    rng = np.random.default_rng(0)
    p = rng.uniform(0, 100, (120, 3))
    tip = np.column_stack([0.3 * (p[:, 0] - p[:, 1]), 0.3 * (p[:, 1] - p[:, 2])])
    schema = Schema.from_names(["p1_kpa", "p2_kpa", "p3_kpa", "tip_x_mm", "tip_y_mm"])
    path = write_dataset(tmp_path / "arm.csv", Dataset(np.column_stack([p, tip]), schema=schema))
    for folder in ("03", "04", "05"):
        (tmp_path / folder).mkdir()
    executed = run(
        paths.ROOT / "notebooks" / "03_som_training.ipynb",
        tmp_path / "03",
        dataset=str(path),
        **SMALL["03_som_training"],
    )
    text = executed.read_text()
    assert "training vectors in the custom schema" in text
    assert (tmp_path / "03" / "results" / "figures" / "03_component_planes.png").is_file()
    for name, words in (
        ("04_umatrix_and_clusters", "need the planar"),
        ("05_prediction_error", "compares predictors on the planar columns"),
    ):
        with pytest.raises(PapermillExecutionError, match=words):
            run(
                paths.ROOT / "notebooks" / f"{name}.ipynb",
                tmp_path / name[:2],
                dataset=str(path),
                **SMALL[name],
            )


def _printed(executed: Path) -> str:
    """Everything an executed notebook printed or displayed as text, in order."""
    out = []
    for cell in json.loads(executed.read_text())["cells"]:
        for output in cell.get("outputs", []):
            out.append("".join(output.get("text", "")))
            data = output.get("data", {})
            out.append("".join(data.get("text/markdown", data.get("text/plain", ""))))
    return "\n".join(out)


def _table(path: Path) -> list[dict]:
    import csv

    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_notebooks_06_and_07_on_a_lab_s_dataset_run_what_recorded_data_can_and_skip_the_rest(
    foreign_arm_dataset, tmp_path
):
    """The foreign arm imported by import_csv (three chambers logged in bar, a tip position
    in m, a clock in ms, twelve trials; conftest.foreign_arm_dataset), given as
    ``-p dataset`` alone. Notebook 06 trains its map on the earliest trials and runs the
    drift alarm over every recorded trial in order; 07 checks the map's control steps on
    held-out whole trials (the Jacobian's prediction beats no step). Every step that needs
    the simulator or a robot says it is skipped, and nothing is scored against pdmap's
    simulated robot: none of the simulator's tables, figures or logs is written."""
    results = {}
    for name, parameters in (
        ("06_recalibration", {"map_side": 8, "window": 8}),
        ("07_control", {"map_side": 8}),
    ):
        folder = tmp_path / name[:2]
        folder.mkdir()
        executed = run(
            paths.ROOT / "notebooks" / f"{name}.ipynb",
            folder,
            dataset=str(foreign_arm_dataset),
            **parameters,
        )
        results[name[:2]] = (folder / "results", _printed(executed))
        shown = [
            o
            for c in json.loads(executed.read_text())["cells"]
            for o in c.get("outputs", [])
            if "image/png" in o.get("data", {})
        ]
        assert len(shown) == 1, f"{name}: the recorded-data figure, shown once"
    out, printed = results["06"]
    assert (
        "480 samples in the custom schema ['p1_kpa', 'p2_kpa', 'p3_kpa', 'tip_x_mm', 'tip_y_mm']"
        in printed
    )
    assert "12 runs, no simulator behind them (dataset without a recording)" in printed
    for step in (
        "babbling robots changed after training (sections 1-3): it needs a simulator's ground truth",
        "recalibrating the map and scoring it on held-out steady states: it needs a simulator's",
        "the dynamic SOM's elasticity sweep: it needs a simulator's ground truth",
    ):
        assert f"skipped on this dataset: {step}" in printed
    drift = _table(out / "tables" / "06_drift_recorded.csv")
    assert [r["segment"] for r in drift] == [f"run {k}" for k in range(12)]
    assert [r["role"] for r in drift] == ["training"] * 7 + ["validation"] * 3 + ["watched"] * 2
    assert all(int(r["samples"]) == 40 for r in drift)
    assert all(
        int(r["alarms"]) == 0 for r in drift if r["role"] != "watched"
    )  # the threshold's own
    assert "watched runs raised the alarm" in printed
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["06_drift_recorded.png"]
    assert sorted(p.name for p in (out / "tables").iterdir()) == ["06_drift_recorded.csv"]

    out, printed = results["07"]
    for step in (
        "reachable and unreachable targets (section 1): it needs a simulator's ground truth",
        "closed-loop reaching, map against the true model (section 2): it needs a live robot",
        "tracking a slow κ sweep, logged to Rerun (section 3): it needs a live robot",
    ):
        assert f"skipped on this dataset: {step}" in printed
    assert "120 held out in 3 whole runs" in printed
    steps = {
        (r["check"].split(":")[0], r["column"]): r
        for r in _table(out / "tables" / "07_recorded_steps.csv")
    }
    assert {column for _, column in steps} == {"p1_kpa", "p2_kpa", "p3_kpa", "tip_x_mm", "tip_y_mm"}
    for column in ("tip_x_mm", "tip_y_mm"):
        jacobian, none = steps["Jacobian step", column], steps["no step", column]
        assert int(jacobian["samples"]) > 40
        assert float(jacobian["median_pct"]) < 0.5 * float(none["median_pct"]), (jacobian, none)
    assert "3 pressures for 2 shape coordinates" in printed
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["07_recorded_steps.png"]
    assert sorted(p.name for p in (out / "tables").iterdir()) == ["07_recorded_steps.csv"]
    assert not list((out / "rerun").glob("*.rrd"))  # the closed loop's log: never written
