"""Moved to :mod:`pdmap.som.local_linear`; this import path keeps working for one release."""

import sys

from pdmap.som import local_linear as _moved

sys.modules[__name__] = _moved
