"""Moved to :mod:`pdmap.drawing.lattice_plots`; this import path keeps working for one release."""

import sys

from pdmap.drawing import lattice_plots as _moved

sys.modules[__name__] = _moved
