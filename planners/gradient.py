"""Gradient-descent baseline planner (the G2-Nav paper's baseline).

From the robot's position, repeatedly step down the interpolated costmap
gradient, with a bounded step and direction smoothing:

    d_k = -(a * grad C(p_k) + b * (p_k - g)/|p_k - g|)
    u_k = normalise(s * u_{k-1} + (1 - s) * normalise(d_k))
    p_{k+1} = p_k + min(v_max * dt, |g - p_k|) * u_k

with a = ``step_gain``, b = ``goal_weight`` (a pull that keeps descending when
the goal lies off the grid and the map is flat) and s = ``smoothing``. The
gradient is the exact derivative of the bilinear interpolant
(:meth:`CostmapGrid.value_and_gradient`). Descent stops before a step would
enter a lethal cell or when the direction reverses (a local minimum in front
of an obstacle): the baseline is honest about getting stuck, it does not
search.
"""

from __future__ import annotations

import math
import time

import numpy as np

from g2nav_safe.config import PlannerSettings, RobotSettings
from g2nav_safe.types import CostmapGrid, Pose2D, Trajectory
from planners.base import PlanResult
from planners.verify import plan_cost, verify_trajectory

#: a step whose direction turns by more than this from the previous one ends descent [rad]
_REVERSAL_RAD = math.radians(120.0)
#: fractions of the full step tried, in order, before descent ends ("no descent")
_STEP_FRACTIONS = (1.0, 0.5, 0.25)


def _descend(costmap: CostmapGrid, p: np.ndarray, c_here: float, step: float,
             directions: tuple[np.ndarray, ...]) -> tuple[np.ndarray | None, float]:
    """The first of ``p + f * step * u`` (each direction ``u`` in order, then ``f`` = 1, 1/2, 1/4)
    whose cost is below ``c_here``, and its cost; ``(None, c_here)`` if none descends."""
    for frac in _STEP_FRACTIONS:
        for u in directions:
            q = p + frac * step * u
            c = float(costmap.value(q[None, :])[0])
            if c < c_here:
                return q, c
    return None, c_here


class GradientPlanner:
    """Gradient descent on the costmap from the robot's position."""

    name = "gradient"
    reads_costmap = True

    def __init__(self, settings: PlannerSettings, robot: RobotSettings) -> None:
        self.settings = settings
        self.robot = robot

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def plan(self, costmap: CostmapGrid, start: Pose2D, goal: Pose2D,
             warm_start: Trajectory | None = None) -> PlanResult:
        t0 = time.perf_counter()

        def fail(reason: str, iterations: int = 0) -> PlanResult:
            return PlanResult(False, None, math.inf, iterations, time.perf_counter() - t0, self.name, reason)

        if not (start.is_finite() and goal.is_finite()):
            return fail("non-finite start or goal")
        if not np.isfinite(costmap.cost).all():
            return fail("non-finite costmap")
        gs = self.settings.gradient
        n, dt = self.settings.steps, self.settings.dt_s
        step_max = self.robot.max_speed_mps * dt
        g = goal.xy
        p = start.xy.copy()
        u_prev = np.array([math.cos(start.theta), math.sin(start.theta)])
        pts = [p.copy()]
        k = 0
        stop_reason = "horizon"
        c_here = float(costmap.value(p[None, :])[0])
        for k in range(1, n + 1):
            to_goal = g - p
            dist = float(np.hypot(*to_goal))
            if dist < 1e-6:
                stop_reason = "goal"
                break
            _, grad = costmap.value_and_gradient(p)
            d = -(gs.step_gain * grad) + gs.goal_weight * to_goal / dist
            nd = float(np.hypot(*d))
            if nd < 1e-9:
                stop_reason = "flat"
                break
            d = d / nd
            if k > 1 and math.acos(max(-1.0, min(1.0, float(d @ u_prev)))) > _REVERSAL_RAD:
                stop_reason = "local minimum"
                break
            u = gs.smoothing * u_prev + (1.0 - gs.smoothing) * d
            nu = float(np.hypot(*u))
            u = d if nu < 1e-9 else u / nu
            step = min(step_max, dist)
            p_next, c_next = _descend(costmap, p, c_here, step, (u, d))
            if p_next is None:
                stop_reason = "no descent"
                break
            if costmap.is_lethal(p_next[None, :])[0] and not costmap.is_lethal(p[None, :])[0]:
                stop_reason = "lethal ahead"
                break
            c_here = c_next
            u = (p_next - p) / float(np.hypot(*(p_next - p)))
            p = p_next
            u_prev = u
            pts.append(p.copy())
        if len(pts) < 2:
            return fail(f"gradient descent made no step ({stop_reason})", k)
        traj = Trajectory.from_xy(np.array(pts), dt, start_theta=start.theta)
        why = verify_trajectory(traj, costmap, start, self.robot, dt)
        if why is not None:
            return fail(f"unverified plan: {why}", k)
        return PlanResult(True, traj, plan_cost(costmap, traj), len(pts) - 1, time.perf_counter() - t0,
                          self.name, "ok", {"stop": stop_reason})
