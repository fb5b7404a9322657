"""Input checks shared by the simulator's specs: each raises InputError naming the field."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from g2nav_safe.errors import InputError


def check_number(value: Any, field: str, lo: float, hi: float, *, lo_open: bool = False,
                 hi_open: bool = False) -> float:
    """``value`` as a float if it is a finite number in the interval, else InputError(field)."""
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool) \
        and math.isfinite(value)
    if ok:
        ok = (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
    if not ok:
        interval = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
        raise InputError(field, f"a number in {interval}", f"got {value!r}")
    return float(value)


def finite_pair(value: Any, field: str) -> tuple[float, float]:
    """``value`` as ``(x, y)`` floats if it is a pair of finite numbers, else InputError(field)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(field, "a pair of finite numbers", f"got {value!r}") from None
    if arr.shape != (2,) or not np.isfinite(arr).all():
        raise InputError(field, "a pair of finite numbers", f"got {value!r}")
    return (float(arr[0]), float(arr[1]))
