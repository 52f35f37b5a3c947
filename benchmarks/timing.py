"""Timing for the benchmarks: every repeat computes, none is recalled.

pdmap keeps the last few results of its pure computations in the process
(:mod:`pdmap.kept`: a trained map, a chosen smoothing, a tuned baseline's folds), so a
repeated call with the same inputs would time a lookup. :func:`timed` empties those stores
before each call. What pdmap builds once per process whatever the data (a lattice's
smoothing matrix, numba's compiled code) is kept: the first repeat pays for it, as the
first call in any session does, and the median of several repeats leaves it out.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

from pdmap.kept import forget_all


@dataclass(frozen=True)
class Timing:
    """Wall-clock and CPU seconds of each call, and what the last call returned."""

    wall_s: tuple[float, ...]
    cpu_s: tuple[float, ...]
    result: object

    @property
    def median(self) -> float:
        return statistics.median(self.wall_s)

    @property
    def best(self) -> float:
        return min(self.wall_s)

    @property
    def median_cpu(self) -> float:
        return statistics.median(self.cpu_s)


def timed(fn: Callable[[], object], repeats: int = 3) -> Timing:
    """``fn()`` called ``repeats`` times, each after :func:`pdmap.kept.forget_all`."""
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}")
    wall, cpu, result = [], [], None
    for _ in range(repeats):
        forget_all()
        start, start_cpu = time.perf_counter(), time.process_time()
        result = fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return Timing(tuple(wall), tuple(cpu), result)
