"""Scored cases kept on disk, keyed by everything that decides their result.

Notebook 05 scores hundreds of cases (a method, a training set, a seed); a
student who changes one parameter changes a few of them. A case's key hashes
the case itself, its robot's data (the training rows or their noise-free
version, the held-out targets, the segment and its dynamics), pdmap's source
code (but the repository tooling and the figures) and the versions of the libraries the methods use: any change to any of
them is another key, so a stored row is only ever reused for the very
computation that made it. Rows are JSON (floats round-trip exactly), written
atomically; rows of an older code version are removed when a new one is
stored.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import shutil
from functools import lru_cache
from importlib import metadata
from pathlib import Path

import numpy as np

from pdmap import atomic

#: Libraries whose versions can change a score.
LIBRARIES = ("numpy", "scipy", "scikit-learn", "minisom", "numba")


#: Hex digits of a code version, the name of the folder of its rows.
VERSION_DIGITS = 16

#: Parts of pdmap that never change a score: repository tooling and figures.
NOT_SCORING = ("_repo", "drawing")


@lru_cache(maxsize=1)
def code_version() -> str:
    """A hash of pdmap's source files (but :data:`NOT_SCORING`) and of :data:`LIBRARIES`' versions."""
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parents[1]
    for source in sorted(package.rglob("*.py")):
        if source.relative_to(package).parts[0] in NOT_SCORING:
            continue
        digest.update(source.relative_to(package).as_posix().encode())
        digest.update(source.read_bytes())
    for library in LIBRARIES:
        try:
            digest.update(f"{library}=={metadata.version(library)}".encode())
        except metadata.PackageNotFoundError:
            digest.update(f"{library} absent".encode())
    return digest.hexdigest()[:VERSION_DIGITS]


def canonical(value: object) -> object:
    """``value`` as plain JSON data for hashing: arrays by their bytes, objects by their fields."""
    if isinstance(value, np.ndarray):
        contiguous = np.ascontiguousarray(value)
        return {
            "array": hashlib.sha256(contiguous.tobytes()).hexdigest(),
            "dtype": str(contiguous.dtype),
            "shape": list(contiguous.shape),
        }
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
        return {"type": type(value).__name__, **{k: canonical(v) for k, v in fields.items()}}
    if hasattr(value, "params") and hasattr(value, "fabrication"):  # a SimulatedSegment
        return {"segment": canonical(value.params), "fabrication": canonical(value.fabrication)}
    if isinstance(value, dict):
        return {str(k): canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, list | tuple):
        return [canonical(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise TypeError(f"cannot key a case on a {type(value).__name__}")


def key(*parts: object) -> str:
    """The key of a computation from everything it depends on (and pdmap's code)."""
    text = json.dumps([code_version(), *map(canonical, parts)], sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def load(folder: str | Path, case_key: str) -> dict | None:
    """The stored row of ``case_key``, or None (never stored, or unreadable)."""
    path = Path(folder) / code_version() / f"{case_key}.json"
    try:
        row = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) else None


def _is_rows_of_a_version(folder: Path) -> bool:
    """Whether ``folder`` is one this module wrote: a version's name (VERSION_DIGITS hex
    digits) holding nothing but rows (``.json``) and atomic writes' leftovers."""
    return bool(re.fullmatch(f"[0-9a-f]{{{VERSION_DIGITS}}}", folder.name)) and all(
        p.is_file() and (p.suffix == ".json" or p.name.startswith(".")) for p in folder.iterdir()
    )


def store(folder: str | Path, case_key: str, row: dict) -> None:
    """Keep ``row`` under ``case_key``; rows of other code versions are removed (their
    folders only: anything else in ``folder`` is left as it is, whatever a user keeps there)."""
    folder = Path(folder)
    if folder.is_dir():
        for other in folder.iterdir():
            if other.is_dir() and other.name != code_version() and _is_rows_of_a_version(other):
                shutil.rmtree(other, ignore_errors=True)
    atomic.write_text(folder / code_version() / f"{case_key}.json", json.dumps(row, allow_nan=True))
