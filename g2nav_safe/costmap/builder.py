"""Costmap builder: the robot-centred bird's-eye grid of paper eq. 2-3.

.. math::

    C = w_{goal} C_{goal} + w_{obs} C_{obs} + w_{obj} C_{obj,eff} + C_{trav} + C_{reflex}

(see :mod:`g2nav_safe.costmap.bounds` for the combination and the bounds of every term).

Geometry: a square grid of ``n = settings.cells`` cells of ``res = settings.resolution_m``
[m] per side, in the robot frame (x forward, y left), centred on the robot: cell ``[0, 0]``
has its lower-left corner at ``(-n*res/2, -n*res/2)``; row ``i`` runs along y, column
``j`` along x (the :class:`~g2nav_safe.types.CostmapGrid` convention). The default is
16 m at 0.1 m = 160 x 160 cells.

``C_goal`` (:mod:`g2nav_safe.costmap.goal`): with ``goal_metric = "geodesic"`` (default) the
path distance to the goal around this cycle's lethal cells, so it is computed after the
obstacle layer; with ``"euclidean"`` the straight-line distance. When the lethal cells cut the
robot off from the goal, or make its way more than ``PEOPLE_DETOUR_M`` (3 m) longer, and
tracked people are among them (a person filling a corridor ahead, a wall of people coming
the other way), the path distance is taken around the static structure alone (the points
outside every person's disc + ``PEOPLE_MARGIN_M``): ``C_goal`` would otherwise be flat (1)
around the robot, or lead back out of the corridor and round, and a planner would have no
way to go but away, not even to follow the person or wait for a gap. The people stay lethal
in the costmap; only the guidance passes through them.

``C_reflex``: the reflex-zone guard hands a :class:`~g2nav_safe.types.CostInjection`
(discs around points it saw). Every cell whose centre lies within ``radius_m`` of a disc
centre (cell-unit comparison with ``CELL_TOLERANCE``), plus the cell containing the
centre itself (so a disc smaller than a cell is never lost), gets the disc's cost,
clipped to ``[0, reflex_cost_max]``; overlapping discs take the maximum.

Bad input fails closed: malformed shapes, a non-finite goal, object, mask or injection
raise :class:`~g2nav_safe.errors.InputError` naming the field. Non-finite LiDAR rows are
dropped and counted in :attr:`CostmapBuilder.last_dropped_points`; stopping the robot on
them is the guards' job, not the costmap's.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from g2nav_safe.config import CostmapSettings, RobotSettings
from g2nav_safe.costmap.bounds import CELL_TOLERANCE, combine
from g2nav_safe.costmap.goal import NavigationFunction, auto_coarse_factor, goal_layer, goal_norm_m
from g2nav_safe.costmap.obstacles import as_points, obstacle_layer, occupancy_of
from g2nav_safe.costmap.ops import NUMPY_OPS
from g2nav_safe.costmap.social import SocialLayer
from g2nav_safe.costmap.traversable import TraversableLayer
from g2nav_safe.errors import InputError
from g2nav_safe.obstacle_points import ObstaclePoints
from g2nav_safe.types import CostInjection, CostmapGrid, FloatArray, Frame, TrackedObject, TraversableMask

logger = logging.getLogger(__name__)

_INJECTION_LIMIT_M = 1e6
#: [m] points this far beyond a tracked object's radius are its own (left out of the static structure)
PEOPLE_MARGIN_M = 0.2
#: [m] a way round the people at most this much longer than the way through them is taken
PEOPLE_DETOUR_M = 3.0


def as_goal(goal_xy: Any) -> FloatArray:
    """Validate the goal: a finite ``(2,)`` point [m]; raises ``InputError("goal_xy")``."""
    try:
        goal = np.asarray(goal_xy, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError("goal_xy", "a finite (2,) point [m]", str(exc)) from exc
    if goal.shape != (2,):
        raise InputError("goal_xy", "a finite (2,) point [m]", f"shape {goal.shape}")
    if not np.isfinite(goal).all():
        raise InputError("goal_xy", "a finite (2,) point [m]", f"got {goal.tolist()}")
    return goal


def _checked_injection(injection: Any) -> tuple[FloatArray, FloatArray, float]:
    """Disc centres ``(K, 2)``, costs ``(K,)`` and radius [m]; raises InputError("injection...")."""
    try:
        pts = np.asarray(injection.points_xy, dtype=np.float64)
        costs = np.asarray(injection.costs, dtype=np.float64)
        radius = float(injection.radius_m)
    except (AttributeError, TypeError, ValueError) as exc:
        raise InputError("injection", "a CostInjection", str(exc)) from exc
    if pts.size == 0 and costs.size == 0:
        return np.empty((0, 2)), np.empty(0), radius if math.isfinite(radius) else 0.0
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError("injection.points_xy", "a (K, 2) array [m]", f"shape {pts.shape}")
    if costs.shape != (pts.shape[0],):
        raise InputError("injection.costs", f"shape ({pts.shape[0]},)", f"shape {costs.shape}")
    if not np.isfinite(pts).all():
        raise InputError("injection.points_xy", "finite points [m]")
    if not np.isfinite(costs).all():
        raise InputError("injection.costs", "finite costs")
    if not (math.isfinite(radius) and radius >= 0.0):
        raise InputError("injection.radius_m", "a finite radius >= 0 [m]", f"got {radius!r}")
    return pts, costs, radius


def reflex_cost_clip(cost: Any, cost_max: float, ops: Any = NUMPY_OPS) -> Any:
    """An injected disc cost as painted: clipped into ``[0, cost_max]``."""
    return ops.clip(cost, 0.0, cost_max)


def reflex_paint(cell: Any, cost: Any, in_disc: Any, ops: Any = NUMPY_OPS) -> Any:
    """A cell after painting one disc: the larger of its value and the disc's cost where it covers the cell."""
    return ops.maximum(cell, ops.where(in_disc, cost, 0.0))


def reflex_layer(injection: CostInjection | None, origin_xy: tuple[float, float], resolution_m: float,
                 shape: tuple[int, int], cost_max: float) -> FloatArray:
    """``C_reflex`` from the reflex guard's cost injection; ``(ny, nx)`` in ``[0, cost_max]``."""
    out = np.zeros(shape)
    if injection is None:
        return out
    pts, costs, radius = _checked_injection(injection)
    if pts.shape[0] == 0:
        return out
    ny, nx = shape
    ox, oy = origin_xy
    costs = reflex_cost_clip(costs, cost_max)
    pts = np.clip(pts, -_INJECTION_LIMIT_M, _INJECTION_LIMIT_M)  # keeps cell arithmetic finite
    r_cells = min(radius, _INJECTION_LIMIT_M) / resolution_m
    lim = (r_cells + CELL_TOLERANCE) ** 2
    # disc centres in continuous cell coordinates (cell j's centre sits at u = j)
    u = (pts[:, 0] - ox) / resolution_m - 0.5
    w = (pts[:, 1] - oy) / resolution_m - 0.5
    for k in np.flatnonzero(costs > 0.0):
        reach = r_cells + CELL_TOLERANCE
        j0 = max(math.ceil(u[k] - reach), 0)
        j1 = min(math.floor(u[k] + reach), nx - 1)
        i0 = max(math.ceil(w[k] - reach), 0)
        i1 = min(math.floor(w[k] + reach), ny - 1)
        if j1 >= j0 and i1 >= i0:
            du = np.arange(j0, j1 + 1) - u[k]
            dw = np.arange(i0, i1 + 1) - w[k]
            disc = (dw * dw)[:, None] + (du * du)[None, :] <= lim
            out[i0:i1 + 1, j0:j1 + 1] = reflex_paint(out[i0:i1 + 1, j0:j1 + 1], costs[k], disc)
        # the cell holding the centre, so a disc narrower than a cell still marks it
        jc = math.floor(u[k] + 0.5)
        ic = math.floor(w[k] + 0.5)
        if 0 <= jc < nx and 0 <= ic < ny:
            out[ic, jc] = reflex_paint(out[ic, jc], costs[k], True)
    return out


class CostmapBuilder:
    """Builds the robot-centred costmap of paper eq. 2-3 each control cycle.

    Grid coordinates and radii in cells are computed once here; :meth:`build` only does
    the per-cycle work. See the module docstring for the geometry and
    :mod:`g2nav_safe.costmap.bounds` for the formula and bounds.

    Args:
        settings: costmap geometry and weights.
        robot: the base; ``footprint_radius_m`` [m] sets the lethal radius around obstacles.

    Attributes:
        last_dropped_points: non-finite LiDAR rows dropped by the last successful :meth:`build`.
    """

    def __init__(self, settings: CostmapSettings, robot: RobotSettings) -> None:
        if not isinstance(settings, CostmapSettings):
            raise InputError("settings", "a CostmapSettings", f"got {type(settings).__name__}")
        if not isinstance(robot, RobotSettings):
            raise InputError("robot", "a RobotSettings", f"got {type(robot).__name__}")
        self.settings = settings
        self.robot = robot
        n = settings.cells
        res = settings.resolution_m
        side = n * res
        self.resolution_m: float = res
        self.shape: tuple[int, int] = (n, n)
        self.origin_xy: tuple[float, float] = (-side / 2.0, -side / 2.0)
        self.xs: FloatArray = self.origin_xy[0] + (np.arange(n) + 0.5) * res
        self.ys: FloatArray = self.origin_xy[1] + (np.arange(n) + 0.5) * res
        self._nav: NavigationFunction | None = None
        if settings.goal_metric == "geodesic":
            factor = settings.goal_coarse_factor or auto_coarse_factor(res, robot.footprint_radius_m)
            self._nav = NavigationFunction(self.shape, self.origin_xy, res, factor)
        #: ``d_norm`` [m] of ``C_goal``: the grid's diagonal (geodesic) or half-diagonal (euclidean)
        self.goal_norm_m: float = self._nav.norm_m if self._nav is not None else goal_norm_m(side)
        self.footprint_cells: float = robot.footprint_radius_m / res
        self.reach_cells: float = (robot.footprint_radius_m + settings.inflation_radius_m) / res
        self._social = SocialLayer(settings, self.origin_xy, res, self.shape)
        self._trav = TraversableLayer(self.xs, self.ys, res, settings.trav_penalty, settings.trav_ramp_m,
                                      settings.trav_margin_m)
        self.last_dropped_points: int = 0
        self._last_goal: FloatArray | None = None
        # cells whose centre lies within the footprint of the robot (the grid centre)
        self._robot_cells = (self.ys * self.ys)[:, None] + (self.xs * self.xs)[None, :] \
            <= robot.footprint_radius_m ** 2 + 1e-12

    def _robot_distance_m(self, c_goal: FloatArray, lethal: Any) -> float:
        """Path distance to the goal [m] from the robot: the least over the free cells within its
        footprint (``inf`` when all of them are unreachable, or none is free)."""
        assert self._nav is not None
        free = self._robot_cells & ~np.asarray(lethal, dtype=bool)
        c = float(c_goal[free].min()) if free.any() else 1.0
        return c * self.goal_norm_m + self._nav.last_offset_m if c < 1.0 - 1e-9 else math.inf

    def _through_people(self, c_goal: FloatArray, lethal: Any, goal: FloatArray, obstacles: ObstaclePoints,
                        objects: Sequence[TrackedObject]) -> FloatArray:
        """``C_goal`` around the static structure alone when the people cut the robot off from the goal
        or make its way longer by more than :data:`PEOPLE_DETOUR_M` (see the module docstring).

        Only computed when the way around the lethal cells is that much longer than the straight
        line (a lower bound of every way): in an open crowd nothing changes.
        """
        assert self._nav is not None
        d_full = self._robot_distance_m(c_goal, lethal)
        if d_full <= float(np.hypot(*goal)) + PEOPLE_DETOUR_M:
            return c_goal
        offset = self._nav.last_offset_m
        static = self._static_lethal(obstacles, objects)
        c_static = self._nav.cost(static, goal)
        if self._robot_distance_m(c_static, lethal) + PEOPLE_DETOUR_M < d_full:
            return c_static
        self._nav.last_offset_m = offset  # the field kept is the first one
        return c_goal

    def _static_lethal(self, obstacles: ObstaclePoints, objects: Sequence[TrackedObject]) -> Any:
        """Lethal mask of the obstacle points outside every tracked object's disc (+ :data:`PEOPLE_MARGIN_M`).

        The structure without the people: what the navigation function routes around when the
        people cut the robot off (:meth:`build`). People remain lethal in the costmap itself.
        """
        pos = np.array([o.position for o in objects], dtype=np.float64).reshape(-1, 2)
        reach = np.array([o.radius_m for o in objects], dtype=np.float64) + PEOPLE_MARGIN_M
        xy = obstacles.xy
        keep = np.ones(xy.shape[0], dtype=bool)
        for (ox, oy), r in zip(pos, reach, strict=True):
            keep &= (xy[:, 0] - ox) ** 2 + (xy[:, 1] - oy) ** 2 > r * r
        col, row = obstacles.cells(self.origin_xy, self.resolution_m)
        ny, nx = self.shape
        col, row = col[keep], row[keep]
        on = (col >= 0) & (col < nx) & (row >= 0) & (row < ny)
        occ = np.zeros(self.shape, dtype=bool)
        occ[row[on], col[on]] = True
        return obstacle_layer(occ, self.footprint_cells, self.reach_cells, self.resolution_m,
                              self.settings.cost_scaling_per_m)[1]

    def goal_distance_m(self, costmap: CostmapGrid, xy: Any) -> FloatArray:
        """Distance to the goal [m] at robot-frame points ``(..., 2)``, read off ``costmap``.

        ``costmap`` must be this builder's last :meth:`build`. Geodesic metric: the
        navigation function's path length, ``C_goal * d_norm + d_off`` (bilinear), ``inf``
        where ``C_goal`` saturates (unreachable, or a detour beyond the grid's slack).
        Euclidean metric: the straight-line distance.
        """
        pts = np.asarray(xy, dtype=np.float64)
        if self._last_goal is None:
            return np.full(pts.shape[:-1], np.inf)
        if self._nav is None:
            return np.hypot(pts[..., 0] - self._last_goal[0], pts[..., 1] - self._last_goal[1])
        c = costmap.layer("goal").value(pts)
        return np.where(c < 1.0 - 1e-9, c * self.goal_norm_m + self._nav.last_offset_m, np.inf)

    def build(self, goal_xy: Any, points_xyz: Any = None, objects: Sequence[TrackedObject] = (),
              traversable: TraversableMask | None = None,
              injection: CostInjection | None = None, *,
              obstacles: ObstaclePoints | None = None) -> CostmapGrid:
        """One costmap from this cycle's inputs, all in the robot frame.

        Args:
            goal_xy: ``(2,)`` goal [m]; may lie off the grid.
            points_xyz: ``(N, 3)`` LiDAR points [m] or ``None``; non-finite rows are dropped.
            objects: tracked objects with their social scores.
            traversable: traversable-ground mask, or ``None`` (no ``C_trav``).
            injection: the reflex guard's cost injection, or ``None``.
            obstacles: the cycle's shared obstacle points of ``points_xyz``
                (:class:`~g2nav_safe.obstacle_points.ObstaclePoints`), or ``None`` to derive
                them here. Used only when built from this very ``points_xyz`` with this
                builder's height band; the result is the same either way (the costmap has no
                self filter: the points within it count too).

        Returns:
            The grid: total ``cost``, ``lethal`` mask and the unweighted ``layers``
            ``goal``, ``obs``, ``obj``, ``trav``, ``reflex``.

        Raises:
            InputError: naming the malformed input (see the module docstring).
        """
        s = self.settings
        goal = as_goal(goal_xy)
        points = as_points(points_xyz)
        if obstacles is not None and not isinstance(obstacles, ObstaclePoints):
            raise InputError("obstacles", "an ObstaclePoints or None", f"got {type(obstacles).__name__}")
        if obstacles is None or not obstacles.matches(points_xyz, obstacles.registered_mask, s.min_height_m,
                                                      s.max_height_m, None):
            obstacles = ObstaclePoints.build(points, min_height_m=s.min_height_m, max_height_m=s.max_height_m)
        dropped = obstacles.n_nonfinite
        if objects is None:
            objects = ()

        occ = occupancy_of(obstacles, self.origin_xy, self.resolution_m, self.shape)
        c_obs, lethal = obstacle_layer(occ, self.footprint_cells, self.reach_cells,
                                       self.resolution_m, s.cost_scaling_per_m)
        # the geodesic goal term routes around this cycle's lethal cells: after the obstacles
        if self._nav is not None:
            c_goal = self._nav.cost(lethal, goal)
            if objects:
                c_goal = self._through_people(c_goal, lethal, goal, obstacles, objects)
        else:
            c_goal = goal_layer(self.xs, self.ys, goal, self.goal_norm_m)
        c_obj = self._social(objects)
        c_trav = self._trav(traversable)
        c_reflex = reflex_layer(injection, self.origin_xy, self.resolution_m, self.shape,
                                s.reflex_cost_max)
        cost = combine(c_goal, c_obs, c_obj, c_trav, c_reflex, lethal, s)
        self._last_goal = goal

        if (dropped > 0) != (self.last_dropped_points > 0):
            if dropped:
                logger.warning("costmap: dropping non-finite LiDAR points (%d this cycle)", dropped)
            else:
                logger.info("costmap: LiDAR points finite again")
        self.last_dropped_points = dropped
        return CostmapGrid(cost=cost, resolution_m=self.resolution_m, origin_xy=self.origin_xy,
                           frame=Frame.ROBOT, lethal=lethal,
                           layers={"goal": c_goal, "obs": c_obs, "obj": c_obj, "trav": c_trav,
                                   "reflex": c_reflex})


def build_costmap(settings: CostmapSettings, robot: RobotSettings, goal_xy: Any, points_xyz: Any = None,
                  objects: Sequence[TrackedObject] = (), traversable: TraversableMask | None = None,
                  injection: CostInjection | None = None) -> CostmapGrid:
    """Convenience: a one-off :class:`CostmapBuilder` and one :meth:`~CostmapBuilder.build`."""
    return CostmapBuilder(settings, robot).build(goal_xy, points_xyz, objects, traversable, injection)
