"""Analysis: clusters of Figure 2, prediction experiments and baselines, recalibration and drift."""
