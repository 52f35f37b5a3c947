"""Moved to :mod:`pdmap.acquisition.importers`; this import path keeps working for one release."""

import runpy
import sys

from pdmap.acquisition import importers as _moved

if __name__ == "__main__":  # python -m pdmap.importers, as documented before
    runpy.run_module("pdmap.acquisition.importers", run_name="__main__", alter_sys=True)
else:
    sys.modules[__name__] = _moved
