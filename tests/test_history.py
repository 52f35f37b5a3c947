"""History columns: by samples and on a recording's clock, run by run, and their bad inputs."""

import numpy as np
import pytest

import pdmap
from pdmap.acquisition import importers
from pdmap.acquisition.datasets import Dataset, history_on_clock
from pdmap.errors import UnitsWarning


def test_history_on_the_clock_by_hand():
    # one column sampled at 2 Hz: x = 10 t; lag 0.75 s interpolates between rows
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    X = np.column_stack([10 * t, -t])
    out = pdmap.with_history_s(X, t, [0.75], [0])
    np.testing.assert_allclose(out[:, 2], [0.0, 0.0, 2.5, 7.5, 12.5])  # before the start: x(0)
    np.testing.assert_allclose(out[:, :2], X)


def test_history_on_the_clock_equals_history_by_samples_at_a_fixed_rate():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(60, 3))
    series = np.repeat([4, 9, 2], 20)
    t = np.concatenate([np.arange(20) / 4.0 + 100 * k for k in range(3)])  # 4 Hz, three runs
    by_clock = pdmap.with_history_s(X, t, [0.25, 1.0], [0, 2], series)
    by_samples = pdmap.with_history(X, [1, 4], [0, 2], series)
    np.testing.assert_allclose(by_clock, by_samples, atol=1e-12)


def test_the_same_lags_in_seconds_mean_the_same_at_another_rate():
    """A ramp logged at 4 Hz and at 12 Hz: the value 1 s ago is the same at both rates."""
    slow, fast = np.arange(0, 10, 0.25), np.arange(0, 10, 1 / 12)
    at_slow = pdmap.with_history_s((8 * slow)[:, None], slow, [1.0], [0])
    at_fast = pdmap.with_history_s((8 * fast)[:, None], fast, [1.0], [0])
    np.testing.assert_allclose(at_slow[-1, 1], np.interp(slow[-1], fast, at_fast[:, 1]))
    np.testing.assert_allclose(at_slow[-1, 1], 8 * (slow[-1] - 1.0))


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"time_s": [0.0, 1.0, 1.0, 2.0]}, ValueError, r"row 2 \(1 s\) does not come after row 1"),
        ({"time_s": [0.0, np.nan, 1.0, 2.0]}, ValueError, "row 1 is not finite"),
        ({"time_s": [0.0, 1.0, 2.0]}, ValueError, "one time per row"),
        ({"lags_s": [-1.0]}, ValueError, "lag_s must be positive"),
        ({"lags_s": ["1"]}, TypeError, "lag_s must be a number"),
        ({"columns": [3]}, ValueError, "column 3 does not exist"),
        ({"series": [0, 0, 1]}, ValueError, "series has 3 ids for 4 rows"),
        ({"series": [0, 1, 0, 0]}, ValueError, "comes back"),
        ({"lags_s": [3.0]}, ValueError, "lag_s 3 is as long as the longest run"),
    ],
)
def test_history_on_the_clock_refuses_bad_input(kwargs, error, message):
    arguments = {
        "X": np.zeros((4, 2)),
        "time_s": [0.0, 1.0, 2.0, 3.0],
        "lags_s": [1.0],
        "columns": [0],
        **kwargs,
    }
    with pytest.raises(error, match=message):
        pdmap.with_history_s(**arguments)


def test_a_gap_in_a_run_is_named_in_a_warning():
    t = np.array([0.0, 0.25, 0.5, 0.75, 5.0, 5.25])
    with pytest.warns(UserWarning, match="gap of 4.25 s before row 4"):
        pdmap.with_history_s(np.zeros((6, 1)), t, [1.0], [0])


def test_a_dataset_builds_history_on_its_own_clock_and_says_when_it_has_none():
    X = np.column_stack([np.arange(8.0), np.zeros(8), np.full(8, 130.0), np.zeros(8)])
    data = Dataset(X, time_s=np.arange(8) * 0.5, run_id=np.repeat([0, 1], 4))
    out = history_on_clock(data, [1.0], ["p1_kpa"])
    np.testing.assert_allclose(out[:, 4], [0, 0, 0, 1, 4, 4, 4, 5])
    with pytest.raises(ValueError, match="no times"):
        history_on_clock(Dataset(X), [1.0], ["p1_kpa"])


def test_the_importer_keeps_the_clock_and_the_runs(tmp_path):
    path = tmp_path / "lab.csv"
    rows = ["t_ms,trial,a,b,c,d"]
    rows += [f"{1000 + 250 * k},{'up' if k < 3 else 'down'},{20 * k},0,130,0.001" for k in range(5)]
    path.write_text("\n".join(rows) + "\n")
    mapping = {"p1_kpa": "a", "p23_kpa": "b", "lambda_mm": "c", "kappa_per_mm": "d"}
    data = importers.import_csv(path, mapping, time="t_ms", time_unit="ms", run="trial")
    np.testing.assert_allclose(data.time_s, [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(data.run_id, [0, 0, 0, 1, 1])
    path.write_text("\n".join([rows[0], rows[1], rows[4], rows[2]]) + "\n")
    with pytest.raises(ValueError, match=r"lab\.csv, row 4, column 'trial': run 'up' comes back"):
        importers.import_csv(path, mapping, time="t_ms", time_unit="ms", run="trial")
    path.write_text("\n".join([rows[0], rows[2], rows[1]]) + "\n")
    with pytest.raises(
        ValueError,
        match=r"lab\.csv, row 3, column 't_ms': time 1 s does not come after the row before \(1.25 s\)",
    ):
        importers.import_csv(path, mapping, time="t_ms", time_unit="ms", run="trial")
    with pytest.raises(ValueError, match="unknown unit 'h'"):
        importers.import_csv(path, mapping, time="t_ms", time_unit="h")


def test_clock_mistakes_warn_and_a_spreadsheet_csv_reads(tmp_path):
    t = np.arange(20) * 250.0  # milliseconds given as seconds
    with pytest.warns(UnitsWarning, match="lag_s 0.5 is shorter than the run's median step"):
        pdmap.with_history_s(np.zeros((20, 1)), t, [0.5], [0])
    with pytest.raises(TypeError, match="not datetimes"):
        pdmap.with_history_s(
            np.zeros((3, 1)),
            np.array(["2026-01-01", "2026-01-02", "2026-01-03"], dtype="datetime64[s]"),
            [1.0],
            [0],
        )
    path = tmp_path / "excel.csv"
    rows = ["\ufefft,a,b,c,d"] + [
        f"{1766000000000 + 250 * k},{20 * k},0,130,0.001" for k in range(5)
    ]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    mapping = {"p1_kpa": "a", "p23_kpa": "b", "lambda_mm": "c", "kappa_per_mm": "d"}
    with pytest.warns(UnitsWarning, match="median step between rows is 250 s"):
        importers.import_csv(path, mapping, time="t")  # epoch milliseconds read as seconds
    with pytest.raises(ValueError, match="no time column"):
        importers.import_csv(path, mapping, time_unit="ms")
