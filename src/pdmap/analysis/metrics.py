"""The prediction metric of the paper (section 3.3), and scoring a predictor with it.

For each coordinate c::

    e_c = 100 · |x̂_c - x_c| / (max_k x^k_c - min_k x^k_c)   [% of range]

with the range taken over the training data x^k, reported as its maximum
over the targets (the paper's figure) and its RMS. Held-out targets are scored
against the pressures that hold them and by the deformation the segment
settles to under the predicted pressures (``reached``: the error that matters
for control).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from pdmap.acquisition.schema import PLANAR
from pdmap.analysis.robots import P, Q, reached

if TYPE_CHECKING:
    from pdmap.analysis.baselines import Predictor
from pdmap.physics.robot import SimulatedSegment
from pdmap.som import SOM

#: The paper's result (section 3.3): maximum coordinate error of the 60x60 map, % of range.


PAPER_MAX_ERROR_PCT = {"p1": 17.3, "p23": 15.1, "lambda": 3.57, "kappa": 5.38}


def percent_of_range(predicted: NDArray, true: NDArray, span: NDArray) -> NDArray[np.float64]:
    """abs(predicted - true) as a percentage of each column's ``span``, ``(n, c)``."""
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
    hyperparameters: str = ""  # what the method chose for the inverse query, if it says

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
    predicted pressures. A predictor whose ``complete`` has ``hyperparameters(known)``
    (the tuned baselines, pdmap's map) reports what it chose for the inverse query.
    """
    complete = predictor(X, seed)
    span = training_span(X)
    train_p = complete(inverse_query(X[:, Q]))[:, P]
    held_p = complete(inverse_query(states))[:, P]
    held_q = complete(forward_query(pressures))[:, Q]
    reach = None
    if segment is not None:
        reach = summarise(percent_of_range(reached(segment, held_p, states), states, span[Q]))
    return Score(
        summarise(percent_of_range(train_p, X[:, P], span[P])),
        summarise(percent_of_range(held_p, pressures, span[P])),
        summarise(percent_of_range(held_q, states, span[Q])),
        reach,
        _chosen(complete, X.shape[1]),
    )


def _chosen(complete: object, width: int) -> str:
    """What ``complete`` chose for the inverse query (shape known, pressures not), if it says."""
    if not hasattr(complete, "hyperparameters"):
        return ""
    known = np.zeros(width, dtype=bool)
    known[Q] = True
    return complete.hyperparameters(known)


def inverse_rms_pct(som: SOM, pressures: NDArray, states: NDArray, span: NDArray) -> float:
    """A map's held-out pressure error: RMS over the targets of ``complete`` (default
    predictor) for [NaN, NaN, λ, κ], in % of ``span`` (the training ranges, (4,) or (2,)),
    averaged over p1 and p23."""
    predicted = som.complete(inverse_query(states), on_outside="ignore")[:, P]
    return float(
        summarise(percent_of_range(predicted, pressures, np.asarray(span)[P]))["rms"].mean()
    )


def shape_error_pct(reached: NDArray, target: NDArray, span: NDArray) -> float:
    """The worse coordinate of abs(reached − target) for shapes (λ, κ), in % of their ranges."""
    return float(
        np.max(100.0 * np.abs(np.asarray(reached) - np.asarray(target)) / np.asarray(span))
    )
