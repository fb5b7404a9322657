"""Four small worlds for single planning calls (planner contract, navigation function), built
from the simulator's own geometry and sensor: :class:`g2nav_safe.sim.world.World` segments,
people as :class:`g2nav_safe.sim.shapes.DynamicShapes` cylinders, and a noise-free
:class:`g2nav_safe.sim.lidar.Lidar` scan.

They replace ``g2nav_safe.scenes`` (a second world model with its own point rendering). The
robot starts at the origin facing +x (odom); ``observe`` gives what the stack would get from
``pose``: the LiDAR points and the tracked people in the robot frame, and the goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from g2nav_safe.geometry import rotate_to_robot, to_robot_frame
from g2nav_safe.sim.lidar import Lidar, LidarSpec
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.world import Segment, World
from g2nav_safe.types import FloatArray, Pose2D, TrackedObject

#: exact geometry: no range noise, no dropouts, a fixed pattern
CLEAN_LIDAR = LidarSpec(range_noise_m=0.0, dropout_prob=0.0, non_repetitive=False)


@dataclass(frozen=True)
class Person:
    """A person walking at constant velocity (odom frame)."""

    start_xy: tuple[float, float]
    velocity_xy: tuple[float, float]
    radius_m: float = 0.25
    height_m: float = 1.75


@dataclass(frozen=True)
class WorldScene:
    name: str
    description: str
    goal_xy: tuple[float, float]
    world: World
    people: tuple[Person, ...] = ()

    def shapes(self, t_s: float) -> DynamicShapes:
        """The people's cylinders at ``t_s`` [s] (odom)."""
        n = len(self.people)
        if not n:
            return DynamicShapes.empty()
        xy = np.array([np.add(p.start_xy, np.multiply(t_s, p.velocity_xy)) for p in self.people])
        return DynamicShapes(xy=xy, radius_m=np.array([p.radius_m for p in self.people]),
                             z_m=np.array([(0.0, p.height_m) for p in self.people]),
                             velocity_xy=np.array([p.velocity_xy for p in self.people], dtype=float),
                             kind=("person",) * n, label=("person",) * n, owner=np.arange(n, dtype=np.int64))

    def observe(self, pose: Pose2D, t_s: float = 0.0) -> tuple[FloatArray, tuple[TrackedObject, ...]]:
        """LiDAR points (robot frame, ground returns included) and every person as a tracked object."""
        shapes = self.shapes(t_s)
        frame = Lidar(CLEAN_LIDAR, np.random.default_rng(0)).scan(self.world, pose, shapes)
        objects = tuple(TrackedObject(i, to_robot_frame(pose, shapes.xy[i]),
                                      rotate_to_robot(pose, shapes.velocity_xy[i]), float(shapes.radius_m[i]))
                        for i in range(len(shapes)))
        return frame.points_xyz, objects

    def goal_in_robot_frame(self, pose: Pose2D) -> FloatArray:
        return to_robot_frame(pose, np.array(self.goal_xy))


SCENES: dict[str, WorldScene] = {
    s.name: s
    for s in (
        WorldScene("free-space", "open ground, goal 6 m ahead", (6.0, 0.0), World()),
        WorldScene("wall-ahead", "a 3 m wall across the straight line to the goal", (6.0, 0.0),
                   World([Segment((2.5, -1.5), (2.5, 1.5))])),
        WorldScene("gap", "a wall with a 1.6 m gap on the straight line to the goal", (6.0, 0.0),
                   World([Segment((3.0, 0.8), (3.0, 5.0)), Segment((3.0, -5.0), (3.0, -0.8))])),
        WorldScene("agent-crossing", "a person crossing the robot's path from the right at 1 m/s", (6.0, 0.0),
                   World(), (Person((2.8, -3.0), (0.0, 1.0)),)),
    )
}
