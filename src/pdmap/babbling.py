"""Moved to :mod:`pdmap.acquisition.babbling`; this import path keeps working for one release."""

import sys

from pdmap.acquisition import babbling as _moved

sys.modules[__name__] = _moved
