"""Moved to :mod:`pdmap.hardware.rig`; this import path keeps working for one release."""

import sys

from pdmap.hardware import rig as _moved

sys.modules[__name__] = _moved
