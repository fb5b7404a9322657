"""Obstacle term ``C_obs`` of the costmap (paper eq. 2): LiDAR occupancy, inflated.

A cell is *occupied* when it contains at least one LiDAR point with
``min_height_m <= z <= max_height_m`` (floor returns and overhead structure are
dropped; points off the grid are ignored). With ``d`` the distance [cells] between a
cell's centre and the centre of the nearest occupied cell, ``r = footprint_radius_m / res``
and ``R = (footprint_radius_m + inflation_radius_m) / res`` (both in cells):

.. math::

    C_{obs} = \\begin{cases}
        1 = \\text{LETHAL\\_COST}             & d \\le r \\quad\\text{(lethal)} \\\\
        \\exp(-k\\,\\text{res}\\,(d - r))        & r < d \\le R \\\\
        0                                     & d > R
    \\end{cases}

with ``k = cost_scaling_per_m`` [1/m]. Comparisons use ``CELL_TOLERANCE`` so a radius that
is a whole number of cells includes that ring exactly. ``C_obs`` lies in [0, 1].

Distances come from :func:`distance_to_cells`, an exact Euclidean distance transform
truncated at ``R`` (separable min-plus passes): it equals
``scipy.ndimage.distance_transform_edt`` up to ``R`` (checked by the tests) at about a
third of its cost, because nothing beyond the inflation reach is needed.

Obstacle cost depends only on LiDAR, never on the social context (architecture contract:
social context can only raise caution, never remove what LiDAR sees).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.costmap.bounds import CELL_TOLERANCE, LETHAL_COST
from g2nav_safe.costmap.ops import NUMPY_OPS
from g2nav_safe.errors import InputError
from g2nav_safe.obstacle_points import ObstaclePoints
from g2nav_safe.types import FloatArray


def as_points(points_xyz: Any) -> FloatArray:
    """Validate LiDAR points: ``None`` or an ``(N, 3)`` numeric array (N may be 0).

    Raises:
        InputError: ``field="points_xyz"`` for anything else. Non-finite *values* are
            not an error here (see :func:`drop_nonfinite`).
    """
    if points_xyz is None:
        return np.empty((0, 3), dtype=np.float64)
    try:
        pts = np.asarray(points_xyz, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError("points_xyz", "an (N, 3) array of numbers", str(exc)) from exc
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError("points_xyz", "an (N, 3) array of numbers", f"shape {pts.shape}")
    return pts


def drop_nonfinite(points: FloatArray) -> tuple[FloatArray, int]:
    """Rows of ``points`` that are all finite, and the number of rows dropped."""
    if points.shape[0] == 0 or np.isfinite(points).all():
        return points, 0
    ok = np.isfinite(points).all(axis=1)
    dropped = int(points.shape[0] - np.count_nonzero(ok))
    return (points if dropped == 0 else points[ok]), dropped


def occupancy_grid(points: FloatArray, min_height_m: float, max_height_m: float,
                   origin_xy: tuple[float, float], resolution_m: float,
                   shape: tuple[int, int]) -> NDArray[np.bool_]:
    """Cells holding at least one point inside the height band.

    The points go through :class:`~g2nav_safe.obstacle_points.ObstaclePoints` (no self
    filter), as in :meth:`CostmapBuilder.build <g2nav_safe.costmap.builder.CostmapBuilder.build>`.

    Args:
        points: ``(N, 3)`` points [m], robot frame (non-finite rows are left out).
        min_height_m: lowest ``z`` kept [m] (inclusive).
        max_height_m: highest ``z`` kept [m] (inclusive).
        origin_xy: lower-left corner of cell ``[0, 0]`` [m].
        resolution_m: cell size [m].
        shape: ``(ny, nx)``.

    Returns:
        ``(ny, nx)`` bool occupancy.
    """
    op = ObstaclePoints.build(points, min_height_m=min_height_m, max_height_m=max_height_m)
    return occupancy_of(op, origin_xy, resolution_m, shape)


def occupancy_of(points: ObstaclePoints, origin_xy: tuple[float, float], resolution_m: float,
                 shape: tuple[int, int]) -> NDArray[np.bool_]:
    """Cells holding at least one of the obstacle points, those within the self filter included.

    A cell ``[row, col]`` holds the point ``(x, y)`` when ``col = floor((x - ox) / res)`` and
    ``row = floor((y - oy) / res)``; points off the grid are ignored. The cell indices are
    the ones :meth:`ObstaclePoints.grid_cells` keeps for this grid.
    """
    ny, nx = shape
    occ = np.zeros(ny * nx, dtype=bool)
    occ[points.grid_cells(origin_xy, resolution_m, shape, include_body=True)] = True
    return occ.reshape(ny, nx)


def is_lethal(d_cells: Any, r_cells: float) -> Any:
    """Lethal test ``d_cells <= r_cells + CELL_TOLERANCE``; elementwise."""
    return d_cells <= r_cells + CELL_TOLERANCE


def obstacle_cost(d_cells: Any, r_cells: float, reach_cells: float, resolution_m: float,
                  cost_scaling_per_m: float, ops: Any = NUMPY_OPS) -> Any:
    """Closed form of ``C_obs`` from the distance to the nearest occupied cell; elementwise.

    Args:
        d_cells: distance between cell centres [cells], >= 0.
        r_cells: footprint radius [cells].
        reach_cells: footprint plus inflation radius [cells].
        resolution_m: cell size [m].
        cost_scaling_per_m: decay rate ``k`` [1/m].
        ops: backend (:mod:`g2nav_safe.costmap.ops`; the proofs pass a symbolic one).

    Returns:
        ``LETHAL_COST`` inside the footprint, ``exp(-k*res*(d - r))`` up to the reach, 0 beyond.
    """
    d = ops.asarray(d_cells)
    decay = ops.exp(-cost_scaling_per_m * resolution_m * ops.maximum(d - r_cells, 0.0))
    inside = d <= reach_cells + CELL_TOLERANCE
    return ops.where(is_lethal(d, r_cells), LETHAL_COST, ops.where(inside, decay, 0.0))


def _min_plus_shifts(g: np.ndarray, k_max: int) -> np.ndarray:
    """``out[i] = min_{|k| <= k_max} g[i + k] + k^2`` along axis 0 (in-range ``i + k`` only)."""
    out = g.copy()
    tmp = np.empty_like(g)
    for k in range(1, min(k_max, g.shape[0] - 1) + 1):
        k2 = k * k
        np.add(g[:-k], k2, out=tmp[:-k])
        np.minimum(out[k:], tmp[:-k], out=out[k:])
        np.add(g[k:], k2, out=tmp[k:])
        np.minimum(out[:-k], tmp[k:], out=out[:-k])
    return out


def distance_to_cells(targets: NDArray[np.bool_], max_cells: float) -> FloatArray:
    """Euclidean distance [cells] from each cell centre to the nearest ``True`` cell centre,
    exact up to ``max_cells`` and ``inf`` beyond.

    Squared distances are separable: ``d^2(i, j) = min_l ((j - l)^2 + v(i, l)^2)`` with
    ``v`` the distance to the nearest target in the same column. Both passes are
    truncated at ``K = ceil(max_cells + CELL_TOLERANCE)`` and run as min-plus shifts along
    axis 0 (contiguous, hence fast; the second pass on the transpose). A distance ``<= K``
    has both components ``<= K``, so it is found exactly; capped or truncated candidates
    are all above ``K^2`` and such cells are reported as ``inf``.

    Args:
        targets: ``(ny, nx)`` bool, True at the cells to measure the distance to.
        max_cells: distance [cells] up to which the result must be exact, >= 0.

    Returns:
        ``(ny, nx)`` float64 distances [cells]; 0 on targets; ``inf`` beyond ``K``.
    """
    if not targets.any():
        return np.full(targets.shape, np.inf)
    k_max = math.ceil(max_cells + CELL_TOLERANCE)
    cap = (k_max + 1) ** 2
    dtype = np.int16 if cap + k_max * k_max < np.iinfo(np.int16).max else np.int64
    base = np.where(targets, dtype(0), dtype(cap))
    vertical = _min_plus_shifts(base, k_max)
    d2 = _min_plus_shifts(np.ascontiguousarray(vertical.T), k_max).T
    out = d2.astype(np.float64, order="C")
    out[d2 > k_max * k_max] = np.inf
    return np.sqrt(out, out=out)


def obstacle_layer(occupied: NDArray[np.bool_], r_cells: float, reach_cells: float,
                   resolution_m: float, cost_scaling_per_m: float
                   ) -> tuple[FloatArray, NDArray[np.bool_]]:
    """``C_obs`` and the lethal mask from an occupancy grid.

    Distances are exact Euclidean distances between cell centres up to the reach
    (:func:`distance_to_cells`).

    Returns:
        ``(cost, lethal)``, both ``(ny, nx)``.
    """
    if not occupied.any():
        return np.zeros(occupied.shape), np.zeros(occupied.shape, dtype=bool)
    d_cells = distance_to_cells(occupied, max(reach_cells, r_cells))
    cost = obstacle_cost(d_cells, r_cells, reach_cells, resolution_m, cost_scaling_per_m)
    return cost, is_lethal(d_cells, r_cells)
