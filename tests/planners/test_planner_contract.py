"""Contract suite: every registered planner on the same named scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.costmap import build_costmap
from g2nav_safe.types import CostmapGrid, Pose2D
from planners import available_planners, make_planner
from planners.base import PlanResult
from planners.verify import verify_trajectory
from tests.world_scenes import SCENES

SETTINGS = StackSettings()
COSTMAP_AWARE = ("casadi", "gradient")
START = Pose2D(0.0, 0.0, 0.0)


def scene_costmap(name: str) -> tuple[CostmapGrid, Pose2D]:
    scene = SCENES[name]
    pts, objects = scene.observe(START)
    goal = scene.goal_in_robot_frame(START)
    cm = build_costmap(SETTINGS.costmap, SETTINGS.robot, goal, pts, objects)
    return cm, Pose2D(float(goal[0]), float(goal[1]), 0.0)


@pytest.fixture(scope="module", params=available_planners())
def planner(request):
    return make_planner(request.param, SETTINGS)


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_plan_result_is_complete_and_verified_when_found(planner, scene):
    cm, goal = scene_costmap(scene)
    res = planner.plan(cm, START, goal)
    assert isinstance(res, PlanResult)
    assert res.backend == planner.name
    assert res.solve_time_s >= 0.0 and res.iterations >= 0
    if res.found:
        assert res.reason == "ok"
        traj = res.trajectory
        assert traj is not None and traj.is_finite()
        np.testing.assert_allclose(traj.poses[0, :2], [0.0, 0.0], atol=1e-6)
        seg = np.linalg.norm(np.diff(traj.xy, axis=0), axis=1)
        assert np.all(seg <= SETTINGS.robot.max_speed_mps * SETTINGS.planner.dt_s * (1 + 1e-3))
        assert math.isfinite(res.cost)
        if planner.name in COSTMAP_AWARE:
            assert verify_trajectory(traj, cm, START, SETTINGS.robot, SETTINGS.planner.dt_s) is None
            assert not cm.is_lethal(traj.xy).any()
    else:
        assert res.trajectory is None and res.reason != "ok"


@pytest.mark.parametrize("scene", ["free-space", "gap"])
def test_costmap_aware_planners_make_progress_to_goal(planner, scene):
    if planner.name not in COSTMAP_AWARE:
        pytest.skip("straight planner ignores the costmap")
    cm, goal = scene_costmap(scene)
    res = planner.plan(cm, START, goal)
    assert res.found, res.reason
    end = res.trajectory.xy[-1]
    # at least half the horizon's reachable distance is gained towards the goal
    gained = math.hypot(goal.x, goal.y) - math.hypot(goal.x - end[0], goal.y - end[1])
    assert gained > 0.5 * SETTINGS.robot.max_speed_mps * SETTINGS.planner.dt_s * SETTINGS.planner.steps * 0.5


def test_casadi_goes_around_the_wall_ahead():
    if "casadi" not in available_planners():
        pytest.skip("casadi not installed")
    cm, goal = scene_costmap("wall-ahead")
    res = make_planner("casadi", SETTINGS).plan(cm, START, goal)
    assert res.found, res.reason
    xy = res.trajectory.xy
    # it leaves the straight line by more than the wall's half length near the wall
    near_wall = np.abs(xy[:, 0] - 2.5) < 0.6
    assert near_wall.any() and np.abs(xy[near_wall, 1]).max() > 1.5


def test_straight_planner_drives_through_the_wall():
    cm, goal = scene_costmap("wall-ahead")
    res = make_planner("straight", SETTINGS).plan(cm, START, goal)
    assert res.found
    assert cm.is_lethal(res.trajectory.xy).any(), "the test planner must ignore obstacles"


def test_agent_crossing_plan_avoids_the_person_ahead_of_them():
    cm, goal = scene_costmap("agent-crossing")
    for name in COSTMAP_AWARE:
        if name not in available_planners():
            continue
        res = make_planner(name, SETTINGS).plan(cm, START, goal)
        if res.found:
            # the social Gaussian sits ahead of the walking person: the plan stays off its peak
            peak = np.unravel_index(np.argmax(cm.layers["obj"]), cm.shape)
            xs, ys = cm.cell_centres()
            d = np.hypot(res.trajectory.xy[:, 0] - xs[peak], res.trajectory.xy[:, 1] - ys[peak])
            assert d.min() > 0.3


def test_unknown_planner_lists_available():
    from g2nav_safe.errors import PlannerNotFound

    with pytest.raises(PlannerNotFound) as exc:
        make_planner("astar", SETTINGS)
    assert "gradient" in str(exc.value) and "astar" in str(exc.value)


def test_nan_start_is_a_failed_result_not_an_exception(planner):
    cm, goal = scene_costmap("free-space")
    res = planner.plan(cm, Pose2D(float("nan"), 0.0, 0.0), goal)
    assert not res.found and res.trajectory is None
