"""Prediction error: the paper's experiment (section 3.3) and the same test on robots the map never saw.

One name for notebook 05 and for scripts of the last release; the parts live in
:mod:`pdmap.analysis.metrics` (the metric and scoring), :mod:`pdmap.analysis.robots`
(the unseen robots, their babbling and targets), :mod:`pdmap.analysis.baselines` (the
predictors compared) and :mod:`pdmap.analysis.experiments` (cases run in parallel,
aggregated, made readable).
"""

from pdmap.analysis.baselines import (
    METHOD_NAMES,
    Predictor,
    lookup_table,
    minisom_nearest_node,
    predictor_for,
    rbf_interpolation,
)
from pdmap.analysis.experiments import Case, aggregate, readable, run_case, run_cases
from pdmap.analysis.metrics import (
    PAPER_MAX_ERROR_PCT,
    P,
    Q,
    Score,
    forward_query,
    inverse_query,
    inverse_rms_pct,
    percent_of_range,
    score,
    shape_error_pct,
    summarise,
    training_span,
)
from pdmap.analysis.robots import (
    VISION_NOISE_SD,
    UnseenRobot,
    held_out_targets,
    measured,
    reached,
    simulate_babbling,
    split_held_out,
    unseen_robots,
)

__all__ = [
    "METHOD_NAMES",
    "PAPER_MAX_ERROR_PCT",
    "VISION_NOISE_SD",
    "Case",
    "P",
    "Predictor",
    "Q",
    "Score",
    "UnseenRobot",
    "aggregate",
    "forward_query",
    "held_out_targets",
    "inverse_query",
    "inverse_rms_pct",
    "lookup_table",
    "measured",
    "minisom_nearest_node",
    "percent_of_range",
    "predictor_for",
    "rbf_interpolation",
    "reached",
    "readable",
    "run_case",
    "run_cases",
    "score",
    "shape_error_pct",
    "simulate_babbling",
    "split_held_out",
    "summarise",
    "training_span",
    "unseen_robots",
]
