"""Moved to :mod:`pdmap.som.kernels`; this import path keeps working for one release."""

import sys

from pdmap.som import kernels as _moved

sys.modules[__name__] = _moved
