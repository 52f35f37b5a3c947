"""Moved to :mod:`pdmap.drawing.rerun_log`; this import path keeps working for one release."""

import sys

from pdmap.drawing import rerun_log as _moved

sys.modules[__name__] = _moved
