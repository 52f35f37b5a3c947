"""Moved to :mod:`pdmap.physics.dynamics`; this import path keeps working for one release."""

import sys

from pdmap.physics import dynamics as _moved

sys.modules[__name__] = _moved
