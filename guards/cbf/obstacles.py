"""Where the CBF-QP filter's barriers come from: LiDAR structure and tracked agents.

* LiDAR structure: the cycle's obstacle points (:class:`~g2nav_safe.obstacle_points.ObstaclePoints`:
  finite, in the costmap height band, outside ``reflex_zone.self_filter_radius_m``) within
  ``cbf.obstacle_range_m``, minus the registered points (flagged in ``registered_mask`` or
  within ``radius + reflex_zone.known_object_margin_m`` of a tracked object), thinned on a
  grid of ``cbf.cell_m`` (:func:`thin_points`): one disc per occupied cell, centred on the
  cell's centroid, with the radius of the farthest point from it. ``w = 0``, ``delta = 0``.
* Tracked agents within ``cbf.agent_range_m``: position, radius and predicted velocity,
  with ``delta = cbf.agent_velocity_error_mps``.

The labels of the obstacles (``cell(x,y)``, ``agent<id>``) are only read for the evidence
(a handful per cycle), so they are formatted when read (:class:`ObstacleLabels`), not for
every cell of every cycle.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any, NamedTuple, overload

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.obstacle_points import ObstaclePoints

__all__ = ["ObstacleLabels", "Obstacles", "agent_obstacles", "lidar_obstacles", "thin_points"]


class ObstacleLabels(Sequence[str]):
    """Names of obstacles, formatted on access: ``cell(x,y)`` from centres, or given strings.

    Built from parts (each a tuple of strings or a ``(K, 2)`` array of cell centres) that
    are concatenated in order.
    """

    __slots__ = ("_parts", "_sizes")

    def __init__(self, *parts: Sequence[str] | NDArray[np.float64]) -> None:
        flat: list[Sequence[str] | NDArray[np.float64]] = []
        for p in parts:
            if isinstance(p, ObstacleLabels):
                flat.extend(p._parts)
            elif len(p):
                flat.append(p)
        self._parts = tuple(flat)
        self._sizes = tuple(int(p.shape[0]) if isinstance(p, np.ndarray) else len(p) for p in flat)

    def __len__(self) -> int:
        return sum(self._sizes)

    @overload
    def __getitem__(self, i: int) -> str: ...
    @overload
    def __getitem__(self, i: slice) -> tuple[str, ...]: ...

    def __getitem__(self, i: int | slice) -> str | tuple[str, ...]:
        if isinstance(i, slice):
            return tuple(self[j] for j in range(*i.indices(len(self))))
        n = len(self)
        j = int(i) + n if int(i) < 0 else int(i)
        if not 0 <= j < n:
            raise IndexError(i)
        for part, size in zip(self._parts, self._sizes, strict=True):
            if j < size:
                if isinstance(part, np.ndarray):
                    return f"cell({part[j, 0]:.2f},{part[j, 1]:.2f})"
                return str(part[j])
            j -= size
        raise IndexError(i)  # not reached

    def __iter__(self) -> Iterator[str]:
        for j in range(len(self)):
            yield self[j]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sequence):
            return NotImplemented
        return len(self) == len(other) and all(a == b for a, b in zip(self, other, strict=True))

    def __hash__(self) -> int:
        return hash(tuple(self))

    def __add__(self, other: Sequence[str]) -> ObstacleLabels:
        return ObstacleLabels(self, other)

    def __radd__(self, other: Sequence[str]) -> ObstacleLabels:
        return ObstacleLabels(other, self)

    def __repr__(self) -> str:
        return f"ObstacleLabels({list(self)!r})"


class Obstacles(NamedTuple):
    """Discs the robot must keep clear of (robot frame).

    Attributes:
        xy: ``(K, 2)`` centres [m].
        radius_m: ``(K,)`` radii of the discs themselves (without the robot) [m].
        velocity: ``(K, 2)`` predicted velocities [m/s].
        delta: ``(K,)`` bounds on the velocity error [m/s].
        labels: ``K`` names for the evidence (``agent<id>`` or ``cell(x,y)``): a tuple or
            an :class:`ObstacleLabels`.
    """

    xy: NDArray[np.float64]
    radius_m: NDArray[np.float64]
    velocity: NDArray[np.float64]
    delta: NDArray[np.float64]
    labels: Sequence[str]

    @staticmethod
    def empty() -> Obstacles:
        return Obstacles(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0), ())

    @staticmethod
    def concat(a: Obstacles, b: Obstacles) -> Obstacles:
        if not len(b):
            return a
        if not len(a):
            return b
        return Obstacles(np.vstack([a.xy, b.xy]), np.concatenate([a.radius_m, b.radius_m]),
                         np.vstack([a.velocity, b.velocity]), np.concatenate([a.delta, b.delta]),
                         ObstacleLabels(a.labels, b.labels))

    def __len__(self) -> int:  # type: ignore[override]
        return int(self.xy.shape[0])


def thin_points(points_xy: NDArray[np.float64], cell_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One covering disc per occupied grid cell: ``(centres (K, 2), radii (K,))``.

    The centre is the centroid of the cell's points and the radius the distance to the
    farthest of them, so every input point lies in its cell's disc. Cells are ordered by
    ``(floor(x/cell), floor(y/cell))``.
    """
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return np.zeros((0, 2)), np.zeros(0)
    cells = np.floor(pts / cell_m).astype(np.int64)
    keys = (cells[:, 0] << 32) + (cells[:, 1] & 0xFFFFFFFF)
    order = np.argsort(keys, kind="stable")
    sk = keys[order]
    first = np.flatnonzero(np.concatenate(([True], sk[1:] != sk[:-1])))
    inv = np.empty(keys.shape[0], dtype=np.intp)
    inv[order] = np.cumsum(np.concatenate(([False], sk[1:] != sk[:-1])))
    counts = np.diff(np.append(first, keys.shape[0]))
    cx = np.bincount(inv, weights=pts[:, 0]) / counts
    cy = np.bincount(inv, weights=pts[:, 1]) / counts
    dist = np.hypot(pts[:, 0] - cx[inv], pts[:, 1] - cy[inv])
    radius = np.maximum.reduceat(dist[order], first)
    return np.column_stack([cx, cy]), radius


class LidarInfo(NamedTuple):
    """Counts for the evidence of :func:`lidar_obstacles`."""

    points_in_range: int
    points_registered: int


def lidar_obstacles(points: ObstaclePoints, objects: NDArray[np.float64], range_m: float, cell_m: float,
                    known_object_margin_m: float, mask_margin_m: float = 0.5) -> tuple[Obstacles, LidarInfo]:
    """The LiDAR structure's discs: unregistered obstacle points within ``range_m``, thinned.

    Args:
        points: the cycle's obstacle points.
        objects: ``(K, 6)`` tracked-object rows (:func:`guards.input_check.objects_table`).
        range_m: ``cbf.obstacle_range_m``.
        cell_m: ``cbf.cell_m``.
        known_object_margin_m: ``reflex_zone.known_object_margin_m``.
        mask_margin_m: ``reflex_zone.mask_trust_margin_m``.
    """
    near = np.flatnonzero(points.r2 <= range_m * range_m)
    cand = points.xy[near]
    registered = points.registered_at(near, objects, known_object_margin_m, cand, mask_margin_m)
    n_reg = int(np.count_nonzero(registered))
    free = cand[~registered] if n_reg else cand
    centres, radii = thin_points(free, cell_m)
    zeros = np.zeros(radii.shape[0])
    obstacles = Obstacles(centres, radii, np.zeros_like(centres), zeros, ObstacleLabels(centres))
    return obstacles, LidarInfo(int(near.size), n_reg)


def agent_obstacles(objects: NDArray[np.float64], tracked: Sequence[Any], range_m: float,
                    velocity_error_mps: float) -> Obstacles:
    """The tracked agents' discs within ``range_m`` (``tracked``: the objects, for their ids)."""
    if not objects.shape[0]:
        return Obstacles.empty()
    rows = np.flatnonzero(np.hypot(objects[:, 0], objects[:, 1]) <= range_m)
    return Obstacles(objects[rows, 0:2].copy(), objects[rows, 4].copy(), objects[rows, 2:4].copy(),
                     np.full(rows.size, velocity_error_mps),
                     tuple(f"agent{int(tracked[i].object_id)}" for i in rows))
