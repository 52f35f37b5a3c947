"""Autograder for the weekly assignments of the pdmap course (course/README.md).

Run from the repository root with the project's Python:

    .venv/bin/python course/check.py week1 course/assignments/week1_kinematics.py
    .venv/bin/python course/check.py week2 my_week2.py

It imports the student's file, compares each function with pdmap on small, seeded
inputs, prints one PASS or FAIL line per check (with what differed and the tolerance),
and exits 0 when every check passes, 1 otherwise (2 for a wrong command line).
Assignments are plain NumPy: a file that imports pdmap fails.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import sys
import uuid
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike

WEEKS: dict[str, str] = {
    "week1": "constant-curvature kinematics (equations 1-2)",
    "week2": "the online SOM rule (equations 5-8)",
    "week3": "reading the map: nearest-node prediction, U-matrix, QE, TE",
    "week4": "one step of the Jacobian controller (notebook 07)",
}
CHECKS: dict[str, list[tuple[str, Callable[[ModuleType], str]]]] = {week: [] for week in WEEKS}


class CheckFailed(AssertionError):
    """A check's numbers did not match; the message says how."""


@dataclass
class Result:
    name: str
    passed: bool
    detail: str


def check(week: str, name: str) -> Callable:
    """Register a check: a function of the student's module that returns a short detail
    on success and raises CheckFailed (or anything else) on failure."""

    def register(func: Callable[[ModuleType], str]) -> Callable[[ModuleType], str]:
        CHECKS[week].append((name, func))
        return func

    return register


# -- helpers ---------------------------------------------------------------------------------
def function(module: ModuleType, name: str) -> Callable:
    found = getattr(module, name, None)
    if not callable(found):
        raise CheckFailed(f"the file defines no function {name}()")
    return found


def close(what: str, got: object, want: object, atol: float, rtol: float = 0.0) -> str:
    """Raise CheckFailed unless |got - want| <= atol + rtol |want| everywhere."""
    want = np.asarray(want, dtype=float)
    try:
        got = np.asarray(got, dtype=float)
    except (TypeError, ValueError) as error:
        raise CheckFailed(f"{what}: expected numbers, got {type(got).__name__} ({error})") from None
    if got.shape != want.shape:
        raise CheckFailed(f"{what}: shape {got.shape}, expected {want.shape}")
    if not np.all(np.isfinite(got)):
        index = np.unravel_index(np.argmax(~np.isfinite(got)), got.shape)
        raise CheckFailed(f"{what}: {got[index]} at index {tuple(map(int, index))}")
    excess = np.abs(got - want) - (atol + rtol * np.abs(want))
    worst = np.unravel_index(np.argmax(excess), got.shape) if got.size else ()
    diff = float(np.abs(got - want).max()) if got.size else 0.0
    tolerance = f"atol {atol:g}" + (f" + rtol {rtol:g}" if rtol else "")
    if got.size and excess[worst] > 0:
        raise CheckFailed(
            f"{what}: at index {tuple(map(int, worst))} got {got[worst]:.12g}, expected "
            f"{want[worst]:.12g} (max |diff| {diff:.3g}, tolerance {tolerance})"
        )
    return f"{what}: max |diff| {diff:.2g} ({tolerance})"


def same(what: str, got: object, want: object) -> str:
    """Raise CheckFailed unless got equals want exactly (integers, indices)."""
    got_a, want_a = np.asarray(got), np.asarray(want)
    if got_a.shape != want_a.shape or not np.array_equal(got_a, want_a):
        raise CheckFailed(f"{what}: got {got_a.tolist()}, expected {want_a.tolist()}")
    return f"{what}: equal"


def wrapped(angle: ArrayLike) -> np.ndarray:
    """An angle difference wrapped to (-π, π]."""
    return np.angle(np.exp(1j * np.asarray(angle, dtype=float)))


# -- week 1: kinematics ----------------------------------------------------------------------
OFFSET_MM = 8.0  # r, the chambers' distance from the backbone in the checks


def _configurations(n: int = 40, seed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    lam = rng.uniform(90.0, 160.0, n)
    kappa = rng.uniform(0.0, 0.015, n)
    psi = rng.uniform(-np.pi, np.pi, n)
    kappa[:2] = 0.0  # straight segments
    psi[2], psi[3] = 0.0, np.pi  # the two planar bends
    return lam, kappa, psi


@check("week1", "chamber_lengths")
def _w1_lengths(m: ModuleType) -> str:
    from pdmap.physics import kinematics

    f = function(m, "chamber_lengths")
    lam, kappa, psi = _configurations()
    details = [
        close(
            "40 random (λ, κ, ψ), lengths [mm]",
            f(lam.copy(), kappa.copy(), psi.copy(), OFFSET_MM),
            kinematics.chamber_lengths(lam, kappa, psi, OFFSET_MM),
            atol=1e-9,
        )
    ]
    turn = np.linspace(-np.pi, np.pi, 13)
    details.append(
        close(
            "scalar λ, κ with 13 directions ψ",
            f(130.0, 0.008, turn.copy(), 5.0),
            kinematics.chamber_lengths(130.0, 0.008, turn, 5.0),
            atol=1e-9,
        )
    )
    return "; ".join(details)


@check("week1", "configuration_from_lengths")
def _w1_inverse(m: ModuleType) -> str:
    from pdmap.physics import kinematics

    f = function(m, "configuration_from_lengths")
    lam, kappa, psi = _configurations(seed=2)
    lengths = kinematics.chamber_lengths(lam, kappa, psi, OFFSET_MM)
    got = f(lengths.copy(), OFFSET_MM)
    if not isinstance(got, tuple | list) or len(got) != 3:
        raise CheckFailed(f"expected a tuple (λ, κ, ψ), got {type(got).__name__}")
    want = kinematics.configuration_from_lengths(lengths, OFFSET_MM)
    details = [
        close("λ [mm]", got[0], want[0], atol=1e-9),
        close("κ [1/mm]", got[1], want[1], atol=1e-12),
    ]
    bent = kappa > 1e-6
    details.append(
        close(
            "ψ of the bent ones [rad]",
            wrapped(np.asarray(got[2])[bent] - psi[bent]),
            np.zeros(bent.sum()),
            atol=1e-7,
        )
    )
    details.append(close("ψ of the straight ones (0)", np.asarray(got[2])[:2], [0.0, 0.0], atol=0))
    return "; ".join(details)


@check("week1", "planar_curvature")
def _w1_planar(m: ModuleType) -> str:
    from pdmap.physics import kinematics

    f = function(m, "planar_curvature")
    _, kappa, psi = _configurations(seed=3)
    detail = close(
        "κ_planar [1/mm]",
        f(kappa.copy(), psi.copy()),
        kinematics.planar_curvature(kappa, psi),
        atol=1e-15,
    )
    away = f(0.01, np.pi)  # bent away from chamber 1: the paper's right bending, positive
    if not float(np.asarray(away)) > 0:
        raise CheckFailed(f"κ = 0.01, ψ = π (away from chamber 1) must be positive, got {away}")
    return detail


@check("week1", "backbone")
def _w1_backbone(m: ModuleType) -> str:
    from pdmap.physics import kinematics

    f = function(m, "backbone")
    cases = [(130.0, 0.008, 0.3), (100.0, 0.015, -2.0), (150.0, 0.0, 1.0), (120.0, 0.01, np.pi)]
    worst = 0.0
    for lam, kappa, psi in cases:
        for n_points in (50, 7):
            want = kinematics.backbone(lam, kappa, psi, n_points=n_points)
            got = f(lam, kappa, psi) if n_points == 50 else f(lam, kappa, psi, n_points=n_points)
            label = f"backbone(λ={lam}, κ={kappa}, ψ={psi:.3g}, n_points={n_points}) [mm]"
            close(label, got, want, atol=1e-9)
            worst = max(worst, float(np.abs(np.asarray(got) - want).max()))
    near = close(
        "nearly straight, κ = 1e-9 1/mm",
        f(140.0, 1e-9, 0.5),
        kinematics.backbone(140.0, 1e-9, 0.5),
        atol=1e-6,
    )
    return f"{len(cases)} shapes incl. κ = 0: max |diff| {worst:.2g} (atol 1e-9 mm); {near}"


@check("week1", "tip_position")
def _w1_tip(m: ModuleType) -> str:
    from pdmap.physics import kinematics

    f = function(m, "tip_position")
    lam, kappa, psi = _configurations(n=10, seed=4)
    got = np.array([f(a, b, c) for a, b, c in zip(lam, kappa, psi, strict=True)])
    want = np.array(
        [kinematics.backbone(a, b, c)[-1] for a, b, c in zip(lam, kappa, psi, strict=True)]
    )
    return close("10 tips incl. κ = 0 [mm]", got, want, atol=1e-9)


# -- week 2: the online SOM ------------------------------------------------------------------
def _training_data(n: int = 24, seed: int = 5) -> np.ndarray:
    """Robot-like samples [p1 kPa, p23 kPa, λ mm, κ 1/mm]: columns of very different sizes."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(0.0, 100.0, (n, 2))
    lam = 100.0 + 0.25 * p.sum(axis=1) + rng.normal(0.0, 1.0, n)
    kappa = 1.5e-4 * (p[:, 0] - p[:, 1]) + rng.normal(0.0, 2e-4, n)
    return np.column_stack([p, lam, kappa])


def _pdmap_fit(shape, X, epochs, shuffle, seed=0, **params):
    from pdmap import SOM

    rng = np.random.default_rng(seed + 100)
    init = X[rng.choice(len(X), int(np.prod(shape)), replace=False)].reshape(*shape, X.shape[1])
    som = SOM(shape=shape, seed=seed, init=init, smoothing=None, **params)
    som.fit(X, epochs=epochs, shuffle=shuffle)
    return som, (init.reshape(-1, X.shape[1]) - som.offset_) / som.scale_


@check("week2", "scale_columns")
def _w2_scale(m: ModuleType) -> str:
    from pdmap import SOM

    f = function(m, "scale_columns")
    X = _training_data()
    X[:, 1] = 42.0  # a constant column: its scale is 1
    som = SOM(2, 2, init=np.tile(X[:1], (4, 1)).reshape(2, 2, 4), smoothing=None).fit(X, epochs=1)
    got = f(X.copy())
    if not isinstance(got, tuple | list) or len(got) != 3:
        raise CheckFailed("expected a tuple (scaled, offset, scale)")
    return "; ".join(
        [
            close("offset", got[1], som.offset_, atol=0, rtol=1e-15),
            close("scale (a constant column gets 1)", got[2], som.scale_, atol=0, rtol=1e-15),
            close("scaled", got[0], som.to_scaled(X), atol=1e-15),
        ]
    )


@check("week2", "lattice_positions")
def _w2_positions(m: ModuleType) -> str:
    from pdmap.som import Lattice

    f = function(m, "lattice_positions")
    for shape in [(2, 3), (4, 1), (3,), (2, 2, 3)]:
        same(f"positions of a {shape} lattice", f(shape), Lattice(shape).positions)
    return "lattices (2, 3), (4, 1), (3,), (2, 2, 3): row by row, equal"


@check("week2", "winner")
def _w2_winner(m: ModuleType) -> str:
    from pdmap.som import kernels

    f = function(m, "winner")
    rng = np.random.default_rng(6)
    weights = rng.uniform(0.0, 1.0, (12, 4))
    weights[9] = weights[4]  # an exact tie: the lower index wins
    samples = np.vstack([rng.uniform(0.0, 1.0, (20, 4)), weights[4]])
    want = kernels.nearest_nodes(weights, samples)[1]
    got = [int(f(weights.copy(), x.copy())) for x in samples]
    same("winners of 21 samples (the last one tied between nodes 4 and 9)", got, want)
    return "21 samples, ties to the lowest index: equal"


@check("week2", "neighbourhood")
def _w2_neighbourhood(m: ModuleType) -> str:
    from pdmap.som import Lattice

    f = function(m, "neighbourhood")
    lattice = Lattice((3, 4))
    worst = 0.0
    for winner in (0, 5, 11):
        for sigma in (0.4, 1.0, 2.5):
            want = lattice.neighbourhood(winner, sigma)
            got = f(lattice.positions.copy(), winner, sigma)
            close(
                f"h on a 3x4 lattice, winner {winner}, σ = {sigma}",
                got,
                want,
                atol=1e-15,
                rtol=1e-13,
            )
            worst = max(worst, float(np.abs(np.asarray(got) - want).max()))
    return f"3x4 lattice, 3 winners x 3 widths: max |diff| {worst:.2g} (rtol 1e-13)"


@check("week2", "update")
def _w2_update(m: ModuleType) -> str:
    f = function(m, "update")
    rng = np.random.default_rng(7)
    weights, x, h = rng.uniform(0, 1, (6, 4)), rng.uniform(0, 1, 4), rng.uniform(0, 1, 6)
    before = weights.copy()
    got = f(weights, x, h, 0.3)
    want = before - 0.3 * h[:, None] * (before - x)  # equation 7
    return close("w - γ h (w - x), 6 nodes, γ = 0.3", got, want, atol=1e-15)


@check("week2", "decay")
def _w2_decay(m: ModuleType) -> str:
    from pdmap.som import schedule

    f = function(m, "decay")
    details = []
    for start, final, eta in [(1.0, 1.0 / 3.0, 50.0), (0.3, 0.01, 7.5)]:
        values = [start]
        for _ in range(199):
            values.append(float(f(values[-1], final, eta)))
        details.append(
            close(
                f"200 steps from {start:g} to {final:.3g}, η = {eta}",
                values,
                schedule(start, final, eta, 200),
                atol=0,
                rtol=1e-12,
            )
        )
    return "; ".join(details)


@check("week2", "time_constant_for")
def _w2_eta(m: ModuleType) -> str:
    from pdmap.som import time_constant_for

    f = function(m, "time_constant_for")
    cases = [(1, 0.01), (2, 0.01), (10, 0.01), (735, 0.01), (73400, 0.01), (500, 0.05)]
    got = [float(f(n, final_gap=gap)) for n, gap in cases]
    want = [time_constant_for(n, final_gap=gap) for n, gap in cases]
    return close(
        "η for n_steps 1, 2, 10, 735, 73400 (and 500 at gap 0.05)", got, want, atol=0, rtol=1e-12
    )


def _w2_training(m: ModuleType, shape, shuffle, eta=None, sigma=1.0) -> str:
    f = function(m, "train_online")
    X = _training_data()
    params = {"sigma": sigma, "sigma_final": 1.0 / 3.0, "gamma": 0.3, "gamma_final": 0.01}
    som, start = _pdmap_fit(shape, X, epochs=5, shuffle=shuffle, seed=3, eta=eta, **params)
    got = f(
        som.to_scaled(X),
        start,
        shape,
        5,
        params["sigma"],
        params["sigma_final"],
        params["gamma"],
        params["gamma_final"],
        eta=eta,
        rng=np.random.default_rng(3) if shuffle else None,
    )
    if not isinstance(got, tuple | list) or len(got) != 3:
        raise CheckFailed("expected a tuple (weights, sigma, gamma)")
    return "; ".join(
        [
            close(
                "weights (scaled units)", got[0], som.weights_.reshape(-1, X.shape[1]), atol=1e-12
            ),
            close("final σ", got[1], som.sigma_, atol=1e-12),
            close("final γ", got[2], som.gamma_, atol=1e-12),
        ]
    )


@check("week2", "train_online (3 nodes, data order)")
def _w2_train_ordered(m: ModuleType) -> str:
    return "SOM(1, 3).fit(24 samples, epochs=5, shuffle=False): " + _w2_training(m, (1, 3), False)


@check("week2", "train_online (3 nodes, shuffled)")
def _w2_train_shuffled(m: ModuleType) -> str:
    return "SOM(1, 3, seed=3).fit(..., shuffle=True): " + _w2_training(m, (1, 3), True)


@check("week2", "train_online (2x3 lattice, given η)")
def _w2_train_grid(m: ModuleType) -> str:
    return "SOM(2, 3, sigma=2, eta=40): " + _w2_training(m, (2, 3), False, eta=40.0, sigma=2.0)


# -- week 3: reading the map -----------------------------------------------------------------
_MAP: dict[str, object] = {}


def _trained_map():
    """A 6x5 map of 150 samples spread independently over the four columns (trained once).

    Four-dimensional data on a 2-D lattice: the map must fold, so some samples' two best
    nodes lie apart on the lattice and the topographic error is above 0.
    """
    if not _MAP.get("som"):
        from pdmap import SOM

        rng = np.random.default_rng(8)
        X = np.column_stack(
            [
                rng.uniform(0.0, 100.0, (150, 2)),
                rng.uniform(100.0, 150.0, 150),
                rng.uniform(-0.01, 0.01, 150),
            ]
        )
        _MAP["som"] = SOM(6, 5, seed=0, smoothing=None).fit(X, epochs=10)
        _MAP["X"] = X
    return _MAP["som"], _MAP["X"]


def _completion(m: ModuleType, rows: np.ndarray, what: str) -> str:
    som, _ = _trained_map()
    f = function(m, "complete_bmu")
    got = f(som.weights_.reshape(-1, 4).copy(), som.offset_.copy(), som.scale_.copy(), rows.copy())
    want = som.complete(rows, method="bmu", on_outside="ignore")
    got_a = np.asarray(got, dtype=float)
    if got_a.shape != want.shape:
        raise CheckFailed(f"{what}: shape {got_a.shape}, expected {want.shape}")
    if np.isnan(got_a).any():
        row, col = np.argwhere(np.isnan(got_a))[0]
        raise CheckFailed(f"{what}: row {row}, column {col} is still NaN")
    return close(
        f"{what}, in the map's scaled units (1 = a column's training range)",
        (got_a - som.offset_) / som.scale_,
        (want - som.offset_) / som.scale_,
        atol=1e-12,
    )


@check("week3", "complete_bmu (pressures of target shapes)")
def _w3_inverse(m: ModuleType) -> str:
    _, X = _trained_map()
    rng = np.random.default_rng(9)
    rows = X[rng.choice(len(X), 25, replace=False)].copy()
    rows[:, 2] += rng.normal(0.0, 1.0, 25)
    rows[:, 3] += rng.normal(0.0, 2e-4, 25)
    rows[:, :2] = np.nan  # [*, *, λ, κ]
    return _completion(m, rows, "25 rows [NaN, NaN, λ, κ]")


@check("week3", "complete_bmu (any pattern of known columns)")
def _w3_patterns(m: ModuleType) -> str:
    _, X = _trained_map()
    rows = X[:8].copy()
    rows[0:3, 2:] = np.nan  # forward: shapes of given pressures
    rows[3, [1, 3]] = np.nan  # mixed: p1 and λ known
    rows[4, 0] = np.nan  # one unknown
    rows[5, 1:] = np.nan  # one known
    # rows 6 and 7 complete: returned unchanged
    return _completion(m, rows, "8 rows: forward, mixed, one known, complete")


@check("week3", "umatrix (4 edge neighbours)")
def _w3_umatrix(m: ModuleType) -> str:
    som, _ = _trained_map()
    f = function(m, "umatrix")
    return close(
        "U-matrix of a 6x5 map vs SOM.umatrix()", f(som.weights_.copy()), som.umatrix(), atol=1e-12
    )


@check("week3", "umatrix (8 neighbours)")
def _w3_umatrix8(m: ModuleType) -> str:
    som, _ = _trained_map()
    f = function(m, "umatrix")
    return close(
        "U-matrix with diagonals vs SOM.umatrix(neighbourhood=8)",
        f(som.weights_.copy(), diagonal=True),
        som.umatrix(neighbourhood=8),
        atol=1e-12,
    )


@check("week3", "quantization_error")
def _w3_qe(m: ModuleType) -> str:
    som, X = _trained_map()
    f = function(m, "quantization_error")
    got = f(som.weights_.reshape(-1, 4).copy(), som.to_scaled(X))
    return close("QE of 150 samples", got, som.quantization_error(X), atol=1e-12)


@check("week3", "topographic_error")
def _w3_te(m: ModuleType) -> str:
    som, X = _trained_map()
    f = function(m, "topographic_error")
    got = f(som.weights_.reshape(-1, 4).copy(), som.to_scaled(X), (6, 5))
    want = som.topographic_error(X)
    return close(f"TE of 150 samples (pdmap: {want:.4f})", got, want, atol=1e-12)


# -- week 4: one controller step -------------------------------------------------------------
def _controller_cases():
    """(p_k, measured q_k, target q̄) triples: small errors, a large one, and near the limits."""
    return [
        (np.array([40.0, 30.0]), np.array([121.0, 0.0010]), np.array([124.0, 0.0018])),
        (np.array([70.0, 20.0]), np.array([125.0, 0.0060]), np.array([126.5, 0.0052])),
        (np.array([20.0, 60.0]), np.array([120.0, -0.0050]), np.array([118.5, -0.0041])),
        (np.array([50.0, 50.0]), np.array([125.0, 0.0]), np.array([150.0, 0.012])),  # large
        (np.array([2.0, 95.0]), np.array([124.0, -0.0095]), np.array([124.0, -0.0150])),  # p1 -> 0
        (np.array([112.0, 60.0]), np.array([135.0, 0.004]), np.array([150.0, 0.004])),  # p -> pmax
    ]


def _controllers(options: dict):
    """pdmap's MapController (with ``options``) on an 8x8 map of 200 robot-like samples, on a
    simulated rig; the map and each controller are built once."""
    from pdmap import SOM
    from pdmap.control import MapController
    from pdmap.hardware.rig import SimulatedRig

    if "control_som" not in _MAP:
        rng = np.random.default_rng(10)
        p = rng.uniform(0.0, 100.0, (200, 2))
        lam = 100.0 + 0.25 * p.sum(axis=1) + 1e-3 * p[:, 0] * p[:, 1]
        kappa = 1.5e-4 * (p[:, 0] - p[:, 1]) * (1.0 + 0.004 * p.sum(axis=1))
        X = np.column_stack([p, lam, kappa])
        _MAP["control_som"] = SOM(8, 8, seed=0, smoothing=None).fit(X, epochs=20)
    som = _MAP["control_som"]
    key = f"controller {sorted(options.items())}"
    if key not in _MAP:
        with SimulatedRig() as rig:
            _MAP[key] = MapController(som, rig, som.scale_[2:], **options)
    controller = _MAP[key]
    return som, controller, controller.rig.max_pressure_kpa


def _jacobian(som, pressures):
    return som.jacobian(np.array([[pressures[0], pressures[1], np.nan, np.nan]]))[0]


@check("week4", "error_pct")
def _w4_error(m: ModuleType) -> str:
    f = function(m, "error_pct")
    span = np.array([40.0, 0.02])
    target, measured = np.array([124.0, 0.0018]), np.array([121.0, 0.0030])
    return close(
        "100 |q̄ - q| / span",
        f(target, measured, span),
        100.0 * np.abs(target - measured) / span,
        atol=1e-12,
    )


@check("week4", "scaled_jacobian")
def _w4_scaled(m: ModuleType) -> str:
    som, _, _ = _controllers({})
    f = function(m, "scaled_jacobian")
    jac = _jacobian(som, [40.0, 30.0])
    p_scale, q_scale = som.scale_[:2].copy(), som.scale_[2:].copy()
    want = jac * p_scale[None, :] / q_scale[:, None]
    return close(
        "J p_scale / q_scale at p = (40, 30) kPa", f(jac, p_scale, q_scale), want, atol=1e-12
    )


@check("week4", "damped_step")
def _w4_step(m: ModuleType) -> str:
    f = function(m, "damped_step")
    details = []
    for damping in (1e-3, 0.3):
        som, controller, _ = _controllers({"damping": damping})
        p_scale, q_scale = som.scale_[:2].copy(), som.scale_[2:].copy()
        got, want = [], []
        for p, measured, target in _controller_cases():
            want.append(controller.correction(p, measured, target))
            got.append(
                f(_jacobian(som, p), target.copy(), measured.copy(), p_scale, q_scale, damping)
            )
        details.append(close(f"Δp [kPa] of 6 cases, ρ = {damping}", got, want, atol=1e-9))
    return "; ".join(details)


@check("week4", "next_pressures")
def _w4_next(m: ModuleType) -> str:
    f = function(m, "next_pressures")
    details = []
    for options in ({}, {"damping": 0.05, "gain": 0.4, "max_step_kpa": 6.0}):
        som, controller, p_max = _controllers(options)
        p_scale, q_scale = som.scale_[:2].copy(), som.scale_[2:].copy()
        got, want = [], []
        for p, measured, target in _controller_cases():
            want.append(controller._clamp(controller.next_pressures(p, measured, target)))
            got.append(
                f(
                    p.copy(),
                    _jacobian(som, p),
                    target.copy(),
                    measured.copy(),
                    p_scale,
                    q_scale,
                    controller.damping,
                    controller.gain,
                    controller.max_step_kpa,
                    p_max,
                )
            )
        label = (
            f"ρ = {controller.damping:g}, g = {controller.gain:g}, "
            f"max step {controller.max_step_kpa:g} kPa"
        )
        details.append(close(f"p_(k+1) [kPa] of 6 cases ({label})", got, want, atol=1e-9))
    return "; ".join(details)


# -- running ---------------------------------------------------------------------------------
def imports_pdmap(source: str) -> bool:
    """Whether a file's code imports pdmap (an assignment must be plain NumPy)."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import) and any(
            a.name.split(".")[0] == "pdmap" for a in node.names
        ):
            return True
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "pdmap":
            return True
    return False


def load(path: str | Path) -> ModuleType:
    """Import a student's file as a fresh module (its own name, so files never clash)."""
    path = Path(path)
    spec = importlib.util.spec_from_file_location(f"student_{uuid.uuid4().hex}", path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # as a normal import does (dataclasses look it up)
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[spec.name]
        raise
    return module


def run(week: str, module: ModuleType) -> list[Result]:
    """Every check of ``week`` on an imported module."""
    results = []
    for name, func in CHECKS[week]:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                results.append(Result(name, True, func(module)))
            except NotImplementedError:
                results.append(Result(name, False, "not implemented yet (NotImplementedError)"))
            except CheckFailed as failure:
                results.append(Result(name, False, str(failure)))
            except Exception as error:  # noqa: BLE001 (a student's error is a failed check)
                results.append(Result(name, False, f"raised {type(error).__name__}: {error}"))
        if caught and not results[-1].passed:
            results[-1].detail += f" (warned: {caught[0].category.__name__}: {caught[0].message})"
    return results


def grade(week: str, path: str | Path) -> list[Result]:
    """Check a student's file for ``week``: the plain-NumPy rule, then every check."""
    source = Path(path).read_text(encoding="utf-8")
    if imports_pdmap(source):
        return [Result("plain NumPy", False, "the file imports pdmap; use NumPy only")]
    try:
        module = load(path)
    except Exception as error:  # noqa: BLE001 (an error on import fails the whole file)
        return [
            Result("import", False, f"importing the file raised {type(error).__name__}: {error}")
        ]
    return run(week, module)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("week", choices=sorted(WEEKS), help="which assignment")
    parser.add_argument("file", type=Path, help="the student's .py file")
    args = parser.parse_args(argv)
    if not args.file.is_file():
        parser.error(f"no such file: {args.file}")
    print(f"{args.week}: {WEEKS[args.week]}, checking {args.file}")
    results = grade(args.week, args.file)
    for r in results:
        print(f"{'PASS' if r.passed else 'FAIL'}  {r.name}: {r.detail}")
    passed = sum(r.passed for r in results)
    print(f"{passed} of {len(results)} checks passed")
    return 0 if passed == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
