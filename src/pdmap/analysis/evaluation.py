"""Prediction error: the paper's experiment (section 3.3) and the same test on robots the map never saw.

The metric (the paper's "maximum coordinate error"): for each coordinate c,

    e_c = 100 · |x̂_c - x_c| / (max_k x^k_c - min_k x^k_c)   [% of range]

with the range taken over the training data x^k, reported as its maximum
over the targets (the paper's figure) and its RMS.

Held-out targets are steady states of a simulated segment at random
pressures, p ~ U([0, p_max]²), scored against those pressures (the
segment's exact inverse holds them) and by the deformation the segment
settles to under the predicted pressures (``reached``: the error that matters
for control). Training data come from babbling through the segment's valve,
hysteresis and creep models, measured with the noise of the vision step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import RBFInterpolator
from scipy.spatial import cKDTree

from pdmap.acquisition import babbling
from pdmap.acquisition.schema import PLANAR
from pdmap.physics import kinematics
from pdmap.physics.dynamics import Dynamics, SegmentSimulation
from pdmap.physics.robot import SegmentParameters, SimulatedSegment
from pdmap.som import SOM, local_linear

#: The paper's result (section 3.3): maximum coordinate error of the 60x60 map, % of range.
#: Where the planar pressures (p1, p23) and shapes (λ, κ) are in a training vector, by name.
P, Q = PLANAR.index(PLANAR.pressures), PLANAR.index(PLANAR.shape)
PAPER_MAX_ERROR_PCT = {"p1": 17.3, "p23": 15.1, "lambda": 3.57, "kappa": 5.38}
#: Vision noise of the shipped replay against the simulator's truth (results/tables/02_vision_errors.csv).
VISION_NOISE_SD = {"lambda_mm": 0.11, "kappa_per_mm": 0.0092e-3}


def percent_of_range(predicted: NDArray, true: NDArray, span: NDArray) -> NDArray[np.float64]:
    """|predicted - true| as a percentage of each column's ``span``, ``(n, c)``."""
    predicted, true, span = (np.asarray(a, dtype=float) for a in (predicted, true, span))
    if predicted.shape != true.shape or predicted.shape[-1:] != span.shape:
        raise ValueError(
            f"shapes differ: predicted {predicted.shape}, true {true.shape}, span {span.shape}"
        )
    if np.any(span <= 0):
        raise ValueError(f"every range must be positive, got {span}")
    return 100.0 * np.abs(predicted - true) / span


def summarise(errors_pct: NDArray) -> dict[str, NDArray[np.float64]]:
    """RMS and maximum of per-coordinate errors ``(n, c)`` over the rows; NaN rows are skipped."""
    errors_pct = np.asarray(errors_pct, dtype=float)
    return {
        "rms": np.sqrt(np.nanmean(errors_pct**2, axis=0)),
        "max": np.nanmax(errors_pct, axis=0),
    }


def training_span(X: NDArray) -> NDArray[np.float64]:
    """Each column's range in the training data (the metric's denominator)."""
    span = X.max(axis=0) - X.min(axis=0)
    return np.where(span > 0, span, 1.0)


# -- robots ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class UnseenRobot:
    """A simulated segment with its rig effects and measurement noise: one robot to judge a map on."""

    name: str
    segment: SimulatedSegment
    dynamics: Dynamics = field(default_factory=Dynamics)
    noise_scale: float = 1.0  # times the vision noise of the shipped replay
    description: str = ""


def unseen_robots() -> list[UnseenRobot]:
    """Six segments unlike the shipped one, each with its own fabrication errors.

    Stiffer and softer elastomer, strongly unbalanced chambers, four times the
    hysteresis, five times the measurement noise, and a horizontal mount (gravity
    in the bending plane). None of them was used to choose a default.
    """
    base = SegmentParameters()
    return [
        UnseenRobot(
            "stiffer",
            SimulatedSegment.with_fabrication_errors(11, replace(base, youngs_modulus_kpa=320.0)),
            description="E = 320 kPa",
        ),
        UnseenRobot(
            "softer",
            SimulatedSegment.with_fabrication_errors(
                12, replace(base, youngs_modulus_kpa=130.0, stretch_limit=1.8)
            ),
            description="E = 130 kPa, braid locks at 1.8",
        ),
        UnseenRobot(
            "asymmetric",
            SimulatedSegment.with_fabrication_errors(
                13,
                base,
                area_error=0.12,
                offset_error=0.06,
                angle_error_deg=6.0,
                rest_curvature_per_mm=1.5e-3,
            ),
            description="chamber areas ±12 %, rest curvature 1.5 1/m",
        ),
        UnseenRobot(
            "hysteretic",
            SimulatedSegment.with_fabrication_errors(14, base),
            Dynamics(hysteresis_half_width_kpa=12.0, creep_fraction=0.3),
            description="play half-width 12 kPa, creep 30 %",
        ),
        UnseenRobot(
            "noisy",
            SimulatedSegment.with_fabrication_errors(15, base),
            noise_scale=5.0,
            description="5x the vision noise",
        ),
        UnseenRobot(
            "horizontal",
            SimulatedSegment.with_fabrication_errors(
                16, replace(base, mount="horizontal", tip_mass_g=20.0)
            ),
            description="horizontal mount, 20 g at the tip",
        ),
    ]


def simulate_babbling(
    robot: UnseenRobot,
    n_samples: int = 734,
    sample_rate_hz: float = 4.0,
    max_pressure_kpa: float = 100.0,
) -> NDArray[np.float64]:
    """Noise-free training vectors [p1, p23, λ, κ] of the planar babbling schedule on ``robot``.

    The rig's path without the camera: commanded ramps through the valve,
    hysteresis and creep models, sampled at ``sample_rate_hz``; pressures are
    those at the valves (what a rig logs), deformations the segment's. Add
    measurement noise with :func:`measured`.
    """
    _, commands = babbling.planar_babbling(n_samples, sample_rate_hz, max_pressure_kpa)
    sim = SegmentSimulation(robot.segment, robot.dynamics)
    dt = 1.0 / sample_rate_hz
    pressures, shapes = [], []
    for command in commands:
        p_valve, _, q = sim.step(command, dt)
        pressures.append(p_valve)
        shapes.append(kinematics.planar_state(q))
    return PLANAR.vector(np.array(pressures), np.array(shapes))


def measured(robot: UnseenRobot, clean: NDArray, seed: int) -> NDArray[np.float64]:
    """``clean`` training vectors with seeded Gaussian measurement noise on λ and κ."""
    rng = np.random.default_rng(seed)
    noisy = np.array(clean, dtype=float)
    for column, sd in ((2, VISION_NOISE_SD["lambda_mm"]), (3, VISION_NOISE_SD["kappa_per_mm"])):
        noisy[:, column] += robot.noise_scale * sd * rng.standard_normal(len(noisy))
    return noisy


def held_out_targets(
    segment: SimulatedSegment, n_targets: int = 300, max_pressure_kpa: float = 100.0, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Random pressures ``(n, 2)`` in [0, max]² and the steady states ``(n, 2)`` [λ, κ] they hold."""
    if n_targets < 1:
        raise ValueError(f"n_targets must be at least 1, got {n_targets}")
    pressures = np.random.default_rng(seed).uniform(0.0, max_pressure_kpa, (n_targets, 2))
    states = np.array([segment.planar_equilibrium(a, b) for a, b in pressures])
    return pressures, states


def reached(segment: SimulatedSegment, pressures_kpa: NDArray) -> NDArray[np.float64]:
    """Steady states [λ, κ] ``(n, 2)`` under predicted pressures, clamped to the robot's range
    as a rig would clamp them (NaN rows stay NaN)."""
    top = segment.params.max_pressure_kpa
    out = np.full((len(pressures_kpa), 2), np.nan)
    for i, (a, b) in enumerate(np.clip(pressures_kpa, 0.0, top)):
        if np.isfinite(a) and np.isfinite(b):
            out[i] = segment.planar_equilibrium(a, b)
    return out


# -- predictors ----------------------------------------------------------------------------------
#: A predictor is trained on X (n, 4) and returns complete(rows with NaN) -> filled rows.
Predictor = Callable[[NDArray, int], Callable[[NDArray], NDArray]]


def _som_predictor(method: str, rows: int = 60, epochs: int = 100) -> Predictor:
    def train(X: NDArray, seed: int) -> Callable[[NDArray], NDArray]:
        som = SOM(rows, rows, seed=seed).fit(X, epochs=epochs)
        return lambda query: som.complete(query, method=method, on_outside="ignore")

    return train


def _scaled_columns(X: NDArray) -> tuple[NDArray, NDArray]:
    return X.min(axis=0), training_span(X)


def lookup_table(X: NDArray, seed: int = 0) -> Callable[[NDArray], NDArray]:  # noqa: ARG001
    """The nearest training sample on the known columns (scaled to [0, 1]); ``seed`` is unused."""
    offset, span = _scaled_columns(X)

    def complete(query: NDArray) -> NDArray:
        return offset + span * _fill_by(query, X, offset, span, _nearest)

    return complete


def _nearest(known: NDArray, unknown_cols: NDArray, data: NDArray) -> Callable[[NDArray], NDArray]:
    tree = cKDTree(data[:, known])
    return lambda q: data[np.ix_(tree.query(q)[1], unknown_cols)]


def rbf_interpolation(
    X: NDArray,
    seed: int = 0,  # noqa: ARG001 (deterministic; the common signature)
    smoothing: float = 1e-3,
) -> Callable[[NDArray], NDArray]:
    """Thin-plate-spline smoothing interpolation of the raw data (scipy's RBFInterpolator), scaled units."""
    offset, span = _scaled_columns(X)

    def fit(known: NDArray, unknown: NDArray, data: NDArray) -> Callable[[NDArray], NDArray]:
        return RBFInterpolator(
            data[:, known], data[:, unknown], smoothing=smoothing, kernel="thin_plate_spline"
        )

    def complete(query: NDArray) -> NDArray:
        return offset + span * _fill_by(query, X, offset, span, fit)

    return complete


def minisom_nearest_node(
    X: NDArray, seed: int = 0, rows: int = 60, epochs: int = 20
) -> Callable[[NDArray], NDArray]:
    """MiniSom with its own defaults (σ = 1, learning rate 0.5, asymptotic decay), PCA start,
    ``epochs`` passes in random order, and the paper's nearest-node prediction."""
    from minisom import MiniSom

    offset, span = _scaled_columns(X)
    scaled = (X - offset) / span
    som = MiniSom(rows, rows, X.shape[1], random_seed=seed)
    som.pca_weights_init(scaled)
    som.train(scaled, epochs * len(X), random_order=True)
    codebook = som.get_weights().reshape(-1, X.shape[1])

    def complete(query: NDArray) -> NDArray:
        return offset + span * _fill_by(query, codebook, offset, span, _nearest, scaled_data=True)

    return complete


def _fill_by(query, data, offset, span, fit, scaled_data: bool = False) -> NDArray:
    """Scaled query rows with NaN filled by ``fit(known, unknown, scaled data)(scaled known part)``."""
    scaled_query = (np.asarray(query, dtype=float) - offset) / span
    scaled = data if scaled_data else (data - offset) / span
    out = scaled_query.copy()
    for pattern, index in local_linear.patterns_of(scaled_query):
        if not pattern.any():
            continue
        known, unknown = np.flatnonzero(~pattern), np.flatnonzero(pattern)
        out[np.ix_(index, unknown)] = fit(known, unknown, scaled)(
            scaled_query[np.ix_(index, known)]
        )
    return out


#: The methods compared in notebook 05.
METHOD_NAMES = (
    "pdmap local linear (default)",
    "pdmap nearest node (paper)",
    "MiniSom nearest node",
    "lookup table",
    "RBF interpolation",
)


def predictor_for(method: str, lattice: int = 60, minisom_epochs: int = 20) -> Predictor:
    """The predictor called ``method`` (one of :data:`METHOD_NAMES`); maps are lattice x lattice."""
    if method == METHOD_NAMES[0]:
        return _som_predictor("local", rows=lattice)
    if method == METHOD_NAMES[1]:
        return _som_predictor("bmu", rows=lattice)
    if method == METHOD_NAMES[2]:
        return lambda X, seed: minisom_nearest_node(X, seed, rows=lattice, epochs=minisom_epochs)
    if method == METHOD_NAMES[3]:
        return lookup_table
    if method == METHOD_NAMES[4]:
        return rbf_interpolation
    raise ValueError(f"unknown method {method!r}; available: {METHOD_NAMES}")


def inverse_query(states: NDArray) -> NDArray[np.float64]:
    """[NaN, NaN, λ, κ] rows: which pressures hold these deformations ``(n, 2)``?"""
    return PLANAR.query(**dict(zip(PLANAR.shape, np.asarray(states, dtype=float).T, strict=True)))


def forward_query(pressures: NDArray) -> NDArray[np.float64]:
    """[p1, p23, NaN, NaN] rows: which deformation do these pressures ``(n, 2)`` give?"""
    return PLANAR.query(
        **dict(zip(PLANAR.pressures, np.asarray(pressures, dtype=float).T, strict=True))
    )


@dataclass
class Score:
    """Errors of one method on one training set, % of the training range per coordinate."""

    train_pressure: dict
    heldout_pressure: dict
    heldout_forward: dict
    reached: dict | None

    def row(self) -> dict[str, float]:
        """Flat columns: <set>_<stat>_<coordinate>."""
        out: dict[str, float] = {}
        pressures, shapes = ("p1", "p23"), ("lambda", "kappa")
        for name, stats, names in (
            ("train_p", self.train_pressure, pressures),
            ("heldout_p", self.heldout_pressure, pressures),
            ("forward_q", self.heldout_forward, shapes),
            ("reached_q", self.reached, shapes),
        ):
            for stat in ("rms", "max"):
                for i, coordinate in enumerate(names):
                    out[f"{name}_{stat}_{coordinate}"] = (
                        float(stats[stat][i]) if stats else float("nan")
                    )
        return out


def score(
    predictor: Predictor,
    X: NDArray,
    pressures: NDArray,
    states: NDArray,
    seed: int = 0,
    segment: SimulatedSegment | None = None,
) -> Score:
    """Train ``predictor`` on X and score it on the training samples and the held-out targets.

    ``segment`` (optional, slow) also scores the deformation reached under the
    predicted pressures.
    """
    complete = predictor(X, seed)
    span = training_span(X)
    train_p = complete(inverse_query(X[:, Q]))[:, P]
    held_p = complete(inverse_query(states))[:, P]
    held_q = complete(forward_query(pressures))[:, Q]
    reach = None
    if segment is not None:
        reach = summarise(percent_of_range(reached(segment, held_p), states, span[Q]))
    return Score(
        summarise(percent_of_range(train_p, X[:, P], span[P])),
        summarise(percent_of_range(held_p, pressures, span[P])),
        summarise(percent_of_range(held_q, states, span[Q])),
        reach,
    )


# -- experiments, run in parallel -----------------------------------------------------------------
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


def inverse_rms_pct(som: SOM, pressures: NDArray, states: NDArray, span: NDArray) -> float:
    """A map's held-out pressure error: RMS over the targets of ``complete`` (default
    predictor) for [NaN, NaN, λ, κ], in % of ``span`` (the training ranges, (4,) or (2,)),
    averaged over p1 and p23."""
    predicted = som.complete(inverse_query(states), on_outside="ignore")[:, P]
    return float(
        summarise(percent_of_range(predicted, pressures, np.asarray(span)[P]))["rms"].mean()
    )


def shape_error_pct(reached: NDArray, target: NDArray, span: NDArray) -> float:
    """The worse coordinate of |reached − target| for shapes (λ, κ), in % of their ranges."""
    return float(
        np.max(100.0 * np.abs(np.asarray(reached) - np.asarray(target)) / np.asarray(span))
    )


def split_held_out(
    X: NDArray, share: float = 0.2, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """For a robot without a simulator behind it: a seeded random ``share`` of the samples
    held out. Returns the training rows and the held-out pressures ``(m, 2)`` and shapes
    ``(m, 2)``, the measured ones standing in for the truth."""
    if not 0 < share < 1:
        raise ValueError(f"share must lie in (0, 1), got {share}")
    X = np.asarray(X, dtype=float)
    held = np.zeros(len(X), dtype=bool)
    held[
        np.random.default_rng(seed).choice(len(X), max(1, round(share * len(X))), replace=False)
    ] = True
    return X[~held], X[np.ix_(held, P)], X[np.ix_(held, Q)]
