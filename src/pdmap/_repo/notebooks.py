"""Run the numbered notebooks headlessly with papermill: ``python -m pdmap._repo.notebooks``.

What ``make reproduce`` runs. Each notebook executes in ``notebooks/`` with
its parameters (defaults unless given), its executed copy goes to
``results/notebooks/``, and one line per notebook says how long it took and
what it wrote. The kernel talks to papermill over IPC sockets rather than
TCP: nothing crosses the network, and the kernel has no transport warning to
print.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from pdmap._repo import paths

NOTEBOOK_DIR = paths.ROOT / "notebooks"


def _ipc_kernel_manager():
    from jupyter_client.manager import AsyncKernelManager
    from traitlets import default

    class IPCKernelManager(AsyncKernelManager):
        @default("transport")
        def _default_transport(self) -> str:
            return "ipc"

    return IPCKernelManager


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
) -> float:
    """Execute one notebook with papermill; returns the seconds it took."""
    import papermill as pm

    start = time.perf_counter()
    pm.execute_notebook(
        str(notebook),
        str(output),
        parameters=parameters or {},
        kernel_name="python3",
        cwd=str(NOTEBOOK_DIR),
        execution_timeout=timeout_s,
        progress_bar=False,
        kernel_manager_class=_ipc_kernel_manager(),
    )
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "names", nargs="*", help="notebook name prefixes (default: all), e.g. 04 05"
    )
    parser.add_argument("--timeout", type=int, default=3600, help="seconds per cell")
    args = parser.parse_args(argv)
    chosen = [nb for nb in notebooks() if not args.names or nb.name.startswith(tuple(args.names))]
    if not chosen:
        parser.error(
            f"no notebook matches {args.names}; available: {[nb.stem for nb in notebooks()]}"
        )
    executed = paths.RESULTS / "notebooks"
    executed.mkdir(parents=True, exist_ok=True)
    for nb in chosen:
        before = _snapshot(paths.RESULTS)
        seconds = run(nb, executed / nb.name, timeout_s=args.timeout)
        after = _snapshot(paths.RESULTS)
        written = [
            p for p, t in after.items() if before.get(p) != t and p.parent.name != "notebooks"
        ]
        kinds = {}
        for p in written:
            kinds[p.parent.name] = kinds.get(p.parent.name, 0) + 1
        summary = ", ".join(f"{n} {kind}" for kind, n in sorted(kinds.items())) or "nothing new"
        print(f"{nb.stem:28s} {seconds:6.1f} s   wrote {summary}", flush=True)
        for warning in warnings_in(executed / nb.name):
            print(f"{'':28s} warning: {warning}", flush=True)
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
