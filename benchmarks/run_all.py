"""Run every benchmark, each in a process of its own, and write their tables to RESULTS.md.

    make bench                                   # the peers installed first
    .venv/bin/python benchmarks/run_all.py [--quick] [--output PATH]

Each script prints Markdown tables; they are kept as printed, under a heading with the
script's wall-clock time, after a header that says when, on what machine and with which
versions they were measured (the ratios against peers are what carries from one machine
to another). A script that fails is recorded as failed, with what it printed and the end
of its error, and the others still run; the exit status is then 1. The file is replaced whole, never left half
written. ``benchmarks/README.md`` reads these numbers against the targets.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import subprocess
import sys
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from pdmap import atomic

HERE = Path(__file__).resolve().parent
#: The benchmarks, in the order they run and appear; the flags each takes for ``--quick``.
SCRIPTS: dict[str, tuple[str, ...]] = {
    "bench_som.py": ("--quick",),
    "bench_predict.py": (),
    "bench_simulator.py": (),
    "bench_vision.py": (),
    "bench_history.py": (),
    "bench_for_data.py": ("--quick",),
}
PACKAGES = ("numpy", "scipy", "numba", "scikit-learn", "minisom", "xpysom")
#: Lines of a failed script's standard error kept in the results.
ERROR_LINES = 20


def machine() -> str:
    """When, where and with what: the header of the results."""
    cpu = platform.processor() or platform.machine()
    with_model = Path("/proc/cpuinfo")
    if with_model.exists():
        models = [
            line.split(":", 1)[1].strip()
            for line in with_model.read_text(errors="replace").splitlines()
            if line.startswith("model name")
        ]
        cpu = models[0] if models else cpu
    load = (
        ", ".join(f"{value:.1f}" for value in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    )
    versions = []
    for name in PACKAGES:
        try:
            versions.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            versions.append(f"{name} (not installed)")
    now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (
        f"Measured {now} on {cpu}, {os.cpu_count()} cores (load {load} at the start), "
        f"Python {platform.python_version()}, {', '.join(versions)}."
    )


def run(script: Path, flags: tuple[str, ...]) -> tuple[str, float, bool]:
    """The Markdown of one benchmark: its output, or what it failed with."""
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, str(script), *flags],
        check=False,
        cwd=HERE.parent,
        capture_output=True,
        encoding="utf-8",
        errors="replace",  # a stray byte costs one character, not the run's tables
    )
    seconds = time.perf_counter() - start
    if done.returncode == 0:
        return done.stdout.strip(), seconds, True
    error = "\n".join(done.stderr.strip().splitlines()[-ERROR_LINES:])
    printed = f"{done.stdout.strip()}\n\n" if done.stdout.strip() else ""
    return (
        f"{printed}failed with exit status {done.returncode}:\n\n```\n{error}\n```",
        seconds,
        False,
    )


def main(argv: list[str] | None = None, scripts: dict[str, tuple[str, ...]] = SCRIPTS) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="the scripts' smoke sizes, where they have them"
    )
    parser.add_argument(
        "--output", type=Path, default=HERE / "RESULTS.md", help="where the tables go"
    )
    options = parser.parse_args(argv)
    if options.output.is_dir():  # found before the minutes of measuring, not after
        parser.error(f"--output {options.output} is a folder; give the file to write")
    blocking = next((d for d in options.output.parents if d.exists()), None)
    if blocking is not None and not blocking.is_dir():
        parser.error(f"--output {options.output}: {blocking} is a file, not a folder")
    sections = [
        "# Benchmark results",
        "",
        "Written by `make bench` (`benchmarks/run_all.py`); `benchmarks/README.md` reads them.",
        "",
        machine(),
    ]
    if options.quick:
        sections.append("\nSmoke sizes (`--quick`): not the sizes the targets are set for.")
    failed = []
    for name, quick_flags in scripts.items():
        print(f"{name} ...", file=sys.stderr, flush=True)
        text, seconds, ok = run(HERE / name, quick_flags if options.quick else ())
        print(text, flush=True)
        sections += ["", f"## `{name}` ({seconds:.0f} s)", "", text]
        if not ok:
            failed.append(name)
    atomic.write_text(options.output, "\n".join(sections) + "\n")
    print(f"tables in {options.output}", file=sys.stderr)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
