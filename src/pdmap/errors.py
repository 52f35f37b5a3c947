"""Every exception and warning pdmap raises, in one place (each also importable where it is used)."""

from __future__ import annotations


class RecordingError(ValueError):
    """A recording or dataset file is missing, malformed or inconsistent."""


class RecordingWarning(UserWarning):
    """Something was recovered from an interrupted recording (and what was dropped)."""


class ValveError(RuntimeError):
    """The valves cannot be driven safely (detached, failsafe tripped, not open)."""


class UnitsWarning(UserWarning):
    """Values implausible for their declared unit."""


class OutsideMapWarning(UserWarning):
    """Rows given to :meth:`pdmap.SOM.complete` lie farther from the map than any training sample."""
