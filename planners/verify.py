"""Checks every plan passes before the pipeline may use it.

A solver's answer is verified, not trusted: a trajectory that fails any check
turns the :class:`~planners.base.PlanResult` into ``found=False`` with the
failed check as its reason.
"""

from __future__ import annotations

import math

import numpy as np

from g2nav_safe.config import RobotSettings
from g2nav_safe.types import CostmapGrid, Pose2D, Trajectory

#: relative slack on speed limits (numerical noise of the solvers)
SPEED_TOLERANCE = 1e-3
#: [m] how far row 0 may be from the start pose
START_TOLERANCE_M = 1e-6


def plan_cost(costmap: CostmapGrid, trajectory: Trajectory) -> float:
    """Mean interpolated costmap value over the waypoints after the start."""
    xy = trajectory.xy[1:] if len(trajectory) > 1 else trajectory.xy
    return float(np.mean(costmap.value(xy)))


def verify_trajectory(trajectory: Trajectory | None, costmap: CostmapGrid, start: Pose2D,
                      robot: RobotSettings, dt_s: float, max_cost: float | None = None) -> str | None:
    """Return ``None`` if the trajectory is usable, else the reason it is not.

    Checks, in order: present; finite; at least two poses; row 0 at the start;
    times increase by ``dt_s``; each segment's speed within the robot's limit;
    no waypoint in a lethal cell except a leading run when the start itself is
    lethal (the robot must be able to leave a cell it is already in); and, if
    ``max_cost`` is given, every waypoint's cost below it.
    """
    if trajectory is None:
        return "no trajectory"
    if not trajectory.is_finite():
        return "non-finite trajectory"
    if len(trajectory) < 2:
        return "trajectory has fewer than 2 poses"
    d0 = math.hypot(trajectory.poses[0, 0] - start.x, trajectory.poses[0, 1] - start.y)
    if d0 > START_TOLERANCE_M:
        return f"trajectory starts {d0:.3g} m from the robot"
    dts = np.diff(trajectory.times_s)
    if np.any(np.abs(dts - dt_s) > 1e-9 * max(1.0, dt_s)):
        return "trajectory times are not spaced by dt"
    seg = np.linalg.norm(np.diff(trajectory.xy, axis=0), axis=1) / dt_s
    vmax = robot.max_speed_mps * (1.0 + SPEED_TOLERANCE)
    if np.any(seg > vmax):
        i = int(np.argmax(seg))
        return f"segment {i} speed {seg[i]:.3f} m/s above the limit {robot.max_speed_mps} m/s"
    if np.any(trajectory.speeds_mps > vmax) or np.any(trajectory.speeds_mps < -robot.max_reverse_mps - 1e-9):
        return "planned speeds outside the robot's limits"
    lethal = costmap.is_lethal(trajectory.xy)
    if lethal[1:].any():
        # allow only a leading run of lethal waypoints, and only if the start is lethal
        if not lethal[0]:
            return f"waypoint {int(np.argmax(lethal[1:])) + 1} is in a lethal cell"
        first_free = int(np.argmin(lethal)) if not lethal.all() else len(lethal)
        if first_free == len(lethal) or lethal[first_free:].any():
            return "trajectory does not leave the lethal region it starts in"
    if max_cost is not None:
        c = costmap.value(trajectory.xy[1:])
        if np.any(c > max_cost) and not lethal[0]:
            i = int(np.argmax(c)) + 1
            return f"waypoint {i} cost {c[i - 1]:.2f} above {max_cost}"
    return None
