"""Moved to :mod:`pdmap.som.files`; this import path keeps working for one release."""

import sys

from pdmap.som import files as _moved

sys.modules[__name__] = _moved
