"""Moved to :mod:`pdmap.hardware.camera`; this import path keeps working for one release."""

import sys

from pdmap.hardware import camera as _moved

sys.modules[__name__] = _moved
