"""Test-only nominal planner: straight at the goal, blind to the costmap.

It exists to show that the guards, not the planner, prevent collisions: its
plans are checked for shape and speed only, never against obstacles.
"""

from __future__ import annotations

import math
import time

import numpy as np

from g2nav_safe.config import PlannerSettings, RobotSettings
from g2nav_safe.types import CostmapGrid, Pose2D, Trajectory
from planners.base import PlanResult
from planners.verify import plan_cost


class StraightPlanner:
    """Drive straight at the goal at the robot's top speed (test only)."""

    name = "straight"
    reads_costmap = False

    def __init__(self, settings: PlannerSettings, robot: RobotSettings) -> None:
        self.settings = settings
        self.robot = robot

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def plan(self, costmap: CostmapGrid, start: Pose2D, goal: Pose2D,
             warm_start: Trajectory | None = None) -> PlanResult:
        t0 = time.perf_counter()
        if not (start.is_finite() and goal.is_finite()):
            return PlanResult(False, None, math.inf, 0, time.perf_counter() - t0, self.name,
                              "non-finite start or goal")
        n, dt = self.settings.steps, self.settings.dt_s
        delta = goal.xy - start.xy
        dist = float(np.hypot(*delta))
        step = self.robot.max_speed_mps * dt
        s = np.minimum(np.arange(n + 1) * step, dist)
        direction = delta / dist if dist > 1e-9 else np.array([math.cos(start.theta), math.sin(start.theta)])
        xy = start.xy[None, :] + s[:, None] * direction[None, :]
        traj = Trajectory.from_xy(xy, dt, start_theta=start.theta)
        return PlanResult(True, traj, plan_cost(costmap, traj), 0, time.perf_counter() - t0, self.name)
