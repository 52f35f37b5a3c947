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
