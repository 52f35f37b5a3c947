"""Where the repository's data and results live, independent of the working directory.

Notebooks run from ``notebooks/`` under papermill, from JupyterLab, or from a
temporary folder in the tests; every path they use comes from here.
"""

from __future__ import annotations

from pathlib import Path

#: The repository root (the folder holding ``pyproject.toml``).
ROOT = Path(__file__).resolve().parents[3]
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
