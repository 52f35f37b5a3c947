"""Moved to :mod:`pdmap._repo.tables`; this import path keeps working for one release."""

import sys

from pdmap._repo import tables as _moved

sys.modules[__name__] = _moved
