"""The notebook runner behind ``make reproduce``: the order notebooks start in, and a kernel shut down without an interrupt."""

import asyncio
import signal
import threading
from pathlib import Path

import pytest

from pdmap._repo import notebooks


def _run_all(chosen, jobs=2, failing=()):
    """notebooks.run_all with a stand-in for papermill: the events in order, what it returned."""
    from concurrent.futures import ThreadPoolExecutor

    events, lock = [], threading.Lock()

    def execute(nb):
        with lock:
            events.append(("start", nb.name[:2]))
        if nb.name[:2] in failing:
            raise RuntimeError(f"{nb.name} failed")
        return 1.0

    def report(nb, outcome):
        kind = "done" if isinstance(outcome, float) else "failed" if outcome else "not run"
        with lock:
            events.append((kind, nb.name[:2]))

    with ThreadPoolExecutor(max_workers=8) as pool:  # more threads than jobs: run_all limits
        unrun = notebooks.run_all(chosen, jobs, lambda nb: pool.submit(execute, nb), report)
    return events, [nb.name[:2] for nb in unrun]


def test_a_notebook_starts_after_those_it_needs_and_at_most_jobs_run_at_once():
    every = notebooks.notebooks()
    for jobs in (1, 2, 3):
        events, unrun = _run_all(every, jobs)
        assert unrun == []
        assert sorted(n for kind, n in events if kind == "start") == sorted(
            nb.name[:2] for nb in every
        )
        at = {(kind, n): k for k, (kind, n) in enumerate(events)}
        for number, needed in notebooks.NEEDS.items():
            for need in needed:
                assert at[("done", need)] < at[("start", number)], (number, need)
        in_flight = 0
        for kind, _ in events:
            in_flight += 1 if kind == "start" else -1
            assert 0 <= in_flight <= jobs
    # those free at once start longest first, then 02, which 03 and 08 wait for
    events, _ = _run_all(every, 2)
    assert [n for kind, n in events if kind == "start"][:2] == ["09", "02"]
    order = ["05", "09", "08", "06", "02", "03", "00", "01", "04", "07"]
    assert [nb.name[:2] for nb in notebooks.in_order(every)] == order


def test_a_failed_notebook_stops_only_those_that_need_it():
    every = notebooks.notebooks()
    events, unrun = _run_all(every, 2, failing=("02",))
    assert sorted(unrun) == ["02", "03", "04", "05", "06", "07", "08"]
    assert {n for kind, n in events if kind == "done"} == {"00", "01", "09"}
    assert {n for kind, n in events if kind == "not run"} == {"03", "04", "05", "06", "07", "08"}
    assert not {n for kind, n in events if kind == "start"} & {"03", "04", "05", "06", "07", "08"}
    # a notebook whose needs were not chosen runs at once (05 reads 03's map if it is there)
    events, unrun = _run_all([nb for nb in every if nb.name[:2] in ("05", "08")], 1)
    assert unrun == []
    assert [n for kind, n in events if kind == "start"] == ["05", "08"]


def test_runner_refuses_no_jobs(capsys):
    with pytest.raises(SystemExit):
        notebooks.main(["--jobs", "0"])
    assert "--jobs must be at least 1" in capsys.readouterr().err


def test_a_finished_kernel_is_shut_down_without_sigint():
    sent = []

    class Recording(notebooks.ipc_kernel_manager()):
        async def _async_signal_kernel(self, signum):
            sent.append(signum)
            await super()._async_signal_kernel(signum)

    async def start_and_stop():
        manager = Recording(kernel_name="python3")
        await manager.start_kernel()
        try:
            await manager.interrupt_kernel()  # while it runs, an interrupt still goes through
        finally:
            await manager.shutdown_kernel()

    asyncio.run(start_and_stop())
    assert sent[:1] == [signal.SIGINT]
    assert signal.SIGINT not in sent[1:]


def test_kernels_started_side_by_side_get_sockets_of_their_own():
    manager = notebooks.ipc_kernel_manager()
    first, second = manager(kernel_name="python3"), manager(kernel_name="python3")
    assert first.transport == "ipc"
    assert first.ip != second.ip
    assert Path(first.ip).is_absolute()  # not in the notebooks' working directory


def test_a_notebook_run_by_the_runner_sends_its_kernel_no_sigint(tmp_path, monkeypatch):
    # a SIGINT that lands while the kernel still handles its last request is what printed
    # "[IPKernelApp] ERROR | KeyboardInterrupt caught in kernel." after a finished notebook
    import nbformat

    sent = []
    manager = notebooks.ipc_kernel_manager()

    class Recording(manager):
        async def _async_signal_kernel(self, signum):
            sent.append(signum)
            await super()._async_signal_kernel(signum)

    monkeypatch.setattr(notebooks, "ipc_kernel_manager", lambda: Recording)
    notebook = nbformat.v4.new_notebook()
    notebook.cells = [nbformat.v4.new_code_cell("answer = 6 * 7\nprint(answer)")]
    nbformat.write(notebook, tmp_path / "tiny.ipynb")
    notebooks.run(tmp_path / "tiny.ipynb", tmp_path / "executed.ipynb", timeout_s=60)
    executed = nbformat.read(tmp_path / "executed.ipynb", as_version=4)
    assert executed.cells[0].outputs[0]["text"] == "42\n"
    assert sent == []


def test_the_cores_are_shared_out_among_the_kernels_blas_threads():
    assert notebooks.blas_threads(jobs=2, cores=2) == 1
    assert notebooks.blas_threads(jobs=1, cores=2) == 2
    assert notebooks.blas_threads(jobs=3, cores=8) == 2
    assert notebooks.blas_threads(jobs=4, cores=2) == 1  # never none
    with pytest.raises(ValueError, match="jobs must be at least 1"):
        notebooks.blas_threads(jobs=0, cores=2)
    with pytest.raises(ValueError, match="BLAS threads must be an integer of at least 1"):
        notebooks.kernel_environment(0).__enter__()
    for wrong in (1.5, True, "2", float("nan")):
        with pytest.raises(TypeError, match="BLAS threads must be an integer"):
            notebooks.kernel_environment(wrong).__enter__()


def test_a_kernel_runs_on_the_blas_threads_it_is_given(tmp_path):
    import os

    import nbformat

    notebook = nbformat.v4.new_notebook()
    notebook.cells = [
        nbformat.v4.new_code_cell(
            "import os, numpy\nfrom threadpoolctl import threadpool_info\n"
            "print(os.environ['OPENBLAS_NUM_THREADS'], "
            "max(i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'))"
        )
    ]
    nbformat.write(notebook, tmp_path / "threads.ipynb")
    before = {name: os.environ.get(name) for name in notebooks.BLAS_THREAD_VARIABLES}
    notebooks.run(tmp_path / "threads.ipynb", tmp_path / "executed.ipynb", timeout_s=60, threads=2)
    executed = nbformat.read(tmp_path / "executed.ipynb", as_version=4)
    # the tests' own default is one (conftest); OpenBLAS uses no more threads than cores
    assert executed.cells[0].outputs[0]["text"] == f"2 {min(2, os.cpu_count())}\n"
    assert {name: os.environ.get(name) for name in notebooks.BLAS_THREAD_VARIABLES} == before


def test_a_failed_warm_up_costs_only_its_time(monkeypatch):
    from pdmap._repo import warm

    def broken(workers=None):  # noqa: ARG001 (warm's signature)
        raise OSError("no temporary folder")

    monkeypatch.setattr(warm, "warm", broken)
    warm.warm_quietly(workers=1)  # says nothing, raises nothing: the notebooks compile instead
    for wrong, error in ((0, ValueError), (-1, ValueError), (1.5, TypeError), ("2", TypeError)):
        with pytest.raises(error, match="workers must be an integer"):  # the caller's mistake
            warm.warm_quietly(wrong)
    with pytest.raises(OSError, match="no temporary folder"):
        warm.warm(workers=1)
