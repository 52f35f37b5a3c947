"""The bundled libusb lets both drivers import on a machine without the system library."""

import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux only")

PROBE = textwrap.dedent(
    """
    import ctypes, pathlib, libusb_package
    bundled = str(pathlib.Path(libusb_package.get_library_path()).resolve())
    ctypes.CDLL(bundled, mode=ctypes.RTLD_GLOBAL)      # what pdmap.hardware.libusb does as a fallback
    import pyrealsense2 as rs
    from Phidget22.Devices.VoltageOutput import VoltageOutput
    device = rs.software_device()
    device.add_sensor("Color")                          # the drivers are used, not just imported
    VoltageOutput().setChannel(0)
    maps = pathlib.Path("/proc/self/maps").read_text().splitlines()
    loaded = {line.split()[-1] for line in maps if "libusb-1.0" in line}
    print(bundled in {str(pathlib.Path(p).resolve()) for p in loaded}, len(loaded))
    """
)


def test_bundled_libusb_is_the_one_the_drivers_use():
    result = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, check=True, timeout=120
    )
    in_use, n_copies = result.stdout.split()
    assert in_use == "True", result.stdout + result.stderr
    assert n_copies == "1", "a second libusb was loaded beside the bundled one"


def test_importing_pdmap_makes_the_drivers_importable():
    code = "import pdmap, pyrealsense2, Phidget22.Devices.VoltageOutput; print(pdmap.LIBUSB)"
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert result.stdout.strip() == "system" or "libusb_package" in result.stdout
