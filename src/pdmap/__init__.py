"""pdmap: pressure-deformation maps of braided continuum robots with self-organizing maps.

Reproduces Navarro-Alarcon et al., *Computing Pressure-Deformation Maps for
Braided Continuum Robots*, Front. Robot. AI 6:4 (2019).
"""

from importlib.metadata import version

from pdmap.hardware.libusb import ensure_libusb

LIBUSB = ensure_libusb()  # before any driver import: see pdmap.hardware.libusb

from pdmap.acquisition.history import with_history, with_history_s
from pdmap.acquisition.schema import PLANAR, SPATIAL, Schema
from pdmap.som import SOM

__version__ = version("pdmap")
__all__ = ["PLANAR", "SOM", "SPATIAL", "Schema", "__version__", "with_history", "with_history_s"]
