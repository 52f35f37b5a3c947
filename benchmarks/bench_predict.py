"""Speed of partial-vector prediction (``SOM.complete``) against peers run in the same process.

Workloads of the prediction issue: 10,000 inverse queries [NaN, NaN, λ, κ] on
a 60x60 map, and training plus prediction on 35,000 five-column samples
(batch mode). Peers: the paper's nearest node (``method="bmu"``), a KD-tree
lookup of the raw data and SciPy's RBFInterpolator on 2,000 of the samples
(it is cubic in the sample count). Prints a Markdown table; times are medians
of 3 runs, speed-ups are peer time / pdmap time.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from scipy.interpolate import RBFInterpolator
from scipy.spatial import cKDTree

from pdmap import SOM


def timed(call, runs=3):
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def smooth(n, dim, seed=0):
    x = np.random.default_rng(seed).uniform(0, 1, (n, 2))
    extra = [np.sin(3 * x[:, 0]) * x[:, 1], x[:, 0] * x[:, 1], x[:, 0] ** 2 + x[:, 1]][: dim - 2]
    return np.column_stack([x, *extra])


def main() -> None:
    X = smooth(734, 4)
    som = SOM(60, 60, seed=0).fit(X)
    queries = smooth(10_000, 4, seed=1)
    queries[:, :2] = np.nan
    som.complete(queries[:10], on_outside="ignore")  # warm up
    local = timed(lambda: som.complete(queries, on_outside="ignore"))
    bmu = timed(lambda: som.complete(queries, method="bmu", on_outside="ignore"))
    tree = cKDTree(X[:, 2:])
    lookup = timed(lambda: X[tree.query(queries[:, 2:])[1], :2])
    rbf_model = RBFInterpolator(X[:, 2:], X[:, :2], smoothing=1e-3)
    rbf = timed(lambda: rbf_model(queries[:, 2:]))
    big = smooth(35_000, 5)
    query5 = big[:10_000].copy()
    query5[:, :2] = np.nan
    train_predict = timed(
        lambda: (
            SOM(60, 60, seed=0)
            .fit(big, mode="batch", epochs=10)
            .complete(query5, on_outside="ignore")
        ),
        runs=1,
    )
    rbf_fit = timed(
        lambda: RBFInterpolator(big[:2000, 2:], big[:2000, :2], smoothing=1e-3)(query5[:, 2:]),
        runs=1,
    )
    rows = [
        ("10,000 inverse queries, 60x60 map", local, 'nearest node (`method="bmu"`)', bmu),
        ("10,000 inverse queries, 60x60 map", local, "KD-tree lookup of the 734 samples", lookup),
        ("10,000 inverse queries, 60x60 map", local, "RBFInterpolator on the 734 samples", rbf),
        (
            "fit (batch, 10 epochs) + 10,000 queries, 35,000 x 5",
            train_predict,
            "RBFInterpolator fit + query on 2,000 of them",
            rbf_fit,
        ),
    ]
    print("| workload | pdmap s | peer | peer s | peer / pdmap |")
    print("|---|---|---|---|---|")
    for workload, ours, peer, theirs in rows:
        print(f"| {workload} | {ours:.3f} | {peer} | {theirs:.3f} | {theirs / ours:.2f} |")


if __name__ == "__main__":
    main()
