"""Run the numbered notebooks headlessly with papermill: ``python -m pdmap._repo.notebooks``.

What ``make reproduce`` runs. Each notebook executes in ``notebooks/`` with
its parameters (defaults unless given), its executed copy goes to
``results/notebooks/``, and one line per notebook says how long it took.
A notebook starts as soon as the notebooks whose outputs it reads have finished
(:data:`NEEDS`), as many at once as there are cores, and the cores are shared out among
their kernels' BLAS threads (:data:`BLAS_THREAD_VARIABLES`). Every kernel computes in the
same bits on any CPU with AVX2 (:mod:`pdmap._repo.arithmetic`), and each is a fork of one
that has already loaded pdmap (:mod:`pdmap._repo.prewarmed`). The kernel talks to papermill
over IPC sockets rather than TCP: nothing crosses the network, and the kernel
has no transport warning to print.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
import time
import uuid
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from pdmap import checks
from pdmap._repo import arithmetic, paths, prewarmed
from pdmap._repo.warm import warm_quietly

NOTEBOOK_DIR = paths.ROOT / "notebooks"
#: The notebooks whose outputs each notebook reads, by number: 02 writes the dataset 03 trains
#: on and 08 reads, and 03 saves the maps 04-07 load. Every other pair may run side by side.
NEEDS = {"03": ("02",), "04": ("03",), "05": ("03",), "06": ("03",), "07": ("03",), "08": ("02",)}
#: Of the notebooks free to start, the longest start first (at their defaults on two cores,
#: beside another: 05 about 90 s, 09 75 s, 08 67 s, 06 30 s, the others 15 s or less), so
#: that no long one starts last and runs alone while the other cores wait; then 02 and 03,
#: which others wait for; the rest by number.
LONGEST_FIRST = ("05", "09", "08", "06", "02", "03")


def ipc_kernel_manager():
    from jupyter_client.manager import AsyncKernelManager
    from traitlets import default

    class IPCKernelManager(AsyncKernelManager):
        @default("transport")
        def _default_transport(self) -> str:
            return "ipc"

        @default("ip")
        def _default_ip(self) -> str:
            # sockets of their own: jupyter_client's default ("kernel-ipc" in the working
            # directory) lets kernels started side by side pick the same ones
            return str(Path(tempfile.gettempdir()) / f"pdmap-kernel-{uuid.uuid4().hex}-ipc")

        def format_kernel_cmd(self, extra_arguments: list[str] | None = None) -> list[str]:
            # a fork of the prewarmed server where one is serving (make reproduce, make test)
            return prewarmed.kernel_command(super().format_kernel_cmd(extra_arguments))

        async def _async_interrupt_kernel(self) -> None:
            # jupyter_client sends SIGINT before every shutdown request, which the kernel
            # logs as "KeyboardInterrupt caught in kernel"; a finished notebook needs none
            if not self.shutting_down:
                await super()._async_interrupt_kernel()

    return IPCKernelManager


#: What OpenBLAS, OpenMP and MKL read for their thread count when a kernel loads them.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def blas_threads(jobs: int, cores: int | None = None) -> int:
    """BLAS threads for each of ``jobs`` kernels running at once on ``cores`` (default: this
    machine's): the cores shared out, at least one. BLAS threads that outnumber the cores
    spin against each other: notebook 09's experiment took 106 s beside another job with
    two threads on two cores, 31 s with one."""
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    return max(1, (cores or os.cpu_count() or 1) // jobs)


def kernel_environment(threads: int | None) -> contextlib.AbstractContextManager[None]:
    """Within the block, kernels started from this process use ``threads`` BLAS threads
    (None: as the environment says) and the pinned arithmetic of
    :func:`pdmap._repo.arithmetic.pins` (where the environment sets none of its own); the
    environment is restored after it."""
    if threads is None:
        return arithmetic.pinned()
    checks.integer("a kernel's BLAS threads", threads, 1)
    return arithmetic.pinned(**{name: str(threads) for name in BLAS_THREAD_VARIABLES})


def notebooks() -> list[Path]:
    """The numbered notebooks, in order."""
    return sorted(NOTEBOOK_DIR.glob("[0-9][0-9]_*.ipynb"))


def _snapshot(folder: Path) -> dict[Path, int]:
    return (
        {p: p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}
        if folder.is_dir()
        else {}
    )


def run(
    notebook: str | Path,
    output: str | Path,
    parameters: dict[str, Any] | None = None,
    timeout_s: int = 3600,
    threads: int | None = None,
) -> float:
    """Execute one notebook with papermill, its kernel on ``threads`` BLAS threads (None: as
    the environment says); returns the seconds it took."""
    import papermill as pm

    start = time.perf_counter()
    with kernel_environment(threads):
        pm.execute_notebook(
            str(notebook),
            str(output),
            parameters=parameters or {},
            kernel_name="python3",
            cwd=str(NOTEBOOK_DIR),
            execution_timeout=timeout_s,
            progress_bar=False,
            kernel_manager_class=ipc_kernel_manager(),
        )
    return time.perf_counter() - start


def in_order(chosen: list[Path]) -> list[Path]:
    """``chosen`` in the order they may start: :data:`LONGEST_FIRST`, then by number."""

    def rank(nb: Path) -> tuple[int, str]:
        number = nb.name[:2]
        first = LONGEST_FIRST.index(number) if number in LONGEST_FIRST else len(LONGEST_FIRST)
        return first, nb.name

    return sorted(chosen, key=rank)


def run_all(
    chosen: list[Path],
    jobs: int,
    submit: Callable[[Path], Future],
    report: Callable[[Path, float | BaseException | None], None],
) -> list[Path]:
    """Run ``chosen``, at most ``jobs`` at once, each started by ``submit`` once the chosen
    notebooks it :data:`NEEDS` have finished, the free ones :func:`in_order`. ``report``
    hears of each: its seconds, its error, or None where a notebook it needs failed (it is
    not run; the others are). Returns the notebooks that failed or were not run."""
    waiting = in_order(chosen)
    numbers = {nb.name[:2] for nb in chosen}
    finished: set[str] = set()
    unrun: list[Path] = []
    running: dict[Future, Path] = {}
    while waiting or running:
        lost = {nb.name[:2] for nb in unrun}
        while blocked := [nb for nb in waiting if lost & _needs(nb)]:  # and what needs those
            for nb in blocked:
                waiting.remove(nb)
                unrun.append(nb)
                report(nb, None)
                lost.add(nb.name[:2])
        for nb in list(waiting):
            if len(running) < jobs and (numbers & _needs(nb)) <= finished:
                waiting.remove(nb)
                running[submit(nb)] = nb
        if not running:
            break
        done, _ = wait(running, return_when=FIRST_COMPLETED)
        for future in sorted(done, key=lambda f: running[f].name):
            nb = running.pop(future)
            try:
                seconds = future.result()
            except Exception as error:  # noqa: BLE001 (papermill names the failing cell; the rest run)
                unrun.append(nb)
                report(nb, error)
            else:
                finished.add(nb.name[:2])
                report(nb, seconds)
    return unrun


def _needs(nb: Path) -> set[str]:
    return set(NEEDS.get(nb.name[:2], ()))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "names", nargs="*", help="notebook name prefixes (default: all), e.g. 04 05"
    )
    parser.add_argument("--timeout", type=int, default=3600, help="seconds per cell")
    parser.add_argument(
        "--jobs", type=int, default=os.cpu_count() or 1, help="notebooks at a time (default: cores)"
    )
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    chosen = [nb for nb in notebooks() if not args.names or nb.name.startswith(tuple(args.names))]
    if not chosen:
        parser.error(
            f"no notebook matches {args.names}; available: {[nb.stem for nb in notebooks()]}"
        )
    executed = paths.RESULTS / "notebooks"
    executed.mkdir(parents=True, exist_ok=True)
    before = _snapshot(paths.RESULTS)
    start = time.perf_counter()
    warm_quietly(args.jobs)  # each numba kernel compiled once, not by every kernel at once
    threads = blas_threads(args.jobs)

    def report(nb: Path, outcome: float | BaseException | None) -> None:
        if outcome is None:
            print(f"{nb.stem:28s} not run: a notebook it needs failed", flush=True)
        elif isinstance(outcome, BaseException):
            print(f"{nb.stem:28s} FAILED: {str(outcome).strip()}", flush=True)
        else:
            print(f"{nb.stem:28s} {outcome:6.1f} s", flush=True)
            for warning in warnings_in(executed / nb.name):
                print(f"{'':28s} warning: {warning}", flush=True)

    with (
        kernel_environment(threads),
        prewarmed.serving(),  # kernels forked from one that has loaded pdmap
        ProcessPoolExecutor(max_workers=args.jobs) as pool,
    ):
        unrun = run_all(
            chosen,
            args.jobs,
            lambda nb: pool.submit(run, nb, executed / nb.name, None, args.timeout, threads),
            report,
        )
    if unrun:
        print(f"stopped: {', '.join(nb.stem for nb in unrun)} did not run to the end")
        return 1
    after = _snapshot(paths.RESULTS)
    written = [p for p, t in after.items() if before.get(p) != t]
    kinds: dict[str, int] = {}
    for p in written:  # results/<kind>/<file>: figures, tables, models, rerun logs (not caches)
        parts = p.relative_to(paths.RESULTS).parts
        if len(parts) == 2 and parts[0] != "notebooks":
            kinds[parts[0]] = kinds.get(parts[0], 0) + 1
    summary = ", ".join(f"{n} {kind}" for kind, n in sorted(kinds.items())) or "nothing new"
    count = f"{len(chosen)} notebook{'s' if len(chosen) != 1 else ''}"
    print(f"{count} in {time.perf_counter() - start:.0f} s; wrote {summary}")
    return 0


def warnings_in(executed: str | Path) -> list[str]:
    """The warnings an executed notebook printed (its stderr), once each, in order: a headless
    run shows them in the terminal, not only inside the notebook."""
    import nbformat

    found: dict[str, None] = {}
    for cell in nbformat.read(str(executed), as_version=4).cells:
        for output in cell.get("outputs", []):
            if output.get("output_type") == "stream" and output.get("name") == "stderr":
                for line in output.get("text", "").splitlines():
                    if "Warning" in line:
                        found[line.strip()] = None
    return list(found)


if __name__ == "__main__":
    sys.exit(main())
