"""Make ``libusb-1.0.so.0`` loadable before pyrealsense2 or Phidget22 is imported.

Both drivers link against the system's libusb. A minimal Linux machine (a
container, a fresh CI image) often lacks it, and then ``import pyrealsense2``
fails with ``libusb-1.0.so.0: cannot open shared object file``. The
``libusb-package`` wheel ships the same library (its SONAME is
``libusb-1.0.so.0``). Loading it once with ``RTLD_GLOBAL`` makes the dynamic
linker resolve the drivers' dependency to it, so both import with nothing
installed by hand. The system library wins wherever it is present.

:func:`ensure_libusb` runs when ``pdmap`` is imported.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys
import warnings

SONAME = "libusb-1.0.so.0"


def ensure_libusb() -> str | None:
    """Load libusb for the drivers; returns where it came from, or None where none is needed.

    ``"system"`` when the system's ``libusb-1.0.so.0`` loads, the path of the
    bundled copy when that is used instead, and None on platforms other than
    Linux (the drivers' wheels bring what they need there).
    """
    if not sys.platform.startswith("linux"):
        return None
    try:
        ctypes.CDLL(SONAME, mode=ctypes.RTLD_GLOBAL)
        return "system"
    except OSError:
        pass
    return load_bundled()


def load_bundled() -> str | None:
    """Load the copy of libusb that ``libusb-package`` ships; returns its path.

    None, with a ``RuntimeWarning`` saying so, where that copy is missing or
    cannot be loaded (a damaged wheel, another architecture): then the camera
    and valve drivers will not import, but analysis, which needs neither, works.
    """
    try:
        import libusb_package
    except ImportError:  # neither: the drivers' import will say what is missing
        return None
    path = libusb_package.get_library_path()
    if path is None:
        return None
    try:
        ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    except OSError as error:
        warnings.warn(
            f"the bundled libusb ({path}) cannot be loaded ({error}): pyrealsense2 and "
            "Phidget22 will not import; everything that needs no device still works",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    return str(path)
