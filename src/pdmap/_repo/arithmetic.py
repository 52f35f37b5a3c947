"""The same floating-point arithmetic on every x86-64 CPU with AVX2, for ``make reproduce``.

NumPy picks its SIMD loops (exp, log, sums of products) by what the CPU offers,
OpenBLAS its kernels, numba the instructions it compiles for: on a CPU with
AVX-512 each takes another order of operations than on one with AVX2. The
results then differ in their last bits, and some computations amplify them:
the principal components a map starts from (notebooks 03-09) and the memory's
fit (an L-BFGS-B search over least squares), whose few-ulp differences the
map's training turns into other cluster borders (notebook 04) and other
unseen-robot rows (05, 08, 09). The committed figures and tables were then the
bits of one machine, and ``make reproduce`` on another left ``git status`` dirty.

:func:`pins` are the switches each library reads at start-up to compute as on an
AVX2 CPU (x86-64-v3, about every x86 server and laptop since 2015): NumPy's
AVX-512 loops off, OpenBLAS's Haswell kernels, numba compiling for Haswell.
Where the CPU lacks one of :data:`NEEDED_FLAGS`, or is not x86, nothing is pinned (forcing
kernels a CPU cannot run would crash it): such machines compute in their own
bits. The library versions of ``environment.txt`` matter as much as the CPU.

The module imports only the standard library, so that ``tests/conftest.py`` can load it by
its path and set these before NumPy loads.
"""

from __future__ import annotations

import contextlib
import os
import platform
from collections.abc import Iterable, Iterator
from pathlib import Path

#: Each library's switch and its value on a CPU with AVX2 and FMA.
PINS = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4,AVX512_ICL,AVX512_SPR",
    "OPENBLAS_CORETYPE": "Haswell",
    "NUMBA_CPU_NAME": "haswell",
    # without it numba adds the host's features (AVX-512 among them) to the CPU it is named;
    # these two are Haswell's own, so the target is Haswell's and nothing else
    "NUMBA_CPU_FEATURES": "+avx2,+fma",
}
#: What the pinned code needs of the CPU (``/proc/cpuinfo`` flags): x86-64-v3, the level of
#: Haswell, which numba compiles for (``abm`` is LZCNT).
NEEDED_FLAGS = frozenset({"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"})


def cpu_flags(cpuinfo: str | Path = "/proc/cpuinfo") -> frozenset[str]:
    """The CPU's feature flags (empty where ``cpuinfo`` cannot be read)."""
    try:
        text = Path(cpuinfo).read_text(errors="replace")
    except OSError:
        return frozenset()
    for line in text.splitlines():
        name, _, value = line.partition(":")
        if name.strip() == "flags":
            return frozenset(value.split())
    return frozenset()


def pins(machine: str | None = None, flags: Iterable[str] | str | None = None) -> dict[str, str]:
    """The environment that makes this machine (``machine``: ``platform.machine()``,
    ``flags``: :func:`cpu_flags`, or a text of flags as cpuinfo writes them) compute as an
    AVX2 CPU: :data:`PINS` on an x86-64 CPU with :data:`NEEDED_FLAGS`, else nothing."""
    machine = platform.machine() if machine is None else machine
    if flags is None:
        flags = cpu_flags()
    flags = frozenset(flags.split() if isinstance(flags, str) else flags)
    if machine.lower() not in ("x86_64", "amd64") or not flags >= NEEDED_FLAGS:
        return {}
    return dict(PINS)


@contextlib.contextmanager
def pinned(**also: str) -> Iterator[None]:
    """Within the block, the environment holds :func:`pins` where it sets none of its own, and
    ``also`` (names to values) over it: what processes started from here compute in. The
    environment is restored after it."""
    values = {name: value for name, value in pins().items() if name not in os.environ} | also
    saved = {name: os.environ.get(name) for name in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def main() -> None:
    """Print :func:`pins` as ``NAME=value`` words, for ``env`` (``make lab``), but those the
    environment already sets (a user's own choice stands)."""
    print(" ".join(f"{k}={v}" for k, v in pins().items() if k not in os.environ))


if __name__ == "__main__":
    main()
