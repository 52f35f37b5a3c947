"""Datasets on disk: format 2 with time, run ids and frames; format 1 still loads."""

import numpy as np
import pytest

from pdmap.acquisition import datasets
from pdmap.acquisition.datasets import Dataset, load_dataset, run_ids_at_gaps, write_dataset
from pdmap.acquisition.schema import PLANAR, SPATIAL, Schema
from pdmap.errors import RecordingError, UnitsWarning

X = np.array([[10.0, 20.0, 125.5, 0.00123], [0.0, 99.5, 134.25, -0.0071], [5.0, 5.0, 130.0, 0.0]])


def test_a_planar_dataset_round_trips_with_its_time_runs_and_frames(tmp_path):
    written = Dataset(X, np.array([3, 7, 8]), np.array([0.25, 1.25, 1.5]), np.array([0, 1, 1]))
    path = write_dataset(tmp_path / "d.csv", written)
    lines = path.read_text().splitlines()
    assert lines[0] == "# pdmap dataset, format 2, schema planar"
    assert lines[1] == "time_s,run_id,frame_number,p1_kpa,p23_kpa,lambda_mm,kappa_per_mm"
    assert lines[2] == "0.250000,0,3,10.0000,20.0000,125.5000,0.00123000"
    back = load_dataset(path)
    assert back.schema is PLANAR
    np.testing.assert_allclose(back.X, X)
    np.testing.assert_array_equal(back.frame_numbers, [3, 7, 8])
    np.testing.assert_array_equal(back.time_s, [0.25, 1.25, 1.5])
    np.testing.assert_array_equal(back.run_id, [0, 1, 1])
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


def test_a_spatial_dataset_keeps_its_schema(tmp_path):
    X6 = np.array([[10.0, 0.0, 30.0, 125.0, 0.001, -0.002], [0.0, 40.0, 0.0, 128.0, -0.003, 0.0]])
    path = write_dataset(tmp_path / "s.csv", Dataset(X6, schema=SPATIAL))
    back = load_dataset(path)
    assert back.schema is SPATIAL
    np.testing.assert_allclose(back.column("kappa_y_per_mm"), [-0.002, 0.0])
    assert np.isnan(back.time_s).all()  # unknown, and written as such
    np.testing.assert_array_equal(back.frame_numbers, [-1, -1])


def test_a_lab_schema_is_read_from_the_header_and_its_units_checked(tmp_path):
    path = tmp_path / "arm.csv"
    path.write_text(
        "# pdmap dataset, format 2\n"
        "time_s,run_id,frame_number,pa_kpa,pb_kpa,tip_x_mm,tip_y_mm\n"
        "0.0,0,-1,10,20,0.5,-40\n0.1,0,-1,30,0,12,3\n"
    )
    back = load_dataset(path)
    assert back.schema.names == ("pa_kpa", "pb_kpa", "tip_x_mm", "tip_y_mm")
    assert back.schema.pressures == ("pa_kpa", "pb_kpa")
    np.testing.assert_allclose(back.column("tip_y_mm"), [-40.0, 3.0])
    path.write_text(path.read_text().replace("10,20", "0.1,0.2").replace("30,0", "0.3,0"))
    with pytest.warns(UnitsWarning, match=r"p[ab]_kpa never exceeds 0.[23] kPa: pressures in bar"):
        load_dataset(path)


def test_format_1_still_loads_with_runs_at_frame_gaps(tmp_path):
    path = tmp_path / "old.csv"
    path.write_text(
        "p1_kpa,p23_kpa,lambda_mm,kappa_per_mm\n10,20,130,0.001\n10,30,131,0\n20,30,132,0\n"
    )
    datasets.frames_sidecar(path).write_text("row,frame_number\n0,1\n1,2\n2,5\n")
    old = load_dataset(path)
    np.testing.assert_array_equal(old.run_id, [0, 0, 1])  # frames 3 and 4 are missing
    assert np.isnan(old.time_s).all()
    converted = write_dataset(tmp_path / "new.csv", old)
    np.testing.assert_array_equal(load_dataset(converted).frame_numbers, [1, 2, 5])


def test_run_ids_change_at_every_gap():
    np.testing.assert_array_equal(run_ids_at_gaps([0, 1, 2, 5, 6, 8]), [0, 0, 0, 1, 1, 2])
    assert run_ids_at_gaps([]).size == 0


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("# pdmap dataset, format 9\n", r"row 1: dataset format 9 is not supported"),
        ("# a comment\n", r"row 1: '# a comment' is not a pdmap dataset header"),
        (
            "# pdmap dataset, format 2, schema planar\ntime_s,run_id,frame_number,p1_kpa\n",
            r"row 2: the planar schema's columns are",
        ),
        (
            "# pdmap dataset, format 2\nt,run_id,frame_number,p1_kpa\n0,0,0,1\n",
            r"row 2: header \['t', 'run_id', 'frame_number', 'p1_kpa'\] must start with",
        ),
        (
            "# pdmap dataset, format 2\ntime_s,run_id,frame_number,a_kpa,a_kpa\n0,0,0,1,1\n",
            r"row 2: column names repeat: \['a_kpa'\]",
        ),
        (
            "# pdmap dataset, format 2\ntime_s,run_id,frame_number,a_kpa\n0,0.5,0,1\n",
            r"row 3: run_id must be an integer, got 0.5",
        ),
        (
            "# pdmap dataset, format 2\ntime_s,run_id,frame_number,a_kpa\n1,0,0,1\n0.5,0,1,1\n",
            r"row 4: time 0.5 s runs backwards within run 0",
        ),
        (
            "# pdmap dataset, format 2\ntime_s,run_id,frame_number,a_kpa\n1,0,0,nan\n",
            r"row 3: values must be finite",
        ),
        (
            "p1_kpa,p23_kpa,lambda_mm,kappa_per_mm\n1,2,3,4\n1,2,nan,4\n",
            "row 3: values must be finite",
        ),
        ("p1,p23,lambda,kappa\n1,2,3,4\n", "row 1: header"),
    ],
)
def test_a_bad_dataset_names_the_file_and_the_row(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(RecordingError, match=rf"bad\.csv(, )?{match}" if "row" in match else match):
        load_dataset(path)


def test_a_non_utf8_dataset_is_named(tmp_path):
    path = tmp_path / "latin.csv"
    path.write_bytes("p1_kpa,p23_kpa,lambda_mm,kappa_per_mm\n1,2,130,0.001 µ\n".encode("latin-1"))
    with pytest.raises(RecordingError, match=r"latin\.csv: not a text \(UTF-8\) file"):
        load_dataset(path)


def test_a_dataset_in_memory_checks_its_shapes():
    with pytest.raises(ValueError, match=r"X must be \(n, 4\) for the planar schema"):
        Dataset(np.zeros((3, 6)))
    with pytest.raises(ValueError, match=r"run_id must be \(3,\)"):
        Dataset(X, run_id=np.zeros(2))


def test_a_dataset_refuses_what_it_could_not_read_back(tmp_path):
    with pytest.raises(ValueError, match=r"row 1, column p23_kpa: nan"):
        write_dataset(
            tmp_path / "n.csv", Dataset(np.array([[1.0, 2.0, 130, 0.0], [1.0, np.nan, 130, 0.0]]))
        )
    with pytest.raises(ValueError, match="comes back after another id"):
        write_dataset(tmp_path / "r.csv", Dataset(X, run_id=np.array([0, 1, 0])))
    with pytest.raises(ValueError, match="frame_numbers must hold whole numbers"):
        Dataset(X, frame_numbers=np.array([1.7, 2.2, 3.9]))
    assert not list(tmp_path.iterdir())
    lab = Schema.from_names(["pa_kpa", "tip_mm"], name="my lab v1.2")
    path = write_dataset(
        tmp_path / "lab.csv", Dataset(np.array([[10.0, 12.0], [20.0, 14.0]]), schema=lab)
    )
    assert path.read_text().splitlines()[0] == "# pdmap dataset, format 2"
    assert load_dataset(path).schema.names == ("pa_kpa", "tip_mm")
