"""Festo VPPE proportional pressure regulators driven by Phidget22 analog outputs.

Pressure to setpoint voltage, V = V_FS · p / p_FS (V_FS = 10 V for the -010-
variants, 5 V for the -005- ones), with p first clamped to [0, min(p_robot_max,
p_FS)] so that no pressure above the robot's limit and no negative voltage is
ever sent (Phidget outputs can go to -10 V). Below 1 % of V_FS the VPPE exhausts.
The actual-value output reads back p = p_FS (V - V_0) / (V_1 - V_0): 0-10 V on the
-010- variants, 1-5 V on the -005- ones (:class:`ValveModel`, from the data sheet).

Safety: the Phidget failsafe timer is enabled on every
output and refreshed by every setpoint, so the outputs drop to 0 V if the
process dies; where a board lacks failsafe (EPHIDGET_UNSUPPORTED), a
software watchdog thread vents when the control loop stops refreshing.
:meth:`ValveBank.vent` follows the manual's switch-off order: setpoints to
0 V, wait for the chambers to exhaust, disable, close; then supply air and
24 V may be switched off by hand.
"""

from __future__ import annotations

import logging
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks, optional
from pdmap.errors import ValveError

log = logging.getLogger(__name__)

SETPOINT_FULL_SCALE_V = 10.0
#: The most chambers (one valve and one output each) a lab configuration may drive; the
#: valve bank itself takes any number, each guarded alike (clamp, failsafe, venting).
MAX_CHAMBERS = 8
#: Festo VPPE part numbers: VPPE-3-1-<port>-<bar>-<signal>-<variant>, e.g. VPPE-3-1-1/8-2-010-E1
_VPPE = re.compile(
    r"^VPPE-3-1-(?P<port>1/8|1/4)-(?P<bar>2|6|10)-(?P<signal>010|420|005)-(?P<rest>[A-Z0-9]+)$"
)
#: Setpoint and actual-value ranges [V] of each signal code (Festo data sheet 557776 and the
#: VPPE catalogue): -010- takes 0-10 V and reports 0-10 V, -005- takes 0-5 V and reports 1-5 V.
SIGNALS = {"010": ((0.0, 10.0), (0.0, 10.0)), "005": ((0.0, 5.0), (1.0, 5.0))}


@dataclass(frozen=True)
class ValveModel:
    """A Festo VPPE variant, from its part number: what its setpoint and actual-value
    signals mean (:func:`valve_model`)."""

    part_number: str  # as Festo writes it (upper case)
    full_scale_kpa: float  # p_FS: 200, 600 or 1000 kPa (2, 6, 10 bar)
    port: str  # "1/8" or "1/4" (G thread)
    setpoint_v: tuple[float, float] = (0.0, 10.0)  # volts at 0 and at p_FS
    actual_v: tuple[float, float] = (0.0, 10.0)  # actual-value output at 0 and at p_FS

    def to_setpoint(self, pressures_kpa: ArrayLike, max_pressure_kpa: float) -> NDArray:
        """Setpoint volts for each pressure, clamped first to the robot's and the valve's limit."""
        return pressure_to_voltage(
            pressures_kpa, self.full_scale_kpa, max_pressure_kpa, self.setpoint_v[1]
        )

    def from_actual(self, volts: ArrayLike) -> NDArray[np.float64]:
        """Pressures [kPa] read on the actual-value output."""
        v0, v1 = self.actual_v
        return self.full_scale_kpa * (np.asarray(volts, dtype=float) - v0) / (v1 - v0)


def valve_model(part_number: str) -> ValveModel:
    """The :class:`ValveModel` of a Festo VPPE part number (any letter case, spaces around
    ignored). 4-20 mA variants (-420-) are refused: they need current outputs, and pdmap
    drives Phidget voltage outputs."""
    text = str(part_number).strip().upper()
    match = _VPPE.match(text)
    if not match:
        raise ValueError(
            f"unknown Festo VPPE part number {part_number!r}; expected "
            "VPPE-3-1-<1/8|1/4>-<2|6|10>-<010|005>-<variant>, e.g. 'VPPE-3-1-1/8-2-010-E1'"
        )
    if match["signal"] not in SIGNALS:
        raise ValueError(
            f"{text}: a 4-20 mA variant needs a current-loop output; pdmap drives Phidget "
            "voltage outputs, so use a 0-10 V (-010-) or 0-5 V (-005-) variant"
        )
    setpoint, actual = SIGNALS[match["signal"]]
    return ValveModel(text, 100.0 * float(match["bar"]), match["port"], setpoint, actual)


def full_scale_kpa(part_number: str) -> float:
    """The regulation full scale of a Festo VPPE from its part number [kPa]."""
    return valve_model(part_number).full_scale_kpa


def clamp_pressure(pressures_kpa: ArrayLike, max_pressure_kpa: float) -> NDArray[np.float64]:
    """Clamp to [0, max]; NaN becomes 0 (vent), never a setpoint."""
    p = np.nan_to_num(np.asarray(pressures_kpa, dtype=float), nan=0.0, posinf=max_pressure_kpa)
    return np.clip(p, 0.0, max_pressure_kpa)


def pressure_to_voltage(
    pressures_kpa: ArrayLike,
    full_scale: float,
    max_pressure_kpa: float,
    setpoint_full_v: float = SETPOINT_FULL_SCALE_V,
) -> NDArray:
    """Setpoint voltage for each pressure, V = V_FS p / p_FS, after clamping p to the robot's
    and the valve's limit."""
    limit = min(max_pressure_kpa, full_scale)
    volts = setpoint_full_v * clamp_pressure(pressures_kpa, limit) / full_scale
    return np.clip(volts, 0.0, setpoint_full_v)


def voltage_to_pressure(
    volts: ArrayLike, full_scale: float, setpoint_full_v: float = SETPOINT_FULL_SCALE_V
) -> NDArray[np.float64]:
    """The pressure a setpoint voltage asks for (the inverse of :func:`pressure_to_voltage`)."""
    return full_scale * np.asarray(volts, dtype=float) / setpoint_full_v


@dataclass(frozen=True)
class Channel:
    """A Phidget channel: device serial number, channel index, and hub port (-1: none)."""

    serial: int
    channel: int
    hub_port: int = -1


def _phidget_classes():
    def load(module: str, name: str):
        return getattr(optional.require(f"Phidget22.{module}", "the valves"), name)

    return (
        load("Devices.VoltageOutput", "VoltageOutput"),
        load("Devices.VoltageInput", "VoltageInput"),
        load("PhidgetException", "PhidgetException"),
        load("ErrorCode", "ErrorCode"),
    )


#: Phidget22.ErrorEventCode.EEPHIDGET_FAILSAFE: the failsafe timer expired and the output went to 0 V.
FAILSAFE_EVENT = 4108


#: The usual limits of a VoltageOutput's failsafe timer [ms]; the board's own
#: (getMinFailsafeTime / getMaxFailsafeTime) are checked again when the valves open.
FAILSAFE_RANGE_MS = (500, 30000)
#: The shortest period of the software watchdog that stands in on boards without failsafe [ms].
WATCHDOG_MIN_MS = 50
_GUARDED = (signal.SIGINT, signal.SIGTERM)
_MASK = getattr(signal, "pthread_sigmask", None)  # POSIX


class _SignalGuard:
    """SIGINT and SIGTERM handlers kept from the moment the valves open until all are at 0 V.

    A signal that arrives while no vent is under way vents the valves first
    and only then raises (``KeyboardInterrupt``, ``SystemExit(128 + signum)``,
    or the handler installed before), so no exception a signal causes can
    leave a chamber pressurised. While a vent is under way in any thread
    (``venting``) a signal is only recorded, and delivered once the vent is
    over. The handler's first instruction records the signal: a burst that
    lands before a vent has marked itself runs a complete vent of its own
    before it raises. A vent that ends in another thread (the software
    watchdog's) re-raises what it held back, and the handler, finding the valves
    closed, puts the previous handlers back and delivers it.
    Signals the process ignored before (``SIG_IGN``) stay ignored.
    """

    def __init__(self, vent) -> None:
        self._vent = vent
        self.venting: set[int] = set()  # the threads inside a vent now
        self.caught: list[int] = []
        self.lost: BaseException | None = None  # a delivery CPython swallowed (_LostSignals)
        self._previous: dict[int, object] = {}
        self._mask_at_open = _MASK(signal.SIG_BLOCK, ()) if _MASK else None  # (reads it)
        if threading.current_thread() is not threading.main_thread():
            log.warning(
                "valves opened outside the main thread: SIGINT and SIGTERM cannot be guarded "
                "(open them in the main thread, or vent them yourself on every exit path)"
            )
            return
        for signum in _GUARDED:
            if signal.getsignal(signum) is not signal.SIG_IGN:
                self._previous[signum] = signal.signal(signum, self._handle)

    def _handle(self, signum: int, _frame: object) -> None:
        self.caught.append(signum)
        if not self.venting:
            self._vent()  # vents, then delivers what was caught

    def release(self) -> None:
        """Put the previous handlers back (main thread; handlers others replaced stay)."""
        if threading.current_thread() is not threading.main_thread():
            return
        # Blocked while the handlers change, so that no signal finds one restored and the
        # other not; what arrives meanwhile is delivered, to the restored handlers, after.
        # The mask goes back to the one the bank opened with, inside `finally` from the
        # first instruction: a handler that runs as the block returns (and raises) must not
        # leave the signals blocked, for this process and every child it starts.
        try:
            if _MASK:
                _MASK(signal.SIG_BLOCK, _GUARDED)
            for signum in _GUARDED:
                self._restore(signum)
        finally:
            if _MASK:
                _MASK(signal.SIG_SETMASK, self._mask_at_open)

    def _restore(self, signum: int) -> None:
        if signum in self._previous and signal.getsignal(signum) == self._handle:
            signal.signal(signum, self._previous[signum])

    def deliver(self) -> None:
        """Raise what the caught signals would have raised (one exception for a burst)."""
        if not self.caught:
            return
        caught, self.caught = self.caught, []
        if threading.current_thread() is not threading.main_thread():
            for signum in dict.fromkeys(caught):  # the main thread's handler delivers them
                signal.raise_signal(signum)
            return
        signum = signal.SIGTERM if signal.SIGTERM in caught else caught[0]
        previous = self._previous.get(signum, signal.getsignal(signum))
        try:
            if callable(previous) and previous not in (self._handle, signal.default_int_handler):
                previous(signum, None)
            elif signum == signal.SIGINT and previous is not signal.SIG_IGN:
                raise KeyboardInterrupt
            elif previous is not signal.SIG_IGN:
                raise SystemExit(128 + signum)
        except BaseException as delivered:
            _LOST_SIGNALS.watch(delivered, self)
            raise


class _LostSignals:
    """The exceptions of signals that CPython swallowed, kept for the valve bank to raise.

    A signal handler runs wherever the main thread is between two bytecodes, and that
    can be inside a garbage-collector callback (libraries register them: Hypothesis
    does), where an exception is not raised but reported as "unraisable"
    (``sys.unraisablehook``) and lost. The valves are vented by then, but the program
    would go on as if no Ctrl-C or SIGTERM had come. The guard registers each exception
    it raises for a signal; this hook recognises one that was swallowed and gives it
    back to its guard, whose valve bank raises it at its next call (the next command,
    refresh or vent), so the program stops as the signal asked.
    """

    def __init__(self) -> None:
        self._raised: tuple[BaseException, _SignalGuard] | None = None
        self._previous_hook = None

    def watch(self, raised: BaseException, guard: _SignalGuard) -> None:
        """``raised`` is leaving ``guard``'s delivery: the latest only, one at a time."""
        if self._previous_hook is None:
            self._previous_hook, sys.unraisablehook = sys.unraisablehook, self._hook
        self._raised = (raised, guard)

    def _hook(self, unraisable) -> None:
        if self._raised is not None and unraisable.exc_value is self._raised[0]:
            raised, guard = self._raised
            self._raised = None
            guard.lost = raised
            return
        self._previous_hook(unraisable)


_LOST_SIGNALS = _LostSignals()


class ValveBank:
    """One VPPE per chamber on Phidget VoltageOutput channels, optional actual-value inputs.

    Any number of chambers (one output each, at least one): every setpoint is one
    pressure per output, clamped before it becomes a voltage; every output gets the
    failsafe and is vented on every exit path; the inputs, none or one per output,
    read back one pressure per chamber.

    ``api`` replaces the Phidget22 classes (tests pass fakes with the same
    method names and error codes).
    """

    def __init__(
        self,
        outputs: list[Channel],
        full_scale: float | ValveModel,
        max_pressure_kpa: float,
        inputs: list[Channel] | None = None,
        input_gain: float = 1.0,
        failsafe_ms: int = 1000,
        attach_timeout_ms: int = 5000,
        vent_settle_s: float = 0.5,
        api: tuple | None = None,
    ) -> None:
        if not outputs:
            raise ValueError("a valve bank needs at least one output channel (one per chamber)")
        if inputs and len(inputs) != len(outputs):
            raise ValueError(
                f"give one actual-value input per output ({len(outputs)}), or none; "
                f"got {len(inputs)}"
            )
        # a number: a 0-10 V valve of that full scale [kPa]
        self.model = (
            full_scale
            if isinstance(full_scale, ValveModel)
            else ValveModel("", checks.positive("full_scale", full_scale), "1/8")
        )
        self.full_scale = self.model.full_scale_kpa
        self.max_pressure_kpa = checks.positive("max_pressure_kpa", max_pressure_kpa)
        if self.max_pressure_kpa > self.full_scale:
            raise ValueError(
                f"max_pressure_kpa = {max_pressure_kpa} exceeds the valve's full scale "
                f"({self.full_scale:g} kPa): the setpoints would be clipped without a word"
            )
        # valve volts per volt read (2.0 behind a 2:1 divider)
        self.input_gain = checks.positive("input_gain", input_gain)
        # the board's own failsafe limits are checked when its channels open; a board
        # without failsafe gets the software watchdog, which can be faster
        self.failsafe_ms = checks.integer("failsafe_ms", failsafe_ms, WATCHDOG_MIN_MS)
        if self.failsafe_ms > FAILSAFE_RANGE_MS[1]:
            raise ValueError(
                f"failsafe_ms must lie in {WATCHDOG_MIN_MS}-{FAILSAFE_RANGE_MS[1]} ms, "
                f"got {failsafe_ms}"
            )
        self.vent_settle_s = checks.number("vent_settle_s", vent_settle_s)
        if not 0.0 <= self.vent_settle_s <= 10.0:
            raise ValueError(f"vent_settle_s must lie in 0-10 s, got {vent_settle_s}")
        self._api = api or _phidget_classes()
        output_cls, input_cls, self._exception, self._codes = self._api
        self._outputs, self._inputs = [], []
        self._faults: list[str] = []  # detaches and tripped failsafes, by channel
        self._software_watchdog: threading.Thread | None = None
        self._last_refresh = time.monotonic()
        self._lock = threading.RLock()
        self._closed = False  # every channel vented, disabled and closed
        self._venting = False  # vent() has started: no new setpoints
        self._vented: set[int] = set()  # outputs confirmed at 0 V
        self._shut: set[int] = set()  # vented outputs that were disabled and closed
        self._guard = _SignalGuard(self.vent)  # from here on, a signal vents first
        try:
            for spec in outputs:
                self._outputs.append(self._open(output_cls(), spec, attach_timeout_ms))
            for spec in inputs or []:
                self._inputs.append(self._open(input_cls(), spec, attach_timeout_ms))
            for ch in self._outputs:
                ch.setVoltage(0.0)
                ch.setEnabled(True)
            self._enable_failsafe()
        except BaseException:
            self.vent()
            raise

    def _open(self, ch, spec: Channel, timeout_ms: int):
        ch.setDeviceSerialNumber(spec.serial)
        if spec.hub_port >= 0:
            ch.setHubPort(spec.hub_port)
        ch.setChannel(spec.channel)
        ch.setOnDetachHandler(self._on_detach)
        ch.setOnErrorHandler(self._on_error)
        ch.openWaitForAttachment(timeout_ms)
        return ch

    @staticmethod
    def _name(ch) -> str:
        return f"serial {ch.getDeviceSerialNumber()} channel {ch.getChannel()}"

    def _on_detach(self, ch) -> None:
        self._faults.append(f"valve channel detached: {self._name(ch)}")

    def _on_error(self, ch, code: int, description: str) -> None:
        if code == FAILSAFE_EVENT:  # the channel now refuses setpoints until reopened
            self._faults.append(f"failsafe tripped on {self._name(ch)}")
        log.error("Phidget error event %s on %s: %s", code, self._name(ch), description)

    def _enable_failsafe(self) -> None:
        unsupported = False
        for ch in self._outputs:
            try:
                low, high = ch.getMinFailsafeTime(), ch.getMaxFailsafeTime()
                if not low <= self.failsafe_ms <= high:
                    raise ValueError(
                        f"failsafe_ms = {self.failsafe_ms} is outside the {low}-{high} ms this "
                        f"board allows ({self._name(ch)})"
                    )
                ch.enableFailsafe(self.failsafe_ms)
            except self._exception as error:
                if error.code != self._codes.EPHIDGET_UNSUPPORTED:
                    raise
                unsupported = True
        if unsupported:
            log.warning("failsafe unsupported on this board: using a software watchdog")
            self._software_watchdog = threading.Thread(target=self._watch, daemon=True)
            self._software_watchdog.start()

    def _watch(self) -> None:
        while not self._closed:  # alive until every channel is vented and closed
            time.sleep(self.failsafe_ms / 3000.0)
            if (
                time.monotonic() - self._last_refresh > self.failsafe_ms / 1000.0
                and not self._closed
            ):
                log.error("control loop silent for %d ms: venting", self.failsafe_ms)
                self.vent()

    def _raise_on_fault(self) -> None:
        if self._faults:
            raise ValveError("; ".join(self._faults))

    @property
    def hardware_failsafe(self) -> bool:
        return self._software_watchdog is None

    def _raise_lost(self) -> None:
        """Raise the exception of a signal that CPython swallowed (:class:`_LostSignals`)."""
        lost, self._guard.lost = self._guard.lost, None
        if lost is not None:
            raise lost

    def set_pressures(self, pressures_kpa: ArrayLike) -> NDArray[np.float64]:
        """Clamp, convert and send one setpoint per chamber; returns the volts sent."""
        self._raise_lost()
        self._raise_on_fault()
        volts = self.model.to_setpoint(pressures_kpa, self.max_pressure_kpa)
        if volts.shape != (len(self._outputs),):
            n = len(self._outputs)
            raise ValueError(
                f"expected {n} pressure{'s' if n != 1 else ''} (one per chamber), "
                f"got an array of shape {volts.shape}"
            )
        with self._lock:  # a vent (the watchdog's) cannot start between the check and the set
            if self._closed or self._venting:
                raise ValveError("the valves are vented and closed")
            for ch, v in zip(self._outputs, volts, strict=True):
                ch.setVoltage(float(v))  # also resets the failsafe timer
            self._last_refresh = time.monotonic()
        return volts

    def refresh(self) -> None:
        """Keep the failsafe from tripping while holding the current setpoints."""
        self._raise_lost()
        self._raise_on_fault()
        with self._lock:
            if self.hardware_failsafe:
                for ch in self._outputs:
                    ch.resetFailsafe()
            self._last_refresh = time.monotonic()

    def hold(self, seconds: float) -> None:
        """Wait ``seconds`` in real time, holding the setpoints: the failsafe is refreshed
        four times per period."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.refresh()
            time.sleep(min(left, self.failsafe_ms / 4000.0))

    def actual_pressures(self) -> NDArray[np.float64] | None:
        """Pressures from the valves' actual-value outputs, or None without inputs."""
        if not self._inputs:
            return None
        volts = [self.input_gain * ch.getVoltage() for ch in self._inputs]
        return self.model.from_actual(volts)

    def vent(self) -> None:
        """Setpoints to 0 V, wait for the exhaust, disable and close every channel.

        Safe to call again, and safe to interrupt: a channel counts as vented
        only once its 0 V setpoint was accepted, an interrupt (Ctrl-C, any
        ``BaseException``) raised while one channel is set does not stop the
        others from being set, and it is raised again only after every
        channel was tried. SIGINT and SIGTERM are guarded from the moment the
        bank opens (:class:`_SignalGuard`): one arriving during a vent is held
        back and delivered after it, one arriving at any other moment vents
        first. A later ``vent()`` retries every channel not yet at 0 V; the
        software watchdog keeps running until all are.
        """
        # Each step below is a single operation, so a signal between any two of them either
        # finds a vent under way (recorded, delivered at the end) or runs a whole vent of
        # its own before it raises. Each thread marks only its own vent (the watchdog's and
        # the main thread's may overlap).
        guard, me = self._guard, threading.get_ident()
        outer = me in guard.venting
        guard.venting.add(me)  # signals are only recorded from here
        try:
            pending = self._vent_channels()
        finally:
            if not outer:
                guard.venting.discard(me)
        if outer:  # a vent inside a vent: the outer one delivers
            if pending is not None:
                raise pending
            return
        if self._closed:
            guard.release()
        if pending is not None:
            raise pending
        guard.deliver()
        self._raise_lost()

    def _vent_channels(self) -> BaseException | None:
        """One pass of venting; returns the first interrupt it held back, if any."""
        pending: BaseException | None = None
        with self._lock:
            self._venting = True  # refuse new setpoints from here on
            for i, ch in enumerate(self._outputs):
                if i in self._vented:
                    continue
                try:
                    ch.setVoltage(0.0)
                    self._vented.add(i)
                except Exception as error:  # noqa: BLE001 (keep venting the others)
                    log.error("could not set 0 V on a valve: %s", error)
                except BaseException as interrupt:  # noqa: BLE001 (vent the rest first)
                    pending = pending or interrupt
            to_close = sorted(self._vented - self._shut)
            if to_close:
                try:
                    time.sleep(self.vent_settle_s)  # let the exhaust run before disabling
                except BaseException as interrupt:  # noqa: BLE001
                    pending = pending or interrupt
                self._close_outputs(to_close)
            if len(self._shut) == len(self._outputs) and not self._closed:
                self._close_inputs()
                self._closed = True
                log.info("valves vented; now switch off supply air, then 24 V (Festo manual §8)")
            elif not self._closed:
                log.error(
                    "valve channels %s not confirmed at 0 V: call vent() again",
                    sorted(set(range(len(self._outputs))) - self._vented),
                )
        return pending

    def _close_outputs(self, indices: list[int]) -> None:
        """Disable and close vented outputs (Festo's order: 0 V, wait, disable, close)."""
        for i in indices:
            ch = self._outputs[i]
            for step in (lambda c: c.setEnabled(False), lambda c: c.close()):
                try:
                    step(ch)
                except Exception as error:  # noqa: BLE001
                    log.warning("while closing a valve channel: %s", error)
            self._shut.add(i)

    def _close_inputs(self) -> None:
        for ch in self._inputs:
            try:
                ch.close()
            except Exception as error:  # noqa: BLE001
                log.warning("while closing an input channel: %s", error)

    @property
    def vented(self) -> bool:
        """Every output confirmed at 0 V."""
        return len(self._vented) == len(self._outputs)
