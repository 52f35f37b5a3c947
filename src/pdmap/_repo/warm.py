"""Compile pdmap's numba kernels once, before processes that use them start side by side.

numba compiles a kernel the first time it is called and keeps the machine code in the
package's ``__pycache__`` (``cache=True``); every later process loads it in milliseconds.
But processes started together before that compile it each on their own: in a fresh
checkout, the notebook kernels of ``make reproduce``, and the test workers with the
kernels and pool processes they start, compiled the map's and the simulator's kernels
(about 10 s of a core each) several times over in their first minute. Small runs of the
paths that call them, one process per group at the same time, compile each
kernel once; where the cache is already there they take a second or two. The processes
are spawned: a script that calls :func:`warm` needs the ``if __name__ == "__main__":``
guard, as for any spawned pool.

``python -m pdmap._repo.warm``; the notebook runner and ``tests/conftest.py`` call
:func:`warm_quietly` first.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from pdmap import checks
from pdmap._repo import arithmetic


def _maps() -> None:
    """The planar map with its memory and smoothing, both read-outs, the nearest-node
    search's tiles, batch training, a 3-D lattice, the Prandtl-Ishlinskii plays."""
    import numpy as np

    from pdmap import PLANAR, SOM, prandtl_ishlinskii
    from pdmap._repo import paths
    from pdmap.acquisition.session import load_dataset
    from pdmap.som import kernels

    X = load_dataset(paths.PROCESSED / "babbling_planar.csv").X[:200]
    som = SOM(8, 8, seed=0).fit(X, feature_names=list(PLANAR.names), epochs=2)
    query = np.column_stack([np.full((5, 2), np.nan), X[:5, 2:]])
    for method in ("local", "bmu"):
        som.complete(query, method=method, on_outside="ignore")
    # queries far from a small codebook, which the nearest-node grid leaves to its tiles
    kernels.nearest_nodes(1e-3 * som.weights_.reshape(-1, X.shape[1]), X[:5])
    SOM(8, 8, seed=0, memory=None).fit(X, mode="batch", epochs=2)
    SOM(shape=(4, 4, 3), seed=0, memory=None, smoothing=None).fit(X, epochs=1).complete(query)
    SOM(shape=(4, 4, 3), seed=0, memory=None).fit(X, epochs=1).complete(query)
    pressures = np.ascontiguousarray(X[:, :2])
    for x in (pressures[:, 0], X[:, 0]):  # a column of its own, and one of a wider table
        prandtl_ishlinskii.play(x, prandtl_ishlinskii.THRESHOLDS_KPA)


def _simulator() -> None:
    """The segment's steady states (one and many), the rig's dynamics, the planar and the
    3-D renderers with camera noise, and both vision paths."""
    import numpy as np

    from pdmap.acquisition import babbling, session
    from pdmap.analysis import spatial
    from pdmap.hardware import render
    from pdmap.hardware.rig import SimulatedRig
    from pdmap.physics.dynamics import Dynamics
    from pdmap.physics.robot import SimulatedSegment

    segment = SimulatedSegment.with_fabrication_errors(1)
    times, commands = babbling.planar_babbling(6, 2.0, 100.0)
    with tempfile.TemporaryDirectory() as folder:
        session.record(
            lambda camera: SimulatedRig(segment, record_to=camera),
            Path(folder) / "warm",
            times,
            commands,
            {"name": "planar_babbling", "n_samples": 6},
            seed=1,
        )
    spatial_times = np.arange(4) / 4.0
    spatial_commands = np.array([[0.0, 0.0, 0.0], [40.0, 0.0, 0.0], [0.0, 40.0, 20.0], [10, 10, 60]])
    _, _, states = spatial.record(segment, spatial_times, spatial_commands, Dynamics())
    spatial.measure_states(states[:2], noise=render.CameraNoise(seed=0))
    q = segment.equilibrium(np.array([[30.0, 0.0, 0.0], [0.0, 50.0, 50.0]]))
    segment.input_matrix(q)  # the controllers' Jacobians
    segment.gradient(q, np.zeros((2, 3)))


GROUPS: dict[str, Callable[[], None]] = {"maps": _maps, "simulator": _simulator}


def _run(name: str) -> float:
    start = time.perf_counter()
    GROUPS[name]()
    return time.perf_counter() - start


def warm(workers: int | None = None) -> dict[str, float]:
    """Run :data:`GROUPS` on ``workers`` processes (at least 1; default one per group), fresh
    interpreters in the pinned arithmetic (:mod:`pdmap._repo.arithmetic`: numba keeps one
    machine code per CPU it compiles for, and the kernels that load it are pinned); the
    seconds each took."""
    if workers is not None:
        checks.integer("workers", workers, 1)
    context = multiprocessing.get_context("spawn")
    with arithmetic.pinned(), ProcessPoolExecutor(workers or len(GROUPS), context) as pool:
        return dict(zip(GROUPS, pool.map(_run, GROUPS), strict=True))


def warm_quietly(workers: int | None = None) -> None:
    """:func:`warm`, where a failure costs only the time it would have saved: each process
    then compiles what it calls, as without it (and reports any real error itself)."""
    if workers is not None:  # a wrong argument is the caller's error, said at once
        checks.integer("workers", workers, 1)
    with contextlib.suppress(Exception):  # an optimisation: nothing depends on it
        warm(workers)


def main() -> None:
    took = warm()
    print("numba kernels ready: " + ", ".join(f"{k} {v:.1f} s" for k, v in took.items()), file=sys.stderr)


if __name__ == "__main__":
    main()
