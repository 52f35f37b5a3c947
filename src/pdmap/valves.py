"""Moved to :mod:`pdmap.hardware.valves`; this import path keeps working for one release."""

import sys

from pdmap.hardware import valves as _moved

sys.modules[__name__] = _moved
