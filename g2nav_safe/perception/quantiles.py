"""Medians and percentiles of the small arrays of one cluster, equal to numpy's bit for bit, cheaper.

``np.median`` and ``np.percentile`` spend most of their time on a general path (axes, NaN checks,
the method table, ``np.unique`` of the partition indices): on the tens to hundreds of values of a
cluster that path costs several times the partition itself, and the perception stage takes a
few hundred of them per frame. The functions here do only the partition and the interpolation
and give the same float64 values as numpy's defaults (``np.median``; ``np.percentile`` with
``method="linear"``, the 7th method of Hyndman and Fan) on finite input:
``tests/perception/test_quantiles.py`` checks equality on random arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["median", "percentile", "percentile_span"]

FloatArray = NDArray[np.float64]


def median(values: FloatArray) -> FloatArray:
    """The median along the first axis (the mean of the two middle values for an even count), as ``np.median(values,
    axis=0)`` on finite input.

    Args:
        values: ``(N,)`` or ``(N, D)`` finite values, ``N >= 1``.
    """
    n = len(values)
    k = n // 2
    if n % 2 == 0 and n > 1:
        part = np.partition(values, (k - 1, k), axis=0)
        return 0.5 * (part[k - 1] + part[k])
    return np.partition(values, k, axis=0)[k]


def _lerp(a: float, b: float, gamma: float) -> float:
    """numpy's ``_lerp``: ``a + (b - a) gamma``, from ``b`` backwards when ``gamma >= 0.5``."""
    diff = b - a
    return b - diff * (1.0 - gamma) if gamma >= 0.5 else a + diff * gamma


def _ranks(n: int, q_pct: float) -> tuple[int, int, float]:
    """The neighbouring ranks of the ``q_pct`` percentile among ``n`` sorted values and the interpolation weight."""
    virtual = (n - 1) * (q_pct / 100.0)
    lo = math.floor(virtual)
    if lo >= n - 1:
        return n - 1, n - 1, 0.0
    return lo, lo + 1, virtual - lo


def percentile(values: FloatArray, q_pct: float) -> float:
    """The ``q_pct`` percentile [same unit as ``values``] of ``(N,)`` finite values, as ``np.percentile(values, q_pct)``.

    Args:
        values: ``(N,)`` finite values, ``N >= 1``.
        q_pct: the percentile in ``[0, 100]``.
    """
    lo, hi, gamma = _ranks(len(values), q_pct)
    part = np.partition(values, (lo, hi))
    return float(_lerp(part[lo], part[hi], gamma))


def percentile_span(values: FloatArray, lo_pct: float, hi_pct: float) -> tuple[float, float]:
    """``(np.percentile(values, lo_pct), np.percentile(values, hi_pct))`` of ``(N,)`` finite values, one partition.

    Args:
        values: ``(N,)`` finite values, ``N >= 1``.
        lo_pct, hi_pct: the two percentiles in ``[0, 100]``.
    """
    n = len(values)
    a0, a1, ga = _ranks(n, lo_pct)
    b0, b1, gb = _ranks(n, hi_pct)
    part = np.partition(values, sorted({a0, a1, b0, b1}))
    return float(_lerp(part[a0], part[a1], ga)), float(_lerp(part[b0], part[b1], gb))
