"""Prediction experiments: cases (a method, a training set, a seed) run in parallel, aggregated."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from pdmap.analysis import case_cache
from pdmap.analysis.baselines import (
    MEMORY_POLYNOMIAL_NAME,
    METHOD_NAMES,
    MINISOM_NAME,
    RBF,
    predictor_for,
)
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
    minisom_epochs: int = 10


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
        "hyperparameters": result.hyperparameters,
    }


def run_cases(
    cases: list[Case], data: dict, workers: int | None = None, cache: str | Path | None = None
) -> list[dict]:
    """Score every case on ``workers`` processes (default: every core); results in case order.

    Cases that score the same computation (:func:`scored_as`) are scored once, and those
    that share a fit (pdmap's maps and the polynomial behind the memory, of one training
    set, seed and lattice) in one process, one after another (:func:`batches`). ``cache``
    (optional): a folder of scored cases (:mod:`pdmap.analysis.case_cache`); a case whose
    key (what it scores, its robot's data, pdmap's code) is there is not scored again, and
    every case scored here is stored there.
    """
    from concurrent.futures import ProcessPoolExecutor

    keys = _keys(cases, data)
    first = {key: k for k, key in reversed(list(enumerate(keys)))}  # one case per key
    unique = sorted(first.values())
    rows = {k: case_cache.load(cache, keys[k]) for k in unique} if cache else {}
    todo = batches([k for k in unique if rows.get(k) is None], cases)
    if workers == 1:
        for batch in todo:
            for k in batch:
                rows[k] = _kept(cache, keys[k], run_case(cases[k], data))
    elif todo:  # scored in the pool even when one is left: one BLAS thread, as the others were
        with ProcessPoolExecutor(max_workers=workers, initializer=one_blas_thread) as pool:
            running = [
                pool.submit(run_batch, [cases[k] for k in batch], _data_of(batch, cases, data))
                for batch in todo
            ]
            for batch, future in zip(todo, running, strict=True):
                for k, row in zip(batch, future.result(), strict=True):
                    rows[k] = _kept(cache, keys[k], row)
    # a row stands for each case that scores it, under that case's own lattice
    return [
        {**rows[first[key]], "lattice": case.lattice} for case, key in zip(cases, keys, strict=True)
    ]


def run_batch(cases: list[Case], data: dict) -> list[dict[str, float | str | int]]:
    """:func:`run_case` of each case, in order, in this process."""
    return [run_case(case, data) for case in cases]


def batches(todo: list[int], cases: list[Case]) -> list[list[int]]:
    """The cases ``todo`` (indices into ``cases``) in batches for one process each: those of
    :data:`SHARING_METHODS` of one robot, seed, training set and lattice together, as
    they train the same codebook once (:meth:`pdmap.SOM.fit` keeps the last few trainings)
    and fit the same memory once (:func:`pdmap.som.memory.fit` keeps its last few), every
    other case alone; the costliest batches first, so that no long one starts last and
    runs alone."""
    grouped: dict[tuple, list[int]] = {}
    for k in todo:
        case = cases[k]
        if case.method in SHARING_METHODS:
            key: tuple = ("maps", case.robot, case.seed, case.n_samples, case.lattice)
        else:
            key = ("alone", k)
        grouped.setdefault(key, []).append(k)
    return sorted(
        grouped.values(),
        key=lambda batch: -sum(_EXPECTED_COST.get(cases[k].method, 1) for k in batch),
    )


def _data_of(batch: list[int], cases: list[Case], data: dict) -> dict:
    """The entries of ``data`` the cases of ``batch`` read: what a pool's task is sent."""
    return {cases[k].robot: data[cases[k].robot] for k in batch}


#: pdmap's maps: they differ in their read-outs only, and train the same codebook.
MAP_METHODS = METHOD_NAMES[:4]
#: The methods scored in one batch per robot, seed and training set (:func:`batches`): the
#: maps, and the polynomial behind the memory the default map fits.
SHARING_METHODS = (*MAP_METHODS, MEMORY_POLYNOMIAL_NAME)
#: The methods whose score depends on a case's lattice: pdmap's maps and MiniSom's.
LATTICE_METHODS = (*MAP_METHODS, MINISOM_NAME)


def scored_as(case: Case, n_rows: int) -> Case:
    """``case`` with what cannot change its score set aside, for a training set of
    ``n_rows``: a subset of all the rows is all of them, the lattice matters to
    :data:`LATTICE_METHODS` only and MiniSom's epochs to MiniSom only."""
    return replace(
        case,
        n_samples=None if case.n_samples is None or case.n_samples >= n_rows else case.n_samples,
        lattice=case.lattice if case.method in LATTICE_METHODS else 0,
        minisom_epochs=case.minisom_epochs if case.method == MINISOM_NAME else 0,
    )


def _keys(cases: list[Case], data: dict) -> list[str]:
    """Each case's key: what it scores (:func:`scored_as`) and its robot's data, each
    robot's data hashed once."""
    robots = {name: case_cache.canonical(data[name]) for name in {c.robot for c in cases}}
    rows = {name: len(data[name]["X" if "X" in data[name] else "clean"]) for name in robots}
    return [case_cache.key(scored_as(case, rows[case.robot]), robots[case.robot]) for case in cases]


def _kept(cache: str | Path | None, key: str | None, row: dict) -> dict:
    """``row``, stored in ``cache`` where it can be (a read-only or full disk only costs
    scoring it again next time: said once per folder)."""
    if cache is not None and key is not None:
        try:
            case_cache.store(cache, key, row)
        except OSError as error:
            if str(cache) not in _UNKEPT:
                _UNKEPT.add(str(cache))
                warnings.warn(
                    f"{cache}: scored cases cannot be kept there ({error}); they will be "
                    "scored again next time",
                    stacklevel=3,
                )
    return row


_UNKEPT: set[str] = set()


#: Rough cost of a case relative to a map's, to schedule the slowest first (MiniSom trains
#: in pure Python; the RBF's cross-validation solves hundreds of dense systems).
_EXPECTED_COST = {MINISOM_NAME: 20, RBF.name: 3}


def one_blas_thread() -> None:
    """Processes that share the cores each use one BLAS thread (spinning threads of several
    processes on the same cores slow every solve many times over)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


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
        chosen = list(dict.fromkeys(r.get("hyperparameters", "") for r in rows))
        entry["hyperparameters"] = chosen[0] + (
            f" (seed {rows[0]['seed']}; {len(chosen)} settings over the seeds)"
            if len(chosen) > 1
            else ""
        )
        for metric in metrics:
            values = np.array([r[metric] for r in rows], dtype=float)
            finite = values[np.isfinite(values)]
            entry[metric] = float(finite.mean()) if finite.size else float("nan")
            entry[f"{metric}_sd"] = float(finite.std()) if finite.size > 1 else float("nan")
        table.append(entry)
    return table


def worse_coordinate(row: dict, prefix: str) -> float:
    """The larger of a metric's two coordinates (p1/p23 or λ/κ) in a result row."""
    coordinates = ("lambda", "kappa") if prefix.endswith("_q_max") else ("p1", "p23")
    return max(row[f"{prefix}_{c}"] for c in coordinates)


#: What the table over drawn robots reports, per method: (result prefix, heading).
OVER_ROBOTS = (
    ("heldout_p_rms", "p RMS"),
    ("heldout_p_max", "p max"),
    ("reached_q_max", "reached q max"),
)


def over_robots(results: list[dict], methods: tuple[str, ...]) -> list[dict]:
    """Per method, the median and the worst over robots of each :data:`OVER_ROBOTS` metric
    (the worse coordinate of each robot), and on how many robots it is the best method
    or within 2 % of the best on held-out pressure RMS."""
    by_robot: dict[str, dict[str, dict]] = {}
    for row in results:
        by_robot.setdefault(row["robot"], {})[row["method"]] = row
    table = []
    for method in methods:
        entry: dict = {"method": method, "robots": 0}
        for prefix, _ in OVER_ROBOTS:
            values = np.array(
                [worse_coordinate(r[method], prefix) for r in by_robot.values() if method in r]
            )
            entry["robots"] = len(values)
            entry[f"{prefix}_median"] = float(np.median(values))
            entry[f"{prefix}_worst"] = float(values.max())
        entry["best_rms_on"] = sum(
            worse_coordinate(r[method], "heldout_p_rms")
            <= 1.02 * min(worse_coordinate(r[m], "heldout_p_rms") for m in methods if m in r)
            for r in by_robot.values()
            if method in r
        )
        table.append(entry)
    return table


def readable_over_robots(row: dict) -> dict[str, str]:
    """One :func:`over_robots` row as the README's columns."""
    out = {"method": row["method"]}
    for prefix, heading in OVER_ROBOTS:
        out[f"{heading} [%], median / worst"] = (
            f"{row[f'{prefix}_median']:.2f} / {row[f'{prefix}_worst']:.2f}"
        )
    out["best p RMS (within 2 %) on"] = f"{row['best_rms_on']} of {row['robots']}"
    return out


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
