"""Moved to :mod:`pdmap._repo.notebooks`; this import path keeps working for one release."""

import runpy
import sys

from pdmap._repo import notebooks as _moved

if __name__ == "__main__":  # python -m pdmap.notebooks, as documented before
    runpy.run_module("pdmap._repo.notebooks", run_name="__main__", alter_sys=True)
else:
    sys.modules[__name__] = _moved
