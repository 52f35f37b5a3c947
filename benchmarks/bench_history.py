"""Speed of maps with memory: history columns, and a map trained on a long history-augmented record.

    .venv/bin/python benchmarks/bench_history.py

Measures, in one process:

* ``pdmap.with_history`` on 1,000,000 rows x 3 columns x 3 lags, in 10 runs (the run
  bookkeeping included), against its floor: the same columns by plain slicing of one
  run (``np.concatenate`` of the first row and the shifted array, no runs);
* ``pdmap.with_history_s`` on the same rows with lags in seconds (interpolated on the clock);
* a map with memory the size of a lab's record (35,000 samples at 12 Hz of three
  pressures and a 2-D tip position, three lagged copies of the pressures: 14 columns):
  ``SOM(60, 60).fit`` and 10,000 forward queries, against k nearest neighbours
  (scikit-learn, k = 5) on the same rows, fitted and queried the same way.

Times are the best of three; ratios are pdmap / peer.
"""

from __future__ import annotations

import numpy as np
from timing import timed

import pdmap
from pdmap.acquisition import babbling


def best_of(fn, repeats: int = 3) -> float:
    return timed(fn, repeats).best


def plain_shift(X: np.ndarray, lags: list[int], columns: list[int]) -> np.ndarray:
    """The floor: history of one run by slicing, nothing checked."""
    shifted = [
        np.concatenate([np.repeat(X[:1, columns], lag, 0), X[:-lag, columns]]) for lag in lags
    ]
    return np.hstack([X, *shifted])


def lab_record(n: int, seed: int = 0) -> np.ndarray:
    """Three pressures ramping between waypoints at 12 Hz and a tip position that lags them."""
    _, p = babbling.waypoint_babbling(n, 12.0, 100.0, n_channels=3, seed=seed)
    lagged = pdmap.with_history(p, [6], [0, 1, 2])[:, 3:]  # the tip follows 0.5 s late
    tip = np.column_stack([lagged @ [0.5, -0.25, -0.25], lagged @ [0.0, 0.43, -0.43]])
    return np.hstack([p, tip])


def main() -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(1_000_000, 4))
    series = np.repeat(np.arange(10), 100_000)
    time_s = np.tile(np.arange(100_000) / 12.0, 10)
    lags, columns = [1, 4, 12], [0, 1, 2]
    ours = best_of(lambda: pdmap.with_history(X, lags, columns, series))
    floor = best_of(lambda: plain_shift(X, lags, columns))
    clock = best_of(lambda: pdmap.with_history_s(X, time_s, [1 / 12, 4 / 12, 1.0], columns, series))
    print("| history columns, 1,000,000 rows x 3 columns x 3 lags | s | / plain slicing |")
    print("|---|---|---|")
    print(f"| pdmap.with_history (10 runs) | {ours:.3f} | {ours / floor:.2f} |")
    print(
        f"| pdmap.with_history_s (lags in seconds, 10 runs) | {clock:.3f} | {clock / floor:.2f} |"
    )
    print(f"| plain slicing of one run (the floor) | {floor:.3f} | 1.00 |")

    record = lab_record(35_000)
    rows = pdmap.with_history(record, [4, 8, 12], [0, 1, 2])  # 5 + 9 = 14 columns
    train, queries = rows, rows[-10_000:].copy()
    queries[:, 3:5] = np.nan  # forward: the tip from the pressures and their history

    def pdmap_map() -> None:
        som = pdmap.SOM(60, 60, seed=0).fit(train)
        som.complete(queries, on_outside="ignore")

    def knn() -> None:
        from sklearn.neighbors import KNeighborsRegressor

        known = [0, 1, 2, *range(5, 14)]
        model = KNeighborsRegressor(5).fit(train[:, known], train[:, 3:5])
        model.predict(queries[:, known])

    pdmap_map()  # the first call loads the compiled training loop
    ours, peer = best_of(pdmap_map), best_of(knn)
    print()
    print(
        "| map with memory, 35,000 x 14 training rows, 10,000 forward queries | fit + queries s | / kNN |"
    )
    print("|---|---|---|")
    print(f"| pdmap SOM(60, 60) fit + complete | {ours:.2f} | {ours / peer:.2f} |")
    print(f"| k nearest neighbours (k = 5) fit + predict | {peer:.2f} | 1.00 |")


if __name__ == "__main__":
    main()
