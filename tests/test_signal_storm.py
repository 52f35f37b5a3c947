"""Signals at exit: no burst of SIGINT and SIGTERM, wherever it lands, leaves a valve pressurised.

Two ways of placing the signals: deterministically, at every function call of the
rig's exit path in turn (``sys.setprofile`` counts the calls), and free-running, from a
second thread at random moments while the rig works and exits. Every ``setVoltage``
the fake board accepted is journaled; each trial ends with every output's last
setpoint at 0 V, the channel closed and the rig reporting itself vented, for a robot of
one to eight chambers (the trials cycle through :data:`test_valves.CHAMBERS`).
"""

import gc
import signal
import sys
import threading
import time

import numpy as np
import pytest
from fake_devices import Board, FakeCamera, phidget_api
from test_valves import CHAMBERS, lab_config

from pdmap import errors as pdmap_errors
from pdmap.hardware.rig import LabRig

BURSTS = {
    "SIGINT": (signal.SIGINT,),
    "SIGINT x3": (signal.SIGINT,) * 3,
    "SIGTERM x2": (signal.SIGTERM,) * 2,
    "SIGINT, SIGTERM, SIGINT": (signal.SIGINT, signal.SIGTERM, signal.SIGINT),
}


def _terminate(signum, _frame):
    raise SystemExit(128 + signum)


@pytest.fixture
def user_handlers():
    """Ctrl-C raising KeyboardInterrupt, SIGTERM raising SystemExit (never killing pytest).

    A shell's background jobs (CI) start with SIGINT ignored; a user's terminal
    has Python's own handler, which is the case that matters here.
    """
    previous = {
        signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
        signal.SIGTERM: signal.signal(signal.SIGTERM, _terminate),
    }
    yield
    for signum, handler in previous.items():
        signal.signal(signum, handler)
    # nothing left blocked: a blocked signal never arrives, here or in a child process
    assert not set(signal.pthread_sigmask(signal.SIG_BLOCK, ())) & {signal.SIGINT, signal.SIGTERM}


def _pressures(n):
    return [90.0] + [40.0] * (n - 1)


def _pressurised_rig(n=3):
    board = Board()
    rig = LabRig(lab_config(n=n), valve_api=phidget_api(board), camera=FakeCamera())
    rig._valves.vent_settle_s = 0.0
    rig.command(_pressures(n))
    return board, rig


def _last_setpoints(board):
    """The last voltage each output accepted, from the journal of calls."""
    last = {}
    for serial, channel, method, args in board.calls:
        if method == "setVoltage":
            last[serial, channel] = args[0]
    return last


def _assert_safe(board, rig, n=3):
    outputs = [ch for ch in board.channels if hasattr(ch, "enabled")]
    assert len(outputs) == n
    assert len(_last_setpoints(board)) == n
    assert all(v == 0.0 for v in _last_setpoints(board).values()), _last_setpoints(board)
    assert all(not ch.is_open for ch in outputs)
    assert rig.vented


def _exit_with_burst_at(call_index, burst, n=3):
    """Leave a pressurised ``n``-chamber rig's `with` block; send ``burst`` at its
    ``call_index``-th call.

    Returns the board, the rig, how many calls the exit path made and what escaped
    (``"not sent"`` if the path ended before its ``call_index``-th call).
    """
    board, rig = _pressurised_rig(n)
    calls, sent = [0], []

    def profile(_frame, event, _arg):
        if event in ("call", "c_call"):
            if calls[0] == call_index:
                sent.append(call_index)
                for signum in burst:
                    signal.raise_signal(signum)
            calls[0] += 1

    escaped = None
    # No garbage collection inside the traced path: a collection runs other libraries' gc
    # callbacks (Hypothesis registers one once imported), whose calls would be counted as
    # the exit path's and could take the burst, out of the path being tested (seen once).
    collecting = gc.isenabled()
    gc.disable()
    try:
        try:
            sys.setprofile(profile)
            rig.__exit__(None, None, None)
        finally:
            sys.setprofile(None)
            if collecting:
                gc.enable()
    except (KeyboardInterrupt, SystemExit) as error:
        escaped = type(error)
    if not sent:
        escaped = "not sent"
    return board, rig, calls[0], escaped


@pytest.mark.usefixtures("user_handlers")
@pytest.mark.parametrize("n", [1, 3, 8])
@pytest.mark.parametrize("burst", list(BURSTS), ids=list(BURSTS))
def test_a_burst_at_every_call_of_the_exit_path_leaves_every_valve_at_zero(burst, n):
    # a quiet exit counts the calls (the first exit of a process makes a few more: caches)
    _, _, n_calls, escaped = _exit_with_burst_at(-1, (), n)
    assert escaped == "not sent"
    assert n_calls > 30 + 5 * n  # every channel's vent is on the path
    raised = []
    for k in range(n_calls):
        board, rig, _, escaped = _exit_with_burst_at(k, BURSTS[burst], n)
        _assert_safe(board, rig, n)
        raised.append(escaped)
    # the signals are not swallowed: each placement stops the program as a signal of the
    # burst asks (SIGTERM wins within a vent; after it, the first to arrive)
    asks = {signal.SIGINT: KeyboardInterrupt, signal.SIGTERM: SystemExit}
    expected = {asks[signum] for signum in BURSTS[burst]}
    assert set(raised) - {"not sent"} == expected
    assert raised.count("not sent") < 10
    assert signal.getsignal(signal.SIGTERM) is _terminate  # the user's handlers are back
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def _storm(seed, stop):
    """Bursts of 1-4 signals at random moments until ``stop`` is set."""
    rng = np.random.default_rng(seed)
    time.sleep(rng.uniform(0.0, 0.03))
    for _ in range(rng.integers(1, 4)):
        if stop.is_set():
            return
        for signum in rng.choice([signal.SIGINT, signal.SIGTERM], size=rng.integers(1, 5)):
            signal.pthread_kill(threading.main_thread().ident, int(signum))
            time.sleep(rng.uniform(0.0, 5e-4))
        time.sleep(rng.uniform(0.0, 0.01))


@pytest.mark.usefixtures("user_handlers")
def test_free_running_signal_storms_never_leave_pressure():
    # the user's handlers raise only while the rig runs: a signal that lands in this test's
    # own bookkeeping (between the rig's end and the storm's) is not the rig's to survive
    armed = threading.Event()

    def interrupt(signum, _frame):
        if armed.is_set():
            raise KeyboardInterrupt if signum == signal.SIGINT else SystemExit(128 + signum)

    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)
    stopped_by = []
    for seed in range(60):
        n = CHAMBERS[seed % len(CHAMBERS)]
        board, rig = _pressurised_rig(n)
        stop = threading.Event()
        storm = threading.Thread(target=_storm, args=(seed, stop))
        outcome = "ran"
        armed.set()  # before the storm starts: a signal may land while it starts
        try:
            try:
                storm.start()
                with rig:
                    for _ in range(4):
                        rig.command(_pressures(n))
                        rig.advance(0.01)
            finally:
                armed.clear()
        except (KeyboardInterrupt, SystemExit) as error:
            outcome = type(error).__name__
        stop.set()
        if storm.ident is not None:  # a signal may have stopped start() before the thread ran
            storm.join()
        time.sleep(0.005)  # let the last signals reach their (now quiet) handler
        _assert_safe(board, rig, n)
        stopped_by.append(outcome)
    # the storms did interrupt most runs, by both kinds of signal
    assert {"KeyboardInterrupt", "SystemExit"} <= set(stopped_by)


CHILD = """
import signal, sys
sys.path.insert(0, sys.argv[1])
n = int(sys.argv[2])  # chambers
signal.signal(signal.SIGINT, signal.default_int_handler)  # a terminal's Ctrl-C; SIGTERM: default
from fake_devices import Board, FakeCamera, phidget_api
from test_valves import lab_config
from pdmap import errors as pdmap_errors
from pdmap.hardware.rig import LabRig


class Journal(list):
    \"\"\"Every call the fake board accepts, written out at once: the parent reads what was
    set even if the process is killed right after.\"\"\"

    def append(self, call):
        super().append(call)
        serial, channel, method, args = call
        if method == "setVoltage":
            sys.stdout.write(f"set {channel} {args[0]}\\n")
            sys.stdout.flush()


board = Board()
board.calls = Journal()
with LabRig(lab_config(n=n), valve_api=phidget_api(board), camera=FakeCamera()) as rig:
    rig._valves.vent_settle_s = 0.0
    print("running", flush=True)
    while True:
        rig.command([90.0] + [40.0] * (n - 1))
        rig.advance(0.005)
"""


@pytest.mark.parametrize("seed", range(6))
def test_bursts_sent_from_another_process_leave_every_valve_at_zero(seed):
    import os
    import subprocess
    from pathlib import Path

    rng = np.random.default_rng(seed)
    n = CHAMBERS[seed % len(CHAMBERS)]
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(Path(__file__).parent), str(n)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        start_new_session=True,  # not in pytest's process group: only these signals reach it
    )
    for line in child.stdout:
        if line.strip() == "running":
            break
    time.sleep(rng.uniform(0.0, 0.2))
    for signum in rng.choice([signal.SIGINT, signal.SIGTERM], size=rng.integers(2, 8)):
        os.kill(child.pid, int(signum))
        time.sleep(rng.uniform(0.0, 0.003))
    out, _ = child.communicate(timeout=60)
    last = {}
    for line in out.splitlines():
        if line.startswith("set "):
            _, channel, volts = line.split()
            last[int(channel)] = float(volts)
    assert last == dict.fromkeys(range(n), 0.0), out[-500:]
    assert child.returncode != 0  # the signals stopped it


@pytest.mark.usefixtures("user_handlers")
@pytest.mark.parametrize("n", [1, 3, 8])
def test_a_watchdog_vent_overlapping_the_exit_leaves_signals_working(n):
    board = Board(failsafe=False)  # the software watchdog vents when the loop stalls
    rig = LabRig(lab_config(n=n), valve_api=phidget_api(board), camera=FakeCamera())
    rig._valves.failsafe_ms = 60
    rig._valves.vent_settle_s = 0.5  # the main thread's vent waits on the watchdog's
    with rig:
        rig.command(_pressures(n))
        time.sleep(0.45)  # the loop stalls: the watchdog (waking every 0.33 s) starts venting
    _assert_safe(board, rig, n)
    time.sleep(0.5)
    with pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
    with pytest.raises(SystemExit):
        signal.raise_signal(signal.SIGTERM)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert signal.getsignal(signal.SIGTERM) is _terminate


@pytest.mark.usefixtures("user_handlers")
@pytest.mark.parametrize("n", [1, 3, 8])
@pytest.mark.parametrize(
    ("signum", "raised"), [(signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, SystemExit)]
)
def test_a_signal_caught_inside_a_garbage_collector_callback_still_stops_the_program(
    signum, raised, n
):
    """CPython swallows an exception raised inside a gc callback (Hypothesis registers
    one). A Ctrl-C landing there vents the valves, but its KeyboardInterrupt is lost and
    the program would go on: the rig's next call raises it instead (not a ValveError)."""
    board, rig = _pressurised_rig(n)
    fired = []

    def callback(phase, _info):
        if phase == "start" and not fired:
            fired.append(phase)
            signal.raise_signal(signum)  # the handler runs here, inside the callback

    gc.callbacks.append(callback)
    try:
        gc.collect()  # the signal's exception is swallowed in here
    finally:
        gc.callbacks.remove(callback)
    assert fired
    _assert_safe(board, rig, n)  # vented at once
    with pytest.raises(raised):
        rig.command(_pressures(n))
    with pytest.raises(pdmap_errors.ValveError):  # raised once: then the bank is just closed
        rig.command(_pressures(n))
