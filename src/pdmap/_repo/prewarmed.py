"""Notebook kernels forked from a process that has already imported and warmed pdmap.

A fresh kernel spends about 3 s of a core before a notebook's first line of work:
0.7 s to start ipykernel, 1.3 s to import NumPy, SciPy, matplotlib and pdmap, and
1.6 s for numba to load the map's and the simulator's machine code from its cache.
``make test`` starts dozens of kernels, ``make reproduce`` ten. Here one server does
that work once (:func:`serve`: it imports what the notebooks import and runs
:data:`pdmap._repo.warm.GROUPS`), and each kernel is a fork of it, a copy made in
milliseconds that starts ipykernel at once. Forked kernels compute the same bits as
fresh ones: they are the same interpreter with the same libraries loaded in the same
environment, and the notebooks seed every random choice.

jupyter_client runs this file by its path as the kernel (:func:`kernel_command`); the file
imports only the standard library, so it starts in milliseconds. That stand-in
(:func:`launch`) hands the server its kernel's arguments, working directory, environment
and standard streams over a Unix socket, then stays as the kernel's process for
jupyter_client: it forwards the signals it is sent (an interrupt, a terminate) to the
fork's process group and exits with the fork's exit status; if it is killed, the server
kills the fork and what it started. The server forks only for an environment equal to its
own in every variable a library reads when it loads (:data:`IMPORT_TIME`). For any other,
or when no server answers, the stand-in replaces itself with the ordinary kernel
(``os.execv``): the notebook runs the same, only slower.

Used by the notebook runner (``make reproduce``) and by ``tests/conftest.py``
(``make test``) through :func:`serving`; never by ``make lab``, whose kernels are the
ordinary ones. POSIX only (fork, Unix sockets); elsewhere :func:`serving` does nothing.
A fork keeps the server's command line, so ``ps`` lists the kernels as ``prewarmed.py
serve``: the server is their parent.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import uuid
from collections.abc import Iterator

#: The variable that tells a kernel manager where the server listens.
ADDRESS_VARIABLE = "PDMAP_PREWARMED_KERNELS"
#: Environment variables read when a library loads (numba, NumPy, OpenBLAS, OpenMP, MKL,
#: matplotlib, the interpreter), by their start: a fork inherits the server's libraries as
#: they loaded, so it is only made where these are the server's. (Intel OpenMP's KMP_*,
#: which scikit-learn sets as it loads, and the dynamic loader's LD_*, which OpenCV amends
#: for subprocesses, do not change what the server has loaded.)
IMPORT_TIME = ("NUMBA_", "NPY_", "OPENBLAS_", "OMP_", "MKL_", "MPL", "PYTHON")
#: What the stand-in forwards to its fork (SIGKILL cannot be caught: the server sees the
#: stand-in's socket close and kills the fork).
FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1, signal.SIGUSR2)
#: The kernel command this stands in for (jupyter_client's python3 kernel spec).
IPYKERNEL = ["-m", "ipykernel_launcher"]


def import_time(env: dict[str, str]) -> dict[str, str]:
    """The variables of ``env`` in :data:`IMPORT_TIME`, each search path (``…PATH``) as its
    folders once each (a folder named twice is searched as if named once)."""
    found = {}
    for name, value in env.items():
        if name.startswith(IMPORT_TIME):
            found[name] = (
                os.pathsep.join(dict.fromkeys(p for p in value.split(os.pathsep) if p))
                if name.endswith("PATH")
                else value
            )
    return found


def kernel_command(command: list[str]) -> list[str]:
    """The command that starts ``command``'s kernel as a fork of the server named by
    :data:`ADDRESS_VARIABLE`, or ``command`` itself where no server is named or it is not
    ipykernel's."""
    address = os.environ.get(ADDRESS_VARIABLE, "")
    if not address or command[1:3] != IPYKERNEL or not os.path.exists(address):
        return command
    return [sys.executable, "-S", os.path.abspath(__file__), "launch", address, *command]


def _read_line(connection: socket.socket) -> bytes:
    """Bytes up to a newline (without it); empty when the other end closed first."""
    chunks = []
    while True:
        chunk = connection.recv(65536)
        if not chunk:
            return b""
        chunks.append(chunk)
        if chunk.endswith(b"\n"):
            return b"".join(chunks)[:-1]


def launch(address: str, command: list[str]) -> None:
    """The stand-in: ask the server at ``address`` for a fork running ``command``'s kernel,
    forward signals to it and exit as it exits; without a fork, become ``command``."""
    reply: dict = {}
    connection = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        connection.connect(address)
        socket.send_fds(connection, [b"k"], [0, 1, 2])
        request = {"argv": command[3:], "cwd": os.getcwd(), "env": dict(os.environ)}
        connection.sendall(json.dumps(request).encode() + b"\n")
        reply = json.loads(_read_line(connection) or b"{}")
    except (OSError, ValueError):
        reply = {}
    if "pid" not in reply:
        connection.close()
        os.execv(command[0], command)
    group = reply["pid"]

    def forward(signum: int, _frame) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(group, signum)

    for signum in FORWARDED:
        signal.signal(signum, forward)
    parent = os.getppid()
    while not select.select([connection], [], [], 1.0)[0]:
        if os.getppid() != parent:  # papermill's process died: the server kills the fork
            sys.exit(1)
    line = _read_line(connection)
    code = json.loads(line)["exit"] if line else 1
    if code < 0:  # the fork died of a signal: so does its stand-in
        signal.signal(-code, signal.SIG_DFL)
        os.kill(os.getpid(), -code)
    sys.exit(code)


def notebook_modules(folder) -> list[str]:
    """Every module the notebooks in ``folder`` import (``import a.b``, ``from a.b import
    c``: ``a.b`` and ``a.b.c``, which may be a module), in order of first appearance."""
    from pathlib import Path

    found: dict[str, None] = {}
    for notebook in sorted(Path(folder).glob("*.ipynb")):
        for cell in json.loads(notebook.read_text(encoding="utf-8"))["cells"]:
            if cell["cell_type"] != "code":
                continue
            for line in "".join(cell["source"]).splitlines():
                words = line.split()
                if len(words) >= 2 and words[0] == "import":
                    for part in " ".join(words[1:]).split(","):
                        found.setdefault(part.split()[0], None)
                elif len(words) >= 4 and words[0] == "from" and words[2] == "import":
                    found.setdefault(words[1], None)
                    for name in " ".join(words[3:]).strip("()").split(","):
                        if name.split():
                            found.setdefault(f"{words[1]}.{name.split()[0]}", None)
    return [name for name in found if not name.startswith(".")]


def _preload() -> None:
    """Import what the notebooks import and ipykernel, then run the warm-up groups: what
    every fork then has without doing it."""
    import importlib

    from pdmap._repo import paths, warm

    for name in notebook_modules(paths.ROOT / "notebooks"):
        # a name that is no module, or a notebook's own error, which the notebook raises itself
        with contextlib.suppress(Exception):
            importlib.import_module(name)
    importlib.import_module("ipykernel.kernelapp")
    for group in warm.GROUPS.values():
        with contextlib.suppress(Exception):  # a checkout without its data: the imports still count
            group()


def _become_kernel(request: dict, streams: list[int], inherited: list[socket.socket]) -> None:
    """In the fork: take the stand-in's streams, directory and environment, run ipykernel
    with its arguments, and exit as an ordinary kernel exits (its exit handlers run)."""
    import atexit
    import traceback

    code = 1
    try:
        os.setpgid(0, 0)  # a process group of its own (the server sets it too, before it replies)
        for open_socket in inherited:
            open_socket.close()
        for target, stream in enumerate(streams):
            os.dup2(stream, target)
            os.close(stream)
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        # NumPy's global generator, seeded from the OS as a fresh interpreter's is (Python's
        # random reseeds itself in a fork); else every fork would draw the server's numbers
        if "numpy" in sys.modules:
            sys.modules["numpy"].random.seed()
        from ipykernel import kernelapp

        # ipykernel read JPY_PARENT_PID when the server imported it; given as an argument,
        # it is this kernel's again (the stand-in's parent: papermill's process)
        parent = request["env"].get("JPY_PARENT_PID", "0")
        sys.argv = [kernelapp.__file__, *request["argv"], f"--IPKernelApp.parent_handle={parent}"]
        kernelapp.launch_new_instance()
        code = 0
    except SystemExit as stop:
        code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
    except BaseException:  # noqa: BLE001 (the fork must not return into the server's loop)
        traceback.print_exc()
    finally:
        try:
            atexit._run_exitfuncs()
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _same_libraries(asked: dict, own: dict, loaded: dict) -> bool:
    """Whether a kernel started with the import-time variables ``asked`` loads its libraries
    as the server did: each is the server's as it started (``own``) or as its libraries set
    it when they loaded (``loaded``), which a process that has loaded them passes on."""
    after = import_time({**own, **loaded})
    return all(asked.get(name) in (own.get(name), after.get(name)) for name in {*asked, *own, *after})


def _fork(
    listener: socket.socket, connection: socket.socket, own: dict, loaded: dict, others: list
) -> int | None:
    """Read one stand-in's request from ``connection`` and fork its kernel (its environment
    the stand-in's with ``loaded`` set over it); the fork's pid, or None (refused: told so,
    and the connection closed)."""
    streams: list[int] = []
    try:
        connection.settimeout(10.0)  # a stand-in that connects and says nothing
        _, streams, _, _ = socket.recv_fds(connection, 1, 3)
        request = json.loads(_read_line(connection))
        connection.settimeout(None)
        if len(streams) != 3 or not _same_libraries(import_time(request["env"]), own, loaded):
            raise ValueError("not this server's environment")
        request["env"].update(loaded)
    except (OSError, ValueError, KeyError, TypeError):
        for stream in streams:
            os.close(stream)
        with contextlib.suppress(OSError):
            connection.sendall(b'{"refused": true}\n')
        connection.close()
        return None
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        _become_kernel(request, streams, [listener, connection, *others])
    with contextlib.suppress(OSError):  # the fork did it first, or has already ended
        os.setpgid(pid, pid)  # before the stand-in can forward a signal to the group
    for stream in streams:
        os.close(stream)
    connection.sendall(json.dumps({"pid": pid}).encode() + b"\n")
    return pid


def _kill_group(pid: int, signum: int = signal.SIGKILL) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pid, signum)


def serve(address: str) -> None:
    """The server: preload, listen at ``address``, then fork a kernel for each stand-in
    that asks, until its parent process ends or it is terminated; its forks end with it."""
    os.setsid()  # out of the terminal's process group: Ctrl-C reaches its parent, not the forks
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))  # stopped: its forks are killed
    parent = os.getppid()
    started = dict(os.environ)
    own = import_time(started)
    _preload()
    # what the libraries set as they loaded (OpenCV its LD_LIBRARY_PATH): a fork has loaded them
    loaded = {name: value for name, value in os.environ.items() if started.get(name) != value}
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(address)
    listener.listen(64)
    forks: dict[int, socket.socket] = {}  # pid -> its stand-in's connection
    abandoned: set[int] = set()  # forks whose stand-in went away (killed)
    try:
        while os.getppid() == parent:
            watched = [listener, *(c for pid, c in forks.items() if pid not in abandoned)]
            readable, _, _ = select.select(watched, [], [], 0.05)
            for ready in readable:
                if ready is listener:
                    connection, _ = listener.accept()
                    pid = _fork(listener, connection, own, loaded, list(forks.values()))
                    if pid is not None:
                        forks[pid] = connection
                    continue
                pid = next(p for p, c in forks.items() if c is ready)
                abandoned.add(pid)  # the stand-in closed its end: it was killed
                _kill_group(pid)
            while forks:
                pid, status = os.waitpid(-1, os.WNOHANG)
                if pid == 0:
                    break
                connection = forks.pop(pid, None)
                abandoned.discard(pid)
                if connection is not None:
                    try:
                        code = os.waitstatus_to_exitcode(status)
                        connection.sendall(json.dumps({"exit": code}).encode() + b"\n")
                    except OSError:
                        pass
                    connection.close()
    finally:
        for pid in forks:
            _kill_group(pid)
        listener.close()
        if os.path.exists(address):
            os.unlink(address)


@contextlib.contextmanager
def serving() -> Iterator[None]:
    """Within the block, kernels started from this process (and from processes it starts)
    are forks of a server started now, in this process's environment: kernels the block
    starts before the server has preloaded (a few seconds) are ordinary ones. Does nothing
    without fork, where a server is already named, or where ``MPLBACKEND`` is not set
    (ipykernel picks its inline backend before matplotlib loads, which a server that
    loaded it first could not follow)."""
    if not hasattr(os, "fork") or ADDRESS_VARIABLE in os.environ or not os.environ.get("MPLBACKEND"):
        yield
        return
    address = os.path.join(tempfile.gettempdir(), f"pdmap-kernels-{uuid.uuid4().hex[:12]}")
    server = subprocess.Popen(
        # by its path: ``-m`` would import pdmap before the server notes its environment
        [sys.executable, os.path.abspath(__file__), "serve", address],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
    )
    os.environ[ADDRESS_VARIABLE] = address
    try:
        yield
    finally:
        os.environ.pop(ADDRESS_VARIABLE, None)
        server.terminate()
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
        if os.path.exists(address):
            os.unlink(address)


if __name__ == "__main__":
    del sys.path[0]  # this file's folder: its modules are pdmap._repo's, not top-level ones
    if sys.argv[1:2] == ["serve"] and len(sys.argv) == 3:
        serve(sys.argv[2])
    elif sys.argv[1:2] == ["launch"] and len(sys.argv) > 4:
        launch(sys.argv[2], sys.argv[3:])
    else:
        sys.exit(f"usage: {sys.argv[0]} serve ADDRESS | launch ADDRESS KERNEL-COMMAND...")
