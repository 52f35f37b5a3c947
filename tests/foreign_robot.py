"""A robot unlike pdmap's, as a lab's own software would log it: for tests of the import path.

Independent chambers (three, or two) logged in bar, a tip position in metres, a clock in ms
and trial labels (``T0``, ``T1``, ...): the shape of the issue's "real three-input soft arm
from another lab". The arm is a constant-curvature segment whose bending vector is the
sum of its chambers' pressures along their directions (0°, 120°, 240°; two chambers: 0°
and 90°) and whose length grows with their mean, so the tip moves smoothly and
nonlinearly with the pressures. Each trial sweeps the whole pressure range, every chamber
a slow cosine of its own frequency and a seeded phase (babbling, as a lab would), with
0.2 mm of camera noise on the tip.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

#: The bending direction of each chamber [deg], by the number of chambers.
DIRECTIONS = {2: (0.0, 90.0), 3: (0.0, 120.0, 240.0)}


def header(chambers: int = 3) -> list[str]:
    """The log's columns."""
    return ["t [ms]", "trial", *(f"P{k + 1} (bar)" for k in range(chambers)), "tip x", "tip y"]


def columns(chambers: int = 3) -> dict[str, str]:
    """How the log's columns map onto pdmap's column schema."""
    names = {f"p{k + 1}_kpa": f"P{k + 1} (bar)" for k in range(chambers)}
    return names | {"tip_x_mm": "tip x", "tip_y_mm": "tip y"}


def units(chambers: int = 3) -> dict[str, str]:
    """The unit of each logged column."""
    return {f"p{k + 1}_kpa": "bar" for k in range(chambers)} | {"tip_x_mm": "m", "tip_y_mm": "m"}


def write_log(
    path: str | Path,
    trials: int = 12,
    per_trial: int = 40,
    seed: int = 0,
    chambers: int = 3,
    changed_from_trial: int | None = None,
    bend_factor: float = 0.7,
) -> Path:
    """Write the arm's log (CSV, :func:`header`) at ``path``; from trial ``changed_from_trial``
    on, the arm bends ``bend_factor`` as much for the same pressures (a changed robot, for
    the drift alarm)."""
    rng = np.random.default_rng(seed)
    s = np.arange(per_trial)[:, None] / per_trial
    sweeps = []
    for _ in range(trials):
        frequency = rng.permutation(np.arange(1.0, chambers + 1.0))
        phase = rng.uniform(0.0, 2.0 * np.pi, chambers)
        sweeps.append(0.5 * (1.0 - np.cos(2.0 * np.pi * frequency * s + phase)))
    p_bar = np.vstack(sweeps)  # 0-1 bar
    kpa = 100.0 * p_bar
    angles = np.deg2rad(DIRECTIONS[chambers])
    bend = 1.2e-4 * kpa @ np.column_stack([np.cos(angles), np.sin(angles)])  # κ vector [1/mm]
    if changed_from_trial is not None:
        bend[changed_from_trial * per_trial :] *= bend_factor
    length = 120.0 + 0.3 * kpa.mean(axis=1)
    kappa = np.linalg.norm(bend, axis=1)
    away = (1.0 - np.cos(kappa * length)) / np.maximum(kappa, 1e-12)  # the tip's sideways move
    direction = np.arctan2(bend[:, 1], bend[:, 0])
    tip_mm = np.column_stack([away * np.cos(direction), away * np.sin(direction)])
    tip_mm += rng.normal(0.0, 0.2, tip_mm.shape)
    path = Path(path)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header(chambers))
        for k, (p, tip) in enumerate(zip(p_bar, tip_mm / 1e3, strict=True)):
            writer.writerow([80 * k, f"T{k // per_trial}", *p, *tip])
    return path


def import_log(log: str | Path, dataset: str | Path, chambers: int = 3) -> Path:
    """The log imported into pdmap's schema (``pdmap.acquisition.importers.import_csv``, with
    its clock and trials) and written as a dataset CSV at ``dataset``; returns its path."""
    from pdmap.acquisition import importers
    from pdmap.acquisition.datasets import write_dataset

    data = importers.import_csv(
        log, columns(chambers), units(chambers), time="t [ms]", time_unit="ms", run="trial"
    )
    return write_dataset(dataset, data)
