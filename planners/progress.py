"""Bounded regress: a plan may not take the robot far back from the best progress it made.

Why. The planners minimise the G2-Nav cost over a short horizon (4 s). In a dense
counter-flow (the 60 m corridor with 50 people) the social and obstacle terms of the
people walking towards the robot are larger than the goal term's slope
(``w_goal / d_norm``, about 0.44 per metre of path), so the cheapest 4 s plan is often
to *flee ahead of them*: turn round and drive back towards the start. Each cycle's plan
is locally sensible; the sequence is not. A unicycle then spends seconds turning round,
the next plan turns it back, and the robot dithers (corridor seed 2: 50 s and 5 m
lost at the start, 79 m driven in a 60 m corridor, time limit hit at 170 s).

What. The progress ``d`` of a point is its geodesic distance to the goal [m] (the
navigation function the costmap's goal term is made of, so a real dead end, which
makes the way back the way forward, needs no special case). The ratchet keeps
``d_best``, the least progress distance the robot itself has reached, and cuts every
plan at its first waypoint with

.. math::

    d(p_i) > \\max(d_{best} + r_{max},\\; d(p_0))

(``r_max`` = ``planner.max_regress_m``): a plan may step back up to ``r_max`` from
the best point reached, to make room, never more, and never further back than where
the robot already is. The cut plan is the prefix, ending at rest; if that prefix
ends behind a unicycle (it would have to turn round for a short step) or is shorter
than one cell, the robot holds where it is and waits for the people to pass. A
unicycle also holds instead of *retreating* within the allowance: a plan that ends
behind it and farther from the goal (by more than :data:`RETREAT_MIN_M`) would have
it turn round, drive back and turn round again (seconds of rotation each way, in
the way of the people it makes room for); a holonomic base may back off.

When the map changes (a door closes, an obstacle appears), ``d`` at the robot jumps
up by more than the robot moved; ``d_best`` is then re-based to the new ``d``, so a
route that became longer is never mistaken for a regress. Waypoints where the goal
term saturates (lethal or unreachable cells) are not judged: a verified plan has none,
and keeping a planner out of obstacles is verification's and the guards' job.

This is liveness, not safety: a cut plan only ever shortens the robot's motion, and
the guards judge whatever follows from it as before.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from g2nav_safe.types import FloatArray, Trajectory

logger = logging.getLogger(__name__)

#: ``d`` at the robot may rise by this much more than the robot moved before the
#: rise counts as a change of the map rather than a step back [m] (the coarse
#: navigation grid moves with the robot, so ``d`` jitters by a fraction of a cell)
MAP_CHANGE_SLACK_M = 0.5
#: a cut plan whose prefix ends closer than this to the start is a hold [m]
MIN_PREFIX_M = 0.1
#: a unicycle plan ending behind the robot this much farther from the goal is a retreat [m]
RETREAT_MIN_M = 0.2


@dataclass(frozen=True)
class RegressCut:
    """What :meth:`ProgressRatchet.limit` did to one plan.

    Attributes:
        cut: the plan was shortened (or replaced by a hold).
        hold: the robot holds where it is.
        index: first waypoint beyond the allowed progress distance (``-1``: none; a unicycle
            retreat within the allowance is a hold with ``-1``).
        allowed_m: the allowed progress distance this cycle [m].
        best_m: the best (least) progress distance reached so far [m].
        robot_m: progress distance at the robot this cycle [m].
    """

    cut: bool
    hold: bool
    index: int
    allowed_m: float
    best_m: float
    robot_m: float


class ProgressRatchet:
    """Cuts plans that regress more than ``max_regress_m`` behind the best progress.

    Args:
        max_regress_m: how far back from the best progress distance reached a plan
            may go [m]; ``math.inf`` switches the ratchet off.
        unicycle: the base cannot move sideways or backwards: a short prefix that
            ends behind it becomes a hold.
    """

    def __init__(self, max_regress_m: float, unicycle: bool = True) -> None:
        if not (max_regress_m >= 0.0):
            raise ValueError(f"max_regress_m must be >= 0, got {max_regress_m!r}")
        self.max_regress_m = float(max_regress_m)
        self.unicycle = unicycle
        self.reset()

    def reset(self) -> None:
        """Forget the progress made (a new goal, a new episode)."""
        self.best_m = math.inf
        self._last_m = math.inf
        self._last_xy: FloatArray | None = None

    def observe(self, robot_m: float, pose_xy: FloatArray) -> None:
        """Record this cycle's progress distance at the robot.

        Args:
            robot_m: geodesic distance from the robot to the goal [m] (``inf``: unknown).
            pose_xy: the robot's position in a fixed frame (odom) [m], to tell a step
                back from a change of the map.
        """
        if not math.isfinite(robot_m):
            return
        if self._last_xy is not None and math.isfinite(self._last_m):
            moved = float(np.hypot(*(np.asarray(pose_xy, dtype=float) - self._last_xy)))
            if robot_m - self._last_m > moved + MAP_CHANGE_SLACK_M:
                logger.info("progress: the route to the goal got longer by %.1f m; re-basing",
                            robot_m - self._last_m)
                self.best_m = robot_m
        self.best_m = min(self.best_m, robot_m)
        self._last_m = robot_m
        self._last_xy = np.array(pose_xy, dtype=float)

    def limit(self, trajectory: Trajectory, waypoint_m: FloatArray, robot_m: float,
              heading_rad: float = 0.0) -> tuple[Trajectory, RegressCut]:
        """Cut ``trajectory`` (robot frame, row 0 at the robot) at its first waypoint that regresses too far.

        Args:
            trajectory: the verified plan.
            waypoint_m: progress distance of every waypoint ``(len(trajectory),)`` [m];
                ``inf`` where unknown or unreachable.
            robot_m: progress distance at the robot [m] (after :meth:`observe`).
            heading_rad: the robot's heading in the plan's frame [rad] (0 in the robot frame).

        Returns:
            The plan, cut or not, and what was done.
        """
        n = len(trajectory)
        if not math.isfinite(self.max_regress_m) or not math.isfinite(self.best_m) or n < 2:
            return trajectory, RegressCut(False, False, -1, math.inf, self.best_m, robot_m)
        allowed = max(self.best_m + self.max_regress_m, robot_m if math.isfinite(robot_m) else -math.inf)
        d = np.asarray(waypoint_m, dtype=float)
        # an unknown distance (a lethal or unreachable cell) is not a regress: verification and the
        # guards deal with those (the straight test planner drives through them on purpose)
        over = np.flatnonzero(np.isfinite(d[1:]) & (d[1:] > allowed)) + 1
        i = int(over[0]) if len(over) else n
        xy = trajectory.xy
        end = xy[i - 1]
        start_theta = float(heading_rad)
        behind = self.unicycle and float(end[0] - xy[0, 0]) * math.cos(start_theta) \
            + float(end[1] - xy[0, 1]) * math.sin(start_theta) < 0.0
        if i == n:
            # within the allowance; but a unicycle would turn round to retreat (and turn back
            # after): it waits facing the way it is going instead
            retreat = behind and math.isfinite(robot_m) and bool(d[n - 1] > robot_m + RETREAT_MIN_M)
            if not retreat:
                return trajectory, RegressCut(False, False, -1, allowed, self.best_m, robot_m)
            hold = True
        else:
            hold = i == 1 or behind or float(np.hypot(*(end - xy[0]))) < MIN_PREFIX_M
        keep = xy[:1] if hold else xy[:i]
        padded = np.vstack([keep, np.repeat(keep[-1:], n - len(keep), axis=0)])
        cut = Trajectory.from_xy(padded, _dt(trajectory), frame=trajectory.frame, start_theta=start_theta)
        return cut, RegressCut(True, hold, i if i < n else -1, allowed, self.best_m, robot_m)


def _dt(trajectory: Trajectory) -> float:
    t = np.asarray(trajectory.times_s, dtype=float)
    return float(t[1] - t[0]) if len(t) > 1 else 1.0
