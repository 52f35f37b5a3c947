"""Dependencies that only some uses need: the lab's drivers and the Rerun viewer.

``pip install pdmap`` brings what analysis needs; ``pdmap[lab]`` adds the
RealSense and Phidget22 drivers (and a bundled libusb), ``pdmap[viewer]`` the
Rerun SDK, ``pdmap[all]`` both. :func:`require` imports one of them where it is
used and, when it is not installed, says which extra brings it.
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: The extra that installs each optional module (by its top-level name).
EXTRAS = {"pyrealsense2": "lab", "Phidget22": "lab", "rerun": "viewer"}


def require(module: str, needed_for: str) -> ModuleType:
    """Import ``module``; if it is not installed, an ImportError that names what needs it
    and the extra to install (a module that is installed but fails to load, e.g. a missing
    system library, keeps its own error)."""
    top = module.partition(".")[0]
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as error:
        if error.name is not None and error.name.partition(".")[0] != top:
            raise  # something the module itself imports is missing: its own message
        raise ImportError(
            f"{needed_for} needs {top}, which is not installed: pip install 'pdmap[{EXTRAS[top]}]'"
        ) from error
