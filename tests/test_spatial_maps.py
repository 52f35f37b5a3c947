"""Maps of a 3-D workspace: the lattice chosen from the data, 3-D smoothing, lattice reads, slices."""

import numpy as np
import pytest

from pdmap import SOM, SPATIAL
from pdmap._repo import paths
from pdmap.acquisition import babbling
from pdmap.acquisition.datasets import load_dataset
from pdmap.drawing import figures, lattice_slices
from pdmap.physics.robot import SimulatedSegment
from pdmap.som import dimension, smoothing


def embedded(coordinates, seed, noise=0.01, width=6):
    """Points of a low-dimensional set, rotated into ``width`` dimensions by a seeded
    orthonormal basis, with seeded Gaussian noise on every coordinate."""
    rng = np.random.default_rng(seed)
    basis, _ = np.linalg.qr(rng.standard_normal((width, width)))
    flat = coordinates @ basis[:, : coordinates.shape[1]].T
    return flat + noise * rng.standard_normal(flat.shape)


def spatial_babbling(n, seed, segment_seed=1):
    """SPATIAL rows [p1, p2, p3, λ, κx, κy] of slow seeded ramps through the pressure cube
    (0-100 kPa) on a segment with fabrication errors: its steady states, with the vision
    noise of the shipped replay on λ (0.11 mm) and κ (0.0092 1/m)."""
    segment = SimulatedSegment.with_fabrication_errors(segment_seed)
    _, pressures = babbling.waypoint_babbling(n, n_channels=3, seed=seed)
    X = SPATIAL.vector(pressures, segment.equilibrium(pressures))
    rng = np.random.default_rng(seed + 1)
    X[:, 3] += 0.11 * rng.standard_normal(n)
    X[:, 4:] += 0.0092e-3 * rng.standard_normal((n, 2))
    return X


@pytest.fixture(scope="module")
def planar():
    return load_dataset(paths.PROCESSED / "babbling_planar.csv").X


# -- the intrinsic dimension and the lattice -----------------------------------------------
def test_intrinsic_dimension_of_a_plane_and_a_ball_in_six_dimensions():
    rng = np.random.default_rng(0)
    plane = embedded(rng.uniform(size=(1000, 2)), seed=1)
    direction = rng.standard_normal((1000, 3))
    radius = rng.uniform(size=(1000, 1)) ** (1 / 3)
    ball = embedded(radius * direction / np.linalg.norm(direction, axis=1, keepdims=True), seed=2)
    assert dimension.intrinsic_dimension(plane, seed=0) == 2
    assert dimension.intrinsic_dimension(ball, seed=0) == 3


def test_the_lattice_has_one_node_per_sample_and_sides_like_the_data():
    # a 2 x 1 rectangle: a 2-D lattice about twice as long as wide, ~800 nodes
    rng = np.random.default_rng(3)
    X = embedded(rng.uniform(size=(800, 2)) * [2.0, 1.0], seed=4, noise=0.005)
    rows, cols = dimension.lattice_shape(X)
    assert rows * cols == pytest.approx(800, rel=0.05)
    assert rows / cols == pytest.approx(2.0, rel=0.1)


def test_for_data_picks_a_2d_lattice_for_the_shipped_planar_babbling(planar):
    som = SOM.for_data(planar, seed=3)
    assert som.lattice.ndim == 2
    assert som.lattice.n_nodes == pytest.approx(len(planar), rel=0.05)
    assert som.weights_ is None  # unfitted
    assert som.seed == 3


def test_for_data_picks_a_3d_lattice_for_spatial_babbling_and_the_map_works():
    X = spatial_babbling(2400, seed=0)
    assert SOM.for_data(X).lattice.ndim == 3
    small = spatial_babbling(500, seed=1, segment_seed=2)
    som = SOM.for_data(small)
    assert som.lattice.ndim == 3
    som.fit(small, epochs=20)
    assert som.umatrix().shape == som.lattice.shape
    assert som.hits(small).sum() == len(small)
    rows = small[::10]
    query = SPATIAL.query(**dict(zip(SPATIAL.shape, rows[:, 3:].T, strict=True)))
    pressures = som.complete(query, on_outside="ignore")[:, :3]
    assert np.sqrt(np.mean((pressures - rows[:, :3]) ** 2)) < 5.0  # kPa, of 0-100 (3.1)


@pytest.mark.parametrize(
    ("X", "message"),
    [
        (np.where(np.eye(60, 4) > 0, np.nan, 1.0), "row 0, column 0: value nan is not finite"),
        (np.ones((10, 4)), "at least 50 samples"),
        (np.ones(100), "expected a 2-D array"),
        (np.ones((100, 1)), "at least 2 columns"),
    ],
    ids=["nan", "too few samples", "1-D X", "one column"],
)
def test_for_data_refuses_bad_input_naming_the_problem(X, message):
    with pytest.raises(ValueError, match=message):
        SOM.for_data(X)


# -- smoothing on 3-D lattices -------------------------------------------------------------
@pytest.mark.parametrize("shape", [(4, 5, 3), (3, 4, 6)])
@pytest.mark.parametrize("level", [1.0, 1e3])
def test_3d_smoothing_is_the_banded_solution_in_any_axis_order(shape, level):
    """The 3-D read-out is solved with the longest axis first; the codebook is that of the
    banded solve in the lattice's own order and of a dense solve of the same system."""
    rng = np.random.default_rng(5)
    n = int(np.prod(shape))
    weights, hits = rng.uniform(size=(n, 6)), rng.integers(0, 4, n).astype(float)
    smoothed = smoothing.smooth(weights, hits, shape, level)
    epsilon = smoothing.DEFINITE * hits.mean()
    rhs = (hits + epsilon)[:, None] * weights
    banded = smoothing._banded_solve(shape, hits + epsilon, level, rhs)
    system = level * smoothing.thin_plate_energy(shape).toarray() + np.diag(hits + epsilon)
    assert smoothed == pytest.approx(banded, abs=1e-9)
    assert smoothed == pytest.approx(np.linalg.solve(system, rhs), abs=1e-9)


def test_the_solve_order_puts_the_longest_axis_first_and_leaves_2d_lattices_alone():
    assert smoothing.solve_order((60, 40)) == ((60, 40), None)
    assert smoothing.solve_order((40, 60))[1] is None
    assert smoothing.solve_order((9, 9, 9))[1] is None
    order, nodes = smoothing.solve_order((2, 3, 4))
    assert order == (4, 3, 2)
    # node (i, j, k) of the lattice is node (k, j, i) of the one solved
    assert nodes[np.ravel_multi_index((3, 1, 0), order)] == np.ravel_multi_index(
        (0, 1, 3), (2, 3, 4)
    )


# -- reading a 3-D lattice -------------------------------------------------------------------
@pytest.fixture
def made_up_map():
    """A (4, 5, 3) map in scaled units whose node (i, j, k) holds (i, 2j, 3k)."""
    som = SOM(shape=(4, 5, 3))
    i, j, k = np.meshgrid(np.arange(4), np.arange(5), np.arange(3), indexing="ij")
    som.weights_ = np.stack([i, 2.0 * j, 3.0 * k], axis=-1)
    som.offset_, som.scale_ = np.zeros(3), np.ones(3)
    return som


def test_bmu_position_and_hits_on_a_3d_lattice(made_up_map):
    som = made_up_map
    X = np.array([[1.1, 4.2, 0.3], [3.0, 8.0, 6.0], [1.0, 3.9, -0.2]])
    # nearest nodes (1, 2, 0), (3, 4, 2), (1, 2, 0); flat index i·15 + j·3 + k
    assert som.bmu(X).tolist() == [21, 59, 21]
    assert som.lattice_position([21, 59]).tolist() == [[1, 2, 0], [3, 4, 2]]
    hits = som.hits(X)
    assert hits.shape == (4, 5, 3)
    assert hits[1, 2, 0] == 2
    assert hits[3, 4, 2] == 1
    assert hits.sum() == 3


def test_component_planes_of_a_3d_lattice(made_up_map):
    planes = made_up_map.component_planes()
    assert planes.shape == (3, 4, 5, 3)
    assert planes[1, 2, 3, 1] == 6.0  # the second column of node (2, 3, 1) is 2·3
    assert planes[2, 2, 3, 1] == 3.0


def test_umatrix_of_a_3d_lattice_by_hand(made_up_map):
    u = made_up_map.umatrix()
    # edge neighbours lie 1, 2 and 3 away along the three axes
    assert u[0, 0, 0] == pytest.approx((1 + 2 + 3) / 3)  # a corner: one of each
    assert u[1, 1, 1] == pytest.approx((2 + 4 + 6) / 6)  # inside: two of each
    assert u[1, 1, 0] == pytest.approx((2 + 4 + 3) / 5)  # on the k = 0 face
    every = made_up_map.umatrix("all")
    # the corner's 7 neighbours: (1,0,0) 1, (0,1,0) 2, (0,0,1) 3, then the diagonals
    corner = [1, 2, 3, np.hypot(1, 2), np.hypot(1, 3), np.hypot(2, 3), np.sqrt(14)]
    assert every[0, 0, 0] == pytest.approx(np.mean(corner))


def test_topographic_error_of_a_3d_lattice_by_hand(made_up_map):
    som = made_up_map
    som.weights_[3, 4, 2] = [0.1, 0.0, 0.0]  # fold the far corner next to node (0, 0, 0)
    X = np.array([[0.04, 0.0, 0.0], [2.0, 4.0, 3.4]])
    # the first sample's two nearest nodes are (0, 0, 0) and (3, 4, 2): not neighbours;
    # the second's (2, 2, 1) and (2, 2, 2) are
    assert som.topographic_error(X) == 0.5


# -- drawing a 3-D lattice as slices ---------------------------------------------------------
@pytest.mark.parametrize(("axis", "panels"), [(-1, 3), (0, 4)])
def test_slices_share_one_colour_scale(made_up_map, tmp_path, axis, panels):
    u = made_up_map.umatrix()
    fig = lattice_slices.slices(u, axis=axis, title="U-matrix", label="U (scaled units)")
    images = [ax.images[0] for ax in fig.axes if ax.images]
    assert len(images) == panels
    assert len(fig.axes) == panels + 1  # and the colour bar
    assert {im.get_clim() for im in images} == {(u.min(), u.max())}
    first = fig.axes[0]
    assert first.get_title() == f"lattice axis {axis % 3 + 1} = 1"
    assert first.get_ylabel().startswith("lattice axis")
    assert figures.save(fig, tmp_path / "slices").exists()


def test_slices_refuse_a_field_that_is_not_3d():
    with pytest.raises(ValueError, match="3-D lattice"):
        lattice_slices.slices(np.zeros((4, 5)))
