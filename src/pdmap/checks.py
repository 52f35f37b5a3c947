"""Argument checks shared by the public functions: one wording for every module.

A bad argument gets a ``TypeError`` (not a number, not an integer) or a
``ValueError`` (out of range) that names it, never a NumPy message about ufuncs.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence

import numpy as np


def number(name: str, value: object) -> float:
    """``value`` as a float; ``TypeError`` naming ``name`` unless it is a real number."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {value!r}")
    return float(value)


def positive(name: str, value: object) -> float:
    """``value`` as a float, which must be finite and above zero."""
    result = number(name, value)
    if not (math.isfinite(result) and result > 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return result


def integer(name: str, value: object, least: int | None = 0) -> int:
    """``value`` as an int, at least ``least`` (None: any); floats and bools are refused."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    if least is not None and value < least:
        raise ValueError(f"{name} must be an integer of at least {least}, got {value}")
    return int(value)


def distinct(values: object, name: str, check: Callable[[object], object]) -> list:
    """``values`` as a non-empty list of distinct items, each passed through ``check``
    (e.g. lags or columns); a bare number or text is a ``TypeError`` naming ``name``."""
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence | np.ndarray):
        raise TypeError(f"{name}s must be a list, e.g. [1, 4], got {values!r}")
    checked = [check(v) for v in values]
    if not checked:
        raise ValueError(f"give at least one {name}")
    if len(set(checked)) != len(checked):
        raise ValueError(f"{name}s repeat: {list(values)}")
    return checked
