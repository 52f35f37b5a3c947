"""Speed of prediction: pdmap's map against every baseline of notebook 05, in one process.

Each method is trained on the shipped babbling (734 samples, 60x60 maps) and
then answers 10,000 inverse queries [NaN, NaN, λ, κ] drawn inside the
workspace. "fit" includes what each method does to choose its settings (the
map's smoothing λ; the baselines' cross-validation over contiguous blocks),
the first query of a pattern included, since the baselines tune lazily per
pattern. Prints a Markdown table; query times are medians of 3 runs, ratios
are method time / pdmap default time.
"""

from __future__ import annotations

import numpy as np
from timing import timed

from pdmap import PLANAR
from pdmap._repo import paths
from pdmap.acquisition.session import load_dataset
from pdmap.analysis import evaluation


def main() -> None:
    X = load_dataset(paths.PROCESSED / "babbling_planar.csv").X
    rng = np.random.default_rng(1)
    shapes = X[rng.integers(len(X), size=10_000)][:, evaluation.Q]
    shapes += 0.01 * np.ptp(X[:, evaluation.Q], axis=0) * rng.standard_normal(shapes.shape)
    queries = evaluation.inverse_query(shapes)
    rows = []
    for method in evaluation.METHOD_NAMES:
        predictor = evaluation.predictor_for(method)

        def fit(p=predictor):
            complete = p(X, 0)
            complete(queries[:1])  # the baselines choose their settings for the pattern here
            return complete

        predictor(X[::4], 0)(queries[:1])  # load what the method compiles, on other data
        fitted = timed(fit, 1)  # nothing recalled from an earlier method's fit of the same map
        query = timed(lambda c=fitted.result: c(queries))
        rows.append((method, fitted.median, query.median))
    _, default_fit, default_query = rows[0]
    print(f"{len(X)} training samples ({', '.join(PLANAR.names)}), 10,000 inverse queries\n")
    print("| method | fit s | fit / default | 10,000 queries s | queries / default |")
    print("|---|---|---|---|---|")
    for method, fit, query in rows:
        print(
            f"| {method} | {fit:.2f} | {fit / default_fit:.2f} | {query:.3f} "
            f"| {query / default_query:.2f} |"
        )


if __name__ == "__main__":
    main()
