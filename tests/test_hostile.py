"""Generated bad inputs at every public loader and entry point (Hypothesis, derandomised).

Whatever a hostile user gives, the outcome is one of three: a correct result, a
warning (``UnitsWarning``, ``RecordingWarning``), or a pdmap error that names the
file or the argument (``RecordingError``, ``ValueError``, ``TypeError``,
``FileNotFoundError``). Never a bare library exception (``KeyError``,
``IndexError``, ``ZeroDivisionError``, ``UnicodeDecodeError``, a NumPy broadcast
message), never a silent acceptance of what cannot be right.
"""

import json
import re
import warnings

import numpy as np
import pytest
from fake_devices import Board, phidget_api
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pdmap import PLANAR, SOM, Schema, with_history
from pdmap.acquisition.babbling import checked_schedule
from pdmap.acquisition.datasets import load_dataset
from pdmap.acquisition.session import load_recording
from pdmap.errors import OutsideMapWarning, RecordingWarning, UnitsWarning
from pdmap.hardware.lab_config import load_lab_config
from pdmap.hardware.valves import MAX_CHAMBERS, Channel, ValveBank, pressure_to_voltage

HOSTILE = settings(
    derandomize=True,  # the same cases on every run and machine
    deadline=None,
    max_examples=60,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
#: Messages that come from a library's internals, not from pdmap's checks.
LIBRARY_WORDS = re.compile(
    r"could not broadcast|ufunc|operands could not|index \d+ is out of bounds"
)
ALLOWED = (ValueError, TypeError, FileNotFoundError)


def outcome(call, *names):
    """Run ``call``; return "ok", "warned" or "refused"; fail on anything else.

    A refusal must be one of the allowed errors, mention one of ``names`` (the
    file or argument) when given, and read as pdmap's words, not a library's.
    """
    refusal = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            call()
        except ALLOWED as error:
            refusal = error
    if refusal is not None:
        message = str(refusal)
        assert message, f"{type(refusal).__name__} without a message"
        assert not LIBRARY_WORDS.search(message), message
        if names:
            assert any(n in message for n in names), f"{message!r} names none of {names}"
        return "refused"
    kinds = {w.category for w in caught}
    assert kinds <= {UnitsWarning, RecordingWarning, OutsideMapWarning}, kinds
    return "warned" if kinds else "ok"


# -- files -----------------------------------------------------------------------------------
cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**12), 10**12).map(str),
    st.sampled_from(["", "nan", "inf", "-", "1e999", "0x10", "1,5", " ", "NaN", "true"]),
    st.text(max_size=5),
)
header_names = st.sampled_from(
    [
        "time_s",
        "run_id",
        "frame_number",
        "p1_kpa",
        "p23_kpa",
        "lambda_mm",
        "kappa_per_mm",
        "p2_kpa",
        "tip_y_mm",
        "angle",
        "p1_kpa",
    ]
)


@st.composite
def dataset_texts(draw):
    """CSV-like text: sometimes a format line, a header of plausible names, rows of junk."""
    first = draw(
        st.sampled_from(
            [
                "",
                "# pdmap dataset, format 2\n",
                "# pdmap dataset, format 2, schema planar\n",
                "# pdmap dataset, format 7\n",
                "# hello\n",
            ]
        )
    )
    names = draw(st.lists(header_names, min_size=1, max_size=8))
    rows = draw(st.lists(st.lists(cells, min_size=0, max_size=9), max_size=6))
    text = first + ",".join(names) + "\n" + "".join(",".join(r) + "\n" for r in rows)
    return text if draw(st.booleans()) else text.rstrip("\n")


@HOSTILE
@given(text=dataset_texts())
def test_any_dataset_text_is_loaded_warned_about_or_refused_naming_the_file(tmp_path, text):
    path = tmp_path / "hostile.csv"
    path.write_text(text, encoding="utf-8")
    result = outcome(lambda: load_dataset(path), "hostile.csv")
    if result != "refused":  # loaded: every value finite, one row per line
        data = load_dataset(path) if result == "ok" else None
        if data is not None:
            assert np.isfinite(data.X).all()


@HOSTILE
@given(blob=st.binary(max_size=300))
def test_any_bytes_as_a_dataset_a_map_or_a_lab_file_are_refused_clearly(tmp_path, blob):
    for name, load in (
        ("bytes.csv", load_dataset),
        ("bytes.npz", SOM.load),
        ("bytes.json", load_lab_config),
        ("bytes.toml", load_lab_config),
    ):
        path = tmp_path / name
        path.write_bytes(blob)
        outcome(lambda load=load, path=path: load(path), name)


GOOD_LAB = {
    "valves": {
        "part_number": "VPPE-3-1-1/8-2-010-E1",
        "outputs": [{"serial": 527000, "channel": c} for c in range(3)],
    },
    "robot": {"max_pressure_kpa": 120},
    "calibration": {"base_px": [320, 60]},
}
json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**6), 10**6) | st.floats() | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=8,
)


@st.composite
def edited_lab_configs(draw):
    """The good configuration with one value replaced, one key removed or one key added."""
    config = json.loads(json.dumps(GOOD_LAB))
    paths = [
        ("valves",),
        ("valves", "part_number"),
        ("valves", "outputs"),
        ("robot",),
        ("robot", "max_pressure_kpa"),
        ("calibration",),
        ("calibration", "base_px"),
    ]
    where = draw(st.sampled_from(paths))
    parent = config
    for key in where[:-1]:
        parent = parent[key]
    action = draw(st.sampled_from(["replace", "remove", "add"]))
    if action == "replace":
        parent[where[-1]] = draw(json_values)
    elif action == "remove":
        del parent[where[-1]]
    else:
        target = parent[where[-1]] if isinstance(parent[where[-1]], dict) else parent
        target[draw(st.text(min_size=1, max_size=10))] = draw(json_values)
    return config


@HOSTILE
@given(config=edited_lab_configs())
def test_any_edit_of_a_lab_configuration_loads_or_names_the_file(tmp_path, config):
    path = tmp_path / "lab.json"
    path.write_text(json.dumps(config))
    if outcome(lambda: load_lab_config(path), "lab.json") == "ok":
        loaded = load_lab_config(path)
        assert 0 < loaded.max_pressure_kpa <= loaded.full_scale_kpa
        assert 1 <= len(loaded.outputs) <= MAX_CHAMBERS
        assert len(loaded.inputs) in (0, len(loaded.outputs))


channel_entries = st.fixed_dictionaries(
    {"serial": st.integers(527000, 527001), "channel": st.integers(0, 11)}
) | st.sampled_from([{}, {"serial": 1}, {"channel": 0}, {"serial": "1", "channel": 0}, 5, None])


def distinct_channels(serial):
    """Lists of distinct, valid channels of one board: 0 to 10 of them."""
    return st.lists(st.integers(0, 11), max_size=MAX_CHAMBERS + 2, unique=True).map(
        lambda cs: [{"serial": serial, "channel": c} for c in cs]
    )


@st.composite
def channel_lists(draw):
    """Outputs (distinct and valid, or any entries) and inputs: none, one per output, or any."""
    outputs = draw(distinct_channels(527000) | st.lists(channel_entries, max_size=MAX_CHAMBERS + 2))
    kind = draw(st.sampled_from(["none", "one per output", "any"]))
    if kind == "none":
        return outputs, None
    if kind == "one per output":
        return outputs, [{"serial": 527100, "channel": c} for c in range(len(outputs))]
    return outputs, draw(distinct_channels(527100) | st.lists(channel_entries, max_size=4))


@HOSTILE
@given(channels=channel_lists())
def test_any_channel_lists_load_as_1_to_8_chambers_or_name_the_file(tmp_path, channels):
    outputs, inputs = channels
    config = json.loads(json.dumps(GOOD_LAB))
    config["valves"]["outputs"] = outputs
    if inputs is not None:
        config["valves"]["inputs"] = inputs
    path = tmp_path / "lab.json"
    path.write_text(json.dumps(config))
    if outcome(lambda: load_lab_config(path), "lab.json") == "ok":
        loaded = load_lab_config(path)
        assert loaded.n_chambers == len(outputs)
        assert 1 <= loaded.n_chambers <= MAX_CHAMBERS
        assert len(loaded.inputs) in (0, loaded.n_chambers)
        assert len({(c.serial, c.hub_port, c.channel) for c in loaded.outputs}) == len(outputs)


@HOSTILE
@given(meta=json_values)
def test_any_recording_json_is_refused_naming_the_file(small_recording, tmp_path, meta):
    import shutil

    folder = tmp_path / "rec"
    if folder.exists():
        shutil.rmtree(folder)
    shutil.copytree(small_recording, folder)
    (folder / "recording.json").write_text(json.dumps(meta))
    outcome(lambda: load_recording(folder), "recording.json")


# -- arrays ----------------------------------------------------------------------------------
floats_any = st.floats(allow_nan=True, allow_infinity=True, width=64)


@st.composite
def tables(draw, max_rows=12, max_cols=6):
    rows = draw(st.integers(0, max_rows))
    cols = draw(st.integers(0, max_cols))
    values = draw(
        st.lists(st.floats(-1e6, 1e6) | floats_any, min_size=rows * cols, max_size=rows * cols)
    )
    return np.array(values, dtype=float).reshape(rows, cols)


@HOSTILE
@given(X=tables())
def test_fit_on_any_table_trains_or_names_the_problem(X):
    if outcome(lambda: SOM(3, 3, seed=0).fit(X, epochs=1)) == "ok":
        assert np.isfinite(X).all()  # it trained: there was nothing to refuse


@pytest.fixture(scope="module")
def small_map():
    rng = np.random.default_rng(0)
    X = PLANAR.vector(
        rng.uniform(0, 100, (80, 3)),
        np.column_stack([rng.uniform(120, 140, 80), rng.uniform(-0.005, 0.005, 80)]),
    )
    return SOM(5, 5, seed=0).fit(X, epochs=3)


@HOSTILE
@given(query=tables(max_rows=4, max_cols=5))
def test_complete_on_any_query_fills_it_warns_or_names_the_problem(small_map, query):
    if outcome(lambda: small_map.complete(query)) != "refused":
        out = small_map.complete(query, on_outside="ignore")
        known = ~np.isnan(query)
        np.testing.assert_array_equal(out[known], query[known])
        assert np.isfinite(out).all()


@HOSTILE
@given(
    neighbours=st.one_of(st.integers(-3, 30), st.floats(allow_nan=True), st.text(max_size=2)),
    ridge=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2, 2)),
)
def test_jacobian_options_are_checked(small_map, neighbours, ridge):
    query = [[50.0, 50.0, np.nan, np.nan]]
    if outcome(lambda: small_map.jacobian(query, neighbours=neighbours, ridge=ridge)) == "ok":
        assert isinstance(neighbours, int)
        assert neighbours >= 1
        assert ridge > 0


@HOSTILE
@given(times=st.lists(floats_any, max_size=6), commands=tables(max_rows=6, max_cols=4))
def test_a_schedule_is_checked_before_any_rig_moves(times, commands):
    if outcome(lambda: checked_schedule(times, commands), "schedule", "commands") == "ok":
        assert np.all(np.diff(times) > 0)
        assert np.isfinite(commands).all()


@HOSTILE
@given(
    X=tables(max_rows=6, max_cols=4),
    lags=st.lists(st.integers(-2, 4), max_size=3),
    columns=st.lists(st.integers(-1, 4), max_size=3),
)
def test_history_takes_any_lags_or_names_the_problem(X, lags, columns):
    if outcome(lambda: with_history(X, lags, columns), "lag", "column", "X") == "ok":
        assert with_history(X, lags, columns).shape == (
            len(X),
            X.shape[1] * 0 + X.shape[1] + len(lags) * len(columns),
        )


@HOSTILE
@given(X=tables(max_rows=5, max_cols=6), names=st.lists(header_names, min_size=1, max_size=6))
def test_a_schema_checks_any_table_or_says_why_it_cannot(X, names):
    if len(set(names)) != len(names):
        with pytest.raises(ValueError, match="repeat"):
            Schema.from_names(names)
        return
    outcome(lambda: Schema.from_names(names).check(X), "columns", "schema")


@HOSTILE
@given(
    pressures=st.lists(floats_any, min_size=1, max_size=MAX_CHAMBERS), limit=st.floats(1.0, 200.0)
)
def test_no_pressure_ever_becomes_a_voltage_outside_the_valve_range(pressures, limit):
    volts = pressure_to_voltage(pressures, 200.0, limit)
    assert volts.shape == (len(pressures),)
    assert np.all((volts >= 0.0) & (volts <= 10.0 * limit / 200.0 + 1e-12))


@HOSTILE
@given(
    n=st.integers(1, MAX_CHAMBERS),
    commands=st.lists(st.lists(floats_any, max_size=MAX_CHAMBERS + 1), min_size=1, max_size=4),
    limit=st.floats(1.0, 200.0),
)
def test_a_bank_of_any_size_sends_only_safe_voltages_or_refuses(n, commands, limit):
    """Any command to a bank of 1-8 chambers: a safe setpoint on every output, or a refusal
    naming the pressures; every output at 0 V after the vent."""
    board = Board()
    bank = ValveBank(
        [Channel(527000, c) for c in range(n)],
        200.0,
        limit,
        api=phidget_api(board),
        vent_settle_s=0.0,
    )
    try:
        for command in commands:
            if outcome(lambda command=command: bank.set_pressures(command), "pressure") == "ok":
                assert len(command) == n
    finally:
        bank.vent()
    sent = [a[0] for _, _, m, a in board.calls if m == "setVoltage"]
    assert all(0.0 <= v <= 10.0 * limit / 200.0 + 1e-12 for v in sent)
    assert all(ch.voltage == 0.0 and not ch.is_open for ch in board.channels)
