"""Speed of a map whose lattice is chosen from the data (``SOM.for_data``) on 3-D workspace data.

    .venv/bin/python benchmarks/bench_for_data.py [--quick]

Times ``SOM.for_data(X).fit(X)`` (choosing the lattice, training, and the read-out's
smoothing λ by cross-validation) against ``SOM(60, 60).fit(X)`` on the same 2,400 x 6
samples [p1, p2, p3, λ, κx, κy]: slow ramps through the pressure cube (0-100 kPa,
seed 0) on ``SimulatedSegment.with_fabrication_errors(1)``, its steady states with the
vision noise of the shipped replay. Also times one thin-plate smoothing solve on 3-D
lattices, in the lattice's own node order and in the order ``smooth`` uses (longest
axis first). Times are medians over repeats, on one BLAS thread: wall-clock seconds and
the process's CPU seconds (what one free core would take when the machine is shared);
ratios, of CPU seconds, are against the 60x60 map or the own-order solve.
"""

from __future__ import annotations

import argparse
import platform

import numpy as np
from threadpoolctl import threadpool_limits
from timing import timed

from pdmap import SOM, SPATIAL
from pdmap.acquisition import babbling
from pdmap.physics.robot import SimulatedSegment
from pdmap.som import smoothing


def spatial_babbling(n: int, seed: int = 0) -> np.ndarray:
    """SPATIAL rows of seeded slow ramps through the pressure cube on a simulated segment."""
    segment = SimulatedSegment.with_fabrication_errors(1)
    _, pressures = babbling.waypoint_babbling(n, n_channels=3, seed=seed)
    X = SPATIAL.vector(pressures, segment.equilibrium(pressures))
    rng = np.random.default_rng(seed + 1)
    X[:, 3] += 0.11 * rng.standard_normal(n)
    X[:, 4:] += 0.0092e-3 * rng.standard_normal((n, 2))
    return X


def solve_times(shape: tuple[int, ...], repeats: int) -> tuple[float, float]:
    """One smoothing solve (λ = 1000, 6 columns, seeded hits) on ``shape``: in the
    lattice's own node order and as :func:`pdmap.som.smoothing.smooth` orders it."""
    rng = np.random.default_rng(0)
    n = int(np.prod(shape))
    weights, hits = rng.uniform(size=(n, 6)), rng.integers(0, 3, n).astype(float)
    diagonal = hits + smoothing.DEFINITE * hits.mean()
    own = timed(lambda: smoothing._banded_solve(shape, diagonal, 1e3, weights), repeats)
    ordered = timed(lambda: smoothing.smooth(weights, hits, shape, 1e3), repeats)
    return own.median_cpu, ordered.median_cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one repeat each, for a smoke run")
    repeats = 1 if parser.parse_args().quick else 3
    X = spatial_babbling(2400)
    chosen = SOM.for_data(X)
    SOM(shape=(4, 4, 4)).fit(X[:50], epochs=1)  # compile the training kernels first
    SOM(4, 4).fit(X[:50], epochs=1)
    with threadpool_limits(limits=1):
        t_choose = timed(lambda: SOM.for_data(X), repeats)
        t_chosen = timed(lambda: SOM.for_data(X).fit(X), repeats)
        t_paper = timed(lambda: SOM(60, 60).fit(X), repeats)
        solves = [(shape, *solve_times(shape, repeats)) for shape in ((15, 15, 15), (9, 15, 25))]
    print(f"Python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}\n")
    print("| 2,400 x 6 spatial samples | lattice | wall s | CPU s | CPU / SOM(60, 60) |")
    print("|---|---|---|---|---|")
    shape = "x".join(map(str, chosen.lattice.shape))
    for name, lattice, timing in (
        ("SOM.for_data(X), choosing only", shape, t_choose),
        ("SOM.for_data(X).fit(X)", shape, t_chosen),
        ("SOM(60, 60).fit(X)", "60x60", t_paper),
    ):
        wall, cpu = timing.median, timing.median_cpu
        print(f"| {name} | {lattice} | {wall:.2f} | {cpu:.2f} | {cpu / t_paper.median_cpu:.2f} |")
    print("\n| one smoothing solve, λ = 1000 | own order CPU s | longest first CPU s | speed-up |")
    print("|---|---|---|---|")
    for solved, own, ordered in solves:
        name = "x".join(map(str, solved))
        print(f"| {name} | {own:.4f} | {ordered:.4f} | {own / ordered:.1f}x |")


if __name__ == "__main__":
    main()
