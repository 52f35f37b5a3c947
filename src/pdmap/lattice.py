"""Moved to :mod:`pdmap.analysis.clusters`; this import path keeps working for one release."""

import sys

from pdmap.analysis import clusters as _moved

sys.modules[__name__] = _moved
