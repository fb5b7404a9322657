"""The control stack end to end: ordering, fallback, fail-closed behaviour, audit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.errors import AuditWriteError
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.pipeline import ControlStack, CycleInput
from g2nav_safe.types import Frame, Pose2D, Twist2D
from guards.audit import MemoryAuditSink
from guards.base import Action, Reason
from planners.base import PlanResult

GOAL = Pose2D(6.0, 0.0, 0.0)
ORIGIN = Pose2D(0.0, 0.0, 0.0)
# free space: a 3D LiDAR still sees the ground (z = 0, below the obstacle height band)
_g = np.linspace(-6.0, 6.0, 13)
EMPTY = np.column_stack([np.repeat(_g, 13), np.tile(_g, 13), np.zeros(169)])


REST = Twist2D(0.0, 0.0)


def cycle_input(t: float, *, points=EMPTY, measured=REST, pose=ORIGIN, goal=GOAL,
                points_age_s=0.0, odom_age_s=0.0, objects=(), registered_mask=None, traversable=None
                ) -> CycleInput:
    perceived = PerceptionResult.of_points(points, t - points_age_s, objects, registered_mask, traversable)
    perceived = dataclasses.replace(perceived, stamp_s=t)  # perception itself is fresh
    return CycleInput(time_s=t, pose=pose, measured=measured, odom_stamp_s=t - odom_age_s, goal=goal,
                      perception=perceived)


def person_ahead(x: float) -> np.ndarray:
    a = np.linspace(0, 2 * math.pi, 16, endpoint=False)
    return np.column_stack([x + 0.15 * np.cos(a), 0.15 * np.sin(a), np.full(16, 0.9)])


def test_free_space_drives_towards_goal_within_limits():
    stack = ControlStack()
    v = Twist2D(0.0, 0.0)
    for k in range(15):
        out = stack.step(cycle_input(0.1 * k, measured=v))
        v = out.command
        assert 0.0 <= v.v <= stack.settings.robot.max_speed_mps + 1e-12
    assert out.reason == "ok" and out.planner_used == "casadi"
    assert v.v > 0.9  # ramped up to (almost) full speed
    assert out.plan.extras.get("init") == "warm"  # later cycles warm-start


def test_stale_point_cloud_stops_at_once_with_reason_in_audit():
    sink = MemoryAuditSink()
    stack = ControlStack(audit=sink)
    out = stack.step(cycle_input(5.0, measured=Twist2D(0.8, 0.0), points_age_s=2.0))
    assert out.command == Twist2D(0.0, 0.0, 0.0)
    assert out.guard.action == Action.STOP and out.guard.reason == Reason.STALE_POINTS
    assert any(r["reason"] == Reason.STALE_POINTS.value and r["action"] == "STOP" for r in sink.records)
    assert sink.verify().ok


def test_unregistered_person_in_path_brakes_at_the_braking_deceleration():
    s = StackSettings()
    stack = ControlStack(s)
    out = stack.step(cycle_input(1.0, points=person_ahead(1.0), measured=Twist2D(1.0, 0.0)))
    assert out.guard.action == Action.BRAKE
    assert out.guard.reason == Reason.UNREGISTERED_POINTS_IN_ZONE
    expected = 1.0 - s.robot.max_decel_mps2 * stack.dt_s
    assert out.command.v == pytest.approx(expected, abs=1e-9)
    assert out.guard.injection is not None  # cost for the next plan


def test_reflex_injection_reaches_the_next_costmap():
    stack = ControlStack()
    stack.step(cycle_input(1.0, points=person_ahead(1.0), measured=Twist2D(1.0, 0.0)))
    out = stack.step(cycle_input(1.1, points=person_ahead(1.0), measured=Twist2D(0.75, 0.0)))
    assert out.costmap.layers["reflex"].max() > 0.0


class _FailingPlanner:
    name = "casadi"

    def plan(self, costmap, start, goal, warm_start=None):
        return PlanResult(False, None, math.inf, 0, 0.0, self.name, "forced failure")

    def reset(self):
        pass


def test_failed_solve_falls_back_to_gradient_and_says_so():
    sink = MemoryAuditSink()
    stack = ControlStack(audit=sink)
    stack.planners[0] = _FailingPlanner()
    out = stack.step(cycle_input(0.0))
    assert out.planner_used == "gradient" and out.plan.found
    rec = [r for r in sink.records if r["guard"] == "planner"]
    assert rec and "forced failure" in rec[0]["evidence"]["failures"]


def test_no_planner_succeeds_means_stop_and_a_no_plan_record():
    sink = MemoryAuditSink()
    stack = ControlStack(audit=sink)
    stack.planning.planners = [_FailingPlanner()]
    out = stack.step(cycle_input(0.0, measured=Twist2D(0.5, 0.0)))
    assert out.plan is None and out.reason.startswith("no plan: casadi: forced failure")
    assert out.command.v < 0.5  # slowing to rest, never speeding up
    assert any(r["reason"] == Reason.NO_PLAN.value for r in sink.records)


class _BrokenSink:
    def __init__(self):
        self.calls = 0

    def write(self, record):
        self.calls += 1
        raise AuditWriteError("disk full")


def test_unwritable_audit_log_stops_the_robot_and_keeps_records():
    sink = _BrokenSink()
    stack = ControlStack(audit=sink)
    out = stack.step(cycle_input(0.0, measured=Twist2D(0.5, 0.0)))
    assert out.command == Twist2D(0.0, 0.0, 0.0)
    assert out.audit_error is not None and "disk full" in out.audit_error
    assert stack._pending, "records that failed to write are kept for the retry"


def test_nan_pose_gives_zero_command_not_an_exception():
    stack = ControlStack()
    out = stack.step(cycle_input(0.0, pose=Pose2D(math.nan, 0.0, 0.0), measured=Twist2D(0.4, 0.0)))
    assert out.command.v <= 0.4 and out.plan is None


def test_goal_reached_commands_rest():
    stack = ControlStack()
    out = stack.step(cycle_input(0.0, pose=Pose2D(5.95, 0.0, 0.0)))
    assert out.goal_reached and out.command.v == 0.0


@pytest.mark.parametrize("stages, collides", [(("input",), True), (("input", "reflex"), False)])
def test_guards_not_the_blind_planner_prevent_the_wall_collision(stages, collides):
    """The simulator's closed loop (LiDAR, odometry, the robot's dynamics) on a wall across the way."""
    from g2nav_safe.sim.runner import RunOptions, run_episode
    from g2nav_safe.sim.scenarios import Scenario
    from g2nav_safe.sim.world import Segment, World

    wall_ahead = Scenario("wall-ahead", "a 3 m wall across the straight line to the goal",
                          World((Segment((2.5, -1.5), (2.5, 1.5)),)), (), Pose2D(0.0, 0.0, 0.0, Frame.ODOM),
                          (6.0, 0.0), 20.0)
    s = from_mapping(StackSettings, {"planner": {"name": "straight", "fallback": []},
                                     "guards": {"stages": list(stages)}})
    # at 1 m/s the wall is 2 s away; 6 s is time enough to hit it or to be held in front of it
    m = run_episode(wall_ahead, s, RunOptions(seed=0, max_time_s=6.0)).metrics
    assert (m["collisions_by_kind"]["obstacle"] > 0) == collides
    assert (m["collisions"] > 0) == collides
    if not collides:
        assert m["min_clearance_m"] > 0.0


def test_an_empty_lidar_frame_is_missing_data_and_stops():
    sink = MemoryAuditSink()
    stack = ControlStack(audit=sink)
    out = stack.step(cycle_input(1.0, points=np.zeros((0, 3)), measured=Twist2D(0.5, 0.0)))
    assert out.command == Twist2D(0.0, 0.0, 0.0)
    assert out.guard.action == Action.STOP and out.guard.reason == Reason.NO_POINTS
    assert any(r["reason"] == Reason.NO_POINTS.value for r in sink.records)


def test_two_rates_the_follow_stage_uses_the_newest_arrived_plan_and_brakes_on_a_stale_one():
    sink = MemoryAuditSink()
    s = from_mapping(StackSettings, {"planner": {"name": "straight", "fallback": [], "max_plan_age_s": 0.5}})
    stack = ControlStack(s, audit=sink)
    # a plan made at t = 0 that arrives 0.3 s later
    stack.plan(cycle_input(0.0), latency_s=0.3)
    out = stack.follow(cycle_input(0.1))
    assert out.plan is None and out.command == Twist2D(0.0, 0.0, 0.0)  # nothing has arrived yet
    v = Twist2D(0.0, 0.0)
    for k in range(3, 6):  # t = 0.3 .. 0.5: the plan has arrived and is young enough
        out = stack.follow(cycle_input(0.1 * k, measured=v))
        v = out.command
        assert out.plan is not None and out.reason == "ok" and out.plan_age_s == pytest.approx(0.1 * k)
    assert v.v > 0.0
    out = stack.follow(cycle_input(0.6, measured=v))  # 0.6 s old: stale
    assert out.guard.action == Action.BRAKE and out.guard.reason == Reason.STALE_PLAN
    assert out.command.v == pytest.approx(max(v.v - s.robot.max_decel_mps2 * stack.dt_s, 0.0))
    assert any(r["guard"] == "plan_age" and r["reason"] == Reason.STALE_PLAN.value for r in sink.records)
    stack.plan(cycle_input(0.6))  # a fresh plan (no latency) releases it
    out = stack.follow(cycle_input(0.7, measured=out.command))
    assert out.guard.action == Action.PASS and out.plan_age_s == pytest.approx(0.1)


def test_the_stack_sends_exactly_what_the_chain_let_through():
    stack = ControlStack(from_mapping(StackSettings, {"planner": {"name": "straight", "fallback": []}}))
    v = Twist2D(0.0, 0.0)
    for k in range(20):
        pts = np.vstack([EMPTY, person_ahead(2.5 - 0.1 * k)]) if k > 8 else EMPTY
        out = stack.step(cycle_input(0.1 * k, points=pts, measured=v))
        assert out.command == out.guard.command and stack.last_sent == out.command
        # the chain judged the candidate: the target ramped from the command sent the cycle before
        assert out.candidate.speed <= v.speed + stack.settings.robot.max_accel_mps2 * stack.dt_s + 1e-9
        v = out.command
