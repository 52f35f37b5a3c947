"""Moved to :mod:`pdmap.drawing.figures`; this import path keeps working for one release."""

import sys

from pdmap.drawing import figures as _moved

sys.modules[__name__] = _moved
