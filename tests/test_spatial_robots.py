"""3-D prediction on drawn robots (pdmap.analysis.spatial_robots)."""

from __future__ import annotations

import numpy as np
import pytest

from pdmap.acquisition.schema import SPATIAL
from pdmap.analysis import spatial_robots
from pdmap.analysis.robots import VISION_NOISE_SD, draw_robots


@pytest.fixture(scope="module")
def robot():
    return draw_robots(1, seed=5)[0]


def test_the_babbling_is_the_robot_s_own_and_its_noise_has_the_vision_s_size(robot) -> None:
    clean = spatial_robots.simulate_babbling(robot, n_samples=500, rate_kpa_per_s=40.0)
    assert clean.shape == (500, len(SPATIAL))
    # the valves' pressures lie in the cube; the robot bends in every direction
    assert clean[:, :3].min() >= 0
    assert clean[:, :3].max() <= 100.0 + 1e-9
    psi = np.degrees(np.arctan2(clean[:, 5], clean[:, 4]))
    bent = np.hypot(clean[:, 4], clean[:, 5]) > 1e-3
    assert np.ptp(psi[bent]) > 300
    noisy = spatial_robots.measured(robot, clean, seed=0)
    np.testing.assert_array_equal(noisy[:, :3], clean[:, :3])
    sd = (noisy - clean)[:, 3:].std(axis=0)
    expected = robot.noise_scale * np.array(
        [VISION_NOISE_SD["lambda_mm"], *[VISION_NOISE_SD["kappa_per_mm"]] * 2]
    )
    np.testing.assert_allclose(sd, expected, rtol=0.15)
    with pytest.raises(ValueError, match="expected spatial rows"):
        spatial_robots.measured(robot, clean[:, :4], seed=0)


def test_each_method_is_scored_and_summarised_per_robot(robot) -> None:
    rows = spatial_robots.score_robots(
        [robot], n_samples=500, rate_kpa_per_s=40.0, n_targets=40, workers=1
    )
    assert [r["method"] for r in rows] == list(spatial_robots.METHODS)
    for row in rows:  # errors in % of range: finite, positive, and the map within reason
        assert 0 < spatial_robots.worst_column(row, "heldout_p_rms") < 15
        assert np.isfinite(spatial_robots.worst_column(row, "reached_q_max"))
    summary = spatial_robots.over_robots([*rows, {**rows[0], "robot": "copy"}])
    first = summary[0]
    assert first["robots"] == 2
    assert first["p RMS median [%]"] == pytest.approx(
        spatial_robots.worst_column(rows[0], "heldout_p_rms")
    )
    with pytest.raises(ValueError, match="n_targets"):
        spatial_robots.score_robot(robot, n_samples=500, rate_kpa_per_s=40.0, n_targets=0)
