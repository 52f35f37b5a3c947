"""Moved to :mod:`pdmap.hardware.render`; this import path keeps working for one release."""

import sys

from pdmap.hardware import render as _moved

sys.modules[__name__] = _moved
