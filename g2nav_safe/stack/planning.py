"""The planning stage: costmap and planner (with fallback), at its own rate.

It may be slow: the follow stage (:mod:`g2nav_safe.stack.follow`) runs on every
LiDAR frame with the newest :class:`Plan`. A plan carries the odometry pose
and the time of the data it was made from, so the follow stage can move it
into the robot's current frame and judge its age.

Per call (see ``docs/architecture.md``):

1. goal into the robot frame; within ``pure_pursuit.goal_tolerance_m``: no plan
   is made (``goal_reached``);
2. the costmap from the perception result and the follow stage's newest cost
   injection (stored in ``odom``, moved to this robot frame);
3. the selected planner, then the fallbacks in order (casadi -> gradient), the
   first verified plan wins; a planner that raises counts as a failure;
4. the progress ratchet cuts a plan that goes too far back
   (:mod:`planners.progress`);
5. the hazard cost (total minus the goal term) at every waypoint, for the
   follower's speed regulation.

Audit: a ``planner`` record whenever the backend in use changes (PASS, LIMIT
``planner_fallback``, BRAKE ``no_plan``) and when the ratchet starts or stops
cutting. Never raises for bad input: a malformed input is a plan-less result
with the reason.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import StackSettings
from g2nav_safe.costmap import CostmapBuilder
from g2nav_safe.costmap.goal import GoalReachability, auto_coarse_factor
from g2nav_safe.errors import G2NavError
from g2nav_safe.geometry import to_odom_frame, to_robot_frame
from g2nav_safe.obstacle_points import ObstaclePoints
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.types import (
    ZERO_TWIST,
    CostInjection,
    CostmapGrid,
    FloatArray,
    Pose2D,
    Trajectory,
)
from guards.base import Action, Reason
from planners import make_planner
from planners.base import PlanResult
from planners.progress import ProgressRatchet

logger = logging.getLogger(__name__)

__all__ = ["GoalView", "Plan", "PlanningStage", "goal_in_robot_frame", "move_trajectory"]

#: the robot frame's origin, where every plan starts
_START = Pose2D(0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Plan:
    """One result of the planning stage.

    Attributes:
        stamp_s: time of the data it was made from [s].
        pose: odometry pose the plan's robot frame is attached to.
        trajectory: the verified plan in that robot frame (``None``: no plan).
        hazard: ``(N,)`` hazard cost at each waypoint (``None`` without a plan).
        result: the planner's result (``None`` without a plan).
        planner: name of the backend that produced it.
        costmap: the costmap it was planned on (``None`` if it could not be built).
        goal_reached: the goal was within tolerance: nothing to plan.
        goal_unreachable: the static structure has made the goal unreachable for
            ``planner.unreachable_after_s`` (no plan; ``reason`` says why).
        reason: ``"ok"``, ``"goal reached"`` or why there is no plan.
        timings_s: wall time of ``costmap`` and ``plan`` [s].
    """

    stamp_s: float
    pose: Pose2D
    trajectory: Trajectory | None
    hazard: FloatArray | None
    result: PlanResult | None
    planner: str | None
    costmap: CostmapGrid | None
    goal_reached: bool
    reason: str
    timings_s: dict[str, float] = field(default_factory=dict)
    goal_unreachable: bool = False


class GoalView(NamedTuple):
    """The goal as seen from a robot pose (see :func:`goal_in_robot_frame`)."""

    xy: FloatArray        # (2,) robot frame [m]; NaN when the pose or the goal is not finite
    distance_m: float     # inf when not finite
    reached: bool         # within the goal tolerance

    @property
    def known(self) -> bool:
        return math.isfinite(self.distance_m)


def goal_in_robot_frame(pose: Pose2D, goal: Pose2D, tolerance_m: float) -> GoalView:
    """The odom ``goal`` in the robot frame of ``pose``, its distance, and whether it is reached."""
    if not (pose.is_finite() and goal.is_finite()):
        return GoalView(np.array([math.nan, math.nan]), math.inf, False)
    xy = to_robot_frame(pose, goal.xy)
    dist = float(np.hypot(*xy))
    return GoalView(xy, dist, dist <= tolerance_m)


def move_trajectory(traj: Trajectory, from_pose: Pose2D, to_pose: Pose2D) -> Trajectory:
    """``traj`` from the robot frame of ``from_pose`` into that of ``to_pose`` (both odom poses)."""
    if from_pose == to_pose:
        return traj
    xy = to_robot_frame(to_pose, to_odom_frame(from_pose, traj.xy))
    theta = traj.poses[:, 2] + (from_pose.theta - to_pose.theta)
    return Trajectory(np.column_stack([xy, theta]), traj.times_s, traj.speeds_mps, traj.frame)


Record = Callable[..., None]


class PlanningStage:
    """Costmap + planner with fallback + progress ratchet, keeping warm starts between calls.

    Args:
        settings: stack settings.
        record: ``record(time_s, guard, action, reason, cmd_in, cmd_out, evidence)``, where the
            stage's audit records go.
        planner: overrides ``settings.planner.name``.
    """

    def __init__(self, settings: StackSettings, record: Record, planner: str | None = None) -> None:
        self.settings = s = settings
        self._record = record
        self.costmap_builder = CostmapBuilder(s.costmap, s.robot)
        first = planner or s.planner.name
        self.planners = [make_planner(n, s) for n in [first] + [n for n in s.planner.fallback if n != first]]
        pl = s.planner
        self._ratchet = ProgressRatchet(pl.max_regress_m, unicycle=s.robot.model != "holonomic") \
            if pl.limit_regress else None
        b = self.costmap_builder
        self._reach = GoalReachability(
            b.shape, b.origin_xy, b.resolution_m,
            s.costmap.goal_coarse_factor or auto_coarse_factor(b.resolution_m, s.robot.footprint_radius_m),
            s.robot.footprint_radius_m, pl.unreachable_after_s)
        self.reset()

    def reset(self) -> None:
        """Forget warm starts, the injection and the ratchet."""
        for p in self.planners:
            p.reset()
        self._warm_odom: FloatArray | None = None
        self._warm_backend: str | None = None
        self._injection_odom: CostInjection | None = None
        self._last_planner: str | None = "<start>"
        if self._ratchet is not None:
            self._ratchet.reset()
        self._ratchet_goal: FloatArray | None = None
        self._reach.reset()
        self._regress_cut = False

    def note_injection(self, injection_odom: CostInjection | None) -> None:
        """The follow stage's newest cost injection (odom frame), for the next costmap."""
        self._injection_odom = injection_odom

    # -- helpers -----------------------------------------------------------------------------------
    def _warm_start(self, pose: Pose2D) -> Trajectory | None:
        if self._warm_odom is None or len(self._warm_odom) < 2:
            return None
        return Trajectory.from_xy(to_robot_frame(pose, self._warm_odom), self.settings.planner.dt_s)

    def _injection(self, pose: Pose2D) -> CostInjection | None:
        inj = self._injection_odom
        if inj is None:
            return None
        return CostInjection(to_robot_frame(pose, inj.points_xy), inj.costs, inj.radius_m)

    def _run_planners(self, costmap: CostmapGrid, goal: Pose2D, pose: Pose2D
                      ) -> tuple[PlanResult | None, list[str]]:
        failures: list[str] = []
        for planner in self.planners:
            warm = self._warm_start(pose) if self._warm_backend == planner.name else None
            try:
                res = planner.plan(costmap, _START, goal, warm_start=warm)
            except Exception as exc:  # a planner bug must not crash the loop
                logger.exception("planner %s raised", planner.name)
                failures.append(f"{planner.name}: raised {type(exc).__name__}: {exc}")
                continue
            if res.found and res.trajectory is not None:
                return res, failures
            failures.append(f"{planner.name}: {res.reason}")
        return None, failures

    def _observe_progress(self, pose: Pose2D, goal: Pose2D, costmap: CostmapGrid) -> float | None:
        """Progress distance at the robot [m] (``None``: no ratchet); a goal moved > 0.5 m restarts it."""
        if self._ratchet is None:
            return None
        if self._ratchet_goal is None or float(np.hypot(*(goal.xy - self._ratchet_goal))) > 0.5:
            self._ratchet.reset()
            self._ratchet_goal = goal.xy.copy()
        robot_m = float(self.costmap_builder.goal_distance_m(costmap, np.zeros(2)))
        self._ratchet.observe(robot_m, pose.xy)
        return robot_m

    def _limit_regress(self, time_s: float, robot_m: float, costmap: CostmapGrid, traj: Trajectory) -> Trajectory:
        """Cut a plan that goes too far back from the best progress; audited on change."""
        assert self._ratchet is not None
        out, cut = self._ratchet.limit(traj, self.costmap_builder.goal_distance_m(costmap, traj.xy), robot_m)
        if cut.cut != self._regress_cut:
            evidence = {"allowed_m": round(cut.allowed_m, 3), "best_m": round(cut.best_m, 3),
                        "robot_m": round(cut.robot_m, 3), "index": cut.index, "hold": cut.hold}
            if cut.cut:
                logger.info("plan cut: it regresses beyond %.2f m from the goal (best %.2f m)",
                            cut.allowed_m, cut.best_m)
            self._record(time_s, "planner", Action.LIMIT if cut.cut else Action.PASS,
                         (Reason.REGRESS_LIMITED if cut.cut else Reason.CLEAR).value, ZERO_TWIST, ZERO_TWIST,
                         evidence)
            self._regress_cut = cut.cut
        return out

    def _audit_backend(self, time_s: float, used: str | None, failures: list[str], cm_error: str | None) -> None:
        if used == self._last_planner:
            return
        if used is None:
            why = cm_error or "; ".join(failures)
            logger.warning("no plan: %s", why)
            self._record(time_s, "planner", Action.BRAKE, Reason.NO_PLAN.value, ZERO_TWIST, ZERO_TWIST,
                         {"failures": why})
        elif failures:
            logger.warning("planner fell back to %s: %s", used, "; ".join(failures))
            self._record(time_s, "planner", Action.LIMIT, Reason.PLANNER_FALLBACK.value, ZERO_TWIST, ZERO_TWIST,
                         {"used": used, "failures": "; ".join(failures)})
        else:
            self._record(time_s, "planner", Action.PASS, Reason.CLEAR.value, ZERO_TWIST, ZERO_TWIST, {"used": used})
        self._last_planner = used

    def _hazard(self, costmap: CostmapGrid, traj: Trajectory) -> FloatArray:
        """Hazard cost at each waypoint: the total minus the goal term (obstacles, people, terrain, reflex).

        Bilinear sampling is linear in the grid, so sampling the goal layer and
        subtracting equals sampling ``total - w_goal * C_goal`` without a full-grid pass.
        """
        hazard = np.asarray(costmap.value(traj.xy), dtype=float)
        if "goal" in costmap.layers:
            hazard = hazard - self.settings.costmap.w_goal * costmap.layer("goal").value(traj.xy)
        return hazard

    def _static_lethal(self, costmap: CostmapGrid, perception: PerceptionResult | None,
                       obstacles: Any) -> NDArray[np.bool_]:
        """The lethal mask of the obstacle points no tracked object explains (people are not walls).

        Without tracked objects it is the costmap's own lethal mask.
        """
        objects = perception.objects if perception is not None else ()
        lethal = costmap.lethal if costmap.lethal is not None else np.zeros(costmap.cost.shape, dtype=bool)
        if not objects:
            return lethal
        b, cm = self.costmap_builder, self.settings.costmap
        if not isinstance(obstacles, ObstaclePoints):
            cloud = perception.cloud if perception is not None else None
            if cloud is None:
                return lethal
            obstacles = ObstaclePoints.build(cloud.points_xyz, min_height_m=cm.min_height_m,
                                             max_height_m=cm.max_height_m)
        # the builder's own static structure (the one its navigation function routes around
        # when people cut the robot off): the points outside every tracked object's disc + margin
        return b._static_lethal(obstacles, objects)

    def _check_reachable(self, time_s: float, goal: Pose2D, goal_xy: FloatArray, costmap: CostmapGrid,
                         perception: PerceptionResult | None, obstacles: Any) -> str | None:
        """Why the goal is unreachable once that has persisted (``planner.unreachable_after_s``), else ``None``.

        The verdict of :class:`~g2nav_safe.costmap.goal.GoalReachability` on the static structure
        and the traversable mask; audited when the goal is declared unreachable and when a
        declaration is withdrawn.
        """
        if self.settings.planner.unreachable_after_s <= 0.0:
            return None
        was = self._reach.declared
        geodesic = self.settings.costmap.goal_metric == "geodesic" and "goal" in costmap.layers
        verdict = self._reach.verdict(self._static_lethal(costmap, perception, obstacles), goal_xy,
                                      perception.traversable if perception is not None else None,
                                      goal_cost=costmap.layers["goal"] if geodesic else None)
        declared = self._reach.observe(time_s, goal.xy, verdict)
        if (declared is None) != (was is None):
            if declared is not None:
                logger.warning("goal unreachable: %s", declared)
                self._record(time_s, "planner", Action.BRAKE, Reason.GOAL_UNREACHABLE.value, ZERO_TWIST,
                             ZERO_TWIST, {"why": declared, "goal_x": round(float(goal_xy[0]), 3),
                                          "goal_y": round(float(goal_xy[1]), 3)})
            else:
                logger.info("goal reachable again")
                self._record(time_s, "planner", Action.PASS, Reason.CLEAR.value, ZERO_TWIST, ZERO_TWIST,
                             {"why": "the goal is no longer found unreachable"})
            self._last_planner = "<start>"  # the backend record is written again when planning resumes
        return declared

    # -- the stage ---------------------------------------------------------------------------------
    def plan(self, time_s: float, pose: Pose2D, goal: Pose2D, perception: PerceptionResult | None,
             obstacles: Any = None) -> Plan:
        """Plan from the data of ``time_s``; never raises for bad input (the reason is in the plan)."""
        s = self.settings
        timings: dict[str, float] = {}
        view = goal_in_robot_frame(pose, goal, s.pure_pursuit.goal_tolerance_m)
        goal_xy = view.xy
        if view.reached:
            return Plan(time_s, pose, None, None, None, None, None, True, "goal reached", timings)

        t = time.perf_counter()
        costmap: CostmapGrid | None = None
        cm_error = None
        if not view.known:
            cm_error = "non-finite pose or goal"
        else:
            cloud = perception.cloud if perception is not None else None
            try:
                costmap = self.costmap_builder.build(
                    goal_xy, cloud.points_xyz if cloud is not None else None,
                    perception.objects if perception is not None else (),
                    perception.traversable if perception is not None else None,
                    self._injection(pose), obstacles=obstacles)
            except G2NavError as exc:
                cm_error = str(exc)
        robot_m = self._observe_progress(pose, goal, costmap) if costmap is not None else None
        timings["costmap"] = time.perf_counter() - t
        if costmap is not None:
            unreachable = self._check_reachable(time_s, goal, goal_xy, costmap, perception, obstacles)
            if unreachable is not None:
                return Plan(time_s, pose, None, None, None, None, costmap, False,
                            f"goal unreachable: {unreachable}", timings, goal_unreachable=True)

        t = time.perf_counter()
        result: PlanResult | None = None
        failures: list[str] = []
        if costmap is not None:
            result, failures = self._run_planners(costmap, Pose2D(float(goal_xy[0]), float(goal_xy[1]), 0.0), pose)
        used = result.backend if result is not None else None
        self._audit_backend(time_s, used, failures, cm_error)
        traj = result.trajectory if result is not None else None
        hazard = None
        if traj is not None and costmap is not None:
            reads = next((getattr(p, "reads_costmap", True) for p in self.planners if p.name == used), True)
            if robot_m is not None and reads and self._ratchet is not None:
                traj = self._limit_regress(time_s, robot_m, costmap, traj)
            self._warm_odom = to_odom_frame(pose, traj.xy[1:])  # shifted by one step for the next plan
            self._warm_backend = used
            hazard = self._hazard(costmap, traj)
        timings["plan"] = time.perf_counter() - t
        if traj is None:
            reason = "no plan: " + (cm_error or "; ".join(failures) or "no planner")
        else:
            reason = "ok"
        return Plan(time_s, pose, traj, hazard, result, used, costmap, False, reason, timings)
