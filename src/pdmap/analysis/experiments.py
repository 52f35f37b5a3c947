"""Prediction experiments: cases (a method, a training set, a seed) run in parallel, aggregated."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pdmap.analysis.baselines import predictor_for
from pdmap.analysis.metrics import score
from pdmap.analysis.robots import measured


@dataclass(frozen=True)
class Case:
    """One training run to score: a method on a training set (optionally cut or resized), one seed."""

    robot: str
    method: str
    seed: int
    n_samples: int | None = None  # a seeded random subset of the training set
    lattice: int = 60  # the map's side, for the map methods
    with_reached: bool = False
    minisom_epochs: int = 20


def _training_set(X: NDArray, n_samples: int | None, seed: int) -> NDArray:
    if n_samples is None or n_samples >= len(X):
        return X
    pick = np.random.default_rng(seed).choice(len(X), n_samples, replace=False)
    return X[np.sort(pick)]


def run_case(case: Case, data: dict) -> dict[str, float | str | int]:
    """Score one :class:`Case`; ``data[robot]`` holds X (its noise drawn per seed when ``clean``),
    the held-out pressures and states, and the segment."""
    entry = data[case.robot]
    X = entry["X"] if "X" in entry else measured(entry["robot"], entry["clean"], case.seed)
    X = _training_set(X, case.n_samples, case.seed)
    predictor = predictor_for(case.method, case.lattice, case.minisom_epochs)
    result = score(
        predictor,
        X,
        entry["pressures"],
        entry["states"],
        case.seed,
        entry["segment"] if case.with_reached else None,
    )
    return {
        "robot": case.robot,
        "method": case.method,
        "seed": case.seed,
        "n_samples": len(X),
        "lattice": case.lattice,
        **result.row(),
    }


def run_cases(cases: list[Case], data: dict, workers: int | None = None) -> list[dict]:
    """Score every case on ``workers`` processes (default: every core); results in case order."""
    from concurrent.futures import ProcessPoolExecutor
    from functools import partial

    if workers == 1:
        return [run_case(case, data) for case in cases]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(partial(run_case, data=data), cases, chunksize=1))


def aggregate(results: list[dict], by: tuple[str, ...], metrics: tuple[str, ...]) -> list[dict]:
    """Mean and standard deviation over seeds of each metric, one row per ``by`` group
    (in first-seen order); columns ``<metric>`` (mean) and ``<metric>_sd``."""
    groups: dict[tuple, list[dict]] = {}
    for row in results:
        groups.setdefault(tuple(row[k] for k in by), []).append(row)
    table = []
    for key, rows in groups.items():
        entry: dict = dict(zip(by, key, strict=True))
        entry["seeds"] = len(rows)
        for metric in metrics:
            values = np.array([r[metric] for r in rows], dtype=float)
            finite = values[np.isfinite(values)]
            entry[metric] = float(finite.mean()) if finite.size else float("nan")
            entry[f"{metric}_sd"] = float(finite.std()) if finite.size > 1 else float("nan")
        table.append(entry)
    return table


def readable(row: dict) -> dict[str, str]:
    """One aggregated row as the README's columns: p1 / p23 and λ / κ pairs, mean ± sd over seeds."""

    def pair(prefix: str, a: str, b: str, sd: bool = True) -> str:
        text = f"{row[f'{prefix}_{a}']:.1f} / {row[f'{prefix}_{b}']:.1f}"
        spread = [row.get(f"{prefix}_{c}_sd", float("nan")) for c in (a, b)]
        if sd and np.all(np.isfinite(spread)):
            text += f" (± {max(spread):.2f})"
        return "" if "nan" in text.split(" (")[0] else text

    return {
        "p̄ max, training [%]": pair("train_p_max", "p1", "p23", sd=False),
        "p̄ RMS, held out [%]": pair("heldout_p_rms", "p1", "p23"),
        "p̄ max, held out [%]": pair("heldout_p_max", "p1", "p23"),
        "q reached max [%]": pair("reached_q_max", "lambda", "kappa", sd=False),
        "q̄ forward max [%]": pair("forward_q_max", "lambda", "kappa"),
    }
