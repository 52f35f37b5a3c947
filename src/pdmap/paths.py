"""Moved to :mod:`pdmap._repo.paths`; this import path keeps working for one release."""

import sys

from pdmap._repo import paths as _moved

sys.modules[__name__] = _moved
