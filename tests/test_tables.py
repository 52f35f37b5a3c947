"""Tables the notebooks write: CSV that reads back as written, Markdown that keeps its columns."""

import csv

import pytest

from pdmap._repo import tables


def test_csv_cells_with_commas_and_quotes_read_back_as_written(tmp_path):
    rows = [
        {
            "method": "pdmap local linear, unsmoothed",
            "chosen": 'kernel "cubic", smoothing 10',
            "x": 1.234,
        },
        {"method": "plain", "chosen": "", "x": float("nan")},
    ]
    path = tables.write(rows, tmp_path / "t")
    with path.open(newline="") as handle:
        back = list(csv.DictReader(handle))
    assert [r["method"] for r in back] == [r["method"] for r in rows]
    assert back[0]["chosen"] == rows[0]["chosen"]
    assert [r["x"] for r in back] == ["1.23", ""]
    assert path.read_text().splitlines()[2] == "plain,,"  # plain cells stay unquoted


def test_markdown_escapes_a_bar_inside_a_cell(tmp_path):
    path = tables.write_markdown([{"a": "x | y", "b": 2}], tmp_path / "t")
    assert path.read_text().splitlines()[2] == "| x \\| y | 2 |"


def test_show_displays_the_rows_as_a_markdown_table(monkeypatch):
    import IPython.display

    shown = []
    monkeypatch.setattr(IPython.display, "display", shown.append)
    tables.show([{"a": 1.23456, "b": "x|y"}, {"a": float("nan"), "b": "z"}], digits=2)
    assert shown[0].data == "| a | b |\n|---|---|\n| 1.23 | x\\|y |\n|  | z |\n"
    with pytest.raises(ValueError, match="row 1 has columns"):
        tables.show([{"a": 1}, {"b": 2}])
