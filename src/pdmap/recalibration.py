"""Moved to :mod:`pdmap.analysis.recalibration`; this import path keeps working for one release."""

import sys

from pdmap.analysis import recalibration as _moved

sys.modules[__name__] = _moved
