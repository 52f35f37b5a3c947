"""Judging maps with memory on time, not rows (notebook 09).

Training data are whole babbling runs of slow ramps between random waypoints
(:func:`pdmap.acquisition.babbling.waypoint_babbling`), each run from the vented
robot, measured with the vision noise. Nothing of a held-out run is trained on:

* **forward**: the shape along a held-out run, predicted from its pressures
  (and their history), against the measured-free truth;
* **inverse**: held-out targets, each a shape the robot holds after a move
  from rest to p₀ and then, by a :class:`~pdmap.analysis.memory.Move`, to the
  target pressures p*. p₀ lies below p* (``"below"``, by :data:`APPROACH_KPA`
  in every chamber, p* drawn so that p₀ stays in the range), above it
  (``"above"``) or anywhere (``"far"``). From far, a move shorter than the play's
  width 2h in a chamber does not change that chamber's effective pressure: every
  command in that dead band gives the same shape, so the pressure error there
  measures which of them a method picked, not how well it reaches the target;
  the reached shape is the fair score of every approach. A method is given the target shape and the pressures logged so
  far, and answers the pressures to command; it is scored by their distance to
  p* and by the shape the robot reaches when it makes that move instead.

Errors are percentages of the training range, as in notebook 05.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

import numpy as np
from numpy.typing import NDArray

from pdmap import checks
from pdmap.acquisition import babbling
from pdmap.acquisition.schema import PLANAR
from pdmap.analysis.baselines import POLYNOMIAL, predictor_for
from pdmap.analysis.memory import MemoryMap, Move
from pdmap.analysis.metrics import training_span
from pdmap.analysis.play_map import PlayMap
from pdmap.analysis.robots import (
    ROBOT_DISTRIBUTION,
    P,
    Q,
    UnseenRobot,
    measured,
    simulate_schedule,
)
from pdmap.physics import kinematics
from pdmap.physics.dynamics import SegmentSimulation
from pdmap.som import SOM

#: Drawn robots with memory worth modelling: :data:`~pdmap.analysis.robots.ROBOT_DISTRIBUTION`
#: with play half-widths of 3-12 kPa (up to the "hysteretic" robot's) and creep of 10-30 %.
HYSTERETIC_DISTRIBUTION = {
    **ROBOT_DISTRIBUTION,
    "hysteresis_half_width_kpa": (3.0, 12.0),
    "creep_fraction": (0.1, 0.3),
}

#: How far below or above the target pressures a "below"/"above" approach starts [kPa]:
#: more than twice the largest play half-width, so the robot arrives on one branch.
APPROACH_KPA = 30.0
APPROACHES = ("below", "above", "far")
#: How long the robot rests at p₀ before the move to the target [s].
REST_AT_START_S = 2.0


def hysteresis_free(robot: UnseenRobot) -> UnseenRobot:
    """``robot`` without play and creep (its valve lag kept): where memory has nothing to learn."""
    dynamics = replace(robot.dynamics, hysteresis=False, creep=False)
    return replace(robot, dynamics=dynamics, name=f"{robot.name} (no hysteresis)")


def babbling_runs(
    robot: UnseenRobot,
    n_runs: int,
    n_samples: int = 734,
    sample_rate_hz: float = 4.0,
    seed: int = 0,
    noise_seed: int | None = None,
    first_run: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """``n_runs`` waypoint-babbling runs on ``robot``, each from the vented robot: runs
    ``first_run``, ``first_run + 1``, ... of ``seed`` (run ``k`` of a seed is the same
    schedule in every call).

    Returns the clean training vectors ``(n_runs * n_samples, 4)`` [p1, p23, λ, κ]
    (valve pressures, as a rig logs them), the same with measurement noise (seeded by
    ``noise_seed``, by default ``seed``), and the run id of each row.
    """
    checks.integer("n_runs", n_runs, 1)
    checks.integer("first_run", first_run, 0)
    runs = range(first_run, first_run + n_runs)
    clean = np.vstack(
        [
            simulate_schedule(
                robot,
                babbling.waypoint_babbling(
                    n_samples,
                    sample_rate_hz,
                    robot.segment.params.max_pressure_kpa,
                    seed=seed * 1000 + run,
                )[1],
                sample_rate_hz,
            )
            for run in runs
        ]
    )
    noisy = measured(robot, clean, seed if noise_seed is None else noise_seed)
    return clean, noisy, np.repeat(np.array(runs), n_samples)


@dataclass
class Targets:
    """Held-out targets of one approach: where each started, what it holds, and the robot then."""

    approach: str
    pressures_kpa: NDArray[np.float64]  # (m, 2) p*, the pressures that hold the target
    start_kpa: NDArray[np.float64]  # (m, 2) p₀
    shapes: NDArray[np.float64]  # (m, 2) [λ, κ] held after the move p₀ -> p*
    past_kpa: NDArray[np.float64]  # (m, L, 2) logged valve pressures up to the move
    simulations: list  # (m,) the robot at p₀, ready for a move


def approach_targets(
    robot: UnseenRobot, approach: str, n_targets: int, move: Move, seed: int = 0
) -> Targets:
    """``n_targets`` held-out targets reached by ``approach`` (one of :data:`APPROACHES`)."""
    if approach not in APPROACHES:
        raise ValueError(f"approach must be one of {APPROACHES}, got {approach!r}")
    checks.integer("n_targets", n_targets, 1)
    high = robot.segment.params.max_pressure_kpa
    rng = np.random.default_rng([seed, APPROACHES.index(approach)])
    low_goal, high_goal = {"below": (APPROACH_KPA, high), "above": (0.0, high - APPROACH_KPA)}.get(
        approach, (0.0, high)
    )
    goal = rng.uniform(low_goal, high_goal, (n_targets, 2))
    start = {
        "below": goal - APPROACH_KPA,
        "above": goal + APPROACH_KPA,
        "far": rng.uniform(0.0, high, (n_targets, 2)),
    }[approach]
    dt = 1.0 / move.sample_rate_hz
    shapes, pasts, simulations = [], [], []
    for p0, p in zip(start, goal, strict=True):
        simulation = SegmentSimulation(robot.segment, robot.dynamics)
        prefix = babbling.ramp(
            np.zeros(2), p0, move.sample_rate_hz, move.rate_kpa_per_s, REST_AT_START_S
        )
        logged = np.vstack(
            [
                np.zeros((1, 2)),
                simulation.run(PLANAR.chamber_command(prefix), dt)["p_valve_kpa"][:, :2],
            ]
        )
        pasts.append(logged)
        simulations.append(copy.deepcopy(simulation))
        shapes.append(_move(simulation, p0, p, move))
    length = max(len(past) for past in pasts)
    padded = np.stack(
        [np.vstack([np.repeat(past[:1], length - len(past), 0), past]) for past in pasts]
    )
    return Targets(approach, goal, start, np.vstack(shapes), padded, simulations)


def _move(simulation: SegmentSimulation, start: NDArray, end: NDArray, move: Move) -> NDArray:
    """Make the move start -> end on ``simulation`` (advancing it); the shape [λ, κ] at its end."""
    ran = simulation.run(
        PLANAR.chamber_command(move.samples(start, end)), 1.0 / move.sample_rate_hz
    )
    return np.array(kinematics.planar_state(ran["q"][-1]))


def reached_after(targets: Targets, pressures_kpa: NDArray, move: Move) -> NDArray[np.float64]:
    """The shapes ``(m, 2)`` the robot holds after moving from each target's p₀ to the
    commanded pressures instead (clamped to the robot's range as a rig clamps them)."""
    out = np.full((len(pressures_kpa), 2), np.nan)
    for i, (simulation, p) in enumerate(zip(targets.simulations, pressures_kpa, strict=True)):
        if np.isfinite(p).all():
            high = simulation.segment.params.max_pressure_kpa
            out[i] = _move(
                copy.deepcopy(simulation), targets.start_kpa[i], np.clip(p, 0, high), move
            )
    return out


@dataclass(frozen=True)
class Method:
    """A predictor compared in notebook 09: pdmap's SOM or a tuned baseline (``predictor``,
    a name of :data:`pdmap.analysis.baselines.METHOD_NAMES`), with no memory
    (``"static"``), memory in plays (``"play"``, :class:`~pdmap.analysis.play_map.PlayMap`)
    or in lag-difference columns (``"lags"``, :class:`~pdmap.analysis.memory.MemoryMap`)."""

    name: str
    memory: str = "static"
    predictor: str | None = None

    def __post_init__(self) -> None:
        if self.memory not in ("static", "play", "lags"):
            raise ValueError(f"memory must be 'static', 'play' or 'lags', got {self.memory!r}")

    def fit(
        self, X: NDArray, series: NDArray, seed: int, map_side: int = 60
    ) -> tuple[Callable, Callable]:
        """Train on the runs; returns ``inverse(targets) -> pressures (m, 2)`` and
        ``forward(pressures (n, 2), series) -> shapes (n, 2)``. pdmap's maps are
        ``map_side`` x ``map_side``."""
        predictor = None if self.predictor is None else predictor_for(self.predictor)
        if self.memory == "static":
            complete = (
                predictor(X, seed)
                if predictor
                else partial(
                    SOM(map_side, map_side, seed=seed, memory=None).fit(X).complete,
                    on_outside="ignore",
                )
            )

            def inverse(targets: Targets) -> NDArray:
                query = np.column_stack([np.full((len(targets.shapes), 2), np.nan), targets.shapes])
                return complete(query)[:, P]

            def forward(pressures: NDArray, run_ids: NDArray) -> NDArray:  # noqa: ARG001
                return complete(np.column_stack([pressures, np.full((len(pressures), 2), np.nan)]))[
                    :, Q
                ]

            return inverse, forward
        kind = PlayMap if self.memory == "play" else MemoryMap
        memory = kind(predictor=predictor, shape=(map_side, map_side)).fit(X, series, seed)

        def inverse_with_memory(targets: Targets) -> NDArray:
            return memory.inverse(targets.shapes, targets.past_kpa).pressures_kpa

        return inverse_with_memory, memory.forward


#: The methods of notebook 09, in the order of its tables.
METHODS = (
    Method("static map (pdmap default)"),
    Method("map with play memory (pdmap)", "play"),
    Method("map with lag history (pdmap)", "lags"),
    Method("Prandtl-Ishlinskii + polynomial (tuned)", "play", POLYNOMIAL.name),
    Method("polynomial with lag history (tuned)", "lags", POLYNOMIAL.name),
)


def evaluate(
    robot: UnseenRobot,
    methods: tuple[Method, ...] = METHODS,
    n_runs: int = 2,
    n_samples: int = 734,
    n_targets: int = 100,
    move: Move | None = None,
    seed: int = 0,
    map_side: int = 60,
) -> list[dict]:
    """Every method on ``robot``: trained on ``n_runs`` babbling runs, scored on a held-out
    run (forward) and on ``n_targets`` targets per approach (inverse, reached shape);
    pdmap's maps are ``map_side`` x ``map_side``.

    One row per method and approach (``"all"`` pools the approaches; on a robot with
    play, :data:`FAR_BEYOND` is the far targets moved further than 2h in every chamber,
    whose pressures the shape determines), with the errors
    in % of the training range: ``p_rms``/``p_max`` (worse pressure coordinate),
    ``reached_rms``/``reached_max`` (worse shape coordinate) and, on the ``"all"`` row,
    ``forward_rms``/``forward_max``.
    """
    checks.integer("map_side", map_side, 2)
    move = move or Move()
    clean, X, series = babbling_runs(robot, n_runs + 1, n_samples, move.sample_rate_hz, seed)
    train = series < n_runs
    held_clean = clean[~train]
    X, series = X[train], series[train]
    p_span, q_span = training_span(X)[P], training_span(X)[Q]
    targets = [approach_targets(robot, a, n_targets, move, seed) for a in APPROACHES]
    rows = []
    for method in methods:
        inverse, forward = method.fit(X, series, seed, map_side)
        shapes = forward(held_clean[:, P], np.zeros(len(held_clean), dtype=int))
        forward_error = 100 * np.abs(shapes - held_clean[:, Q]) / q_span
        pooled_p, pooled_q = [], []
        for target in targets:
            pressures = inverse(target)
            p_error = 100 * np.abs(pressures - target.pressures_kpa) / p_span
            q_error = 100 * np.abs(reached_after(target, pressures, move) - target.shapes) / q_span
            pooled_p.append(p_error)
            pooled_q.append(q_error)
            rows.append(_row(robot, method, target.approach, p_error, q_error))
            if target.approach == "far" and robot.dynamics.hysteresis:
                beyond = _beyond_the_band(robot, target)
                if beyond.any():
                    rows.append(_row(robot, method, FAR_BEYOND, p_error[beyond], q_error[beyond]))
        rows.append(
            _row(robot, method, "all", np.vstack(pooled_p), np.vstack(pooled_q), forward_error)
        )
    return rows


def evaluate_robots(robots: list[UnseenRobot], workers: int | None = None, **options) -> list[dict]:
    """:func:`evaluate` on each robot, ``workers`` processes at a time (None: every core;
    1: in this process), rows in the order of ``robots``. ``options`` go to :func:`evaluate`."""
    if workers == 1 or len(robots) == 1:
        return [row for robot in robots for row in evaluate(robot, **options)]
    from concurrent.futures import ProcessPoolExecutor

    from pdmap.analysis.experiments import one_blas_thread

    with ProcessPoolExecutor(max_workers=workers, initializer=one_blas_thread) as pool:
        results = list(pool.map(partial(evaluate, **options), robots))
    return [row for rows in results for row in rows]


#: The row of :func:`evaluate` for the far targets whose move is longer than the play band
#: 2h in every chamber: those whose pressures the shape determines.
FAR_BEYOND = "far, beyond 2h"


def _beyond_the_band(robot: UnseenRobot, target: Targets) -> NDArray[np.bool_]:
    """Targets whose move p₀ -> p* is longer than the robot's play band 2h in every chamber."""
    band = 2.0 * robot.dynamics.hysteresis_half_width_kpa
    return (np.abs(target.pressures_kpa - target.start_kpa) > band).all(axis=1)


def _row(robot, method, approach, p_error, q_error, forward_error=None) -> dict:
    def stats(name: str, error: NDArray | None) -> dict:
        if error is None:  # the forward errors belong to the pooled row only
            return {f"{name}_rms": float("nan"), f"{name}_max": float("nan")}
        return {
            f"{name}_rms": float(np.sqrt(np.nanmean(error**2, axis=0)).max()),
            f"{name}_max": float(np.nanmax(error, axis=0).max()),
        }

    return {
        "robot": robot.name,
        "method": method.name,
        "approach": approach,
        **stats("p", p_error),
        **stats("reached", q_error),
        **stats("forward", forward_error),
    }


def over_robots(rows: list[dict], approach: str = "all") -> list[dict]:
    """Per method, the median and the worst over robots of each error of ``approach``'s rows."""
    chosen = [row for row in rows if row["approach"] == approach]
    methods = list(dict.fromkeys(row["method"] for row in chosen))
    metrics = [k for k in chosen[0] if k.startswith(("p_", "reached_", "forward_"))]
    summary = []
    for method in methods:
        mine = [row for row in chosen if row["method"] == method]
        entry = {"method": method, "robots": len(mine)}
        for metric in metrics:
            values = np.array([row.get(metric, np.nan) for row in mine], dtype=float)
            values = values[np.isfinite(values)]  # the forward errors are on pooled rows only
            entry[f"{metric} median"] = float(np.median(values)) if len(values) else np.nan
            entry[f"{metric} worst"] = float(np.max(values)) if len(values) else np.nan
        summary.append(entry)
    return summary


def hysteretic_robot() -> UnseenRobot:
    """The "hysteretic" robot of :func:`~pdmap.analysis.robots.unseen_robots` (play 12 kPa, creep 30 %)."""
    from pdmap.analysis.robots import unseen_robots

    return next(robot for robot in unseen_robots() if robot.name == "hysteretic")


def drift_with_memory(
    robot: UnseenRobot,
    n_runs: int = 2,
    n_unchanged: int = 4,
    n_samples: int = 734,
    window: int = 25,
    seed: int = 0,
    map_side: int = 60,
) -> list[dict]:
    """The drift alarm of notebook 06 (:class:`~pdmap.analysis.drift.DriftDetector`) on a
    robot with hysteresis, for a static map of [p, q] and for the play map's [y, q].

    As in notebook 06, the robot is checked by re-running its babbling (here the
    training runs' schedules, in turn) with fresh camera noise: both maps train on
    ``n_runs`` runs, each detector is calibrated on a re-run of the first, then fed
    ``n_unchanged`` further re-runs of the unchanged robot (false alarms: samples with
    the alarm on) and a re-run after each change of
    :data:`pdmap.analysis.changes.CHANGES` (the sample of the first alarm). One row
    per map and run; both maps ``map_side`` x ``map_side``.
    """
    from pdmap.analysis.changes import CHANGES, changed_segment
    from pdmap.analysis.drift import DriftDetector

    checks.integer("map_side", map_side, 2)
    _, X, series = babbling_runs(robot, n_runs, n_samples, seed=seed)
    play_map = PlayMap(shape=(map_side, map_side)).fit(X, series, seed)
    static = SOM(map_side, map_side, seed=seed, memory=None).fit(X)

    def rerun(of: UnseenRobot, k: int, noise: int) -> NDArray:
        """Run k's schedule again on the robot ``of``, with fresh noise."""
        return babbling_runs(of, 1, n_samples, seed=seed, noise_seed=noise, first_run=k)[1]

    validation = rerun(robot, 0, seed + 100)
    tested = [
        (f"unchanged, re-run {k + 1}", rerun(robot, k % n_runs, seed + 200 + k))
        for k in range(n_unchanged)
    ]
    for name, change in CHANGES.items():
        changed = replace(robot, segment=changed_segment(robot.segment, **change))
        tested.append((name, rerun(changed, 0, seed + 300)))

    def as_rows(kind: str, run: NDArray) -> NDArray:
        if kind == "static map":
            return run
        return np.column_stack([play_map.effective(run[:, P]), run[:, Q]])

    rows = []
    for kind, som in (("static map", static), ("map with play memory", play_map.som_)):
        detector = DriftDetector(som, window=window)
        threshold = detector.calibrate(as_rows(kind, validation))
        for name, run in tested:
            detector.reset()
            alarms = detector.update(as_rows(kind, run))
            rows.append(
                {
                    "map": kind,
                    "run": name,
                    "samples": len(run),
                    "threshold": threshold,
                    "alarm_samples": int(alarms.sum()),
                    "first_alarm": int(np.argmax(alarms)) if alarms.any() else -1,
                }
            )
    return rows


def lag_sweep(
    X: NDArray,
    series: NDArray,
    held: NDArray,
    spacings: tuple[int, ...] = (2, 4, 8),
    counts: tuple[int, ...] = (1, 2, 3),
    seed: int = 0,
    map_side: int = 60,
) -> list[dict]:
    """Forward error of :class:`~pdmap.analysis.memory.MemoryMap` along the held-out run
    ``held`` (clean rows [p, q]) for lags l, 2l, ..., kl (every spacing l and count k):
    the RMS and maximum (worse coordinate, % of the training range) and the width of
    the training vector, the cost of each lag in dimensions (maps ``map_side`` x
    ``map_side``)."""
    checks.integer("map_side", map_side, 2)
    q_span = training_span(X)[Q]
    rows = []
    for spacing in spacings:
        for count in counts:
            lags = tuple(spacing * (j + 1) for j in range(count))
            memory = MemoryMap(lags=lags, shape=(map_side, map_side)).fit(X, series, seed)
            error = 100 * np.abs(memory.forward(held[:, P]) - held[:, Q]) / q_span
            rows.append(
                {
                    "spacing": spacing,
                    "lags": count,
                    "longest_s": lags[-1] / memory.move.sample_rate_hz,
                    "columns": X.shape[1] + count * len(P),
                    "forward_rms": float(np.sqrt(np.mean(error**2, axis=0)).max()),
                    "forward_max": float(error.max(axis=0).max()),
                }
            )
    return rows


__all__ = [
    "APPROACHES",
    "APPROACH_KPA",
    "FAR_BEYOND",
    "HYSTERETIC_DISTRIBUTION",
    "METHODS",
    "Method",
    "Targets",
    "approach_targets",
    "babbling_runs",
    "drift_with_memory",
    "evaluate",
    "evaluate_robots",
    "hysteresis_free",
    "hysteretic_robot",
    "lag_sweep",
    "over_robots",
    "reached_after",
]
