"""Moved to :mod:`pdmap.physics.kinematics`; this import path keeps working for one release."""

import sys

from pdmap.physics import kinematics as _moved

sys.modules[__name__] = _moved
