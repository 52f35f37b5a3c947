"""Moved to :mod:`pdmap.acquisition.session`; this import path keeps working for one release."""

import sys

from pdmap.acquisition import session as _moved

sys.modules[__name__] = _moved
