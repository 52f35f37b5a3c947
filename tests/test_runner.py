"""The notebook runner behind ``make reproduce``: stages, and a kernel shut down without an interrupt."""

import asyncio
import signal
from pathlib import Path

import pytest

from pdmap._repo import notebooks


def test_stages_keep_dependencies_in_order_and_run_the_rest_together():
    every = notebooks.notebooks()
    grouped = notebooks.stages(every)
    order = [nb.name[:2] for stage in grouped for nb in stage]
    assert sorted(order) == sorted(nb.name[:2] for nb in every)  # each once
    position = {
        number: k for k, stage in enumerate(grouped) for number in (nb.name[:2] for nb in stage)
    }
    assert position["02"] < position["03"] < position["04"] == position["05"] == position["07"]
    just_two = notebooks.stages([nb for nb in every if nb.name[:2] in ("05", "03")])
    assert [[nb.name[:2] for nb in stage] for stage in just_two] == [["03"], ["05"]]
    # the longest of a stage start first, the rest in their order
    assert [nb.name[:2] for nb in grouped[-1]] == ["05", "09", "08", "06", "04", "07"]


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
