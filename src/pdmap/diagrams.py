"""Moved to :mod:`pdmap.drawing.diagrams`; this import path keeps working for one release."""

import sys

from pdmap.drawing import diagrams as _moved

sys.modules[__name__] = _moved
