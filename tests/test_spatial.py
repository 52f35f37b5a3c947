"""Maps of 3-D motions (notebook 08): the simulated rig in three pressures, held-out targets
and their score, and the clusters of Figure 2 in 3-D."""

import numpy as np
import pytest
from papermill.exceptions import PapermillExecutionError

from pdmap import PLANAR, SOM, SPATIAL
from pdmap._repo import notebooks, paths
from pdmap.analysis import spatial
from pdmap.physics.dynamics import Dynamics
from pdmap.physics.robot import SimulatedSegment

SEGMENT = SimulatedSegment.with_fabrication_errors(1)


def polar(kappa, psi_deg):
    """Curvature vectors (κx, κy) of magnitudes κ towards directions ψ [deg]."""
    psi = np.deg2rad(psi_deg)
    return np.asarray(kappa) * np.cos(psi), np.asarray(kappa) * np.sin(psi)


# -- sectors and dominant chambers --------------------------------------------------------
def test_sectors_of_hand_made_curvature_vectors():
    # centres of the six sectors, 25° either side of them, both boundaries of sector 1
    # (30° opens it, 90° opens the next), and two nearly straight vectors
    psi = [0, 60, 120, 180, 240, 300, 25, -25, 205, 30, 90, 89.9, 10, 200]
    kappa = [5e-3] * 12 + [4e-4, 0.0]
    expected = [0, 1, 2, 3, 4, 5, 0, 0, 3, 1, 2, 1, 6, 6]
    assert spatial.sectors(*polar(kappa, psi)).tolist() == expected
    # "straight" is a share of the largest κ: with none straight, the small one has a sector
    assert spatial.sectors(*polar(kappa, psi), straight_fraction=0.0)[12] == 0
    # four sectors, centred on 0°, 90°, 180°, 270°
    assert spatial.sectors(*polar([1, 1, 1, 1], [44, 46, 180, -100]), n_sectors=4).tolist() == [
        0,
        1,
        2,
        3,
    ]
    assert spatial.sector_names(6)[3] == "ψ 180° (p1)"
    assert spatial.sector_names(4) == ("ψ 0°", "ψ 90°", "ψ 180°", "ψ 270°", "straight")


def test_sectors_keep_the_shape_of_their_input_and_call_all_straight_when_nothing_bends():
    kx, ky = polar(np.full((2, 3, 4), 1e-3), np.arange(24).reshape(2, 3, 4) * 15.0)
    assert spatial.sectors(kx, ky).shape == (2, 3, 4)
    assert (spatial.sectors(np.zeros(5), np.zeros(5)) == 6).all()
    with pytest.raises(ValueError, match="straight_fraction"):
        spatial.sectors(kx, ky, straight_fraction=1.0)


def test_each_chamber_and_each_pair_bend_the_segment_into_its_named_sector():
    """What the names say, on the simulated segment: a chamber alone bends it away from
    itself (CHAMBER_SECTORS), a pair towards the third chamber (SECTOR_DRIVES)."""
    segment = SimulatedSegment()
    for sector, drive in enumerate(spatial.SECTOR_DRIVES):
        pressures = np.zeros(3)
        pressures[[int(name[1]) - 1 for name in drive.split("+")]] = 80.0
        q = segment.equilibrium(pressures)
        assert spatial.sectors([q[1], 1e-3], [q[2], 0.0])[0] == sector, drive
    for chamber, sector in enumerate(spatial.CHAMBER_SECTORS):
        assert spatial.SECTOR_DRIVES[sector] == f"p{chamber + 1}"


def test_dominant_chamber_of_hand_made_pressures():
    pressures = [
        [100, 0, 0],  # p1 alone
        [10, 60, 30],  # p2 has 60 %
        [20, 20, 60],  # p3 has 60 %
        [40, 30, 30],  # no chamber has half
        [50, 50, 0],  # a pair: 50 % each, both at the threshold, the first wins
        [0, 0, 0],  # at rest
        [0, 1, 0],  # nearly at rest: below 2 % of the largest sum
        [-5, 30, 0],  # a negative pressure counts as none
    ]
    assert spatial.dominant_chamber(pressures).tolist() == [0, 1, 2, 3, 0, 3, 3, 1]
    assert spatial.dominant_chamber(pressures, dominance=0.7).tolist() == [0, 3, 3, 3, 3, 3, 3, 1]
    assert spatial.CHAMBER_NAMES[3] == "combined"
    with pytest.raises(ValueError, match="dominance"):
        spatial.dominant_chamber(pressures, dominance=0.3)


@pytest.fixture
def hand_made_map():
    """A (2, 3, 1) map with a known codebook: node (i, j, 0) holds pressures with chamber
    j + 1 dominant, or none for i = 1, and a curvature towards ψ = 60°·(2j + i)."""
    codebook = np.zeros((2, 3, 1, len(SPATIAL)))
    for i in range(2):
        for j in range(3):
            p = np.full(3, 30.0) if i else np.eye(3)[j] * 90.0
            kx, ky = polar(5e-3, 60.0 * (2 * j + i))
            codebook[i, j, 0] = [*p, 130.0, kx, ky]
    som = SOM(shape=(2, 3, 1))
    som.offset_, som.scale_ = np.zeros(len(SPATIAL)), np.ones(len(SPATIAL))
    som.weights_ = codebook
    som.feature_names = list(SPATIAL.names)
    return som


def test_node_sectors_and_chambers_of_a_hand_made_map(hand_made_map):
    assert spatial.node_sectors(hand_made_map)[..., 0].tolist() == [[0, 2, 4], [1, 3, 5]]
    assert spatial.node_chambers(hand_made_map)[..., 0].tolist() == [[0, 1, 2], [3, 3, 3]]
    hand_made_map.feature_names = [*PLANAR.names, "a", "b"]
    with pytest.raises(ValueError, match="not the spatial"):
        spatial.node_sectors(hand_made_map)


# -- held-out targets and their score -----------------------------------------------------
def test_held_out_targets_are_reproducible_with_a_seed():
    p, q = spatial.held_out_targets(SEGMENT, 20, 80.0, seed=3)
    again_p, again_q = spatial.held_out_targets(SEGMENT, 20, 80.0, seed=3)
    np.testing.assert_array_equal(p, again_p)
    np.testing.assert_array_equal(q, again_q)
    assert p.shape == q.shape == (20, 3)
    assert (p >= 0).all()
    assert (p <= 80.0).all()
    np.testing.assert_allclose(q, SEGMENT.equilibrium(p))
    other, _ = spatial.held_out_targets(SEGMENT, 20, 80.0, seed=4)
    assert not np.allclose(other, p)
    with pytest.raises(ValueError, match="n"):
        spatial.held_out_targets(SEGMENT, 0)


def test_the_score_of_a_perfect_predictor_is_zero():
    p, q = spatial.held_out_targets(SEGMENT, 25, 100.0, seed=0)
    span = np.array([100.0, 100.0, 100.0, 20.0, 0.015, 0.015])
    row = spatial.score(p, p, q, span, SEGMENT)
    assert set(row) == {
        f"{where}_{stat}_{c}"
        for where, columns in (
            ("heldout_p", ("p1", "p2", "p3")),
            ("reached_q", spatial.COLUMN_KEYS[3:]),
        )
        for stat in ("rms", "max")
        for c in columns
    }
    assert all(row[k] == 0.0 for k in row if k.startswith("heldout"))
    assert all(row[k] < 1e-6 for k in row if k.startswith("reached"))
    # the exact inverse of the hysteresis-free model is a perfect predictor too
    assert spatial.score(SEGMENT.pressures(q), p, q, span)["heldout_p_max_p2"] < 1e-6


def test_the_score_in_percent_of_the_range_by_hand():
    p, q = spatial.held_out_targets(SEGMENT, 4, 100.0, seed=1)
    span = np.array([50.0, 100.0, 200.0, 20.0, 0.015, 0.015])
    predicted = p + np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 0], [0, 3.0, 4.0]])
    row = spatial.score(predicted, p, q, span)  # no segment: no shape reached
    assert row["heldout_p_max_p1"] == pytest.approx(2.0)  # 1 kPa of 50
    assert row["heldout_p_rms_p1"] == pytest.approx(np.sqrt(2 * 2.0**2 / 4))
    assert row["heldout_p_max_p2"] == pytest.approx(3.0)
    assert row["heldout_p_rms_p3"] == pytest.approx(np.sqrt(2.0**2 / 4))
    assert np.isnan(row["reached_q_max_lambda"])
    with pytest.raises(ValueError, match="training ranges"):
        spatial.score(predicted, p, q, span[:4])


def test_reached_clamps_pressures_as_a_rig_and_keeps_nan_rows():
    pressures = np.array([[150.0, -10.0, 0.0], [np.nan, 0.0, 0.0], [20.0, 30.0, 40.0]])
    q = spatial.reached(SEGMENT, pressures)
    np.testing.assert_allclose(q[0], SEGMENT.equilibrium([120.0, 0.0, 0.0]))
    assert np.isnan(q[1]).all()
    np.testing.assert_allclose(q[2], SEGMENT.equilibrium(pressures[2]))


def test_queries_ask_for_the_unknown_columns():
    q = np.array([[130.0, 1e-3, -2e-3]])
    inverse = spatial.inverse_query(q)
    assert np.isnan(inverse[0, spatial.P]).all()
    np.testing.assert_array_equal(inverse[0, spatial.Q], q[0])
    forward = spatial.forward_query([[1.0, 2.0, 3.0]])
    assert forward[0, :3].tolist() == [1.0, 2.0, 3.0]
    assert np.isnan(forward[0, 3:]).all()


def test_split_held_out_holds_out_whole_runs_or_one_block():
    X = np.arange(100 * 6, dtype=float).reshape(100, 6)
    runs = np.repeat([0, 1, 2, 3, 4], 20)
    train, p, q = spatial.split_held_out(X, 0.2, seed=0, run_id=runs)
    assert len(train) == 80
    assert p.shape == q.shape == (20, 3)
    held = np.setdiff1d(X[:, 0], train[:, 0])
    assert len(np.unique(runs[(held / 6).astype(int)])) == 1  # one whole run
    np.testing.assert_array_equal(p[:, 0], held)
    train, p, _ = spatial.split_held_out(X, 0.2, seed=1)  # one run: one contiguous block
    rows = (p[:, 0] / 6).astype(int)
    assert len(rows) == 20
    assert (np.diff(rows) == 1).all()
    with pytest.raises(ValueError, match="spatial rows"):
        spatial.split_held_out(X[:, :4])


def test_a_planar_dataset_is_refused_naming_both_sets_of_columns():
    spatial.require_spatial(SPATIAL, "fine.csv")
    with pytest.raises(ValueError, match=r"planar.csv: .*p1_kpa', 'p2_kpa'.*p23_kpa") as error:
        spatial.require_spatial(PLANAR, "planar.csv")
    assert "p2 = p3" in str(error.value)


def test_notebook_08_refuses_a_planar_dataset_before_it_babbles(tmp_path):
    with pytest.raises(PapermillExecutionError, match="3-D motions need the spatial columns"):
        notebooks.run(
            paths.ROOT / "notebooks" / "08_3d_motions.ipynb",
            tmp_path / "08.ipynb",
            {
                "results_dir": str(tmp_path / "results"),
                "dataset": str(paths.PROCESSED / "babbling_planar.csv"),
            },
            timeout_s=120,
        )
    assert not list((tmp_path / "results" / "figures").glob("*.png"))


# -- the simulated rig and its camera -----------------------------------------------------
def test_record_without_dynamics_gives_the_steady_states_of_the_clamped_commands():
    times = np.arange(4) / 4.0
    commands = np.array([[0.0, 0.0, 0.0], [50.0, 0.0, 0.0], [150.0, 20.0, 0.0], [-5.0, 0, 30]])
    at, pressures, states = spatial.record(SEGMENT, times, commands, Dynamics.off())
    np.testing.assert_allclose(at, times + 0.25)
    clamped = np.clip(commands, 0.0, 120.0)
    np.testing.assert_allclose(pressures, clamped)
    np.testing.assert_allclose(states, SEGMENT.equilibrium(clamped), atol=1e-9)
    # with the valve's lag the measured pressure trails a step
    _, lagged, _ = spatial.record(SEGMENT, times, commands, Dynamics())
    assert 0 < lagged[1, 0] < 50.0
    with pytest.raises(ValueError, match="evenly spaced"):
        spatial.record(SEGMENT, [0.0, 0.25, 0.75], commands[:3])


def test_measure_states_reads_back_known_shapes_and_vision_errors_by_hand():
    states = SEGMENT.equilibrium([[80.0, 0.0, 0.0], [0.0, 60.0, 60.0]])
    measured, reasons = spatial.measure_states(states)
    assert reasons == ("", "")
    np.testing.assert_allclose(measured[:, 0], states[:, 0], atol=0.3)
    np.testing.assert_allclose(measured[:, 1:], states[:, 1:], atol=1e-4)
    truth = np.array([[130.0, 5e-3, 0.0], [130.0, 0.0, 4e-3], [130.0, 1e-4, 0.0], [120.0, 0, 0]])
    kx, ky = polar(5e-3, 2.0)  # 2° off, with the same magnitude
    seen = np.array([[130.1, kx, ky], [129.9, 0.0, 4e-3], [130.1, 1e-4, 0.0], [np.nan] * 3])
    errors = spatial.vision_errors(truth, seen)
    assert errors["measured"] == 3
    assert errors["frames"] == 4
    assert errors["lambda_rms_mm"] == pytest.approx(0.1)
    assert errors["kappa_rms_per_m"] == pytest.approx(0.0, abs=1e-9)
    assert errors["psi_frames"] == 2  # the third is nearly straight
    assert errors["psi_rms_deg"] == pytest.approx(np.sqrt(2.0**2 / 2))


def test_tips_of_known_arcs():
    quarter = np.pi / 2 / 100.0  # a 100 mm arc bent by 90°
    tips = spatial.tips([[100.0, 0.0, 0.0], [100.0, 0.0, quarter]])
    np.testing.assert_allclose(tips[0], [0.0, 0.0, 100.0], atol=1e-12)
    radius = 1 / quarter
    np.testing.assert_allclose(tips[1], [0.0, radius, radius], atol=1e-9)


def test_single_chamber_ramps():
    ramps = spatial.single_chamber_ramps(90.0, 4)
    assert list(ramps) == ["p1 alone", "p2 alone", "p3 alone"]
    np.testing.assert_allclose(ramps["p2 alone"], [[0, 0, 0], [0, 30, 0], [0, 60, 0], [0, 90, 0]])
