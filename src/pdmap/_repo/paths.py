"""Where the repository's data and results live, independent of the working directory.

Notebooks run from ``notebooks/`` under papermill, from JupyterLab, or from a
temporary folder in the tests; every path they use comes from here.

The root is ``$PDMAP_HOME`` when that is set; else the checkout pdmap runs from
(an editable install, ``make``); else, for pdmap installed with ``pip install .``
outside a checkout, the working directory: ``data/`` and ``results/`` are then
looked for and written there.
"""

from __future__ import annotations

import os
from pathlib import Path

#: The checkout this module would be in: src/pdmap/_repo/paths.py -> the repository.
_CHECKOUT = Path(__file__).resolve().parents[3]


def _root() -> Path:
    home = os.environ.get("PDMAP_HOME", "").strip()
    if home:
        return Path(home).expanduser().resolve()
    if (_CHECKOUT / "pyproject.toml").is_file() and (_CHECKOUT / "src" / "pdmap").is_dir():
        return _CHECKOUT
    return Path.cwd()


#: The repository root (the folder holding ``pyproject.toml``), or where a pip-installed
#: pdmap keeps its data and results (see the module's docstring).
ROOT = _root()
#: Whether ROOT is a pdmap checkout, with the notebooks ``make reproduce`` runs.
IS_CHECKOUT = (ROOT / "notebooks").is_dir() and (ROOT / "src" / "pdmap").is_dir()
#: Recorded sessions and the datasets derived from them.
DATA = ROOT / "data"
RAW = DATA / "raw"
PROCESSED = DATA / "processed"
#: What ``make reproduce`` writes.
RESULTS = ROOT / "results"


def results_dir(override: str | Path = "") -> Path:
    """The results folder: ``override`` if given (tests pass a temporary folder), else ``results/``.

    The ``figures/``, ``tables/``, ``models/`` and ``rerun/`` sub-folders are created.
    """
    base = Path(override) if str(override) else RESULTS
    for sub in ("figures", "tables", "models", "rerun"):
        (base / sub).mkdir(parents=True, exist_ok=True)
    return base


def resolve(path: str | Path) -> Path:
    """An absolute path as given; a relative one against the repository root, wherever the
    notebook runs (``"data/processed/x.csv"`` means the repository's, not ``notebooks/data/...``)."""
    path = Path(path).expanduser()
    return path if path.is_absolute() else ROOT / path
