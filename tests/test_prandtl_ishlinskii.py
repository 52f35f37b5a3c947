"""The Prandtl-Ishlinskii model: play operators by hand, Kuhnen's inverse round trip, a fit that finds a known play."""

import numpy as np
import pytest

from pdmap import prandtl_ishlinskii as pi


def test_play_operator_by_hand():
    # threshold 1 from rest at 0: up to 3 (output follows x - 1), back to 1.5 (inside the band)
    out = pi.play([0.0, 1.0, 2.0, 3.0, 2.0, 1.5, 0.0], [0.0, 1.0], initial=[0.0, 0.0])
    np.testing.assert_allclose(out[:, 0], [0, 1, 2, 3, 2, 1.5, 0])
    np.testing.assert_allclose(out[:, 1], [0, 0, 1, 2, 2, 2, 1])


def _clip_play(x, r, initial):
    """The play operator as NumPy defines it, one np.clip per sample."""
    state, out = np.array(initial, dtype=float), np.empty((len(x), len(r)))
    for t, value in enumerate(x):
        state = np.clip(state, value - r, value + r)
        out[t] = state
    return out


@pytest.mark.parametrize("trial", range(40))
def test_the_compiled_play_has_np_clips_bits_signed_zeros_too(trial):
    rng = np.random.default_rng(trial)
    n, m = int(rng.integers(1, 200)), int(rng.integers(1, 12))
    x = np.round(rng.normal(0, 20, n), int(rng.integers(0, 3)))
    x[rng.random(n) < 0.3] = 0.0
    x = -x if trial % 2 else x  # negative zeros among the inputs half the time
    r = np.abs(np.round(rng.normal(0, 5, m), 1))
    r[0] = 0.0
    initial = np.round(rng.normal(0, 10, m)) * (-0.0 if trial % 3 == 0 else 1.0)
    compiled = pi.play(x, r, initial)
    assert compiled.tobytes() == _clip_play(x, r, initial).tobytes()
    assert pi.play(x, r).tobytes() == _clip_play(x, r, np.full(m, x[0])).tobytes()


def test_a_single_play_is_a_backlash_with_branches_2r_apart():
    model = pi.PrandtlIshlinskii((0.0, 5.0), (0.0 + 1e-9, 1.0 - 1e-9))
    up = np.linspace(0, 50, 51)
    y = model(np.concatenate([up, up[::-1]]), initial=[0.0, 0.0])
    # at x = 25 going up y = 20, going down y = 30
    assert y[25] == pytest.approx(20.0, abs=1e-6)
    assert y[51 + 25] == pytest.approx(30.0, abs=1e-6)


@pytest.mark.parametrize("split", [0, 120, 299])
def test_kuhnen_inverse_undoes_the_model_from_any_state(split):
    rng = np.random.default_rng(3)
    model = pi.PrandtlIshlinskii((0.0, 2.0, 5.0, 9.0), (0.4, 0.3, 0.2, 0.1))
    x = np.cumsum(rng.normal(0.0, 3.0, 300))
    y = model(x, initial=np.zeros(4))
    inverse = model.inverse()
    states = model.states(x[:split], initial=np.zeros(4))[-1] if split else np.zeros(4)
    back = inverse(y[split:], initial=model.inverse_states(states))
    np.testing.assert_allclose(back, x[split:], atol=1e-9)


def test_inverse_thresholds_and_weights_by_hand():
    # r' = (0, w0 (r1 - r0)) = (0, 0.5 * 4); w' = (1/w0, -w1 / ((w0 + w1) w0))
    inverse = pi.PrandtlIshlinskii((0.0, 4.0), (0.5, 0.5)).inverse()
    np.testing.assert_allclose(inverse.thresholds, [0.0, 2.0])
    np.testing.assert_allclose(inverse.weights, [2.0, -1.0])


def test_bad_models_are_refused():
    with pytest.raises(ValueError, match="start at 0"):
        pi.PrandtlIshlinskii((1.0, 2.0), (0.5, 0.5))
    with pytest.raises(ValueError, match="equal"):
        pi.PrandtlIshlinskii((0.0, 2.0), (1.0,))
    with pytest.raises(ValueError, match="not invertible"):
        pi.PrandtlIshlinskii((0.0, 2.0), (0.0, 1.0)).inverse()
    with pytest.raises(ValueError, match="finite"):
        pi.play([0.0, np.nan], [0.0])


def test_fit_finds_a_known_play_and_compensates_it():
    """Shapes that are a smooth function of one play of half-width 6 kPa per channel:
    the fitted y must follow that play, and the command for a wanted y must reach it."""
    rng = np.random.default_rng(0)
    waypoints = rng.uniform(0, 100, (40, 2))
    p = np.vstack(
        [
            np.linspace(a, b, 12)
            for a, b in zip([np.zeros(2), *waypoints[:-1]], waypoints, strict=True)
        ]
    )
    truth = np.column_stack([pi.play(p[:, c], [6.0], initial=[0.0])[:, 0] for c in range(2)])
    shapes = np.column_stack([truth[:, 0] + 0.5 * truth[:, 1], truth[:, 0] - truth[:, 1]])
    compensation = pi.fit(p, shapes, thresholds_kpa=(0.0, 2.0, 4.0, 6.0, 8.0, 12.0), creep=False)
    y = compensation.effective(p)
    assert np.sqrt(np.mean((y - truth) ** 2)) < 0.6  # kPa, of branches 12 kPa apart
    command = compensation.command(p, truth[-1] + [-10.0, 10.0])
    reached = compensation.effective(np.vstack([p, command]))[-1]
    np.testing.assert_allclose(reached, truth[-1] + [-10.0, 10.0], atol=1e-6)


def test_fit_refuses_bad_input():
    p = np.zeros((30, 2))
    with pytest.raises(ValueError, match="shapes must be finite"):
        pi.fit(p, np.full((30, 2), np.nan))
    with pytest.raises(ValueError, match="series has"):
        pi.fit(p, np.zeros((30, 2)), series=np.zeros(29))
    with pytest.raises(ValueError, match="comes back"):
        pi.fit(p, np.zeros((30, 2)), series=np.repeat([0, 1, 0], 10))
    with pytest.raises(ValueError, match="not finite"):
        pi.fit(np.full((30, 2), np.inf), np.zeros((30, 2)))
    with pytest.raises(ValueError, match="at least 20 rows"):
        pi.fit(p[:5], np.zeros((5, 2)))
    with pytest.raises(ValueError, match="start at 0 and increase"):
        pi.fit(p, np.zeros((30, 2)), thresholds_kpa=(0.0, 5.0, 2.0))
    with pytest.raises(TypeError, match="thresholds must be a list"):
        pi.fit(p, np.zeros((30, 2)), thresholds_kpa=5.0)


def test_constant_shapes_give_no_plays_not_the_optimiser_start():
    p = np.cumsum(np.random.default_rng(2).uniform(-3, 3, (200, 2)), axis=0) % 100
    compensation = pi.fit(p, np.ones((200, 2)))
    for model in compensation.models:
        assert model.weights[0] == 1.0


def test_states_of_the_wrong_length_or_not_finite_are_refused():
    model = pi.PrandtlIshlinskii((0.0, 5.0), (0.5, 0.5))
    with pytest.raises(ValueError, match="2 finite play states"):
        model.inverse_states([1.0])
    with pytest.raises(ValueError, match="2 finite play states"):
        model([1.0, 2.0], initial=[np.nan, 0.0])
    with pytest.raises(ValueError, match="thresholds must be finite"):
        pi.PrandtlIshlinskii((0.0, np.nan), (0.5, 0.5))
    assert pi.PrandtlIshlinskii([0, 5], [0.5, 0.5]) == model  # lists are stored as tuples


def test_fit_without_hysteresis_in_the_data_is_the_identity():
    """A robot whose shape is a smooth function of the present pressures, plus noise: the
    cross-validated choice keeps no play, so the compensation changes nothing."""
    rng = np.random.default_rng(1)
    runs = [np.cumsum(rng.uniform(-4, 4, (300, 2)), axis=0) % 100 for _ in range(2)]
    p = np.vstack(runs)
    shapes = np.column_stack([p[:, 0] + 0.3 * p[:, 1], p[:, 0] - p[:, 1] ** 1.2])
    shapes += rng.normal(0, 0.5, shapes.shape)
    compensation = pi.fit(p, shapes, series=np.repeat([0, 1], 300))
    for model in compensation.models:
        np.testing.assert_array_equal(model.weights, [1.0] + [0.0] * (len(model.weights) - 1))
    np.testing.assert_allclose(compensation.effective(runs[0]), runs[0])


def test_fit_finds_a_known_creep_and_a_move_reaches_the_wanted_pressures():
    """A play of 6 kPa, then 30 % of the response settling with τ = 2 s (sampled at 4 Hz):
    the fit recovers β and τ, and the command for a wanted u, made by a ramp and a hold,
    reaches it."""
    from pdmap.acquisition import babbling

    runs = [babbling.waypoint_babbling(600, seed=k)[1] for k in range(2)]
    truth_model = pi.PressureCompensation(
        (pi.PrandtlIshlinskii((0.0, 6.0), (0.02, 0.98)),) * 2, pi.Creep(0.3, 2.0), 0.25
    )
    u = np.vstack([truth_model.effective(run) for run in runs])
    shapes = np.column_stack([u[:, 0] + 0.5 * u[:, 1], u[:, 0] - u[:, 1]])
    fitted = pi.fit(np.vstack(runs), shapes, np.repeat([0, 1], 600), (0.0, 2.0, 4.0, 6.0, 8.0))
    assert fitted.creep.fraction == pytest.approx(0.3, abs=0.03)
    assert fitted.creep.time_constant_s == pytest.approx(2.0, rel=0.15)

    def move(start, end):
        return babbling.ramp(start, end, 4.0, 8.0, hold_s=1.0)

    past = runs[0][:300]
    wanted = np.array([30.0, 70.0])
    command = fitted.command(past, wanted, move)
    reached = truth_model.effective(np.vstack([past, move(past[-1], command)]))[-1]
    np.testing.assert_allclose(reached, wanted, atol=0.5)
    # a move that returns no run of samples is refused, not read as one
    for bad, message in (
        (lambda _a, _b: np.full((3, 2), np.nan), "not finite"),
        (lambda _a, _b: np.zeros(4), "must be a run"),
        (lambda _a, _b: np.zeros((3, 3)), "must be a run"),
    ):
        with pytest.raises(ValueError, match=message):
            fitted.command(past, wanted, bad)


@pytest.mark.parametrize("creep", [True, False])
def test_the_fit_objectives_gradient_is_exact(creep):
    """The variable-projection gradient of the fit's error equals central differences of
    the error itself to 1e-6 (relative), with and without creep, over two runs, on a
    subset of the rows."""
    rng = np.random.default_rng(3)
    p = np.abs(np.cumsum(rng.normal(0.0, 3.0, (300, 2)), axis=0)) % 100.0
    r = np.array(pi.THRESHOLDS_KPA)
    features = np.stack([pi.play(p[:, c], r, initial=np.zeros(len(r))) for c in range(2)])
    shapes = np.column_stack([np.sin(p[:, 0] / 40.0) + p[:, 1] / 90.0, p[:, 0] * p[:, 1] / 1e4])
    fit = pi._WeightFit(features, shapes, 3, np.array([0, 170, 300]), 0.25 if creep else None)
    theta = rng.normal(0.0, 1.0, 2 * len(r) + (2 if creep else 0))
    if creep:
        theta[-2:] = [0.2, np.log(1.5)]
    rows = np.arange(300) % 3 != 0
    error, gradient = fit.error_and_gradient(theta, rows)
    assert error == pytest.approx(fit.error(fit.unpack(theta), rows, rows), rel=1e-12)
    step = 1e-6
    numeric = [
        (fit.error_and_gradient(theta + e, rows)[0] - fit.error_and_gradient(theta - e, rows)[0])
        / (2 * step)
        for e in np.eye(len(theta)) * step
    ]
    np.testing.assert_allclose(gradient, numeric, rtol=0, atol=1e-6 * np.abs(numeric).max())


def test_a_fit_made_before_is_recalled_and_anything_it_reads_makes_a_new_one(monkeypatch):
    """Two predictors fitted to one babbling (notebook 09's play map and its polynomial)
    share one fit; each input of the fit is part of its key."""
    from pdmap.acquisition import babbling

    p = babbling.waypoint_babbling(300, seed=4)[1]
    truth = pi.PressureCompensation((pi.PrandtlIshlinskii((0.0, 6.0), (0.3, 0.7)),) * 2)
    u = truth.effective(p)
    shapes = np.column_stack([u[:, 0] + 0.5 * u[:, 1], u[:, 0] - u[:, 1]])
    monkeypatch.setattr(pi, "_FITS", pi.Kept(4))
    fitted = []
    real = pi._fit
    monkeypatch.setattr(pi, "_fit", lambda *a: fitted.append(a) or real(*a))
    first = pi.fit(p, shapes, creep=False)
    assert pi.fit(p, shapes, creep=False) is first
    assert len(fitted) == 1
    nudged = shapes.copy()
    nudged[0, 0] += 1e-9
    for again in (
        pi.fit(p, nudged, creep=False),
        pi.fit(p, shapes),
        pi.fit(p, shapes, creep=False, dt_s=0.5),
        pi.fit(p, shapes, creep=False, degree=3),
        pi.fit(p, shapes, np.repeat([0, 1], 150), creep=False),
        pi.fit(p, shapes, thresholds_kpa=(0.0, 3.0, 6.0), creep=False),
    ):
        assert again is not first
    assert len(fitted) == 7
