"""Moved to :mod:`pdmap.analysis.evaluation`; this import path keeps working for one release."""

import sys

from pdmap.analysis import evaluation as _moved

sys.modules[__name__] = _moved
