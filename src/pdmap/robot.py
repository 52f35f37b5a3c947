"""Moved to :mod:`pdmap.physics.robot`; this import path keeps working for one release."""

import sys

from pdmap.physics import robot as _moved

sys.modules[__name__] = _moved
