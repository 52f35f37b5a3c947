"""Every "try this" command in the notebooks is well formed and runs as written, into its own folder.

An exercise command is a backquoted ``.venv/bin/papermill notebooks/NN_….ipynb OUT -p …``
in the "Try this" list that ends a notebook. It must name that notebook, write its executed copy and its
results under /tmp (never into the repository), give each parameter a value of the type
the notebook's ``parameters`` cell declares (lists through ``-y``), and run: each is
executed with the test sizes of ``test_notebooks.SMALL`` for the parameters it does not
set, as a test of its own (``make test`` runs them side by side on every core, pytest-xdist).
An exercise that asks for the student's own dataset (``-p dataset path/to/your_dataset.csv``)
runs on the foreign arm of ``conftest.foreign_arm_dataset``: a lab's dataset, imported.
"""

import json
import os
import shlex
from pathlib import Path

import papermill as pm
import pytest
import yaml
from papermill.cli import _resolve_type
from test_notebooks import SMALL

from pdmap._repo import notebooks, paths

NOTEBOOKS = sorted((paths.ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
PREFIX = ".venv/bin/papermill "


def exercise_commands() -> list[tuple[Path, str]]:
    found = []
    for notebook in NOTEBOOKS:
        text = "".join(json.loads(notebook.read_text())["cells"][-1]["source"])
        exercises = text[text.lower().find("try this") :]
        found += [
            (notebook, span) for span in exercises.split("`")[1::2] if span.startswith(PREFIX)
        ]
    return found


def parse(command: str) -> tuple[str, str, dict]:
    """(notebook, output, parameters) of a papermill command line."""
    tokens = shlex.split(command)[1:]
    notebook, output, rest = tokens[0], tokens[1], tokens[2:]
    parameters: dict = {}
    while rest:
        flag = rest.pop(0)
        if flag == "-p":
            name, value = rest.pop(0), rest.pop(0)
            parameters[name] = _resolve_type(value)
        elif flag == "-y":
            parameters.update(yaml.safe_load(rest.pop(0)))
        else:
            raise AssertionError(f"unexpected {flag!r} in {command!r}")
    return notebook, output, parameters


COMMANDS = exercise_commands()
IDS = [Path(parse(command)[1]).stem for _, command in COMMANDS]  # 01-1, 01-2, ...
TYPES = {"int": (int,), "float": (int, float), "str": (str,), "bool": (bool,), "list": (list,)}


def test_notebooks_have_exercise_commands():
    with_commands = {notebook.stem for notebook, _ in COMMANDS}
    assert with_commands >= {n.stem for n in NOTEBOOKS} - {"00_overview"}


@pytest.mark.parametrize(("notebook", "command"), COMMANDS, ids=IDS)
def test_an_exercise_command_is_well_formed(notebook: Path, command: str):
    named, output, parameters = parse(command)
    assert paths.ROOT / named == notebook, f"{command!r} is in {notebook.name}"
    assert output.startswith("/tmp/")
    assert str(parameters.get("results_dir", "")).startswith("/tmp/"), (
        "results go to the repository"
    )
    declared = pm.inspect_notebook(str(notebook))
    for name, value in parameters.items():
        assert name in declared, f"{name} is not a parameter of {notebook.name}"
        wanted = declared[name]["inferred_type_name"]
        assert isinstance(value, TYPES[wanted]), (
            f"{name}={value!r}: {notebook.name} wants a {wanted}"
        )
        if isinstance(value, str) and name.endswith("_dir"):
            assert value.startswith("/tmp/"), f"{name} writes into the repository"


def test_every_exercise_writes_to_its_own_folder():
    folders = [parse(command)[2]["results_dir"] for _, command in COMMANDS]
    assert len(folders) == len(set(folders))


#: What an exercise writes for the student's own dataset; the test gives it a lab's dataset.
YOUR_DATASET = "path/to/your_dataset.csv"


def run_exercise(notebook: Path, command: str, folder: Path, dataset: Path, cases: Path) -> None:
    """Run one exercise as written, with the test sizes for what it does not set, its
    folders moved under ``folder`` (the test leaves /tmp as it was), ``dataset`` for
    :data:`YOUR_DATASET` and ``cases`` for the scored cases the exercises share (as a
    student's share the repository's ``results/models/05_cases``)."""
    folder.mkdir(parents=True)
    _, _, parameters = parse(command)
    known = pm.inspect_notebook(str(notebook))
    moved = {k: str(folder / Path(v).name) for k, v in parameters.items() if k.endswith("_dir")}
    own = {k: str(dataset) for k, v in parameters.items() if v == YOUR_DATASET}
    small = {k: v for k, v in SMALL[notebook.stem].items() if k in known}
    shared = {"cases_dir": str(cases)} if "cases_dir" in known else {}
    run = {**small, **shared, **parameters, **moved, **own}
    notebooks.run(notebook, folder / "executed.ipynb", run, 900)
    if not list((folder / Path(parameters["results_dir"]).name / "figures").glob("*.png")):
        raise AssertionError("the exercise wrote no figure")


@pytest.fixture(scope="session")
def exercise_cases(tmp_path_factory) -> Path:
    """One folder of scored cases for every exercise of the run, on every xdist worker (their
    temporary folders share a parent): cases are keyed by all they depend on, so an exercise
    scores only what the others have not (the notebook tests score theirs anew)."""
    base = tmp_path_factory.getbasetemp()
    return (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "exercise_cases"


@pytest.mark.parametrize(("notebook", "command"), COMMANDS, ids=IDS)
def test_every_exercise_runs(notebook: Path, command: str, tmp_path: Path, request, exercise_cases):
    """Each one as written; a failure names the exercise (the test's id) and papermill the
    cell and its error. The lab's dataset is only built for an exercise that asks for it."""
    dataset = request.getfixturevalue("foreign_arm_dataset") if YOUR_DATASET in command else Path()
    folder = tmp_path / Path(parse(command)[1]).stem
    run_exercise(notebook, command, folder, dataset, exercise_cases)
