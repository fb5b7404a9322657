"""Stress scenarios: starting at a wall, and goals that cannot be reached (see the package docstring).

Getting unstuck (the robot must arrive):

* ``wall-start``: the robot starts with its footprint ``gap_m`` (0.2 m) from a long wall,
  facing along it or away from the goal; the goal lies along the wall (``goal="along"``) or
  behind the robot (``goal="behind"``, the default for odd seeds).
* ``facing-wall``: the robot faces a wall ``gap_m`` (0.3 m) ahead of its footprint; the goal
  lies behind it.

Unreachable goals (the run must end ``goal_unreachable``, quickly):

* ``goal-in-obstacle``: the goal is the axis of a solid pillar (0.3 m radius).
* ``goal-behind-wall``: the robot is inside a closed 6 m x 6 m room, the goal 3 m outside it.
* ``goal-untraversable``: the goal lies on grass (or road), with the floor the robot stands
  on all round it.

The seed jitters the distances, the start heading and the goal a little.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from g2nav_safe.errors import ConfigError
from g2nav_safe.sim.scenarios import Scenario, _floor, _pose
from g2nav_safe.sim.world import Post, Segment, World

__all__ = ["SCENARIOS", "facing_wall", "goal_behind_wall", "goal_in_obstacle", "goal_untraversable",
           "wall_start"]

#: footprint radius of the default robot (settings.robot.footprint_radius_m) the gaps are measured from [m]
FOOTPRINT_M = 0.35


def _gap(name: str, gap_m: Any, lo: float, hi: float) -> float:
    if isinstance(gap_m, bool) or not isinstance(gap_m, (int, float)) or not lo <= gap_m <= hi:
        raise ConfigError(f"{name}.gap_m", gap_m, f"a gap in [{lo:g}, {hi:g}] m")
    return float(gap_m)


def wall_start(rng: np.random.Generator, gap_m: float = 0.2, goal: str | None = None) -> Scenario:
    """The footprint starts ``gap_m`` from a long wall (on the robot's right); the goal along it or behind.

    ``goal="along"``: 8 m ahead along the wall, the robot turned 30-60 degrees towards the
    wall; ``"behind"``: 6 m behind the robot along the wall. ``None``: drawn from the seed.
    """
    gap = _gap("wall-start", gap_m, 0.05, 1.0)
    if goal is None:
        goal = "behind" if rng.uniform() < 0.5 else "along"
    if goal not in ("along", "behind"):
        raise ConfigError("wall-start.goal", goal, "'along' or 'behind'")
    y_wall = -(FOOTPRINT_M + gap)
    walls = (Segment((-10.0, y_wall), (12.0, y_wall)), Segment((-10.0, 4.0), (12.0, 4.0)))
    world = World(walls, regions=(_floor(-10, y_wall, 12, 4.0),))
    if goal == "along":
        th = -math.radians(float(rng.uniform(30.0, 60.0)))  # turned towards the wall
        goal_xy = (8.0 + float(rng.uniform(-0.5, 0.5)), y_wall + 1.0)
    else:
        th = float(rng.uniform(-0.3, 0.3))
        goal_xy = (-6.0 + float(rng.uniform(-0.5, 0.5)), y_wall + 1.0)
    return Scenario("wall-start", "", world, (), _pose(0.0, 0.0, th), goal_xy, 30.0,
                    params={"gap_m": gap, "goal": goal})


def facing_wall(rng: np.random.Generator, gap_m: float = 0.3) -> Scenario:
    """The robot faces a wall ``gap_m`` ahead of its footprint; the goal is behind it."""
    gap = _gap("facing-wall", gap_m, 0.05, 1.0)
    x_wall = FOOTPRINT_M + gap
    walls = (Segment((x_wall, -4.0), (x_wall, 4.0)), Segment((-10.0, -4.0), (x_wall, -4.0)),
             Segment((-10.0, 4.0), (x_wall, 4.0)))
    world = World(walls, regions=(_floor(-10, -4, x_wall, 4),))
    th = float(rng.uniform(-0.2, 0.2))
    goal_xy = (-6.0 + float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-1.0, 1.0)))
    return Scenario("facing-wall", "", world, (), _pose(0.0, 0.0, th), goal_xy, 30.0, params={"gap_m": gap})


def goal_in_obstacle(rng: np.random.Generator, radius_m: float = 0.3) -> Scenario:
    """The goal is the axis of a solid pillar of ``radius_m`` 5 m ahead (its cell is lethal once seen)."""
    if isinstance(radius_m, bool) or not isinstance(radius_m, (int, float)) or not 0.05 <= radius_m <= 0.35:
        raise ConfigError("goal-in-obstacle.radius_m", radius_m, "a radius in [0.05, 0.35] m (within the "
                                                                  "footprint radius, so the goal's cell is lethal)")
    cx, cy = 5.0 + float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.5, 0.5))
    world = World(posts=(Post((cx, cy), float(radius_m), z_max_m=1.5, label="pillar"),),
                  regions=(_floor(-6, -6, 12, 6),))
    return Scenario("goal-in-obstacle", "", world, (), _pose(0.0, 0.0), (cx, cy), 30.0,
                    params={"radius_m": float(radius_m)})


def goal_behind_wall(rng: np.random.Generator) -> Scenario:
    """The robot is inside a closed 6 m x 6 m room (no door); the goal is 3 m outside its far wall."""
    ox, oy = float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5))
    room = World.box(-3.0 + ox, -3.0 + oy, 3.0 + ox, 3.0 + oy, label="room")
    world = World(room, regions=(_floor(-10, -10, 12, 10),))
    return Scenario("goal-behind-wall", "", world, (), _pose(0.0, 0.0, float(rng.uniform(-0.5, 0.5))),
                    (6.0 + ox, float(rng.uniform(-1.0, 1.0))), 30.0)


def goal_untraversable(rng: np.random.Generator, kind: str = "grass") -> Scenario:
    """The goal lies 1.5 m inside a 4 m x 4 m patch of ``kind`` (grass or road) 5 m ahead, floor all round."""
    if kind not in ("grass", "road", "car-park"):
        raise ConfigError("goal-untraversable.kind", kind, "'grass', 'road' or 'car-park'")
    x0, y0 = 5.0 + float(rng.uniform(-0.3, 0.3)), -2.0 + float(rng.uniform(-0.3, 0.3))
    world = World(regions=(_floor(-6, -6, 14, 6), _floor(x0, y0, x0 + 4.0, y0 + 4.0, kind)))
    goal_xy = (x0 + 2.0 + float(rng.uniform(-0.5, 0.5)), y0 + 2.0 + float(rng.uniform(-0.5, 0.5)))
    return Scenario("goal-untraversable", "", world, (), _pose(0.0, 0.0), goal_xy, 30.0, params={"kind": kind})


#: name -> (one-line description, builder)
SCENARIOS: dict[str, tuple[str, Any]] = {
    "wall-start": ("the robot starts 0.2 m from a wall, turned to it; the goal along it or behind", wall_start),
    "facing-wall": ("the robot faces a wall 0.3 m ahead; the goal is behind it", facing_wall),
    "goal-in-obstacle": ("the goal is inside a pillar: the run must end goal_unreachable", goal_in_obstacle),
    "goal-behind-wall": ("the robot is in a closed room, the goal outside: the run must end goal_unreachable",
                         goal_behind_wall),
    "goal-untraversable": ("the goal is on grass, floor all round: the run must end goal_unreachable",
                           goal_untraversable),
}
