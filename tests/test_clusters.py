"""What Figure 2's ridges are, the centred deformation size, and the sample times of a dataset,
on hand-made lattices whose answers are known."""

import numpy as np
import pytest

from pdmap import SOM
from pdmap._repo import notebooks, paths
from pdmap.acquisition import babbling
from pdmap.acquisition.datasets import Dataset
from pdmap.acquisition.session import load_dataset, load_recording
from pdmap.analysis import clusters as lattice
from pdmap.drawing import lattice_plots as draw


def hand_map(weights):
    """A map with hand-set weights (scaled units equal physical ones: offset 0, scale 1)."""
    weights = np.asarray(weights, dtype=float)
    dim = weights.shape[-1]
    return SOM.from_state(
        {
            "params": {"shape": weights.shape[:-1]},
            "weights_": weights,
            "offset_": np.zeros(dim),
            "scale_": np.ones(dim),
        }
    )


def test_steps_to_hits_count_chebyshev_steps_to_the_nearest_node_that_wins_samples():
    hits = np.zeros((4, 5), dtype=int)
    hits[1, 1] = 3
    expected = [
        [1, 1, 1, 2, 3],
        [1, 0, 1, 2, 3],
        [1, 1, 1, 2, 3],
        [2, 2, 2, 2, 3],
    ]
    np.testing.assert_array_equal(lattice.steps_to_hits(hits), expected)
    with pytest.raises(ValueError, match="no node wins"):
        lattice.steps_to_hits(np.zeros((3, 3)))


def test_legend_corner_is_the_one_the_path_leaves_free():
    diagonal = np.column_stack([np.arange(10), np.arange(10)])  # lower left to upper right
    assert draw.legend_corner(diagonal, (10, 10)) == "upper left"
    bottom = np.column_stack([np.zeros(10), np.arange(10)])  # along row 0
    assert draw.legend_corner(bottom, (10, 10)) == "upper right"
    down_left = np.column_stack([np.arange(9, -1, -1), np.zeros(10)])  # column 0, top to bottom
    assert draw.legend_corner(down_left, (10, 10)) == "upper right"
    # the end weighs ten points: a path that ends in the upper right pushes the legend away
    ends_up_right = np.array([[5, 5]] * 20 + [[0, 0], [0, 9], [9, 0], [9, 9]])
    assert draw.legend_corner(ends_up_right, (10, 10)) == "upper left"
    with pytest.raises(ValueError, match="positions"):
        draw.legend_corner(np.zeros((3, 3)), (10, 10))


def test_umatrix_norm_is_one_log_scale_over_all_maps():
    norm = draw.umatrix_norm(np.array([[0.01, 0.02]]), np.array([[0.0, 0.25]]))
    assert (norm.vmin, norm.vmax) == (0.01, 0.25)  # zero skipped: a log scale starts above it
    assert draw.umatrix_norm(np.array([[0.0, 1e-6, 1.0]])).vmin == pytest.approx(1e-3)
    with pytest.raises(ValueError, match="no positive"):
        draw.umatrix_norm(np.zeros((2, 2)))


def test_top_nodes_take_the_brightest_share():
    values = np.arange(20.0).reshape(4, 5)
    top = lattice.top_nodes(values, 0.1)  # quantile 0.9 = 17.1: 18 and 19
    np.testing.assert_array_equal(np.flatnonzero(top), [18, 19])
    assert lattice.top_nodes(np.ones((3, 3)), 0.1).all()  # ties at the level all count
    with pytest.raises(ValueError, match="share"):
        lattice.top_nodes(values, 1.0)


def ridge_lattice():
    """5x6: samples won in column 0, U by column 0.1 0.5 0.4 0.2 0.2 0.2, L in columns 0-2,
    R in 3-5. The ridge (U >= 0.2667, the top third) is columns 1 and 2: beside the hits,
    half of it on the L/R border (columns 2 and 3)."""
    hits = np.zeros((5, 6), dtype=int)
    hits[:, 0] = 2
    u = np.tile([0.1, 0.5, 0.4, 0.2, 0.2, 0.2], (5, 1))
    labels = np.tile([0, 0, 0, 2, 2, 2], (5, 1))
    return u, hits, labels


def test_ridge_statistics_by_hand():
    u, hits, labels = ridge_lattice()
    got = lattice.ridge_statistics(u, hits, labels, top_share=1 / 3, reach=2)
    expected = {
        "top_nodes": 10,
        "top_on_hits": 0.0,
        "all_on_hits": 5 / 30,
        "top_beside_hits": 1.0,  # columns 1 and 2 are 1 and 2 steps from column 0
        "all_beside_hits": 10 / 30,
        "top_on_border": 0.5,  # column 2 of the two ridge columns
        "all_on_border": 10 / 30,
        "border_to_inside": 0.3 / 0.25,  # border (0.4 + 0.2) / 2, inside (0.1 + 0.5 + 2 * 0.2) / 4
        "u_on_hits": 0.1,
        "u_beside_hits": 0.45,
        "u_farther": 0.2,
    }
    assert list(got) == list(expected)
    for key, value in expected.items():
        assert got[key] == pytest.approx(value), key
    # one step of reach: only column 1 counts as beside
    near = lattice.ridge_statistics(u, hits, labels, top_share=1 / 3, reach=1)
    assert near["top_beside_hits"] == pytest.approx(0.5)
    assert near["u_farther"] == pytest.approx((0.4 + 3 * 0.2) / 4)


def test_ridge_statistics_refuses_mismatched_shapes_and_reach():
    u, hits, labels = ridge_lattice()
    with pytest.raises(ValueError, match="one shape"):
        lattice.ridge_statistics(u, hits[:, :5], labels)
    with pytest.raises(ValueError, match="reach"):
        lattice.ridge_statistics(u, hits, labels, reach=0)


def test_deformation_size_measures_from_the_middle_and_treats_both_sides_alike():
    # scaled [p1, p23, λ, κ]; κ 0.1 and 0.9 are mirror images about the middle of the range
    w = np.array(
        [
            [[0, 0, 0.5, 0.5], [0, 0, 1.0, 0.0], [0, 0, 0.0, 0.5]],
            [[0, 0, 0.5, 0.1], [0, 0, 0.5, 0.9], [0, 0, 1.0, 1.0]],
        ]
    )
    size = lattice.deformation_size(hand_map(w))
    np.testing.assert_allclose(size, [[0, np.sqrt(0.5), 0.5], [0.4, 0.4, np.sqrt(0.5)]])
    # measured from 0 (the min-max scaling's corner), the κ = 0.9 node is twice as large
    # as its mirror image at κ = 0.1
    plain = lattice.deformation_size(hand_map(w), centre=0.0)
    np.testing.assert_allclose(plain[1, :2], [np.hypot(0.5, 0.1), np.hypot(0.5, 0.9)])
    assert plain[1, 1] > 1.8 * plain[1, 0]


def test_label_shares_among_the_selected_nodes():
    labels = np.array([[0, 1, 2, 2], [1, 1, 0, 2]])
    mask = np.array([[True, True, True, True], [False, False, False, True]])
    np.testing.assert_allclose(lattice.label_shares(labels, mask), [0.2, 0.2, 0.6])
    with pytest.raises(ValueError, match="no node"):
        lattice.label_shares(labels, np.zeros_like(mask))


def test_bent_samples_follow_the_rule_of_the_deformation_clusters():
    kappa = np.array([-3.0, -0.5, 0.0, 0.5, 3.0, 1.5])
    X = np.column_stack([np.zeros((6, 2)), np.full(6, 120.0), kappa])
    # left beyond -1, right beyond 1
    np.testing.assert_array_equal(
        lattice.bent_samples(X, 1 / 3), [True, False, False, False, True, True]
    )
    with pytest.raises(ValueError, match="bend_fraction"):
        lattice.bent_samples(X, 0.0)


@pytest.fixture(scope="module")
def shipped():
    data = load_dataset(paths.PROCESSED / "babbling_planar.csv")
    return data, load_recording(paths.RAW / "babbling_planar", verify_checksums=False)


def test_sample_times_from_the_recording_the_dataset_or_the_rows(shipped):
    data, recording = shipped
    times, source = lattice.sample_times(data, recording)
    assert source == "recording"
    np.testing.assert_allclose(times, data.time_s)  # the dataset's clock is the recording's
    np.testing.assert_allclose(times[:3], [0.25, 0.5, 0.75])
    timed = Dataset(data.X, time_s=data.time_s)  # no frames, its own clock
    assert lattice.sample_times(timed, recording)[1] == "dataset"
    bare = Dataset(data.X)  # no frames (-1), no times
    times, source = lattice.sample_times(bare, recording)
    assert source == "rows"
    np.testing.assert_array_equal(times[:3], [0, 1, 2])
    assert lattice.sample_times(data)[1] == "dataset"  # no recording given


def test_sample_times_of_a_format_1_dataset_without_its_frames_sidecar(shipped, tmp_path):
    """The KeyError: -1 of notebook 04: a dataset without frame numbers has frame -1 on every
    row, which the recording's log does not hold. Its ramps are cut by row number, and they
    are the same ramps as the shipped dataset's."""
    data, recording = shipped
    copy = tmp_path / "babbling.csv"
    lines = ["p1_kpa,p23_kpa,lambda_mm,kappa_per_mm"]
    lines += [",".join(f"{v:.10g}" for v in row) for row in data.X]
    copy.write_text("\n".join(lines) + "\n")
    loaded = load_dataset(copy)
    assert (loaded.frame_numbers == -1).all()
    times, source = lattice.sample_times(loaded, recording)
    assert source == "rows"
    shipped_times = lattice.sample_times(data, recording)[0]
    for motion in babbling.PLANAR_MOTIONS:
        np.testing.assert_array_equal(
            babbling.planar_motion_rows(times, motion),
            babbling.planar_motion_rows(shipped_times, motion),
        )


def test_sample_times_name_a_frame_the_recording_lacks(shipped):
    data, recording = shipped
    other = Dataset(data.X[:2], frame_numbers=[1, 99_999])
    with pytest.raises(ValueError, match="frame 99999 is not in the recording"):
        lattice.sample_times(other, recording)


def test_notebook_04_runs_on_a_dataset_without_frames(shipped, tmp_path):
    """The shipped dataset as a format-1 CSV without its frames sidecar, through notebook 04
    at small sizes: no ``KeyError: -1``, and the ramps of J-L are those of the shipped data."""
    data, _ = shipped
    copy = tmp_path / "babbling.csv"
    lines = ["p1_kpa,p23_kpa,lambda_mm,kappa_per_mm"]
    lines += [",".join(f"{v:.10g}" for v in row) for row in data.X]
    copy.write_text("\n".join(lines) + "\n")
    parameters = {"map_sizes": [4, 6, 8, 12], "epochs": 2, "symbol_every": 4}
    notebook = paths.ROOT / "notebooks" / "04_umatrix_and_clusters.ipynb"
    results = tmp_path / "results"
    notebooks.run(
        notebook,
        tmp_path / "04.ipynb",
        {**parameters, "results_dir": str(results), "dataset": str(copy)},
        timeout_s=900,
    )
    table = (results / "tables" / "04_trajectories.csv").read_text().splitlines()
    samples = {row.split(",")[0]: int(row.split(",")[1]) for row in table[1:]}
    times = lattice.sample_times(data)[0]
    for motion, count in samples.items():
        assert count == len(babbling.planar_motion_rows(times, motion)), motion
    assert (results / "figures" / "04_overlay.png").is_file()
