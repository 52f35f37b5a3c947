"""Changed robots, the dynamic SOM rule by hand, recalibration, and the drift alarm."""

import numpy as np
import pytest

from pdmap import SOM
from pdmap.analysis import evaluation, recalibration
from pdmap.physics.robot import SegmentParameters, SimulatedSegment


def test_a_changed_segment_changes_exactly_what_it_says():
    base = SimulatedSegment.with_fabrication_errors(2, SegmentParameters(tip_mass_g=5.0))
    blocked = recalibration.changed_segment(base, chamber1_area_factor=0.85)
    np.testing.assert_allclose(
        blocked.fabrication.areas_mm2, base.fabrication.areas_mm2 * [0.85, 1, 1]
    )
    stiffer = recalibration.changed_segment(base, stiffness_factor=1.2)
    assert stiffer.params.youngs_modulus_kpa == pytest.approx(1.2 * base.params.youngs_modulus_kpa)
    assert recalibration.changed_segment(base, tip_mass_g=30.0).params.tip_mass_g == 30.0
    assert recalibration.changed_segment(base).params == base.params
    # physics: less area on chamber 1 bends less under p1 alone
    assert blocked.planar_equilibrium(80, 0)[1] < base.planar_equilibrium(80, 0)[1]


def test_two_dynamic_som_updates_by_hand():
    """A 1x2 map at w = (0, 1) (scaled units), the sample x = 0.5 presented twice, ε = 0.5,
    η = 1, no cap; lattice positions 0 and 1 on the unit side.

    1st: winner node 0 (a tie: lowest index), ‖x − w‖ = 0.5 for both, h₁ = exp(−1/0.5²) = e⁻⁴:
         w₀ = 0 + 0.5·0.5·1·0.5 = 0.125,  w₁ = 1 − 0.5·0.5·e⁻⁴·0.5 = 1 − 0.125 e⁻⁴.
    2nd: winner node 0 at distance 0.375, h₁ = exp(−1/0.375²):
         w₀ = 0.125 + 0.5·0.375·0.375 = 0.1953125,
         w₁ ← w₁ − 0.5 (w₁ − 0.5)² h₁.
    """
    som = SOM(1, 2, seed=0)
    som.weights_ = np.array([[[0.0], [1.0]]])
    som.offset_, som.scale_ = np.zeros(1), np.ones(1)
    som.support_ = np.zeros((0, 1))
    recalibration.dynamic_som_update(
        som, [[0.5], [0.5]], epochs=1, learning_rate=0.5, elasticity=1.0, max_reach=10.0
    )
    w1 = 1.0 - 0.125 * np.exp(-4.0)
    w1 -= 0.5 * (w1 - 0.5) ** 2 * np.exp(-1.0 / 0.375**2)
    np.testing.assert_allclose(som.weights_.ravel(), [0.1953125, w1], rtol=1e-12)


def test_the_reach_cap_keeps_a_far_sample_from_collapsing_the_map():
    X = np.random.default_rng(0).uniform(0, 1, (200, 2))
    som = SOM(10, 10, seed=0).fit(X, epochs=10)
    spread = np.ptp(som.weights_.reshape(-1, 2), axis=0).min()
    far = np.array([[3.0, 3.0]])  # far outside the data, in physical = scaled units here
    capped = recalibration.recalibrate(
        som, np.repeat(far, 2, 0), "dynamic", learning_rate=0.5, elasticity=8.0, epochs=1
    )
    free = recalibration.recalibrate(
        som,
        np.repeat(far, 2, 0),
        "dynamic",
        learning_rate=0.5,
        elasticity=8.0,
        max_reach=100.0,
        epochs=1,
    )
    assert np.ptp(capped.weights_.reshape(-1, 2), axis=0).min() > 0.5 * spread
    assert (
        np.ptp(free.weights_.reshape(-1, 2), axis=0).min() < 0.1 * spread
    )  # collapsed onto the sample
    np.testing.assert_array_equal(
        som.weights_, SOM(10, 10, seed=0).fit(X, epochs=10).weights_
    )  # original untouched


@pytest.fixture(scope="module")
def robots():
    base = evaluation.UnseenRobot("base", SimulatedSegment.with_fabrication_errors(1))
    clean = evaluation.simulate_babbling(base, 300)
    changed = evaluation.UnseenRobot(
        "stiffer", recalibration.changed_segment(base.segment, stiffness_factor=1.2)
    )
    return base, clean, changed


def test_recalibration_repairs_a_changed_robot(robots):
    base, clean, changed = robots
    X_old = evaluation.measured(base, clean, 0)
    old = SOM(20, 20, seed=0).fit(X_old)
    X_new = evaluation.measured(changed, evaluation.simulate_babbling(changed, 300), 1)
    pressures, states = evaluation.held_out_targets(changed.segment, 60, 100.0, seed=2)
    span = evaluation.training_span(X_old)
    before = evaluation.inverse_rms_pct(old, pressures, states, span)
    for method, options in (
        ("dynamic", {"learning_rate": 0.3, "elasticity": 4.0}),
        ("scratch", {}),
    ):
        after = evaluation.inverse_rms_pct(
            recalibration.recalibrate(old, X_new[::3], method, **options), pressures, states, span
        )
        assert after < 0.6 * before, (method, before, after)
    with pytest.raises(ValueError, match="available"):
        recalibration.recalibrate(old, X_new, "magic")


def test_the_drift_alarm_stays_quiet_on_the_same_robot_and_fires_on_a_changed_one(robots):
    base, clean, changed = robots
    som = SOM(20, 20, seed=0).fit(evaluation.measured(base, clean, 0))
    detector = recalibration.DriftDetector(som, window=15, margin=1.5)
    threshold = detector.calibrate(evaluation.measured(base, clean, 1))
    assert threshold > 0
    assert not detector.update(evaluation.measured(base, clean, 2)).any()
    detector.reset()
    alarms = detector.update(
        evaluation.measured(changed, evaluation.simulate_babbling(changed, 300), 3)
    )
    assert alarms.any()
    assert alarms[: detector.window - 1].sum() == 0  # a full window first
    with pytest.raises(RuntimeError, match="calibrate"):
        recalibration.DriftDetector(som).update(clean[:3])


def test_scratch_recalibration_keeps_every_setting_and_refuses_misspelt_options():
    from pdmap.analysis.recalibration import recalibrate

    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (80, 2))
    som = SOM(4, 5, seed=0, sigma=2.0, gamma=0.2, eta=50.0, init="random").fit(X, epochs=2)
    fresh = recalibrate(som, X + 0.1, "scratch", seed=3, epochs=2)
    expected = {**som.get_params(), "seed": 3}
    assert fresh.get_params() == expected
    with pytest.raises(ValueError, match="takes no option 'sigmaa'; it takes"):
        recalibrate(som, X, "restart", sigmaa=3.0)


def test_the_drift_detector_refuses_a_threshold_of_a_map_since_retrained():
    from pdmap.analysis.recalibration import DriftDetector

    rng = np.random.default_rng(1)
    X = rng.uniform(0, 1, (100, 2))
    som = SOM(4, 4, seed=0).fit(X, epochs=2)
    detector = DriftDetector(som, window=10)
    detector.calibrate(rng.uniform(0, 1, (40, 2)))
    assert not detector.update(X[:5]).any()
    som.fit(X * 2, epochs=2)
    with pytest.raises(RuntimeError, match="retrained since the detector was calibrated"):
        detector.update(X[:5])
