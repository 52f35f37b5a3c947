"""Figure 2's data: U-matrices by hand, cluster rules, trajectories on the shipped recording."""

import numpy as np
import pytest

from pdmap import SOM
from pdmap._repo import paths
from pdmap.acquisition import babbling
from pdmap.acquisition.session import load_dataset, load_recording
from pdmap.analysis import clusters as lattice


def hand_map(weights):
    """A map with hand-set weights (already in scaled units)."""
    weights = np.asarray(weights, dtype=float)
    dim = weights.shape[-1]
    params = {"shape": weights.shape[:-1]}
    return SOM.from_state(
        {"params": params, "weights_": weights, "offset_": np.zeros(dim), "scale_": np.ones(dim)}
    )


def test_umatrix_by_hand_with_4_and_8_neighbours():
    som = hand_map(np.arange(6.0).reshape(2, 3, 1))  # weights 0 1 2 / 3 4 5
    # node (0, 0): |0-1| and |0-3| -> 2; node (0, 1): 1, 1, 3 -> 5/3
    np.testing.assert_allclose(som.umatrix(), [[2, 5 / 3, 2], [2, 5 / 3, 2]])
    # with diagonals: (0, 0) adds |0-4| -> 8/3; (0, 1) adds |1-3|, |1-5| -> 11/5; (0, 2) adds |2-4| -> 2
    np.testing.assert_allclose(
        som.umatrix(neighbourhood=8), [[8 / 3, 11 / 5, 2], [2, 11 / 5, 8 / 3]]
    )
    np.testing.assert_allclose(som.umatrix(8, normalise=True).max(), 1.0)
    np.testing.assert_array_equal(som.umatrix("all"), som.umatrix(8))
    with pytest.raises(ValueError, match="'edges', 'all', 4, 8"):
        som.umatrix(neighbourhood=6)


def planar_hand_map():
    """A 3x3 map whose κ runs -3 .. +3 (1/mm, for the test) across columns and p1 share across rows."""
    kappa = np.tile([-3.0, 0.5, 3.0], (3, 1))
    p1 = np.array([[90.0] * 3, [50.0] * 3, [10.0] * 3])
    p23 = 100.0 - p1
    return hand_map(np.stack([p1, p23, np.full((3, 3), 130.0), kappa], axis=-1))


def test_threshold_clusters_partition_the_lattice_and_move_as_documented():
    som = planar_hand_map()
    labels = lattice.deformation_labels(som, bend_fraction=1 / 3)
    np.testing.assert_array_equal(labels[0], [0, 1, 2])  # L, C, R
    assert set(np.unique(labels)) <= {0, 1, 2}  # one label per node
    # raising the fraction moves only bent nodes into C, never L <-> R
    strict = lattice.deformation_labels(som, bend_fraction=0.99)
    assert np.all((strict == labels) | (strict == 1))
    pressure = lattice.pressure_labels(som, dominance=2 / 3)
    np.testing.assert_array_equal(
        pressure[:, 0], [0, 2, 1]
    )  # share 0.9 -> Π¹, 0.5 -> Π³, 0.1 -> Π²
    assert np.all(lattice.pressure_labels(som, dominance=0.95) == 2)
    with pytest.raises(ValueError, match="bend_fraction"):
        lattice.deformation_labels(som, bend_fraction=1.5)


def test_grown_clusters_are_connected_and_follow_the_weights():
    # two flat halves: the cheapest merges stay inside each half
    w = np.zeros((4, 6, 1))
    w[:, 3:] = 1.0
    som = hand_map(w)
    labels = lattice.grown_clusters(som, [0], n_clusters=2)
    np.testing.assert_array_equal(labels[:, :3], 0)
    np.testing.assert_array_equal(labels[:, 3:], 1)
    assert lattice.compare_labels(labels, labels) == 0
    on_border, inside = lattice.border_contrast(som.umatrix(), labels)
    assert on_border > inside


@pytest.fixture(scope="module")
def shipped():
    data = load_dataset(paths.PROCESSED / "babbling_planar.csv")
    rec = load_recording(paths.RAW / "babbling_planar", verify_checksums=False)
    times = rec.log["time_s"][rec.rows_of(data.frame_numbers)]
    return data.X, times, SOM(30, 30, seed=0).fit(data.X, epochs=30)


def test_slow_motions_move_to_neighbouring_nodes_and_shuffled_ones_do_not(shipped):
    """Floor: a sample steps about 2 % of a pressure's range (7.6 kPa/s at 4 Hz over 100 kPa)
    and the nodes of a 30x30 map lie about 3 % apart, so most steps stay within one node;
    we require at least half of them."""
    X, times, som = shipped
    rng = np.random.default_rng(0)
    for motion in babbling.PLANAR_MOTIONS:
        rows = babbling.planar_motion_rows(times, motion)
        assert len(rows) > 20
        path = lattice.trajectory(som, X[rows])
        assert lattice.neighbour_share(path) >= 0.5, motion
        assert lattice.neighbour_share(path[rng.permutation(len(path))]) < 0.25, motion


def test_small_maps_merge_left_and_right_bendings(shipped):
    X, _, big = shipped
    small = SOM(4, 4, seed=0).fit(X, epochs=30)
    assert lattice.samples_per_shared_node(small, X) > lattice.samples_per_shared_node(big, X)
