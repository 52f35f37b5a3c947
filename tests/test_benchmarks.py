"""The benchmarks' own code: timing that computes every repeat (benchmarks/timing.py), and
``make bench`` writing every table to one file (benchmarks/run_all.py)."""

import importlib.util
import sys

import numpy as np
import pytest

from pdmap import SOM
from pdmap._repo import paths
from pdmap.som import estimator


def _load(name):
    spec = importlib.util.spec_from_file_location(name, paths.ROOT / "benchmarks" / f"{name}.py")
    module = sys.modules.setdefault(name, importlib.util.module_from_spec(spec))
    spec.loader.exec_module(module)
    return module


timing, run_all = _load("timing"), _load("run_all")


def test_every_repeat_trains_the_map_again(monkeypatch):
    trained = []
    original = estimator.SOM._train_kept

    def counting(self, *args, **kwargs):
        trained.append(len(estimator._TRAINED._results))  # what the store held before
        return original(self, *args, **kwargs)

    monkeypatch.setattr(estimator.SOM, "_train_kept", counting)
    data = np.random.default_rng(0).uniform(size=(30, 3))
    fit = lambda: SOM(4, 4, seed=0, smoothing=0.0).fit(data, epochs=2, progress=False)
    fit()
    assert estimator._TRAINED._results, "the training is kept in the process now"
    trained.clear()
    result = timing.timed(fit, 3)
    assert trained == [0, 0, 0], "a repeat found the training kept"
    assert len(result.wall_s) == len(result.cpu_s) == 3
    assert result.best <= result.median
    np.testing.assert_array_equal(result.result.weights_, fit().weights_)


def test_a_timing_needs_a_repeat():
    with pytest.raises(ValueError, match="repeats must be at least 1"):
        timing.timed(lambda: None, 0)


def test_make_bench_writes_every_table_and_records_a_failure(tmp_path, capsys):
    table = tmp_path / "table.py"
    table.write_text(
        'import sys\nprint("| a | b |")\nprint("|---|---|")\nprint(f"| 1 | {sys.argv[1:]} |")\n'
    )
    broken = tmp_path / "broken.py"
    broken.write_text('print("| before | the failure |")\nraise SystemExit("no peer installed")\n')
    output = tmp_path / "RESULTS.md"
    status = run_all.main(
        ["--output", str(output), "--quick"], {str(table): ("--quick",), str(broken): ()}
    )
    assert status == 1
    text = output.read_text()
    assert "| 1 | ['--quick'] |" in text  # the table as printed, with its quick flag
    assert "Python " in text
    assert "cores" in text
    assert "failed with exit status 1" in text
    assert "no peer installed" in text
    assert "| before | the failure |" in text  # what it printed before failing is kept
    assert text.index("table.py") < text.index("broken.py")
    assert "failed: " in capsys.readouterr().err
    assert run_all.main(["--output", str(output)], {str(table): ("--quick",)}) == 0
    assert "| 1 | [] |" in output.read_text()  # replaced whole: the failure is gone
    assert "broken.py" not in output.read_text()


def test_make_bench_refuses_a_folder_for_its_results_before_measuring(tmp_path, capsys):
    never = tmp_path / "never.py"
    never.write_text("raise SystemExit('measured')\n")
    with pytest.raises(SystemExit):
        run_all.main(["--output", str(tmp_path)], {str(never): ()})
    err = capsys.readouterr().err
    assert "is a folder" in err
    assert "never.py" not in err  # nothing was run


def test_make_bench_keeps_the_tables_of_a_script_that_prints_a_stray_byte(tmp_path):
    stray = tmp_path / "stray.py"
    stray.write_text('import sys\nsys.stdout.buffer.write(b"| caf\\xe9 | 1 |\\n")\n')
    output = tmp_path / "RESULTS.md"
    assert run_all.main(["--output", str(output)], {str(stray): ()}) == 0
    assert "| caf\ufffd | 1 |" in output.read_text()


def test_make_bench_refuses_a_results_file_under_a_file_before_measuring(tmp_path, capsys):
    never = tmp_path / "never.py"
    never.write_text("raise SystemExit('measured')\n")
    with pytest.raises(SystemExit):
        run_all.main(["--output", str(never / "RESULTS.md")], {str(never): ()})
    err = capsys.readouterr().err
    assert "is a file, not a folder" in err
    assert "never.py ..." not in err
