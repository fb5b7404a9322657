"""Traversability term ``C_trav`` of the costmap (paper eq. 2-3).

The social context supplies a bird's-eye :class:`~g2nav_safe.types.TraversableMask`
(True = ground the robot may use: pavement, corridor floor). With ``d_out`` [m] the
distance from a cell centre to the centre of the nearest traversable cell:

.. math::

    C_{trav} = \\text{trav\\_penalty} \\cdot \\min\\left(1, \\frac{d_{out}}{\\text{trav\\_ramp\\_m}}\\right)

so traversable cells cost 0 and the penalty ramps up over ``trav_ramp_m`` outside the
region (a slope a gradient-based planner can descend). ``C_trav`` lies in
``[0, trav_penalty]``.

Resampling: the mask may have its own geometry. Each costmap cell takes the value of
the mask cell containing its centre (nearest cell). Costmap cells whose centre lies
outside the mask's extent count as traversable: unknown ground carries no penalty
(LiDAR obstacles still do), so a narrow mask can never make the whole map expensive.
A mask with no traversable cell on the grid gives ``trav_penalty`` everywhere.

Margin: ``C_trav`` is about the robot's centre, but its footprint must stay on the
ground too. With ``trav_margin_m > 0`` the mask is first eroded: a traversable cell
whose centre lies within ``trav_margin_m`` of the region's boundary counts as outside, so the ramp starts that far inside the region (about the footprint radius
keeps the whole body on the path). If erosion would leave no traversable cell on the
grid (a path narrower than twice the margin), the uneroded mask is used: a
slope toward the path beats a flat penalty everywhere.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.costmap.obstacles import distance_to_cells
from g2nav_safe.costmap.ops import NUMPY_OPS
from g2nav_safe.errors import InputError
from g2nav_safe.types import FloatArray, TraversableMask


def trav_cost(d_out_m: Any, penalty: float, ramp_m: float, ops: Any = NUMPY_OPS) -> Any:
    """Closed form of ``C_trav``: ``penalty * min(1, d_out_m / ramp_m)``; elementwise.

    Args:
        d_out_m: distance to the nearest traversable cell [m], >= 0 (0 on traversable cells).
        penalty: ``trav_penalty`` (>= 0).
        ramp_m: ``trav_ramp_m`` [m] (> 0).
        ops: backend (:mod:`g2nav_safe.costmap.ops`; the proofs pass a symbolic one).
    """
    return penalty * ops.minimum(1.0, d_out_m / ramp_m)


def _checked(mask: Any) -> tuple[NDArray[np.bool_], float, tuple[float, float]]:
    """The mask's bool array, resolution [m] and origin [m]; raises InputError("traversable")."""
    try:
        arr = np.asarray(mask.mask)
        res = float(mask.resolution_m)
        origin = (float(mask.origin_xy[0]), float(mask.origin_xy[1]))
    except (AttributeError, TypeError, ValueError, IndexError) as exc:
        raise InputError("traversable", "a TraversableMask", str(exc)) from exc
    if arr.ndim != 2 or arr.size == 0:
        raise InputError("traversable.mask", "a non-empty 2-D bool array", f"shape {arr.shape}")
    if arr.dtype != np.bool_:
        if not np.issubdtype(arr.dtype, np.integer):
            raise InputError("traversable.mask", "a 2-D bool array", f"dtype {arr.dtype}")
        arr = arr != 0
    if not (math.isfinite(res) and res > 0.0):
        raise InputError("traversable.resolution_m", "a finite number > 0 [m]", f"got {res!r}")
    if not (math.isfinite(origin[0]) and math.isfinite(origin[1])):
        raise InputError("traversable.origin_xy", "finite (x, y) [m]", f"got {origin!r}")
    return arr, res, origin


def resample_mask(mask: TraversableMask, xs: FloatArray, ys: FloatArray) -> NDArray[np.bool_]:
    """Nearest-cell resampling of ``mask`` onto cell centres ``xs`` (columns), ``ys`` (rows).

    Cells outside the mask's extent are traversable (unknown = no penalty).

    Returns:
        ``(len(ys), len(xs))`` bool, True = traversable.

    Raises:
        InputError: naming ``traversable...`` for a malformed mask.
    """
    arr, res, (ox, oy) = _checked(mask)
    mny, mnx = arr.shape
    cols = np.floor((xs - ox) / res)
    rows = np.floor((ys - oy) / res)
    cin = np.flatnonzero((cols >= 0) & (cols < mnx))
    rin = np.flatnonzero((rows >= 0) & (rows < mny))
    out = np.ones((ys.shape[0], xs.shape[0]), dtype=bool)
    if cin.size and rin.size:
        # xs, ys increase, so the in-extent cells form one contiguous block
        block = arr.take(rows[rin].astype(np.int64), axis=0).take(cols[cin].astype(np.int64), axis=1)
        out[rin[0]:rin[-1] + 1, cin[0]:cin[-1] + 1] = block
    return out


def erode(traversable: NDArray[np.bool_], resolution_m: float, margin_m: float) -> NDArray[np.bool_]:
    """Traversable cells whose centre is at least ``margin_m`` from the region's boundary.

    Returns the input unchanged if ``margin_m <= 0``, if all of it is traversable, or if
    erosion would leave no traversable cell.
    """
    if margin_m <= 0.0 or traversable.all() or not traversable.any():
        return traversable
    # centre-to-centre distance to the nearest outside cell; the boundary lies half a cell nearer
    d_in = distance_to_cells(~traversable, margin_m / resolution_m + 1.0) * resolution_m - 0.5 * resolution_m
    eroded = traversable & (d_in >= margin_m - 1e-9)
    return eroded if eroded.any() else traversable


def traversable_cost(traversable: NDArray[np.bool_], resolution_m: float, penalty: float,
                     ramp_m: float, margin_m: float = 0.0) -> FloatArray:
    """``C_trav`` from a traversable grid already in costmap geometry.

    Args:
        traversable: ``(ny, nx)`` bool, True = traversable.
        resolution_m: cell size [m].
        penalty: ``trav_penalty``.
        ramp_m: ``trav_ramp_m`` [m].
        margin_m: ``trav_margin_m`` [m]: erode the mask by this much first (see the module doc).
    """
    if traversable.all() or penalty == 0.0:
        return np.zeros(traversable.shape)
    if not traversable.any():
        return np.full(traversable.shape, float(penalty))
    traversable = erode(traversable, resolution_m, margin_m)
    # beyond the ramp the cost saturates, so exact distances are needed only up to it
    d_out_m = distance_to_cells(traversable, ramp_m / resolution_m) * resolution_m
    return trav_cost(d_out_m, penalty, ramp_m)


class TraversableLayer:
    """``C_trav`` for one costmap geometry, reusing the last result when the resampled
    mask has not changed (the social context updates far slower than the control loop).

    Args:
        xs: ``(nx,)`` column centres [m].
        ys: ``(ny,)`` row centres [m].
        resolution_m: cell size [m].
        penalty: ``trav_penalty``.
        ramp_m: ``trav_ramp_m`` [m].
        margin_m: ``trav_margin_m`` [m].
    """

    def __init__(self, xs: FloatArray, ys: FloatArray, resolution_m: float, penalty: float,
                 ramp_m: float, margin_m: float = 0.0) -> None:
        self._xs = xs
        self._ys = ys
        self._res = resolution_m
        self._penalty = penalty
        self._ramp = ramp_m
        self._margin = margin_m
        self._last_key: NDArray[np.bool_] | None = None
        self._last_cost: FloatArray | None = None

    def __call__(self, mask: TraversableMask | None) -> FloatArray:
        """``(ny, nx)`` float64 ``C_trav`` in ``[0, trav_penalty]``; all 0 for ``None``."""
        if mask is None:
            return np.zeros((self._ys.shape[0], self._xs.shape[0]))
        resampled = resample_mask(mask, self._xs, self._ys)
        if self._last_key is None or self._last_cost is None or not np.array_equal(resampled, self._last_key):
            self._last_key = resampled
            self._last_cost = traversable_cost(resampled, self._res, self._penalty, self._ramp, self._margin)
        # a copy: callers own the returned layer and may edit it without poisoning the cache
        return self._last_cost.copy()
