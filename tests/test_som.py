"""pdmap.SOM: equations 5-8, batch training, masked prediction, persistence, bad input."""

import json

import numpy as np
import pytest

from pdmap import SOM
from pdmap.som import FINAL_GAP, schedule, time_constant_for, training_curve
from pdmap.som.grid import Lattice
from pdmap.som.init import initial_weights
from pdmap.som.kernels import batch_epoch, online_epoch
from pdmap.som.prediction import PREVIOUS_RIDGE


def planar_dataset(n=400, seed=0):
    """A smooth pressure -> deformation relation in physical units (not the simulator)."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 100, (n, 2))
    lam = 120 + 0.15 * p.sum(axis=1) + 0.002 * (p[:, 0] - p[:, 1]) ** 2
    kappa = 8e-5 * (p[:, 0] - p[:, 1])
    return np.column_stack([p, lam, kappa])


@pytest.fixture(scope="module")
def trained():
    X = planar_dataset()
    return SOM(15, 15, seed=0).fit(X, epochs=30), X


# -- equation 8 -------------------------------------------------------------------------
def test_schedule_starts_at_the_initial_value_and_ends_at_the_documented_residual():
    eta = time_constant_for(1000)
    values = schedule(30.0, 1.0, eta, 1000)
    assert values[0] == 30.0
    assert values[-1] == pytest.approx(1.0 + FINAL_GAP * 29.0, rel=1e-12)
    # and it is the recursion of equation 8
    v = 30.0
    for _ in range(999):
        v = v - (v - 1.0) / eta
    assert v == pytest.approx(values[-1], rel=1e-12)


def test_fit_leaves_sigma_and_gamma_where_equation_8_says():
    X = planar_dataset(50)
    som = SOM(4, 4, seed=0, sigma=3.0, sigma_final=0.5, gamma=0.4, gamma_final=0.02).fit(
        X, epochs=4
    )
    n = 4 * len(X)
    eta = time_constant_for(n)
    assert som.n_updates_ == n
    assert som.sigma_ == pytest.approx(0.5 + 2.5 * (1 - 1 / eta) ** n, rel=1e-10)
    assert som.gamma_ == pytest.approx(0.02 + 0.38 * (1 - 1 / eta) ** n, rel=1e-10)


def test_one_update_by_hand_on_a_three_node_map():
    # lattice (0,0), (0,1), (0,2); one feature; weights 0, 0.5, 1; sample 0.9
    weights_t = np.array([[0.0, 0.5, 1.0]])
    sigma, gamma = online_epoch(
        weights_t, 3, np.array([[0.9]]), np.array([0]), 1.0, 0.5, 0.2, 0.1, 4.0
    )
    # winner: node 2 (eq. 5); h = exp(-d²/2) for d = 2, 1, 0 (eq. 6); w -= 0.5 h (w - 0.9) (eq. 7)
    expected = [0.45 * np.exp(-2.0), 0.5 + 0.2 * np.exp(-0.5), 0.95]
    np.testing.assert_allclose(weights_t[0], expected, rtol=1e-15)
    assert weights_t[0, 0] == pytest.approx(0.0609008774, abs=1e-10)
    # eq. 8: σ = 1 - (1 - 0.2)/4 = 0.8, γ = 0.5 - (0.5 - 0.1)/4 = 0.4
    assert (sigma, gamma) == pytest.approx((0.8, 0.4))


def test_online_mode_matches_minisom_update_for_update():
    minisom = pytest.importorskip("minisom")
    X = planar_dataset(120, seed=3)
    som = SOM(7, 5, seed=0)
    epochs, n = 3, len(X)
    # the same initial weights and sample order for both
    start = SOM(7, 5, seed=0).fit(X, epochs=1)
    scaled = (X - start.offset_) / start.scale_
    initial = initial_weights("pca", start.lattice, scaled, start.offset_, start.scale_, None)
    som.fit(X, epochs=epochs, shuffle=False)
    eta = time_constant_for(epochs * n)
    sig = schedule(som.initial_sigma(), som.sigma_final, eta, epochs * n)
    gam = schedule(som.gamma, som.gamma_final, eta, epochs * n)
    ref = minisom.MiniSom(
        7,
        5,
        4,
        sigma=som.initial_sigma(),
        learning_rate=som.gamma,
        neighborhood_function="gaussian",
        decay_function=lambda _, t, __: gam[t],
    )
    ref._sigma_decay_function = lambda _, t, __: sig[t]
    ref._weights = initial.copy()
    ref.train(scaled, epochs * n, random_order=False)
    np.testing.assert_allclose(som.weights_, ref._weights, rtol=0, atol=1e-12)


def test_training_is_deterministic_bit_for_bit():
    from pdmap.som import estimator

    X = planar_dataset(200)
    a = SOM(8, 9, seed=4).fit(X, epochs=5).weights_
    estimator._TRAINED.clear()  # trained again, not recalled (test below)
    b = SOM(8, 9, seed=4).fit(X, epochs=5).weights_
    c = SOM(8, 9, seed=5).fit(X, epochs=5).weights_
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_a_training_done_before_is_recalled_with_all_it_left(monkeypatch):
    """Maps that differ only in their read-out train once in a process: the second fit
    has the weights, σ, γ, update count and generator state of a fit that trained."""
    from pdmap.som import estimator

    X = planar_dataset(200)
    estimator._TRAINED.clear()
    trained = SOM(8, 9, seed=4, smoothing=None).fit(X, epochs=5)
    calls = []
    real = SOM._train
    monkeypatch.setattr(SOM, "_train", lambda self, *a: calls.append(a) or real(self, *a))
    recalled = SOM(8, 9, seed=4, smoothing=1e3, memory=None, ridge=1e-2).fit(X, epochs=5)
    assert calls == []
    for name in ("weights_", "offset_", "scale_", "sigma_", "gamma_", "n_updates_", "hits_"):
        np.testing.assert_array_equal(getattr(recalled, name), getattr(trained, name))
    assert recalled.rng_.bit_generator.state == trained.rng_.bit_generator.state
    assert recalled.smoothing_ == 1e3
    assert trained.smoothing_ == 0.0
    recalled.weights_[0, 0, 0] += 1.0  # a copy: changing it changes no later recall
    again = SOM(8, 9, seed=4, smoothing=None).fit(X, epochs=5)
    np.testing.assert_array_equal(again.weights_, trained.weights_)
    # whatever training reads is part of the key: each of these trains
    for changed in (
        SOM(8, 9, seed=5, smoothing=None).fit(X, epochs=5),
        SOM(8, 9, seed=4, gamma=0.2, smoothing=None).fit(X, epochs=5),
        SOM(8, 9, seed=4, smoothing=None).fit(X, epochs=6),
        SOM(8, 9, seed=4, smoothing=None).fit(X, epochs=5, shuffle=False),
        SOM(8, 9, seed=4, smoothing=None).fit(X[::-1], epochs=5),
        SOM(9, 8, seed=4, smoothing=None).fit(X, epochs=5),
    ):
        assert not np.array_equal(changed.weights_, trained.weights_)
    assert len(calls) == 6
    seen = []  # a fit that reports its epochs trains, so that it can report them
    SOM(8, 9, seed=4, smoothing=None).fit(X, epochs=5, on_epoch=lambda e, _: seen.append(e))
    assert seen == [1, 2, 3, 4, 5]
    assert len(calls) == 7


# -- initialisation ------------------------------------------------------------------------
def test_pca_initialisation_spans_the_two_main_directions():
    rng = np.random.default_rng(0)
    t = rng.uniform(-1, 1, (300, 2))
    X = np.column_stack([t[:, 0], 0.3 * t[:, 1], np.zeros(300) + 1e-3 * rng.standard_normal(300)])
    w = initial_weights("pca", Lattice((10, 5)), X, np.zeros(3), np.ones(3), None)
    # the long side of the lattice runs along the first component, over the data's extent
    assert np.ptp(w[:, 0, 0]) == pytest.approx(np.ptp(X[:, 0]), rel=1e-3)
    second = np.linalg.eigh(np.cov(X, rowvar=False))[1][:, -2]  # the second principal direction
    assert np.linalg.norm(w[0, -1] - w[0, 0]) == pytest.approx(np.ptp(X @ second), rel=1e-6)
    assert np.abs(w[..., 2]).max() < 0.01


def test_initial_weights_can_be_given_in_physical_units():
    X = planar_dataset(100)
    rng = np.random.default_rng(0)
    start = rng.uniform(0, 1, (3, 4, 4)) * [100, 100, 30, 0.02] + [0, 0, 120, -0.01]
    # with a vanishing gain, training leaves the given weights where they were
    som = SOM(3, 4, init=start, gamma=1e-12, gamma_final=1e-12).fit(X, epochs=1)
    np.testing.assert_allclose(som.codebook, start, rtol=1e-6)
    with pytest.raises(ValueError, match=r"\(3, 4, d\)"):
        SOM(3, 4, init=np.zeros((4, 3, 4)))


def test_random_initialisation_uses_seeded_samples():
    X = planar_dataset(100)
    a, b = SOM(4, 4, seed=2, init="random").fit(X, epochs=1), SOM(4, 4, seed=2, init="random")
    scale = (np.zeros(4), np.ones(4))
    wa = initial_weights("random", a.lattice, X, *scale, np.random.default_rng(2))
    assert np.array_equal(
        wa, initial_weights("random", b.lattice, X, *scale, np.random.default_rng(2))
    )
    assert all(any(np.array_equal(node, x) for x in X) for node in wa.reshape(-1, 4))


# -- batch mode ---------------------------------------------------------------------------
def test_batch_epoch_is_the_gaussian_weighted_mean_of_the_samples():
    rng = np.random.default_rng(1)
    w = rng.uniform(size=(3, 4, 2))
    data = rng.uniform(size=(30, 2))
    out = batch_epoch(w, data, sigma=1.2)
    winners = np.argmin(((data[:, None, :] - w.reshape(-1, 2)[None]) ** 2).sum(-1), axis=1)
    pos = np.argwhere(np.ones((3, 4)))
    h = np.exp(-((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1) / (2 * 1.2**2))
    weights = h[winners]  # (n, nodes)
    expected = (weights.T @ data) / weights.sum(axis=0)[:, None]
    np.testing.assert_allclose(out.reshape(-1, 2), expected, rtol=1e-12)


def test_batch_training_reaches_online_quality():
    X = planar_dataset()
    online = SOM(12, 12, seed=0, sigma=6.0, sigma_final=1.0).fit(X, epochs=40)
    batch = SOM(12, 12, seed=0, sigma=6.0, sigma_final=1.0).fit(X, mode="batch", epochs=40)
    assert batch.quantization_error(X) < 1.3 * online.quantization_error(X)
    assert batch.topographic_error(X) < 0.1
    # σ follows equation 8 once per epoch: the last epoch used σ̃ + 1 % of the gap
    eta = time_constant_for(40)
    assert batch.sigma_ == pytest.approx(1.0 + 5.0 * (1 - 1 / eta) ** 40, rel=1e-12)
    assert schedule(6.0, 1.0, eta, 40)[-1] == pytest.approx(1.0 + FINAL_GAP * 5.0)


# -- using the map -------------------------------------------------------------------------
def test_complete_predicts_pressures_from_deformation_and_back(trained):
    som, _X = trained
    test = planar_dataset(100, seed=9)
    query = test.copy()
    query[:, :2] = np.nan
    pressures = som.complete(query, on_outside="ignore")[:, :2]
    assert np.abs(pressures - test[:, :2]).mean() < 8.0  # kPa over a 0-100 kPa range
    query = test.copy()
    query[:, 2:] = np.nan
    deformation = som.complete(query, on_outside="ignore")[:, 2:]
    assert np.abs(deformation[:, 0] - test[:, 2]).mean() < 1.5  # mm
    assert np.abs(deformation[:, 1] - test[:, 3]).mean() < 8e-4  # 1/mm


def test_complete_reads_the_unknowns_from_the_bmu_on_known_columns(trained):
    som, _ = trained
    target = np.array(
        [[np.nan, np.nan, 135.0, 0.002], [30.0, np.nan, np.nan, 0.001], [1, 2, 130, 0]]
    )
    out = som.complete(target, method="bmu")
    flat = som.codebook.reshape(-1, 4)
    scaled = (flat - som.offset_) / som.scale_
    for row, known in ((0, [2, 3]), (1, [0, 3])):
        x = (target[row, known] - som.offset_[known]) / som.scale_[known]
        winner = np.argmin(((scaled[:, known] - x) ** 2).sum(axis=1))
        unknown = [c for c in range(4) if c not in known]
        np.testing.assert_allclose(out[row, unknown], flat[winner, unknown])
        np.testing.assert_array_equal(out[row, known], target[row, known])
    np.testing.assert_array_equal(out[2], target[2])


def test_umatrix_hits_and_errors_on_a_hand_made_map():
    som = SOM(2, 2, seed=0)
    som.offset_, som.scale_ = np.zeros(1), np.ones(1)
    som.weights_ = np.array([[[0.0], [1.0]], [[3.0], [10.0]]])
    # node (0,0): neighbours 1.0 (right), 3.0 (down) -> mean 2; (0,1): 1, 9 -> 5
    np.testing.assert_allclose(som.umatrix(), [[2.0, 5.0], [5.0, 8.0]])
    X = np.array([[0.1], [0.9], [1.2], [9.0], [9.5]])
    np.testing.assert_array_equal(som.hits(X), [[1, 2], [0, 2]])
    assert som.quantization_error(X) == pytest.approx((0.1 + 0.1 + 0.2 + 1.0 + 0.5) / 5)
    # on a 2x2 lattice every pair of nodes is 8-adjacent
    assert som.topographic_error(X) == 0.0
    np.testing.assert_allclose(som.component_planes()[0], [[0, 1], [3, 10]])


def test_topographic_error_counts_non_adjacent_second_bmus():
    som = SOM(1, 3, seed=0)
    som.offset_, som.scale_ = np.zeros(1), np.ones(1)
    som.weights_ = np.array([[[0.0], [5.0], [1.0]]])  # a fold: nodes 0 and 2 are close
    assert som.topographic_error(np.array([[0.4], [0.6], [4.0]])) == pytest.approx(2 / 3)


def test_partial_fit_continues_and_adapts_to_a_changed_robot(trained, tmp_path):
    som, X = trained
    som = SOM.load(som.save(tmp_path / "copy"))  # leave the shared fixture untouched
    updates, sigma = som.n_updates_, som.sigma_
    changed = X.copy()
    changed[:, 2] += 3.0  # the robot got 3 mm longer
    before = som.quantization_error(changed)
    som.partial_fit(changed, epochs=5, sigma=2.0, gamma=0.2)
    assert som.n_updates_ == updates + 5 * len(X)
    assert som.sigma_ < 2.0
    assert sigma < 2.0
    assert som.quantization_error(changed) < 0.7 * before


def test_the_progress_bar_does_not_change_the_training():
    X = planar_dataset(30)
    shown = SOM(3, 3).fit(X, epochs=2, progress=True).weights_
    assert np.array_equal(shown, SOM(3, 3).fit(X, epochs=2).weights_)


# -- persistence ---------------------------------------------------------------------------
def test_save_load_round_trip(trained, tmp_path):
    som, X = trained
    path = som.save(tmp_path / "map")
    back = SOM.load(path)
    assert np.array_equal(back.weights_, som.weights_)
    assert np.array_equal(back.scale_, som.scale_)
    query = X[:20].copy()
    query[:, :2] = np.nan
    np.testing.assert_array_equal(back.complete(query), som.complete(query))
    assert (back.sigma_, back.n_updates_, back.eta) == (som.sigma_, som.n_updates_, som.eta)
    assert not np.load(path, allow_pickle=False)["weights"].dtype.hasobject


def test_loading_an_unknown_version_or_a_damaged_file_fails_clearly(trained, tmp_path):
    som, _ = trained
    path = som.save(tmp_path / "map")
    with np.load(path) as archive:
        arrays = dict(archive)
    meta = json.loads(arrays["metadata"].tobytes())
    arrays["metadata"] = np.frombuffer(json.dumps(meta | {"format_version": 99}).encode(), np.uint8)
    np.savez(tmp_path / "future.npz", **arrays)
    with pytest.raises(ValueError, match="version 99"):
        SOM.load(tmp_path / "future.npz")
    (tmp_path / "cut.npz").write_bytes(path.read_bytes()[:500])
    with pytest.raises(ValueError, match=r"cut\.npz"):
        SOM.load(tmp_path / "cut.npz")


def test_a_map_saved_before_the_ridge_parameter_reads_out_as_it_did(trained, tmp_path):
    som, X = trained
    with np.load(som.save(tmp_path / "map")) as archive:
        arrays = dict(archive)
    meta = json.loads(arrays["metadata"].tobytes())
    del meta["params"]["ridge"]  # what a format-5 file holds
    arrays["metadata"] = np.frombuffer(json.dumps(meta | {"format_version": 5}).encode(), np.uint8)
    np.savez(tmp_path / "v5.npz", **arrays)
    old = SOM.load(tmp_path / "v5.npz")
    assert old.ridge == PREVIOUS_RIDGE == 1e-2
    assert som.ridge == "auto"  # 1e-3 for the two known columns of these queries
    query = X[:30].copy()
    query[:, :2] = np.nan
    np.testing.assert_array_equal(old.complete(query), som.complete(query, ridge=1e-2))
    assert np.abs(old.complete(query) - som.complete(query))[:, :2].max() > 1e-6


# -- bad input -------------------------------------------------------------------------------
def test_bad_input_fails_clearly(trained):
    som, X = trained
    with pytest.raises(ValueError, match="4 columns"):
        som.complete(X[:, :3])
    bad = X.copy()
    bad[17, 2] = np.nan
    with pytest.raises(ValueError, match="row 17, column 2"):
        SOM(4, 4).fit(bad)
    bad[17, 2] = np.inf
    with pytest.raises(ValueError, match="row 17"):
        som.complete(bad)
    with pytest.raises(ValueError, match="at least 2 samples"):
        SOM(4, 4).fit(X[:1])
    with pytest.raises(ValueError, match="at least 2 nodes"):
        SOM(0, 5)
    with pytest.raises(ValueError, match="row 0 has no known value"):
        som.complete(np.full((1, 4), np.nan))
    with pytest.raises(ValueError, match="mode"):
        SOM(3, 3).fit(X, mode="stochastic")
    with pytest.raises(ValueError, match="method"):
        som.complete(X, method="knn")
    with pytest.raises(RuntimeError, match="not trained"):
        SOM(3, 3).bmu(X)


def test_on_epoch_sees_every_epoch_and_the_curve_traces_falling_errors():
    X = planar_dataset(150)
    seen = []
    SOM(6, 6).fit(X, epochs=5, on_epoch=lambda e, som: seen.append((e, som.n_updates_)))
    assert seen == [(e, 150 * e) for e in range(1, 6)]
    curve = training_curve(SOM(6, 6, seed=1), X, epochs=9, every=4)
    np.testing.assert_array_equal(curve["epoch"], [4, 8, 9])
    assert np.all(np.diff(curve["seconds"]) > 0)
    assert curve["qe"][-1] < curve["qe"][0]
    batch = training_curve(SOM(6, 6), X, epochs=3, mode="batch")
    np.testing.assert_array_equal(batch["epoch"], [1, 2, 3])


def test_the_fused_four_feature_path_equals_the_general_one():
    # a constant fifth column scales to 0 and stays 0: same winners, same updates
    # (to rounding: the compiler fuses multiply-adds differently in the two loops)
    X = planar_dataset(150, seed=5)
    start = SOM(6, 7, seed=0).fit(X, epochs=1).codebook
    X5 = np.column_stack([X, np.full(len(X), 7.0)])
    start5 = np.concatenate([start, np.full((6, 7, 1), 7.0)], axis=-1)
    four = SOM(6, 7, seed=3, init=start).fit(X, epochs=3)
    five = SOM(6, 7, seed=3, init=start5).fit(X5, epochs=3)
    np.testing.assert_allclose(four.weights_, five.weights_[..., :4], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(four.bmu(X), five.bmu(X5))


# -- scikit-learn conventions and transactions ------------------------------------------------
def test_parameters_round_trip_and_a_clone_is_unfitted():
    som = SOM(5, 6, seed=3, sigma=2.0, gamma=0.2)
    params = som.get_params()
    assert params["rows"] == 5
    assert params["sigma"] == 2.0
    assert params["shape"] is None
    twin = som.clone()
    assert twin.get_params() == params
    assert twin.weights_ is None
    assert som.set_params(gamma=0.4, seed=1) is som
    assert (som.gamma, som.seed) == (0.4, 1)
    with pytest.raises(ValueError, match="unknown SOM parameter 'gama'; valid"):
        som.set_params(gama=0.1)
    with pytest.raises(ValueError, match="gamma must be at most 1"):
        som.set_params(gamma=2.0)
    assert som.gamma == 0.4  # a refused change leaves the parameters as they were
    with pytest.raises(ValueError, match="either rows and cols, or shape"):
        SOM(3, 3, shape=(3, 3))


def test_fit_twice_gives_the_same_map():
    X = planar_dataset(120)
    som = SOM(6, 6, seed=2)
    first = som.fit(X, epochs=3).weights_.copy()
    np.testing.assert_array_equal(som.fit(X, epochs=3).weights_, first)


def test_an_interrupted_fit_or_partial_fit_leaves_the_trained_map_as_it_was(trained):
    som, X = trained
    before = som.state()

    def interrupt(epoch, _som):
        if epoch == 2:
            raise KeyboardInterrupt

    for train in (
        lambda: som.fit(X[:50], epochs=5, on_epoch=interrupt),
        lambda: som.partial_fit(X[:50], epochs=5, on_epoch=interrupt),
    ):
        with pytest.raises(KeyboardInterrupt):
            train()
        assert som.weights_ is before["weights_"]
        assert som.support_ is before["support_"]
        assert som.n_updates_ == before["n_updates_"]


def test_save_never_renames_a_dotted_name(trained, tmp_path):
    som, _ = trained
    first, second = som.save(tmp_path / "model.v1.1"), som.save(tmp_path / "model.v1.2")
    assert (first.name, second.name) == ("model.v1.1.npz", "model.v1.2.npz")
    assert som.save(tmp_path / "m.npz").name == "m.npz"


def test_a_map_saved_in_format_1_loads_and_adapts(trained, tmp_path):
    som, X = trained
    path = som.save(tmp_path / "new")
    with np.load(path) as archive:
        arrays = dict(archive)
    import json

    meta = json.loads(arrays["metadata"].tobytes())
    old = {"format_version": 1, **meta["params"], "dim": meta["dim"]}
    old.update(
        {k: meta[k] for k in ("sigma_current", "gamma_current", "n_updates", "feature_names")}
    )
    del old["shape"]
    arrays["metadata"] = np.frombuffer(json.dumps(old).encode(), dtype=np.uint8)
    del arrays["support"]  # format 1 had none
    np.savez(tmp_path / "v1.npz", **arrays)
    loaded = SOM.load(tmp_path / "v1.npz")
    np.testing.assert_array_equal(loaded.weights_, som.weights_)
    assert loaded.support_ is None
    from pdmap.analysis.recalibration import dynamic_som_update

    dynamic_som_update(loaded, X[:20], epochs=1)  # crashed on a map without support
    assert loaded.support_.shape == (20, 4)


def test_a_map_file_with_nan_weights_or_a_missing_key_is_named(trained, tmp_path):
    som, _ = trained
    path = som.save(tmp_path / "good")
    with np.load(path) as archive:
        arrays = dict(archive)
    arrays["weights"] = arrays["weights"].copy()
    arrays["weights"][0, 0, 0] = np.nan
    np.savez(tmp_path / "nan.npz", **arrays)
    with pytest.raises(ValueError, match=r"nan\.npz: inconsistent map file .*not finite"):
        SOM.load(tmp_path / "nan.npz")
    np.save(tmp_path / "weights.npy", arrays["weights"])
    with pytest.raises(ValueError, match=r"weights\.npy: not a readable pdmap SOM file"):
        SOM.load(tmp_path / "weights.npy")


def test_load_or_fit_reuses_a_map_only_for_the_same_data_parameters_and_options(tmp_path):
    from pdmap.som.files import load_or_fit

    X = planar_dataset(150)
    path = tmp_path / "models" / "som_6x6"
    first, loaded = load_or_fit(path, SOM(6, 6, seed=1), X, epochs=4)
    assert not loaded
    again, loaded = load_or_fit(path, SOM(6, 6, seed=1), X, epochs=4)
    assert loaded
    np.testing.assert_array_equal(again.weights_, first.weights_)
    # the generator continues where training left it: the same partial fit either way
    a = first.partial_fit(X[:40], epochs=2).weights_
    b = again.partial_fit(X[:40], epochs=2).weights_
    np.testing.assert_array_equal(a, b)
    for other in (
        lambda: load_or_fit(path, SOM(6, 6, seed=1, sigma_final=0.5), X, epochs=4),
        lambda: load_or_fit(path, SOM(6, 6, seed=1), X[:-1], epochs=4),
        lambda: load_or_fit(path, SOM(6, 6, seed=1), X, epochs=5),
    ):
        assert other()[1] is False  # another parameter, other data, another option: retrained


def test_a_lattice_changed_on_a_fitted_map_unfits_it_and_load_finds_npz(tmp_path):
    X = planar_dataset(60)
    som = SOM(shape=(4, 6), seed=0).fit(X, epochs=2)
    som.save(tmp_path / "model")
    assert SOM.load(tmp_path / "model").lattice.shape == (4, 6)  # .npz added as save adds it
    som.set_params(shape=(6, 4))
    with pytest.raises(RuntimeError, match="not trained yet"):
        som.hits(X)
    from pdmap.som.files import load_or_fit

    assert load_or_fit(tmp_path / "m3", SOM(shape=[3, 4], seed=0), X, epochs=1)[1] is False
    assert load_or_fit(tmp_path / "m3", SOM(shape=(3, 4), seed=0), X, epochs=1)[1] is True
    with pytest.raises(ValueError, match="offset_ and scale_ must hold 4 values"):
        SOM.from_state({**som.clone().fit(X, epochs=1).state(), "offset_": np.zeros(3)})


def test_default_epochs_are_100_for_small_data_and_fewer_for_large():
    from pdmap.som.estimator import default_epochs

    assert default_epochs(734) == 100
    assert default_epochs(2000) == 100
    assert default_epochs(4000) == 50  # 200,000 updates
    assert default_epochs(35_000) == 10  # at least 10 epochs
    assert default_epochs(10**7) == 10
    X = np.random.default_rng(0).uniform(size=(300, 3))
    np.testing.assert_array_equal(
        SOM(5, 5, seed=1, smoothing=None).fit(X).weights_,
        SOM(5, 5, seed=1, smoothing=None).fit(X, epochs=100).weights_,
    )


def test_smoothing_scores_at_most_its_cap_of_each_fold_evenly():
    from pdmap.som import smoothing

    rows = np.arange(1000.0)[:, None]
    kept = smoothing._evenly(rows)
    assert len(kept) == smoothing.MAX_SCORED_PER_FOLD
    assert kept[0, 0] == 0.0
    assert kept[-1, 0] == 999.0
    assert np.all(np.diff(kept[:, 0]) >= 4)
    np.testing.assert_array_equal(smoothing._evenly(rows[:150]), rows[:150])


def test_a_long_fit_shows_its_progress_and_a_short_one_does_not(monkeypatch, capsys):
    from pdmap.som import estimator

    X = np.random.default_rng(0).random((40, 3))
    SOM(4, 4, smoothing=None).fit(X, epochs=3)
    assert "SOM online" not in capsys.readouterr().err  # 1,920 node updates: no bar
    monkeypatch.setattr(estimator, "PROGRESS_AFTER_NODE_UPDATES", 1000)
    SOM(4, 4, seed=1, smoothing=None).fit(X, epochs=3)  # (a seed of its own: not recalled)
    assert "SOM online" in capsys.readouterr().err
    SOM(4, 4, seed=2, smoothing=None).fit(X, epochs=3, progress=False)
    assert "SOM online" not in capsys.readouterr().err
