"""Moved to :mod:`pdmap.hardware.live`; this import path keeps working for one release."""

import sys

from pdmap.hardware import live as _moved

sys.modules[__name__] = _moved
