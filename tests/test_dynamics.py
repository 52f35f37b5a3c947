"""Valve lag, hysteresis and creep of the simulated rig."""

import numpy as np
import pytest

from pdmap.physics.dynamics import Dynamics, PlayOperator, SegmentSimulation, Valve
from pdmap.physics.robot import SimulatedSegment


def triangle(peak_kpa, n_steps):
    up = np.linspace(0, peak_kpa, n_steps // 2 + 1)
    return np.concatenate([up, up[-2::-1]])


def planar_p1_ramp(sim, peak_kpa=100.0, n_steps=200, dt_s=0.5):
    p1 = triangle(peak_kpa, n_steps)
    out = sim.run(np.column_stack([p1, np.zeros_like(p1), np.zeros_like(p1)]), dt_s)
    return p1, out


@pytest.fixture(scope="module")
def segment():
    return SimulatedSegment.with_fabrication_errors(seed=2)


@pytest.mark.parametrize("half_width", [2.0, 5.0])
def test_up_and_down_ramps_differ_by_the_set_width(segment, half_width):
    dyn = Dynamics(valve_lag=False, creep=False, hysteresis_half_width_kpa=half_width)
    p1, out = planar_p1_ramp(SegmentSimulation(segment, dyn))
    n = len(p1) // 2
    up, down = n // 2, n + n // 2  # both at p1 = 50 kPa
    assert p1[up] == pytest.approx(p1[down])
    # the pressure that would hold each measured shape, by the exact inverse
    q_up, q_down = out["q"][up], out["q"][down]
    p_up = segment.planar_pressures(q_up[0], -q_up[1])[0]
    p_down = segment.planar_pressures(q_down[0], -q_down[1])[0]
    assert p_down - p_up == pytest.approx(2 * half_width, abs=1e-6)
    assert -q_up[1] < -q_down[1]  # less bent on the way up


def test_without_hysteresis_the_branches_coincide(segment):
    dyn = Dynamics(valve_lag=False, creep=False, hysteresis=False)
    p1, out = planar_p1_ramp(SegmentSimulation(segment, dyn))
    n = len(p1) // 2
    np.testing.assert_allclose(out["q"][n // 2], out["q"][n + n // 2], rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(out["p_effective_kpa"][:, 0], p1)


def test_play_operator_is_rate_independent():
    x = np.concatenate([np.linspace(0, 10, 11), np.linspace(10, 0, 11)])
    fast, slow = PlayOperator(1.0, 1), PlayOperator(1.0, 1)
    y_fast = [fast.step([v])[0] for v in x]
    y_slow = [slow.step([v])[0] for v in np.repeat(x, 7)][6::7]
    np.testing.assert_allclose(y_fast, y_slow)
    assert y_fast[10] == pytest.approx(9.0)
    assert y_fast[13] == pytest.approx(9.0)  # x = 8, inside the dead band after reversal: held
    assert y_fast[15] == pytest.approx(7.0)  # x = 6: dragged down, one half-width above x


def test_valve_is_a_first_order_lag_with_a_slew_limit():
    valve = Valve(time_constant_s=0.1, slew_kpa_per_s=1e9, n_chambers=1)
    after_tau = [valve.step([10.0], 0.001)[0] for _ in range(100)][-1]
    assert after_tau == pytest.approx(10 * (1 - np.exp(-1)), rel=1e-9)
    slow = Valve(time_constant_s=0.1, slew_kpa_per_s=50.0, n_chambers=1)
    assert slow.step([100.0], 0.1)[0] == pytest.approx(5.0)  # capped at 50 kPa/s


def test_creep_settles_a_step_slowly_to_the_steady_state(segment):
    dyn = Dynamics(valve_lag=False, hysteresis=False, creep_fraction=0.2, creep_time_constant_s=2.0)
    sim = SegmentSimulation(segment, dyn)
    q_rest = segment.equilibrium(np.zeros(3))
    q_final = segment.equilibrium([80.0, 0.0, 0.0])
    trace = np.array([sim.step([80.0, 0.0, 0.0], 0.1)[2] for _ in range(200)])
    gap = (trace - q_final) / (q_rest - q_final)
    t = 0.1 * np.arange(1, 201)
    for component in range(3):  # each coordinate: 80 % at once, 20 % with τ = 2 s
        np.testing.assert_allclose(gap[:, component], 0.2 * np.exp(-t / 2.0), atol=1e-7)


def test_negative_commands_are_treated_as_vented(segment):
    sim = SegmentSimulation(segment, Dynamics.off())
    p_valve, _, q = sim.step([-20.0, 0.0, 0.0], 0.1)
    np.testing.assert_allclose(p_valve, 0.0)
    np.testing.assert_allclose(q, segment.equilibrium(np.zeros(3)))


def _stepped_as_numpy(segment, dynamics, commands, dt_s):
    """SegmentSimulation.run as it was written in NumPy, one step at a time: the reference
    its compiled loops must equal bit for bit."""
    valve_out, play_out = np.zeros(3), np.zeros(3)
    q_static0 = segment.equilibrium(np.zeros(3))
    slow = q_static0.copy()
    commands = np.clip(commands, 0.0, None)
    p_valve, p_eff = np.empty_like(commands), np.empty_like(commands)
    for i, command in enumerate(commands):
        if dynamics.valve_lag:
            lagged = command + (valve_out - command) * np.exp(
                -dt_s / dynamics.valve_time_constant_s
            )
            limit = dynamics.valve_slew_kpa_per_s * dt_s
            valve_out = valve_out + np.clip(lagged - valve_out, -limit, limit)
        p_valve[i] = valve_out if dynamics.valve_lag else command
        if dynamics.hysteresis:
            h = dynamics.hysteresis_half_width_kpa
            play_out = np.clip(play_out, p_valve[i] - h, p_valve[i] + h)
        p_eff[i] = play_out if dynamics.hysteresis else p_valve[i]
    q_static = segment.equilibrium(p_eff, start=q_static0)
    q = q_static.copy()
    decay, beta = np.exp(-dt_s / dynamics.creep_time_constant_s), dynamics.creep_fraction
    for i, target in enumerate(q_static if dynamics.creep else []):
        slow = target + (slow - target) * decay
        q[i] = (1 - beta) * target + beta * slow
    return p_valve, p_eff, q


@pytest.mark.parametrize(
    "dynamics",
    [Dynamics(), Dynamics(valve_slew_kpa_per_s=30.0, hysteresis_half_width_kpa=7), Dynamics.off()],
)
def test_the_compiled_steps_are_numpys_bit_for_bit(segment, dynamics):
    rng = np.random.default_rng(3)
    commands = np.vstack([rng.uniform(-5, 100, (60, 3)), np.zeros((5, 3)), np.full((5, 3), 40.0)])
    expected = _stepped_as_numpy(segment, dynamics, commands, 0.25)
    ran = SegmentSimulation(segment, dynamics).run(commands, 0.25)
    for key, want in zip(("p_valve_kpa", "p_effective_kpa", "q"), expected, strict=True):
        np.testing.assert_array_equal(ran[key], want)
        assert np.array_equal(np.signbit(ran[key]), np.signbit(want))
    # a NaN stays NaN in the valve and the play (np.clip's rule), and the states keep it
    valve, play = Valve(0.1, 400.0, 2), PlayOperator(3.0, 2)
    assert np.isnan(valve.run([[np.nan, 1.0], [5.0, 5.0]], 0.1)[:, 0]).all()
    assert np.isnan(play.run([[np.nan, 1.0], [5.0, 5.0]])[:, 0]).all()
    with pytest.raises(ValueError, match="3 chamber pressures"):
        SegmentSimulation(segment, dynamics).run(np.zeros((4, 2)), 0.25)


def test_a_state_set_as_whole_numbers_is_stepped_as_floats():
    """A valve or play whose state a user set to integers steps as if it were floats (the
    compiled loops would otherwise write into an integer array)."""
    valve, reference = Valve(0.1, 400.0, 2), Valve(0.1, 400.0, 2)
    valve.output_kpa, reference.output_kpa = np.array([10, 20]), np.array([10.0, 20.0])
    np.testing.assert_array_equal(
        valve.run([[15.5, 0.5]], 0.05), reference.run([[15.5, 0.5]], 0.05)
    )
    play = PlayOperator(2.0, 1)
    play.output = [3]
    assert play.step([10.25])[0] == 8.25
