"""Notebook kernels forked from a process that has already imported and warmed pdmap.

A fresh kernel spends about 3 s of a core before a notebook's first line of work:
0.7 s for papermill to start ipykernel and run an empty cell, 1.3-2.1 s to import NumPy,
SciPy, matplotlib and pdmap (by notebook), and 1.6 s for numba to load the map's and the
simulator's machine code from its cache.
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
kills the fork and what it started. The server forks only for the interpreter it runs and an
environment equal to its own in every variable read as a library loads (:data:`IMPORT_TIME`;
or as its libraries set it when they loaded). For any other, when no
server answers within :data:`REPLY_S`, or when a signal reaches the stand-in before its
fork is known, the stand-in replaces itself with the ordinary kernel (``os.execv``): the
notebook runs the same, only slower.

What a fork shares with the server and a fresh kernel would not: the hash seed of strings
(``hash("abc")``; set ``PYTHONHASHSEED`` for the same in every process), the server's
umask, resource limits and niceness, and the libraries' own settings at import (OpenCV's
``LD_LIBRARY_PATH`` for subprocesses). NumPy's global generator and Python's ``random``
are reseeded from the OS in each fork.

Used by the notebook runner (``make reproduce``) and by ``tests/conftest.py``
(``make test``) through :func:`serving`; never by ``make lab``, whose kernels are the
ordinary ones. Linux only (fork after libraries have loaded is what Linux's C library and
these libraries support; macOS's system frameworks do not); elsewhere :func:`serving` does
nothing.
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
import time
import uuid
from collections.abc import Iterator

#: The variable that tells a kernel manager where the server listens.
ADDRESS_VARIABLE = "PDMAP_PREWARMED_KERNELS"
#: Environment variables, by their start, that the interpreter and the libraries a server
#: has loaded read as they load: numba, NumPy, OpenBLAS, OpenMP and MKL, matplotlib (its
#: MPL* and the HOME and XDG_* folders of its configuration), the interpreter's PYTHON*,
#: tempfile's folder, time's zone, the locale, pdmap's own PDMAP_*. A fork is made only
#: where each is the server's. (Others, such as a terminal's LINES and COLUMNS, are read
#: when used, and the fork has the stand-in's environment.)
IMPORT_TIME = (
    "NUMBA_", "NPY_", "OPENBLAS_", "OMP_", "MKL_", "MPL", "HOME", "XDG_", "PYTHON",
    "TMPDIR", "TEMP", "TMP", "TZ", "LANG", "LC_", "PDMAP_",
)  # fmt: skip
#: What the stand-in forwards to its fork (SIGKILL cannot be caught: the server sees the
#: stand-in's socket close and kills the fork).
FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1, signal.SIGUSR2)
#: The kernel command this stands in for (jupyter_client's python3 kernel spec).
IPYKERNEL = ["-m", "ipykernel_launcher"]
#: Seconds the server gives a stand-in to say what it wants, and the stand-in the server to
#: answer (longer: the server forks only within its own limit, never after the stand-in
#: has given up and become an ordinary kernel on the same connection file).
HANDSHAKE_S, REPLY_S = 5.0, 30.0


def comparable(env: dict[str, str]) -> dict[str, str]:
    """The variables of ``env`` in :data:`IMPORT_TIME` (but :data:`ADDRESS_VARIABLE`), each
    search path (``…PATH``) as its folders once each (a folder named twice is searched as if
    named once)."""
    found = {}
    for name, value in env.items():
        if name.startswith(IMPORT_TIME) and name != ADDRESS_VARIABLE:
            found[name] = (
                os.pathsep.join(dict.fromkeys(p for p in value.split(os.pathsep) if p))
                if name.endswith("PATH")
                else value
            )
    return found


def same_environment(asked: dict, started: dict, loaded: dict) -> bool:
    """Whether a kernel started in ``asked`` would load its libraries as the server did:
    each variable of :data:`IMPORT_TIME` is the server's as it started (``started``) or as
    its libraries set it when they loaded (``loaded``, which a process that has loaded them
    passes on), and no folder of ``PYTHONPATH`` is relative (it would be found from another
    working directory)."""
    asked, before, after = comparable(asked), comparable(started), comparable({**started, **loaded})
    if any(not os.path.isabs(folder) for folder in asked.get("PYTHONPATH", "").split(os.pathsep) if folder):
        return False
    return all(asked.get(name) in (before.get(name), after.get(name)) for name in {*asked, *before, *after})


def kernel_command(command: list[str]) -> list[str]:
    """The command that starts ``command``'s kernel as a fork of the server named by
    :data:`ADDRESS_VARIABLE`, or ``command`` itself where no server is named or listens,
    or where it is not ipykernel's on this interpreter."""
    address = os.environ.get(ADDRESS_VARIABLE, "")
    # the interpreters' paths, not what they link to: a venv's python links to its base
    # interpreter, which has other packages
    if (
        not address
        or command[1:3] != IPYKERNEL
        or os.path.abspath(command[0]) != os.path.abspath(sys.executable)
        or not os.path.exists(address)
    ):
        return command
    return [sys.executable, "-S", os.path.abspath(__file__), "launch", address, *command]


class Lines:
    """Newline-ended messages read from a socket, one at a time (two that arrive together
    are two)."""

    def __init__(self, connection: socket.socket):
        self.connection, self.buffer = connection, b""

    def next(self, deadline: float | None = None) -> bytes:
        """The next message without its newline; empty when the other end closed first. A
        ``deadline`` (time.monotonic()) bounds the whole wait: TimeoutError after it."""
        while b"\n" not in self.buffer:
            if deadline is not None:
                self.connection.settimeout(max(deadline - time.monotonic(), 1e-3))
            chunk = self.connection.recv(65536)
            if not chunk:
                return b""
            self.buffer += chunk
        line, self.buffer = self.buffer.split(b"\n", 1)
        return line


def launch(address: str, command: list[str]) -> None:
    """The stand-in: ask the server at ``address`` for a fork running ``command``'s kernel,
    forward signals to it and exit as it exits; without a fork, become ``command``. Signals
    are held until the fork is known, then forwarded: none is lost, and none kills the
    stand-in half-way."""
    signal.pthread_sigmask(signal.SIG_BLOCK, FORWARDED)
    reply: dict = {}
    connection = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    lines = Lines(connection)
    try:
        connection.settimeout(REPLY_S)
        connection.connect(address)
        socket.send_fds(connection, [b"k"], [0, 1, 2])
        request = {"argv": command[3:], "cwd": os.getcwd(), "env": dict(os.environ),
                   "executable": os.path.abspath(command[0])}  # fmt: skip
        connection.sendall(json.dumps(request).encode() + b"\n")
        reply = json.loads(lines.next(time.monotonic() + REPLY_S) or b"{}")
    except (OSError, ValueError):
        reply = {}
    if "pid" not in reply:
        connection.close()
        signal.pthread_sigmask(signal.SIG_UNBLOCK, FORWARDED)  # a held signal is the kernel's
        os.execv(command[0], command)
    group = reply["pid"]

    def forward(signum: int, _frame) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(group, signum)

    for signum in FORWARDED:
        signal.signal(signum, forward)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, FORWARDED)
    connection.settimeout(None)
    parent = os.getppid()
    while not lines.buffer and not select.select([connection], [], [], 1.0)[0]:
        if os.getppid() != parent:  # papermill's process died: the server kills the fork
            sys.exit(1)
    try:
        line = lines.next()
    except OSError:
        line = b""
    code = json.loads(line)["exit"] if line else 1
    if code < 0:  # the fork died of a signal: so does its stand-in
        with contextlib.suppress(OSError, ValueError):  # SIGKILL's action is fixed already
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
    with its arguments, and exit as an ordinary kernel exits (its threads joined, its exit
    handlers run)."""
    import atexit
    import traceback

    code = 1
    try:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGTERM])  # held by the server to fork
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
        try:  # as the interpreter ends: its threads joined, then its exit handlers
            import threading

            threading._shutdown()
            atexit._run_exitfuncs()
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _fork(
    listener: socket.socket, connection: socket.socket, started: dict, loaded: dict, forks: dict
) -> None:
    """Read one stand-in's request from ``connection`` within :data:`HANDSHAKE_S` and fork
    its kernel (its environment the stand-in's with ``loaded`` set over it), recorded in
    ``forks`` before the stand-in is told; or tell it no and close the connection."""
    streams: list[int] = []
    try:
        deadline = time.monotonic() + HANDSHAKE_S
        connection.settimeout(HANDSHAKE_S)
        _, streams, _, _ = socket.recv_fds(connection, 1, 3)
        request = json.loads(Lines(connection).next(deadline))
        connection.settimeout(None)
        if (
            len(streams) != 3
            or request["executable"] != os.path.abspath(sys.executable)
            or not same_environment(request["env"], started, loaded)
            or time.monotonic() > deadline
        ):
            raise ValueError("not this server's interpreter or environment")
        request["env"].update(loaded)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        for stream in streams:
            os.close(stream)
        with contextlib.suppress(OSError):
            connection.sendall(b'{"refused": true}\n')
        connection.close()
        return
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        pid = os.fork()
    except OSError:  # out of processes or memory: the stand-in starts an ordinary kernel
        for stream in streams:
            os.close(stream)
        connection.close()
        return
    if pid == 0:
        _become_kernel(request, streams, [listener, connection, *forks.values()])
    forks[pid] = connection
    with contextlib.suppress(OSError):  # the fork did it first, or has already ended
        os.setpgid(pid, pid)  # before the stand-in can forward a signal to the group
    for stream in streams:
        os.close(stream)
    with contextlib.suppress(OSError):  # a stand-in gone already: its end is seen closed
        connection.sendall(json.dumps({"pid": pid}).encode() + b"\n")


def _kill_group(pid: int, signum: int = signal.SIGKILL) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pid, signum)


def serve(address: str) -> None:
    """The server: preload, listen at ``address``, then fork a kernel for each stand-in
    that asks, until its parent process ends or it is terminated; its forks end with it.
    A terminate is held while it forks (so no fork is left unrecorded) and handled between
    requests; nothing one stand-in does ends the loop."""
    os.setsid()  # out of the terminal's process group: Ctrl-C reaches its parent, not the forks
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(True))
    parent = os.getppid()
    started = dict(os.environ)
    _preload()
    # what the libraries set as they loaded (OpenCV its LD_LIBRARY_PATH): a fork has loaded them
    loaded = {name: value for name, value in os.environ.items() if started.get(name) != value}
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    forks: dict[int, socket.socket] = {}  # pid -> its stand-in's connection
    abandoned: set[int] = set()  # forks whose stand-in went away (killed)
    try:
        listener.bind(address)
        listener.listen(64)
        while os.getppid() == parent and not stopping:
            watched = [listener, *(c for pid, c in forks.items() if pid not in abandoned)]
            readable, _, _ = select.select(watched, [], [], 0.05)
            for ready in readable:
                if ready is not listener:  # a stand-in closed its end: it was killed
                    pid = next(p for p, c in forks.items() if c is ready)
                    abandoned.add(pid)
                    _kill_group(pid)
                    continue
                with contextlib.suppress(OSError):
                    connection, _ = listener.accept()
                    signal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGTERM])
                    try:
                        _fork(listener, connection, started, loaded, forks)
                    finally:
                        signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGTERM])
            _reap(forks, abandoned)
    finally:
        for pid in forks:
            _kill_group(pid)
        listener.close()
        with contextlib.suppress(OSError):
            os.unlink(address)


def _reap(forks: dict[int, socket.socket], abandoned: set[int]) -> None:
    """Collect the forks that ended; tell each one's stand-in its exit status."""
    while forks:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        connection = forks.pop(pid, None)
        abandoned.discard(pid)
        if connection is not None:
            with contextlib.suppress(OSError):
                connection.sendall(json.dumps({"exit": os.waitstatus_to_exitcode(status)}).encode() + b"\n")
            connection.close()


@contextlib.contextmanager
def serving() -> Iterator[subprocess.Popen | None]:
    """Within the block, kernels started from this process (and from processes it starts)
    are forks of a server started now, in this process's environment (the block yields its
    process): kernels the block starts before the server has preloaded (a few seconds) are
    ordinary ones. Does nothing (yields None) off Linux, where a server is already named,
    or where ``MPLBACKEND`` is not set (ipykernel picks its inline backend before
    matplotlib loads, which a server that loaded it first could not follow). A server that
    ended before the block is said so on stderr: its kernels were ordinary ones."""
    if not sys.platform.startswith("linux") or ADDRESS_VARIABLE in os.environ or not os.environ.get("MPLBACKEND"):
        yield None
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
        yield server
    finally:
        os.environ.pop(ADDRESS_VARIABLE, None)
        if server.poll() is not None:
            print(
                f"note: the prewarmed kernel server ended early (exit status {server.returncode}); "
                "later notebooks started ordinary kernels",
                file=sys.stderr,
            )
        server.terminate()
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
        with contextlib.suppress(OSError):
            os.unlink(address)


if __name__ == "__main__":
    del sys.path[0]  # this file's folder: its modules are pdmap._repo's, not top-level ones
    if sys.argv[1:2] == ["serve"] and len(sys.argv) == 3:
        serve(sys.argv[2])
    elif sys.argv[1:2] == ["launch"] and len(sys.argv) > 4:
        launch(sys.argv[2], sys.argv[3:])
    else:
        sys.exit(f"usage: {sys.argv[0]} serve ADDRESS | launch ADDRESS KERNEL-COMMAND...")
