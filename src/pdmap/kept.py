"""The last few results of a computation, kept in memory and keyed by its inputs' bytes.

For pure computations asked again with the same inputs within one process: the
tuned baselines' cross-validation (a grid's settings share one fold's products)
and the read-out's memory (maps of several lattices on one babbling). A result is
returned as stored, so it must not be changed by the caller. :func:`forget_all` empties
every store of the process (a benchmark times what is computed, not what is recalled).
"""

from __future__ import annotations

import hashlib
import weakref
from collections.abc import Callable
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike

T = TypeVar("T")
#: Every store of the process (weakly: a store that goes is dropped), for :func:`forget_all`.
_EVERY: weakref.WeakSet[Kept] = weakref.WeakSet()


class Kept:
    """At most ``size`` results; the oldest is dropped to keep a new one."""

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"size must be at least 1, got {size}")
        self.size = size
        self._results: dict[tuple, object] = {}
        _EVERY.add(self)

    def get(self, setting: tuple, arrays: tuple[ArrayLike, ...], make: Callable[[], T]) -> T:
        """``make()``, computed once for ``setting`` (hashable) and the bytes, types and
        shapes of ``arrays``, and returned as kept the next time they are asked. Arrays of
        Python objects have no bytes of their values (only of their addresses): with one of
        them, ``make()`` is computed every time and nothing is kept."""
        contiguous_arrays = [np.ascontiguousarray(array) for array in arrays]
        if any(array.dtype.hasobject for array in contiguous_arrays):
            return make()
        digest = hashlib.sha1()
        for contiguous in contiguous_arrays:
            digest.update(f"{contiguous.dtype}{contiguous.shape}".encode())
            digest.update(contiguous.tobytes())
        key = (*setting, digest.hexdigest())
        if key not in self._results:
            while len(self._results) >= self.size:
                self._results.pop(next(iter(self._results)))
            self._results[key] = make()
        return self._results[key]

    def clear(self) -> None:
        self._results.clear()


def forget_all() -> None:
    """Empty every store of this process: the next call of each computation computes it.
    For timing a computation (``benchmarks/``), whose repeats would otherwise be recalled."""
    for kept in list(_EVERY):
        kept.clear()
