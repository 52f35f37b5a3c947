"""3-D prediction on robots the map never saw (notebook 08): drawn three-chamber segments.

The robots of :func:`pdmap.analysis.robots.draw_robots` (elastomer, geometry,
fabrication errors, mount, noise, hysteresis, creep and valve lag drawn at random)
babble the spatial schedule (:func:`pdmap.acquisition.babbling.spatial_babbling`)
through their valve, hysteresis and creep models, without a camera: the vision's
error is drawn as Gaussian noise of each robot's scale, the planar vision's standard
deviations for λ and for each of κx, κy (the 3-D vision measured on rendered frames
is within them: notebook 08, section 2). Each robot's held-out targets are steady
states at random pressures in the cube (:func:`pdmap.analysis.spatial.held_out_targets`),
scored by :func:`pdmap.analysis.spatial.score`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pdmap import checks
from pdmap.acquisition import babbling
from pdmap.acquisition.schema import SPATIAL
from pdmap.analysis import baselines, spatial
from pdmap.analysis.experiments import one_blas_thread
from pdmap.analysis.metrics import training_span
from pdmap.analysis.robots import VISION_NOISE_SD, UnseenRobot
from pdmap.som import SOM

#: The methods of :func:`score_robot`, in table order: pdmap's map and the tuned polynomial
#: (the tuned RBF, as good on the shipped 3-D robot, takes about 45 s a robot on 2,400
#: samples; notebook 08 compares it there).
METHODS = ("pdmap (for_data lattice, default read-out)", baselines.POLYNOMIAL.name)


def simulate_babbling(
    robot: UnseenRobot,
    n_samples: int = 2400,
    sample_rate_hz: float = 4.0,
    max_pressure_kpa: float = 100.0,
    rate_kpa_per_s: float = babbling.SLOW_RATE_KPA_PER_S,
    hold_s: float = 1.0,
    seed: int = 0,
) -> NDArray[np.float64]:
    """Noise-free spatial training vectors [p1, p2, p3, λ, κx, κy] ``(n, 6)`` of the spatial
    babbling (ramps at ``rate_kpa_per_s``, held ``hold_s`` at each knot, waypoints seeded by
    ``seed``) on ``robot``, from the vented robot: the valves' pressures as a rig logs them
    and the segment's shapes, run as the simulated rig runs it (:func:`spatial.record`)."""
    times, commands = babbling.spatial_babbling(
        n_samples, sample_rate_hz, max_pressure_kpa, rate_kpa_per_s, hold_s, seed=seed
    )
    _, pressures, states = spatial.record(robot.segment, times, commands, robot.dynamics)
    return SPATIAL.vector(pressures, states)


def measured(robot: UnseenRobot, clean: NDArray, seed: int) -> NDArray[np.float64]:
    """``clean`` spatial vectors ``(n, 6)`` with seeded Gaussian noise on λ, κx and κy, at
    ``robot.noise_scale`` times the vision's standard deviations."""
    noisy = np.array(clean, dtype=float)
    if noisy.ndim != 2 or noisy.shape[1] != len(SPATIAL):
        raise ValueError(f"expected spatial rows (n, {len(SPATIAL)}), got {noisy.shape}")
    rng = np.random.default_rng(seed)
    sd = np.array([VISION_NOISE_SD["lambda_mm"], *[VISION_NOISE_SD["kappa_per_mm"]] * 2])
    noisy[:, spatial.Q] += robot.noise_scale * sd * rng.standard_normal((len(noisy), 3))
    return noisy


def score_robot(
    robot: UnseenRobot,
    n_samples: int = 2400,
    n_targets: int = 300,
    seed: int = 0,
    rate_kpa_per_s: float = babbling.SLOW_RATE_KPA_PER_S,
) -> list[dict[str, float | str]]:
    """Every method of :data:`METHODS` trained on ``robot``'s noisy babbling (``n_samples``
    at 4 Hz, ramps at ``rate_kpa_per_s``) and scored on ``n_targets`` held-out steady states:
    one row per method (``robot``, ``method``, the columns of
    :func:`pdmap.analysis.spatial.score` with the shape reached, ``chosen``)."""
    checks.integer("n_targets", n_targets, 1)
    clean = simulate_babbling(robot, n_samples, rate_kpa_per_s=rate_kpa_per_s, seed=seed)
    X = measured(robot, clean, seed)
    pressures, targets = spatial.held_out_targets(robot.segment, n_targets, seed=seed)
    span, queries = training_span(X), spatial.inverse_query(targets)
    som = SOM.for_data(X, seed=seed).fit(X, progress=False, feature_names=list(SPATIAL.names))
    predicted = {METHODS[0]: som.complete(queries, on_outside="ignore")}
    chosen = {METHODS[0]: f"{'x'.join(map(str, som.lattice.shape))}, λ {som.smoothing_:.3g}"}
    complete = baselines.tuned(baselines.POLYNOMIAL)(X, seed)
    predicted[METHODS[1]] = complete(queries)
    chosen[METHODS[1]] = complete.hyperparameters(~np.isnan(queries[0]))
    return [
        {
            "robot": robot.name,
            "method": method,
            **spatial.score(p[:, spatial.P], pressures, targets, span, robot.segment),
            "chosen": chosen[method],
        }
        for method, p in predicted.items()
    ]


def score_robots(
    robots: list[UnseenRobot],
    n_samples: int = 2400,
    n_targets: int = 300,
    seed: int = 0,
    rate_kpa_per_s: float = babbling.SLOW_RATE_KPA_PER_S,
    workers: int | None = None,
) -> list[dict[str, float | str]]:
    """:func:`score_robot` for each robot, on ``workers`` processes (default: every core; 1:
    in this process), rows in robot order."""
    from concurrent.futures import ProcessPoolExecutor
    from functools import partial

    score = partial(
        score_robot,
        n_samples=n_samples,
        n_targets=n_targets,
        seed=seed,
        rate_kpa_per_s=rate_kpa_per_s,
    )
    if workers == 1:
        return [row for robot in robots for row in score(robot)]
    with ProcessPoolExecutor(max_workers=workers, initializer=one_blas_thread) as pool:
        return [row for rows in pool.map(score, robots) for row in rows]


def worst_column(row: dict, prefix: str) -> float:
    """The worse column of one statistic of a :func:`score_robot` row, e.g. ``heldout_p_rms``."""
    return max(float(v) for k, v in row.items() if k.startswith(prefix + "_"))


def over_robots(rows: list[dict]) -> list[dict[str, float | str]]:
    """Per method (in :data:`METHODS` order), the median and worst robot of the held-out
    pressure RMS and max and the reached shape's max, each the worse column of its robot."""
    stats = {"p RMS": "heldout_p_rms", "p max": "heldout_p_max", "reached q max": "reached_q_max"}
    out = []
    for method in METHODS:
        mine = [r for r in rows if r["method"] == method]
        if not mine:
            continue
        summary: dict[str, float | str] = {"method": method, "robots": len(mine)}
        for name, prefix in stats.items():
            values = np.array([worst_column(r, prefix) for r in mine])
            summary[f"{name} median [%]"] = float(np.median(values))
            summary[f"{name} worst [%]"] = float(values.max())
        out.append(summary)
    return out
