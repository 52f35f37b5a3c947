"""Prediction error: the paper's experiment (section 3.3) and the same test on robots the map never saw.

One name for notebook 05 and for scripts of the last release; the parts live in
:mod:`pdmap.analysis.metrics` (the metric and scoring), :mod:`pdmap.analysis.robots`
(the unseen robots, drawn robots, their babbling and targets),
:mod:`pdmap.analysis.baselines` (the predictors compared, each tuned by
:mod:`pdmap.analysis.tuning`) and :mod:`pdmap.analysis.experiments` (cases run in
parallel, aggregated, summarised over robots, made readable).
"""

from pdmap.analysis.baselines import (
    GAUSSIAN_PROCESS,
    KNN,
    METHOD_NAMES,
    MINISOM_NAME,
    POLYNOMIAL,
    RBF,
    Baseline,
    Predictor,
    minisom_baseline,
    predictor_for,
    tuned,
)
from pdmap.analysis.experiments import (
    Case,
    aggregate,
    over_robots,
    readable,
    readable_over_robots,
    run_case,
    run_cases,
    worse_coordinate,
)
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
    ROBOT_DISTRIBUTION,
    VISION_NOISE_SD,
    UnseenRobot,
    draw_robots,
    held_out_targets,
    measured,
    reached,
    simulate_babbling,
    split_held_out,
    unseen_robots,
)

__all__ = [
    "GAUSSIAN_PROCESS",
    "KNN",
    "METHOD_NAMES",
    "MINISOM_NAME",
    "PAPER_MAX_ERROR_PCT",
    "POLYNOMIAL",
    "RBF",
    "ROBOT_DISTRIBUTION",
    "VISION_NOISE_SD",
    "Baseline",
    "Case",
    "P",
    "Predictor",
    "Q",
    "Score",
    "UnseenRobot",
    "aggregate",
    "draw_robots",
    "forward_query",
    "held_out_targets",
    "inverse_query",
    "inverse_rms_pct",
    "measured",
    "minisom_baseline",
    "over_robots",
    "percent_of_range",
    "predictor_for",
    "reached",
    "readable",
    "readable_over_robots",
    "run_case",
    "run_cases",
    "score",
    "shape_error_pct",
    "simulate_babbling",
    "split_held_out",
    "summarise",
    "training_span",
    "tuned",
    "unseen_robots",
    "worse_coordinate",
]
