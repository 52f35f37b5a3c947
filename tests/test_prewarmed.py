"""Kernels forked from a prewarmed server (pdmap._repo.prewarmed): the same results as an
ordinary kernel, signals and deaths passed on, and an ordinary kernel wherever a fork
would not be the same."""

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pdmap._repo import notebooks, prewarmed

#: What a probe cell prints: its process, whether pdmap was loaded before the cell, and
#: bits of a small map trained in it (two kernels that compute alike print the same).
PROBE = """import os, sys
loaded = "pdmap.som" in sys.modules
import hashlib
import numpy as np
from pdmap import SOM
X = np.random.default_rng(3).uniform(size=(200, 4))
som = SOM(6, 6, seed=0).fit(X, epochs=3)
import random
print(json.dumps({"pid": os.getpid(), "ppid": os.getppid(), "loaded": loaded, "cwd": os.getcwd(),
                  "threads": os.environ.get("OPENBLAS_NUM_THREADS"),
                  "unseeded": [np.random.rand(), random.random()],
                  "bits": hashlib.sha256(som.weights_.tobytes()).hexdigest()}))"""


def probe_notebook(folder: Path) -> Path:
    cells = [{"cell_type": "code", "id": "probe", "metadata": {}, "outputs": [],
              "execution_count": None, "source": "import json\n" + PROBE}]
    notebook = folder / "probe.ipynb"
    notebook.write_text(json.dumps({
        "cells": cells, "nbformat": 4, "nbformat_minor": 5,
        "metadata": {"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}},
    }))
    return notebook


def run_probe(folder: Path, threads: int | None = None) -> dict:
    executed = folder / "executed.ipynb"
    notebooks.run(probe_notebook(folder), executed, threads=threads)
    return json.loads("".join(json.loads(executed.read_text())["cells"][0]["outputs"][0]["text"]))


@pytest.fixture(scope="module")
def server():
    """A server of this module's own (the suite's may be serving too), ready: its address."""
    outer = os.environ.pop(prewarmed.ADDRESS_VARIABLE, None)
    try:
        with prewarmed.serving() as process:
            address = os.environ[prewarmed.ADDRESS_VARIABLE]
            deadline = time.monotonic() + 120
            while not os.path.exists(address):
                assert process.poll() is None, f"the server ended (exit status {process.returncode})"
                assert time.monotonic() < deadline, "the server did not start listening"
                time.sleep(0.1)
            yield address
    finally:
        if outer is not None:
            os.environ[prewarmed.ADDRESS_VARIABLE] = outer


def test_a_forked_kernel_has_pdmap_loaded_and_computes_the_bits_of_an_ordinary_one(server, tmp_path):
    (tmp_path / "fork").mkdir()
    (tmp_path / "plain").mkdir()
    forked = run_probe(tmp_path / "fork")
    os.environ.pop(prewarmed.ADDRESS_VARIABLE)
    try:
        plain = run_probe(tmp_path / "plain")
    finally:
        os.environ[prewarmed.ADDRESS_VARIABLE] = server
    assert forked["loaded"]
    assert not plain["loaded"]
    assert plain["ppid"] == os.getpid()  # an ordinary kernel is papermill's child
    assert forked["ppid"] != os.getpid()  # a fork is the server's
    assert forked["bits"] == plain["bits"]
    # what is not seeded is not the server's: each fork draws its own numbers, as a fresh
    # interpreter does (NumPy's global generator and Python's random)
    (tmp_path / "again").mkdir()
    again = run_probe(tmp_path / "again")
    assert again["loaded"]
    assert again["unseeded"][0] != forked["unseeded"][0]
    assert again["unseeded"][1] != forked["unseeded"][1]
    assert forked["cwd"] == plain["cwd"] == str(notebooks.NOTEBOOK_DIR)


@pytest.mark.usefixtures("server")
def test_a_kernel_in_another_environment_is_an_ordinary_one(tmp_path):
    # other BLAS threads than the server loaded OpenBLAS with: a fork would not have them
    other = str(int(os.environ.get("OPENBLAS_NUM_THREADS", "1")) + 1)
    found = run_probe(tmp_path, threads=int(other))
    assert not found["loaded"]
    assert found["ppid"] == os.getpid()
    assert found["threads"] == other


def kernel_manager():
    return notebooks.ipc_kernel_manager()(kernel_name="python3")


async def _started(manager):
    await manager.start_kernel(cwd=str(notebooks.NOTEBOOK_DIR))
    client = manager.client()
    client.start_channels()
    await client.wait_for_ready(timeout=60)
    return client


async def _kernel_pid(client, folder: Path) -> int:
    marker = folder / "pid"
    client.execute(f"import os; open({str(marker)!r}, 'w').write(str(os.getpid()))")
    await client.get_shell_msg(timeout=30)
    return int(marker.read_text())


@pytest.mark.usefixtures("server")
def test_an_interrupt_reaches_the_forked_kernel(tmp_path):
    async def interrupted() -> dict:
        manager = kernel_manager()
        client = await _started(manager)
        try:
            pid = await _kernel_pid(client, tmp_path)
            assert pid != manager.provisioner.process.pid  # the fork, not its stand-in
            client.execute("import time; time.sleep(120)")
            await asyncio.sleep(1.0)
            await manager.interrupt_kernel()
            return (await client.get_shell_msg(timeout=30))["content"]
        finally:
            client.stop_channels()
            await manager.shutdown_kernel(now=True)

    reply = asyncio.run(interrupted())
    assert reply["status"] == "error"
    assert reply["ename"] == "KeyboardInterrupt"


def _gone(pid: int, within_s: float = 20.0) -> bool:
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


def _kill(tmp_path: Path, victim: str) -> tuple[int, int]:
    """Start a kernel, SIGKILL its ``victim`` ("stand-in" or "fork"); (the fork's pid, the
    stand-in's exit status)."""

    async def killed() -> tuple[int, int]:
        manager = kernel_manager()
        client = await _started(manager)
        pid = await _kernel_pid(client, tmp_path)
        client.stop_channels()
        stand_in = manager.provisioner.process
        assert pid != stand_in.pid  # the fork, not its stand-in
        os.kill(stand_in.pid if victim == "stand-in" else pid, signal.SIGKILL)
        status = await asyncio.to_thread(stand_in.wait, 20)
        await manager.cleanup_resources()
        return pid, status

    return asyncio.run(killed())


@pytest.mark.usefixtures("server")
def test_killing_the_stand_in_kills_its_fork(tmp_path):
    fork, _ = _kill(tmp_path, "stand-in")  # as jupyter_client kills a kernel that hangs
    assert _gone(fork)


@pytest.mark.usefixtures("server")
def test_a_fork_killed_is_a_kernel_killed_for_jupyter_client(tmp_path):
    _, status = _kill(tmp_path, "fork")  # as the out-of-memory killer would
    assert status == -signal.SIGKILL


def test_the_server_and_its_forks_end_with_the_process_that_started_it(tmp_path):
    script = tmp_path / "owner.py"
    script.write_text(
        "import os, sys, time\n"
        "from pdmap._repo import prewarmed\n"
        "with prewarmed.serving():\n"
        "    print(os.environ[prewarmed.ADDRESS_VARIABLE], flush=True)\n"
        "    time.sleep(300)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != prewarmed.ADDRESS_VARIABLE}
    owner = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, env=env, text=True)
    try:
        address = owner.stdout.readline().strip()
        deadline = time.monotonic() + 120
        while not os.path.exists(address):
            assert time.monotonic() < deadline, "the server did not start listening"
            time.sleep(0.1)
    finally:
        owner.kill()  # no clean-up of its own: the server must notice
        owner.wait()
        owner.stdout.close()
    deadline = time.monotonic() + 20
    while os.path.exists(address) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not os.path.exists(address), "the server outlived the process that started it"


def test_kernel_command_forks_only_ipykernel_and_only_where_a_server_listens(server, tmp_path, monkeypatch):
    ipykernel = [sys.executable, "-m", "ipykernel_launcher", "-f", "c.json"]
    assert prewarmed.kernel_command(ipykernel)[-5:] == ipykernel
    assert prewarmed.kernel_command(ipykernel)[3:5] == ["launch", server]
    other = ["/usr/bin/julia", "-i", "kernel.jl", "c.json"]
    assert prewarmed.kernel_command(other) == other
    # the interpreter a venv's python links to has other packages: not this server's
    base = [os.path.realpath(sys.executable), *ipykernel[1:]]
    if base[0] != sys.executable:
        assert prewarmed.kernel_command(base) == base
    monkeypatch.setenv(prewarmed.ADDRESS_VARIABLE, str(tmp_path / "nobody"))
    assert prewarmed.kernel_command(ipykernel) == ipykernel
    monkeypatch.delenv(prewarmed.ADDRESS_VARIABLE)
    assert prewarmed.kernel_command(ipykernel) == ipykernel


def test_the_server_refuses_a_stranger_and_stays_up(server, tmp_path):
    import socket

    for request in (b"not json\n", json.dumps({"argv": [], "cwd": "/", "env": {"NUMBA_X": "1"}}).encode() + b"\n"):
        connection = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        connection.connect(server)
        socket.send_fds(connection, [b"k"], [0, 1, 2])
        connection.sendall(request)
        assert json.loads(prewarmed.Lines(connection).next()) == {"refused": True}
        connection.close()
    (tmp_path / "after").mkdir()
    assert run_probe(tmp_path / "after")["loaded"]


def test_notebook_modules_reads_each_form_of_import(tmp_path):
    source = (
        "import numpy as np, json\n"
        "from pdmap.analysis import evaluation, metrics as m\n"
        "from pdmap.som import (smoothing)\n"
        "    import scipy.linalg\n"
        "x = 1  # import nothing\n"
        "from . import local\n"
    )
    cell = {"cell_type": "code", "source": source, "metadata": {}, "outputs": []}
    text = {"cell_type": "markdown", "source": "import markdown_is_not_code", "metadata": {}}
    (tmp_path / "a.ipynb").write_text(json.dumps({"cells": [text, cell]}))
    assert prewarmed.notebook_modules(tmp_path) == [
        "numpy", "json", "pdmap.analysis", "pdmap.analysis.evaluation", "pdmap.analysis.metrics",
        "pdmap.som", "pdmap.som.smoothing", "scipy.linalg",
    ]


def test_search_paths_compare_by_their_folders_and_what_no_library_reads_as_it_loads_is_ignored():
    once = {"PYTHONPATH": "/a:/b", "OPENBLAS_NUM_THREADS": "1", "JPY_PARENT_PID": "3", "LINES": "24"}
    twice = {"PYTHONPATH": "/a:/a:/b:", "OPENBLAS_NUM_THREADS": "1", "PYTEST_XDIST_WORKER": "gw1",
             prewarmed.ADDRESS_VARIABLE: "/tmp/x"}  # fmt: skip
    assert prewarmed.comparable(once) == prewarmed.comparable(twice) == {
        "PYTHONPATH": "/a:/b", "OPENBLAS_NUM_THREADS": "1",
    }
    assert prewarmed.comparable({"PYTHONPATH": "/b:/a"}) != prewarmed.comparable(once)


def test_a_fork_needs_the_servers_environment_but_what_its_libraries_set_as_they_load():
    started = {"OPENBLAS_NUM_THREADS": "1", "HOME": "/root", "TZ": "UTC"}
    loaded = {"MPLCONFIGDIR": "/set/as/it/loads"}
    assert prewarmed.same_environment(started, started, loaded)
    assert prewarmed.same_environment({**started, **loaded, "JPY_PARENT_PID": "9"}, started, loaded)
    for changed in ({"MPLCONFIGDIR": "/other"}, {"OPENBLAS_NUM_THREADS": "2"}, {"HOME": "/tmp"},
                    {"TZ": "EST"}, {"PDMAP_HOME": "/elsewhere"}, {"PYTHONPATH": "src"}):  # fmt: skip
        assert not prewarmed.same_environment({**started, **changed}, started, loaded), changed
    assert not prewarmed.same_environment({}, started, loaded)
