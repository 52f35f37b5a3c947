"""Fair baselines: contiguous folds, tuning that picks the known-best setting, robots drawn at random."""

from dataclasses import replace

import numpy as np
import pytest

from pdmap.acquisition.folds import contiguous_folds
from pdmap.analysis import evaluation
from pdmap.analysis.tuning import cross_validate


def ramp_samples(n=240, noise=0.0, seed=0):
    """Two columns in time order along a slow back-and-forth ramp: y = x³ - x (+ noise), x."""
    x = np.abs(((np.arange(n) / (n / 4)) % 2) - 1)  # 0 → 1 → 0 → 1 → 0
    y = x**3 - x + noise * np.random.default_rng(seed).standard_normal(n)
    return np.column_stack([y, x])


def test_contiguous_folds_cover_every_sample_once_in_blocks():
    folds = contiguous_folds(10, 3)
    assert [np.flatnonzero(f).tolist() for f in folds] == [[0, 1, 2], [3, 4, 5, 6], [7, 8, 9]]
    assert np.array_equal(np.sum(folds, axis=0), np.ones(10))


@pytest.mark.parametrize(
    ("n_samples", "n_folds", "error"),
    [(10, 1, ValueError), (5, 3, ValueError), (10, 2.0, TypeError), (0, 2, ValueError)],
)
def test_contiguous_folds_refuse_what_cannot_be_split(n_samples, n_folds, error):
    with pytest.raises(error):
        contiguous_folds(n_samples, n_folds)


def test_cross_validation_picks_the_setting_made_best():
    """A model that adds a constant to the truth: the constant 0 must win, whatever the grid order."""
    data = ramp_samples()

    def fit(train, seed, shift):  # noqa: ARG001
        def complete(rows):
            out = rows.copy()
            out[:, 0] = rows[:, 1] ** 3 - rows[:, 1] + shift
            return out

        return complete

    grid = [{"shift": 0.3}, {"shift": 0.0}, {"shift": -0.1}]
    tuned = cross_validate(fit, data, np.array([False, True]), grid, n_folds=4)
    assert tuned.params == {"shift": 0.0}
    assert tuned.cv_rms_pct == pytest.approx(0.0, abs=1e-9)
    # RMS of a constant error c is 100 |c| (scaled units): each setting's error by hand
    assert tuned.errors_pct == pytest.approx((30.0, 0.0, 10.0))


def test_tuned_polynomial_picks_the_degree_of_the_truth():
    """Noise-free cubic data: degree 1 and 2 miss, degree 3 is exact; the grid lists 3 first
    among the exact ones, so a tie cannot hide a wrong choice."""
    X = ramp_samples()
    complete = evaluation.tuned(
        replace(
            evaluation.POLYNOMIAL, grid=tuple({"degree": d, "ridge": 1e-10} for d in (1, 2, 3, 4))
        )
    )(X, 0)
    query = np.column_stack([np.full(5, np.nan), np.linspace(0.1, 0.9, 5)])
    filled = complete(query)
    assert np.allclose(filled[:, 0], query[:, 1] ** 3 - query[:, 1], atol=1e-6)
    assert complete.hyperparameters(np.array([False, True])) == "degree 3, ridge 1e-10"


def test_tuned_rbf_smooths_noise_and_interpolates_clean_data():
    """Where the data are noisy, cross-validation chooses more smoothing than where they are
    not; and on the noisy data its choice predicts the truth better than the least smoothing."""
    grid = tuple({"kernel": "thin_plate_spline", "smoothing": s} for s in (1e-4, 1e-2, 1.0, 100.0))
    baseline = replace(evaluation.RBF, grid=grid)
    known = np.array([False, True])
    clean, noisy = ramp_samples(), ramp_samples(noise=0.05)
    chosen = {}
    for name, X in (("clean", clean), ("noisy", noisy)):
        complete = evaluation.tuned(baseline)(X, 0)
        complete(np.column_stack([[np.nan], [0.5]]))
        chosen[name] = complete.tuning[tuple(known)].params["smoothing"]
    assert chosen["clean"] < chosen["noisy"]
    x = np.linspace(0.05, 0.95, 50)
    query = np.column_stack([np.full_like(x, np.nan), x])
    truth = x**3 - x
    tuned_error = np.abs(evaluation.tuned(baseline)(noisy, 0)(query)[:, 0] - truth).mean()
    least = replace(baseline, grid=grid[:1])
    least_error = np.abs(evaluation.tuned(least)(noisy, 0)(query)[:, 0] - truth).mean()
    assert tuned_error < 0.7 * least_error


def test_tuned_knn_averages_more_neighbours_on_noisy_data():
    known = (False, True)
    picks = []
    for noise in (0.0, 0.1):
        complete = evaluation.tuned(evaluation.KNN)(ramp_samples(noise=noise), 0)
        complete(np.column_stack([[np.nan], [0.5]]))
        picks.append(complete.tuning[known].params["k"])
    assert picks[0] < picks[1]


def test_drawn_robots_are_seeded_and_inside_their_distribution():
    first = evaluation.draw_robots(3, seed=7)
    again = evaluation.draw_robots(5, seed=7)[:3]  # robot k does not depend on how many are drawn
    other = evaluation.draw_robots(3, seed=8)
    for a, b in zip(first, again, strict=True):
        assert a.segment.params == b.segment.params
        assert a.dynamics == b.dynamics
        assert np.array_equal(a.segment.fabrication.areas_mm2, b.segment.fabrication.areas_mm2)
    assert first[0].segment.params != other[0].segment.params
    bounds = evaluation.ROBOT_DISTRIBUTION
    for robot in evaluation.draw_robots(40, seed=3):
        p, d = robot.segment.params, robot.dynamics
        low, high = bounds["youngs_modulus_kpa_log"]
        assert low <= p.youngs_modulus_kpa <= high
        assert bounds["stretch_limit"][0] <= p.stretch_limit <= bounds["stretch_limit"][1]
        assert 0.0 <= d.hysteresis_half_width_kpa <= bounds["hysteresis_half_width_kpa"][1]
        assert p.chamber_radius_mm + p.chamber_offset_mm < p.outer_radius_mm
        assert p.mount in ("hanging", "horizontal")


@pytest.mark.parametrize(
    ("n_robots", "seed", "error"), [(0, 1, ValueError), (2, -1, ValueError), (2.0, 1, TypeError)]
)
def test_draw_robots_refuses_bad_counts_and_seeds(n_robots, seed, error):
    with pytest.raises(error):
        evaluation.draw_robots(n_robots, seed)


def test_over_robots_gives_median_worst_and_wins_by_hand():
    def row(robot, method, rms, top, reach):
        out = {"robot": robot, "method": method}
        for c, v in (("p1", rms), ("p23", rms / 2)):
            out[f"heldout_p_rms_{c}"] = v
        for c, v in (("p1", top / 2), ("p23", top)):
            out[f"heldout_p_max_{c}"] = v
        for c, v in (("lambda", reach), ("kappa", 0.0)):
            out[f"reached_q_max_{c}"] = v
        return out

    results = [
        row("r1", "a", 1.0, 4.0, 2.0),
        row("r1", "b", 2.0, 3.0, 1.0),
        row("r2", "a", 3.0, 6.0, 5.0),
        row("r2", "b", 1.0, 9.0, 4.0),
        row("r3", "a", 2.0, 5.0, 3.0),
        row("r3", "b", 2.01, 5.0, 3.0),
    ]
    a, b = evaluation.over_robots(results, ("a", "b"))
    assert (a["heldout_p_rms_median"], a["heldout_p_rms_worst"]) == (2.0, 3.0)
    assert (b["heldout_p_max_median"], b["heldout_p_max_worst"]) == (5.0, 9.0)
    assert a["reached_q_max_median"] == 3.0
    assert (a["best_rms_on"], b["best_rms_on"]) == (2, 2)  # r3: b is within 2 % of a


def test_the_default_against_the_tuned_baselines_on_a_drawn_robot():
    """A robot drawn from a seed no default was chosen on (5), at small size (400 babbling
    samples, 30x30 maps, 100 held-out targets). The smoothed read-out beats the paper's
    nearest node and pdmap's previous default by a margin; it does not beat a tuned
    regression, and the README says so: here it must stay within 20 % of the best one's
    held-out pressure RMS (measured: 2.55 % against 2.24 % for the tuned polynomial)."""
    robot = evaluation.draw_robots(1, seed=5)[0]
    X = evaluation.measured(robot, evaluation.simulate_babbling(robot, 400), seed=0)
    pressures, states = evaluation.held_out_targets(robot.segment, 100, 100.0, seed=1)

    def rms(method):
        predictor = evaluation.predictor_for(method, lattice=30)
        return evaluation.score(predictor, X, pressures, states).heldout_pressure["rms"].max()

    default, paper, unsmoothed = (rms(m) for m in evaluation.METHOD_NAMES[:3])
    best_baseline = min(
        rms(b.name) for b in (evaluation.RBF, evaluation.POLYNOMIAL, evaluation.KNN)
    )
    assert default < 0.9 * unsmoothed
    assert default < 0.7 * paper
    assert default <= 1.2 * best_baseline


def test_a_tuned_baseline_refuses_training_rows_it_cannot_use():
    rows = np.random.default_rng(0).random((50, 4))
    rows[7, 2] = np.nan
    with pytest.raises(ValueError, match="training row 7 is not finite"):
        evaluation.tuned(evaluation.POLYNOMIAL)(rows, 0)
    with pytest.raises(ValueError, match=r"must be \(n >= 2, d\)"):
        evaluation.tuned(evaluation.KNN)(rows[:1], 0)
