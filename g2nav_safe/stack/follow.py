"""The guarded follow stage: Pure Pursuit and the guard chain, on every LiDAR frame.

One way through, once per frame (see ``docs/architecture.md``):

1. the newest plan, moved from the robot frame it was made in to the current one;
2. Pure Pursuit's target for it (pure: :meth:`~planners.pure_pursuit.PurePursuit.target`);
3. the candidate: that target reached from the LAST SENT command within the
   acceleration limits (pure: :func:`~planners.pure_pursuit.candidate_command`);
4. the guard chain on the candidate: the plan-age check, then
   ``guards.stages`` (CBF-QP last). BRAKE ramps to rest from the last sent
   command, STOP is zero at once; what the chain lets through is what is sent;
5. the sent command becomes ``last_sent``; the guards' cost injection goes back
   to the planning stage (odom frame).

The stage keeps ``last_sent`` and nothing else of the command; no other
component's state is written from here. Before the first step (and after a
reset) there is no last sent command: the ramp starts from the measured twist.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from g2nav_safe.config import StackSettings
from g2nav_safe.geometry import to_odom_frame
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.stack.planning import Plan, goal_in_robot_frame, move_trajectory
from g2nav_safe.types import ZERO_TWIST, CostInjection, Pose2D, Trajectory, Twist2D
from guards.base import GuardInput
from guards.chain import ChainResult, GuardChain
from guards.plan_age import PlanAgeGuard
from guards.registry import make_chain
from planners.pure_pursuit import PurePursuit, PursuitMode, candidate_command, clamp_twist

__all__ = ["FollowResult", "FollowStage"]

#: waypoints ahead of the robot whose hazard cost regulates the speed
_AHEAD = 5


@dataclass(frozen=True)
class FollowResult:
    """What one follow step did.

    Attributes:
        command: the command sent (what the chain let through).
        target: Pure Pursuit's target for the plan.
        candidate: the target ramped from the last sent command (what the chain judged).
        last_sent: the command sent the step before.
        mode: Pure Pursuit's mode.
        trajectory: the plan in the current robot frame (``None``: none).
        chain: the guard chain's result.
        goal_reached: within the goal tolerance.
        goal_distance_m: distance to the goal [m] (``inf`` if unknown).
    """

    command: Twist2D
    target: Twist2D
    candidate: Twist2D
    last_sent: Twist2D
    mode: PursuitMode
    trajectory: Trajectory | None
    chain: ChainResult
    goal_reached: bool
    goal_distance_m: float


def build_chain(settings: StackSettings) -> GuardChain:
    """The follow stage's chain: the plan-age check, then ``guards.stages`` in order."""
    configured = make_chain(settings)  # the registry checks the names and the order (CBF-QP last)
    return GuardChain([PlanAgeGuard(settings.planner.max_plan_age_s), *configured.stages],
                      brake_decel_mps2=settings.robot.max_decel_mps2)


class FollowStage:
    """Pure Pursuit + the guard chain on the newest plan; keeps the last sent command."""

    def __init__(self, settings: StackSettings) -> None:
        self.settings = settings
        self.follower = PurePursuit(settings.pure_pursuit, settings.robot)
        self.guards = build_chain(settings)
        self.dt_s = 1.0 / settings.control_rate_hz
        self.last_sent: Twist2D | None = None
        self.injection_odom: CostInjection | None = None

    def reset(self) -> None:
        """Forget the last sent command (the next ramp starts from the measured twist) and the holds."""
        self.guards.reset()
        self.last_sent = None
        self.injection_odom = None

    def hold(self) -> None:
        """Something outside the chain forced a zero command (the audit log failed): ramp from rest."""
        self.last_sent = ZERO_TWIST

    @staticmethod
    def _cost_ahead(traj: Trajectory, hazard: np.ndarray | None) -> float:
        """Largest hazard cost at the waypoints ahead of the robot (after the nearest one)."""
        if hazard is None or len(traj) < 2:
            return 0.0
        i0 = int(np.argmin(np.hypot(traj.xy[:, 0], traj.xy[:, 1])))
        ahead = hazard[i0 + 1:i0 + 1 + _AHEAD]
        return float(ahead.max()) if ahead.size else 0.0

    def step(self, time_s: float, cycle: int, pose: Pose2D, measured: Twist2D, odom_stamp_s: float | None,
             goal: Pose2D, perception: PerceptionResult | None, plan: Plan | None,
             obstacles: object = None, memory: object = None) -> FollowResult:
        """One guarded follow step on the newest ``plan`` (``None``: none yet).

        ``obstacles``: the cycle's shared obstacle points (``GuardInput.obstacles``);
        ``memory``: the obstacle memory seen from ``pose`` (``GuardInput.memory``).
        """
        s = self.settings
        view = goal_in_robot_frame(pose, goal, s.pure_pursuit.goal_tolerance_m)
        goal_dist, reached = view.distance_m, view.reached

        traj: Trajectory | None = None
        cost_ahead = 0.0
        if plan is not None and plan.trajectory is not None and pose.is_finite() and plan.pose.is_finite():
            traj = move_trajectory(plan.trajectory, plan.pose, pose)
            cost_ahead = self._cost_ahead(traj, plan.hazard)
        target, mode = self.follower.target(None if reached else traj, measured, cost_ahead, goal_dist)
        last = self.last_sent
        if last is None:  # the first step (or after a reset): ramp from what the robot is doing
            last = clamp_twist(measured, s.robot, math.inf) if measured.is_finite() else ZERO_TWIST
        candidate = candidate_command(last, target, self.dt_s, s.robot)
        cloud = perception.cloud if perception is not None else None
        ginp = GuardInput(
            time_s=time_s, cycle=cycle,
            points_xyz=cloud.points_xyz if cloud is not None else None,
            points_stamp_s=cloud.stamp_s if cloud is not None else None,
            measured=measured, odom_stamp_s=odom_stamp_s, command=candidate, trajectory=traj,
            objects=perception.objects if perception is not None else (),
            registered_mask=cloud.registered if cloud is not None else None,
            last_sent=last, dt_s=self.dt_s,
            perception_stamp_s=perception.stamp_s if perception is not None else None,
            perception_error=perception.error if perception is not None else None,
            plan_stamp_s=plan.stamp_s if traj is not None and plan is not None else None,
            obstacles=obstacles, memory=memory)
        chain = self.guards.apply(ginp)
        sent = chain.command
        self.last_sent = sent
        inj = chain.injection
        self.injection_odom = (CostInjection(to_odom_frame(pose, inj.points_xy), inj.costs, inj.radius_m)
                               if inj is not None and pose.is_finite() else None)
        return FollowResult(sent, target, candidate, last, mode, traj, chain, reached, goal_dist)
