"""Small named scenes for the planner contract and navigation-function tests.

A scene is world geometry (wall segments, constant-velocity people) in the
``odom`` frame with the robot starting at the origin facing +x. It renders
LiDAR-like points and tracked objects in the robot frame for any robot pose
and time, so the same scene serves a single planning call or a few cycles of the stack.
The closed loop itself (sensors, crowd, robot dynamics) is the simulator's,
:mod:`g2nav_safe.sim` (``g2nav-safe run``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from g2nav_safe.errors import G2NavError
from g2nav_safe.geometry import rotate_to_robot, to_robot_frame
from g2nav_safe.types import FloatArray, Pose2D, TrackedObject

#: spacing of points sampled along walls [m] and the heights of the rings [m]
_WALL_SPACING_M = 0.05
_RING_HEIGHTS_M = (0.2, 0.5, 0.9, 1.3)


@dataclass(frozen=True)
class Person:
    """A person moving at constant velocity (odom frame)."""

    start_xy: tuple[float, float]
    velocity_xy: tuple[float, float]
    radius_m: float = 0.25
    score: float | None = None

    def position(self, t_s: float) -> FloatArray:
        return np.array(self.start_xy) + t_s * np.array(self.velocity_xy)


@dataclass(frozen=True)
class Scene:
    """Walls and people; the robot starts at the origin facing +x."""

    name: str
    description: str
    goal_xy: tuple[float, float]
    walls: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = ()
    people: tuple[Person, ...] = ()
    time_limit_s: float = 20.0
    _wall_points: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = []
        for (x0, y0), (x1, y1) in self.walls:
            n = max(2, math.ceil(math.hypot(x1 - x0, y1 - y0) / _WALL_SPACING_M) + 1)
            s = np.linspace(0.0, 1.0, n)
            seg = np.column_stack([x0 + s * (x1 - x0), y0 + s * (y1 - y0)])
            for z in _RING_HEIGHTS_M:
                pts.append(np.column_stack([seg, np.full(n, z)]))
        wall = np.vstack(pts) if pts else np.zeros((0, 3))
        object.__setattr__(self, "_wall_points", wall)

    def world_points(self, t_s: float) -> tuple[FloatArray, FloatArray]:
        """All points (odom frame) at time ``t_s`` and a bool mask of those on people."""
        parts = [self._wall_points]
        masks = [np.zeros(len(self._wall_points), dtype=bool)]
        ang = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)
        for person in self.people:
            c = person.position(t_s)
            ring = np.column_stack([c[0] + person.radius_m * np.cos(ang), c[1] + person.radius_m * np.sin(ang)])
            for z in _RING_HEIGHTS_M[:3]:
                parts.append(np.column_stack([ring, np.full(len(ang), z)]))
                masks.append(np.ones(len(ang), dtype=bool))
        return np.vstack(parts), np.concatenate(masks)

    def observe(self, pose: Pose2D, t_s: float, *, track_people: bool = True
                ) -> tuple[FloatArray, tuple[TrackedObject, ...], np.ndarray]:
        """Points, tracked objects and registered-point mask in the robot frame."""
        world, on_person = self.world_points(t_s)
        pts = np.column_stack([to_robot_frame(pose, world[:, :2]), world[:, 2]])
        objects: list[TrackedObject] = []
        if track_people:
            for i, person in enumerate(self.people):
                objects.append(TrackedObject(i, to_robot_frame(pose, person.position(t_s)),
                                             rotate_to_robot(pose, np.array(person.velocity_xy)),
                                             person.radius_m, person.score))
        registered = on_person if track_people else np.zeros(len(pts), dtype=bool)
        return pts, tuple(objects), registered

    def goal_in_robot_frame(self, pose: Pose2D) -> FloatArray:
        return to_robot_frame(pose, np.array(self.goal_xy))


SCENES: dict[str, Scene] = {
    s.name: s
    for s in (
        Scene("free-space", "open ground, goal 6 m ahead", (6.0, 0.0)),
        Scene("wall-ahead", "a 3 m wall across the straight line to the goal", (6.0, 0.0),
              walls=(((2.5, -1.5), (2.5, 1.5)),)),
        Scene("gap", "a wall with a 1.6 m gap on the straight line to the goal", (6.0, 0.0),
              walls=(((3.0, 0.8), (3.0, 5.0)), ((3.0, -5.0), (3.0, -0.8)))),
        Scene("agent-crossing", "a person crossing the robot's path from the right at 1 m/s", (6.0, 0.0),
              people=(Person((2.8, -3.0), (0.0, 1.0)),)),
    )
}


def get_scene(name: str) -> Scene:
    """The scene called ``name``; an unknown name lists the available ones."""
    try:
        return SCENES[name]
    except KeyError:
        raise G2NavError(f"unknown scene {name!r}; available: {', '.join(SCENES)}") from None
