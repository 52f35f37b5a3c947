"""pdmap.som.kernels.nearest_nodes against a brute-force search: same nodes, same order."""

import numpy as np
import pytest

from pdmap.som.kernels import nearest_nodes


def brute_force(codebook, data, k):
    d2 = ((data[:, None, :] - codebook[None, :, :]) ** 2).sum(axis=-1)
    order = np.lexsort((np.broadcast_to(np.arange(len(codebook)), d2.shape), d2), axis=-1)[:, :k]
    return np.sqrt(np.take_along_axis(d2, order, axis=1)), order


@pytest.mark.parametrize(
    ("n", "dim", "k"), [(400, 4, 1), (400, 4, 2), (300, 2, 49), (50, 1, 3), (120, 6, 5)]
)
def test_nearest_nodes_equal_a_brute_force_search(n, dim, k):
    rng = np.random.default_rng(n + dim + k)
    codebook = rng.random((n, dim))
    codebook[1::7] = codebook[::7][: len(codebook[1::7])]  # exact duplicates: ties to the lowest
    data = np.concatenate([rng.random((300, dim)), 5 + rng.random((20, dim)), codebook[:10]])
    dist, idx = nearest_nodes(codebook, data, k)
    ref_d, ref_i = brute_force(codebook, data, k)
    if k == 1:
        ref_d, ref_i = ref_d[:, 0], ref_i[:, 0]
    np.testing.assert_array_equal(idx, ref_i)
    np.testing.assert_allclose(dist, ref_d, rtol=1e-12, atol=1e-15)


def test_nearest_nodes_of_a_collapsed_codebook_and_beyond_its_size():
    codebook = np.full((30, 4), 0.5) + 1e-9 * np.arange(30)[:, None]
    data = np.random.default_rng(0).random((50, 4))
    np.testing.assert_array_equal(
        nearest_nodes(codebook, data)[1], brute_force(codebook, data, 1)[1][:, 0]
    )
    dist, idx = nearest_nodes(codebook[:2], data, 3)
    assert np.isinf(dist[:, 2]).all()
    assert (idx[:, 2] == 2).all()


def numpy_grid(projected, points, nodes_per_cell=2.0):
    """The search grid as NumPy built it before it was compiled (kernels._grid's reference)."""
    low = projected.min(axis=0)
    extent = projected.max(axis=0) - low
    cells = len(projected) / nodes_per_cell
    if extent[1] > 0:
        width = np.sqrt(extent[0] * extent[1] / cells)
    else:
        width = extent[0] / cells if extent[0] > 0 else 1.0
    shape = np.minimum(np.floor(extent / width).astype(np.int64) + 1, 4 * int(cells) + 1)
    cell = np.minimum(np.floor((projected - low) / width).astype(np.int64), shape - 1)
    flat = cell[:, 0] * shape[1] + cell[:, 1]
    order = np.argsort(flat, kind="stable")
    counts = np.bincount(flat, minlength=shape[0] * shape[1])
    table = np.zeros((shape[0] + 1, shape[1] + 1), dtype=np.int64)
    table[1:, 1:] = counts.reshape(shape).cumsum(axis=0).cumsum(axis=1)
    starts = np.concatenate([[0], counts.cumsum()])
    return points[order], order, starts, table, low, width, shape


@pytest.mark.parametrize("case", ["spread", "a line", "one point", "duplicates"])
def test_the_compiled_search_grid_is_numpys(case):
    from pdmap.som.kernels import NODES_PER_CELL, _grid

    rng = np.random.default_rng(3)
    points = rng.normal(size=(900, 3)) * [3.0, 1.0, 0.2]
    if case == "a line":
        points[:, 1:] = 0.0
    elif case == "one point":
        points = points[:1]
    elif case == "duplicates":
        points[::3] = points[0]
    centred = points - points.mean(axis=0)
    axes = np.linalg.svd(centred, full_matrices=False)[2][:2]
    axes = np.vstack([axes, np.zeros((2 - len(axes), 3))])
    projected = centred @ axes.T
    for got, want in zip(
        _grid(projected, points), numpy_grid(projected, points, NODES_PER_CELL), strict=True
    ):
        np.testing.assert_array_equal(got, want)


def test_a_codebook_that_is_not_finite_is_refused():
    codebook = np.random.default_rng(0).random((40, 2))
    codebook[7, 1] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        nearest_nodes(codebook, np.zeros((3, 2)), 2)


def _left_by_the_grid(codebook, data, k):
    """The rows of ``data`` the grid search leaves (to the tiles or the k-d tree)."""
    from pdmap.som import kernels

    centre = codebook.mean(axis=0)
    axes = np.zeros((2, codebook.shape[1]))
    principal = np.linalg.svd(codebook - centre, full_matrices=False)[2][:2]
    axes[: len(principal)] = principal
    grid = kernels._grid((codebook - centre) @ axes.T, codebook)
    dist, idx = np.full((len(data), k), np.inf), np.zeros((len(data), k), dtype=np.int64)
    kernels._grid_query(*grid[:4], centre, axes, *grid[4:], data, k, dist, idx)
    return np.flatnonzero(idx[:, 0] < 0)


def four_sums_brute_force(codebook, data, k):
    """The exact k nearest, ties to the lowest index, distances summed as scipy's k-d tree
    sums them: columns in fours into four running sums, then the rest in order (in
    feature order below 8 columns), and ordered by their square roots."""
    diff = data[:, None, :] - codebook[None, :, :]
    blocks = diff.shape[-1] - diff.shape[-1] % 4
    sums = [np.zeros(diff.shape[:2]) for _ in range(4)]
    for f in range(0, blocks, 4):
        for a in range(4):
            sums[a] = sums[a] + diff[..., f + a] ** 2
    d2 = ((sums[0] + sums[1]) + sums[2]) + sums[3] if blocks else np.zeros(diff.shape[:2])
    for f in range(blocks, diff.shape[-1]):
        d2 = d2 + diff[..., f] ** 2
    distance = np.sqrt(d2)  # ordered after the square root, then by index, as the tree was
    order = np.lexsort((np.broadcast_to(np.arange(len(codebook)), d2.shape), distance), axis=-1)
    return np.take_along_axis(distance, order[:, :k], axis=1), order[:, :k]


@pytest.mark.parametrize("k", [1, 2, 5, 49])
@pytest.mark.parametrize("dim", [3, 4, 7, 9])
def test_queries_far_from_a_small_codebook_are_searched_tile_by_tile_exactly(dim, k):
    """A codebook drawn together (a batch map's after its first wide epoch) and queries
    all round it: the grid leaves nearly all of them to its tiles, which find them to the
    bits of a brute-force search (summed as the k-d tree they replaced summed) and ties to
    the lowest index, also on a lattice of values, where ties are many (the k-d tree
    ordered only three candidates beyond the k-th)."""
    rng = np.random.default_rng(dim * 100 + k)
    plane = rng.normal(size=(2, dim))
    codebook = 0.5 + 0.01 * rng.random((900, 2)) @ plane + 1e-4 * rng.normal(size=(900, dim))
    data = rng.random((300, dim))
    assert len(_left_by_the_grid(codebook, data, k)) > 0.9 * len(data)
    for book, queries in (
        (codebook, data),
        (np.round(codebook * 400) / 400, np.round(data * 8) / 8),
    ):
        dist, idx = nearest_nodes(book, queries, k)
        ref_d, ref_i = four_sums_brute_force(book, queries, k)
        np.testing.assert_array_equal(np.reshape(idx, ref_i.shape), ref_i)
        np.testing.assert_array_equal(np.reshape(dist, ref_d.shape), ref_d)


def test_the_tiles_answer_every_query_even_where_distances_overflow():
    """Squared differences beyond float64's range are inf: every node is then as far as
    any other, and the k nearest are the first k (not a previous query's answer)."""
    codebook = np.array([[1e154, 0.0], [2e154, 0.0], [3e154, 1e154]])
    data = np.array([[1e154, 0.0], [-2e154, 0.0]])
    assert len(_left_by_the_grid(codebook, data, 3)) == 2
    dist, idx = nearest_nodes(codebook, data, 3)
    np.testing.assert_array_equal(idx, [[0, 1, 2], [0, 1, 2]])
    np.testing.assert_array_equal(dist, [[0.0, 1e154, np.inf], [np.inf] * 3])


def test_a_query_far_beyond_the_grid_gets_a_node_of_the_codebook():
    """A projected coordinate too large for an integer cell is clipped to the grid."""
    codebook = np.random.default_rng(0).random((200, 2))
    data = np.array([[1e20, 0.5], [-1e20, 0.5], [0.5, 1e150]])
    idx = nearest_nodes(codebook, data)[1]
    np.testing.assert_array_equal(idx, brute_force(codebook, data, 1)[1][:, 0])


@pytest.mark.parametrize("scale", [1e-32, 1e-150, 1e-310])
def test_tiny_and_subnormal_codebooks_are_searched_as_any_other(scale):
    rng = np.random.default_rng(3)
    codebook, data = scale * rng.random((50, 3)), scale * rng.random((20, 3))
    dist, idx = nearest_nodes(codebook, data, 2)
    ref_d, ref_i = brute_force(codebook, data, 2)
    np.testing.assert_array_equal(idx, ref_i)
    np.testing.assert_array_equal(dist, ref_d)
