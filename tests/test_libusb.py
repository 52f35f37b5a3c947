"""The bundled libusb lets both drivers import on a machine without the system library."""

import subprocess
import sys
import textwrap

import pytest

from pdmap.hardware import libusb

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux only")

PROBE = textwrap.dedent(
    """
    import importlib.util, pathlib, sys
    # pdmap's own fallback, run alone (importing pdmap would load the system's copy first)
    spec = importlib.util.spec_from_file_location("fallback", sys.argv[1])
    fallback = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fallback)
    bundled = str(pathlib.Path(fallback.load_bundled()).resolve())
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


def test_the_bundled_libusb_is_the_one_the_drivers_use():
    result = subprocess.run(
        [sys.executable, "-c", PROBE, libusb.__file__],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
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


def test_a_bundled_copy_that_cannot_load_warns_instead_of_breaking_the_import(
    tmp_path, monkeypatch
):
    import libusb_package

    broken = tmp_path / "libusb-1.0.so.0"
    broken.write_bytes(b"not an ELF file")
    monkeypatch.setattr(libusb_package, "get_library_path", lambda: broken)
    with pytest.warns(RuntimeWarning, match="cannot be loaded .* everything that needs no device"):
        assert libusb.load_bundled() is None
