"""Moved to :mod:`pdmap.hardware.libusb`; this import path keeps working for one release."""

import sys

from pdmap.hardware import libusb as _moved

sys.modules[__name__] = _moved
