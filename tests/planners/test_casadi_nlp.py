"""Tests of the CasADi/Ipopt trajectory optimiser (planners/casadi_nlp.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from g2nav_safe.config import CasadiSettings, PlannerSettings, RobotSettings
from g2nav_safe.types import CostmapGrid, Pose2D, Trajectory
from planners.base import Planner
from planners.casadi_nlp import CasadiPlanner, local_cost_model, shift_warm_start
from planners.verify import SPEED_TOLERANCE, plan_cost, verify_trajectory

ROBOT = RobotSettings()
# the hand-made costmaps here carry no navigation-function goal term, so the planner's own
# straight-line goal pull (off by default, where the costmap supplies the goal term) is on
SETTINGS = PlannerSettings(casadi=CasadiSettings(w_goal=2.0))
DT = SETTINGS.dt_s
STEP_MAX = ROBOT.max_speed_mps * DT
ACC_MAX = SETTINGS.casadi.max_lateral_accel_mps2 * DT ** 2
REACH = SETTINGS.steps * STEP_MAX
ORIGIN = (-6.0, -6.0)
RES = 0.1
CELLS = 120


# ------------------------------------------------------------------ scenes
def _centres(res: float = RES, cells: int = CELLS,
             origin: tuple[float, float] = ORIGIN) -> tuple[np.ndarray, np.ndarray]:
    xs = origin[0] + (np.arange(cells) + 0.5) * res
    ys = origin[1] + (np.arange(cells) + 0.5) * res
    return np.meshgrid(xs, ys)


def free_space(goal_xy: tuple[float, float] = (0.0, 0.0)) -> CostmapGrid:
    """No obstacles; a weak goal-distance term like the costmap's C_goal."""
    x, y = _centres()
    return CostmapGrid(np.hypot(x - goal_xy[0], y - goal_xy[1]) / 20.0, RES, ORIGIN)


def lethal_disc(centre: tuple[float, float], radius_m: float,
                goal_xy: tuple[float, float]) -> CostmapGrid:
    """A lethal disc (cost 12) with an exponentially decaying inflation ring."""
    x, y = _centres()
    d = np.hypot(x - centre[0], y - centre[1])
    lethal = d < radius_m
    inflation = 10.0 * np.exp(-4.0 * np.maximum(d - radius_m, 0.0)) * (d < radius_m + 1.0)
    cost = np.where(lethal, 12.0, inflation) + np.hypot(x - goal_xy[0], y - goal_xy[1]) / 20.0
    return CostmapGrid(cost, RES, ORIGIN, lethal=lethal)


def pocket_in_lethal_field() -> CostmapGrid:
    """The robot at (0, 0) stands in a four-cell pocket of cost 9.5; all else is lethal."""
    x, y = _centres()
    lethal = np.hypot(x, y) > 0.12
    return CostmapGrid(np.where(lethal, 20.0, 9.5), RES, ORIGIN, lethal=lethal)


def quadratic_bowl(a: float, b: float) -> CostmapGrid:
    x, y = _centres()
    return CostmapGrid(a * x ** 2 + b * y ** 2, RES, ORIGIN)


def smooth_hills() -> CostmapGrid:
    """A smooth non-convex field: a slope plus two Gaussian hills."""
    x, y = _centres()
    cost = 0.1 * x + 3.0 * np.exp(-((x - 1.5) ** 2 + (y - 0.3) ** 2) / 0.5)
    cost += 2.0 * np.exp(-((x - 0.5) ** 2 + (y + 1.0) ** 2) / 0.3)
    return CostmapGrid(cost, RES, ORIGIN)


@pytest.fixture(scope="module")
def planner() -> CasadiPlanner:
    return CasadiPlanner(SETTINGS, ROBOT)


@pytest.fixture(autouse=True)
def _fresh(planner: CasadiPlanner) -> None:
    planner.reset()


START = Pose2D(0.0, 0.0, 0.0)


def _second_differences(traj: Trajectory) -> np.ndarray:
    seg = np.diff(traj.xy, axis=0)
    return np.linalg.norm(np.diff(seg, axis=0), axis=1)


# ---------------------------------------------------------------- behaviour
def test_planner_satisfies_the_planner_protocol(planner: CasadiPlanner) -> None:
    assert isinstance(planner, Planner)
    assert planner.name == "casadi"


def test_free_space_plan_reaches_a_near_goal_within_the_horizon(planner: CasadiPlanner) -> None:
    goal = Pose2D(2.0, 0.5, 0.0)
    res = planner.plan(free_space((2.0, 0.5)), START, goal)
    assert res.found, res.reason
    assert res.trajectory is not None
    assert np.linalg.norm(res.trajectory.xy[-1] - goal.xy) < 0.1
    # it starts off towards the goal
    first = res.trajectory.xy[3] - START.xy
    assert float(first @ (goal.xy - START.xy)) > 0.0


def test_free_space_plan_to_a_far_goal_runs_at_full_speed_towards_it(planner: CasadiPlanner) -> None:
    goal = Pose2D(30.0, 0.0, 0.0)
    res = planner.plan(free_space((30.0, 0.0)), START, goal)
    assert res.found, res.reason
    assert res.trajectory is not None
    end = res.trajectory.xy[-1]
    assert end[0] == pytest.approx(REACH, rel=0.02)
    assert abs(end[1]) < 0.05


def test_plan_goes_around_a_lethal_blob_on_the_straight_line(planner: CasadiPlanner) -> None:
    goal = Pose2D(4.0, 0.0, 0.0)
    costmap = lethal_disc((2.0, 0.0), 0.5, (4.0, 0.0))
    res = planner.plan(costmap, START, goal)
    assert res.found, res.reason
    traj = res.trajectory
    assert traj is not None
    assert not costmap.is_lethal(traj.xy).any()
    assert verify_trajectory(traj, costmap, START, ROBOT, DT) is None
    # it gets past the blob, not just away from it
    assert traj.xy[-1, 0] > 2.5
    assert np.min(np.hypot(traj.xy[:, 0] - 2.0, traj.xy[:, 1])) > 0.5


def test_plan_on_a_coarse_grid_with_an_odd_origin_avoids_the_wall() -> None:
    res_m, origin = 0.37, (-3.3, 7.1)
    xs = origin[0] + (np.arange(40) + 0.5) * res_m
    ys = origin[1] + (np.arange(40) + 0.5) * res_m
    x, y = np.meshgrid(xs, ys)
    lethal = (np.abs(x - 1.5) < 0.4) & (y > 8.4) & (y < 10.0)
    cost = np.where(lethal, 15.0, 0.0) + np.hypot(x - 3.0, y - 9.0) / 10.0
    costmap = CostmapGrid(cost, res_m, origin, lethal=lethal)
    pl = CasadiPlanner(SETTINGS, ROBOT)
    start, goal = Pose2D(0.0, 9.0, 0.0), Pose2D(3.0, 9.0, 0.0)
    res = pl.plan(costmap, start, goal)
    assert res.found, res.reason
    assert res.trajectory is not None
    assert not costmap.is_lethal(res.trajectory.xy).any()
    assert np.linalg.norm(res.trajectory.xy[-1] - goal.xy) < 0.5


@settings(max_examples=40, deadline=None, derandomize=True)
@given(gx=st.floats(-4.0, 5.0), gy=st.floats(-4.0, 4.0), bx=st.floats(0.8, 3.0), by=st.floats(-1.0, 1.0),
       theta=st.floats(-math.pi, math.pi))
@example(gx=-3.0, gy=0.0, bx=1.5, by=0.0, theta=0.0)  # goal behind the robot
@example(gx=4.0, gy=0.0, bx=2.0, by=0.0, theta=0.0)  # blob dead ahead
def test_verified_plans_respect_speed_and_curvature_bounds(planner: CasadiPlanner, gx: float, gy: float,
                                                           bx: float, by: float, theta: float) -> None:
    planner.reset()
    costmap = lethal_disc((bx, by), 0.4, (gx, gy))
    res = planner.plan(costmap, Pose2D(0.0, 0.0, theta), Pose2D(gx, gy, 0.0))
    # the start is always clear of the blob, so a verified plan must exist
    assert res.found, res.reason
    traj = res.trajectory
    assert traj is not None
    seg = np.linalg.norm(np.diff(traj.xy, axis=0), axis=1)
    assert np.all(seg <= STEP_MAX * (1.0 + SPEED_TOLERANCE))
    # kappa <= a_lat / v^2, enforced as |second difference| <= a_lat dt^2
    assert np.all(_second_differences(traj) <= ACC_MAX * (1.0 + 1e-3))
    assert not costmap.is_lethal(traj.xy[1:]).any()


def test_unicycle_plan_does_not_back_out_of_the_start(planner: CasadiPlanner) -> None:
    res = planner.plan(free_space((-3.0, 0.0)), START, Pose2D(-3.0, 0.0, 0.0))
    assert res.found, res.reason
    assert res.trajectory is not None
    first = res.trajectory.xy[1] - START.xy
    assert first[0] >= -1e-6  # forward component of the first segment
    assert res.trajectory.xy[-1, 0] < -1.0  # and it still heads for the goal


def test_holonomic_robot_moves_sideways_sooner_than_a_unicycle() -> None:
    goal = Pose2D(0.0, 2.0, 0.0)
    costmap = free_space((0.0, 2.0))
    uni = CasadiPlanner(SETTINGS, ROBOT).plan(costmap, START, goal)
    holo = CasadiPlanner(SETTINGS, RobotSettings(model="holonomic")).plan(costmap, START, goal)
    assert uni.found and holo.found
    assert uni.trajectory is not None and holo.trajectory is not None
    assert holo.trajectory.xy[1, 1] > uni.trajectory.xy[1, 1] + 0.05


def test_goal_at_the_start_keeps_the_robot_in_place(planner: CasadiPlanner) -> None:
    res = planner.plan(free_space(), START, Pose2D(0.0, 0.0, 0.0))
    assert res.found, res.reason
    assert res.trajectory is not None
    assert np.max(np.linalg.norm(res.trajectory.xy - START.xy, axis=1)) < 0.02


def test_result_reports_status_iterations_cost_and_times(planner: CasadiPlanner) -> None:
    costmap = lethal_disc((2.0, 0.5), 0.4, (4.0, 0.0))
    res = planner.plan(costmap, START, Pose2D(4.0, 0.0, 0.0))
    assert res.found and res.reason == "ok" and res.backend == "casadi"
    assert res.trajectory is not None
    assert res.extras["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert int(res.extras["sqp_iterations"]) >= 1
    assert 0.0 < float(res.extras["ipopt_time_s"]) <= res.solve_time_s
    assert res.iterations > 0
    assert res.cost == pytest.approx(plan_cost(costmap, res.trajectory))
    assert len(res.trajectory) == SETTINGS.steps + 1
    assert np.allclose(np.diff(res.trajectory.times_s), DT)
    # row 0 is heading along the first segment, which the heading term keeps near the start's
    assert abs(res.trajectory.poses[0, 2] - START.theta) < 0.2


# --------------------------------------------------------------- warm start
def test_warm_start_uses_no_more_iterations_than_a_cold_solve(planner: CasadiPlanner) -> None:
    costmap = lethal_disc((2.0, 0.3), 0.4, (5.0, 0.0))
    goal = Pose2D(5.0, 0.0, 0.0)
    cold = planner.plan(costmap, START, goal)
    assert cold.found and cold.trajectory is not None
    # the robot follows the plan for one step, then re-plans from there
    nxt = Pose2D(*cold.trajectory.poses[1])
    warm = planner.plan(costmap, nxt, goal, warm_start=cold.trajectory)
    assert warm.found, warm.reason
    assert warm.extras["init"] == "warm"
    assert warm.iterations <= cold.iterations
    assert int(warm.extras["sqp_iterations"]) == SETTINGS.casadi.sqp_iterations_warm


def test_following_warm_started_plans_reaches_the_goal_safely(planner: CasadiPlanner) -> None:
    costmap = lethal_disc((2.0, 0.2), 0.4, (4.0, 0.0))
    goal = Pose2D(4.0, 0.0, 0.0)
    res = planner.plan(costmap, START, goal)
    pose = START
    for _ in range(60):
        assert res.found, res.reason
        assert res.trajectory is not None
        pose = Pose2D(*res.trajectory.poses[1])
        assert not costmap.is_lethal(pose.xy)
        if np.linalg.norm(pose.xy - goal.xy) < 0.1:
            break
        res = planner.plan(costmap, pose, goal, warm_start=res.trajectory)
    assert np.linalg.norm(pose.xy - goal.xy) < 0.1


def test_warm_start_through_a_new_lethal_obstacle_is_replaced(planner: CasadiPlanner) -> None:
    goal = Pose2D(4.0, 0.0, 0.0)
    old = planner.plan(free_space((4.0, 0.0)), START, goal)
    assert old.found and old.trajectory is not None
    blocked = lethal_disc((1.5, 0.0), 0.4, (4.0, 0.0))
    assert blocked.is_lethal(old.trajectory.xy).any()
    res = planner.plan(blocked, START, goal, warm_start=old.trajectory)
    assert res.found, res.reason
    assert res.extras["init"] == "cold"
    assert res.trajectory is not None
    assert not blocked.is_lethal(res.trajectory.xy).any()


def test_shifted_warm_start_is_last_plan_advanced_by_one_step() -> None:
    xy = np.column_stack([np.arange(SETTINGS.steps + 1) * 0.1, np.zeros(SETTINGS.steps + 1)])
    last = Trajectory.from_xy(xy, DT)
    shifted = shift_warm_start(last, Pose2D(0.1, 0.0, 0.0), DT, SETTINGS.steps)
    assert shifted is not None
    expected = 0.1 + 0.1 * np.arange(1, SETTINGS.steps + 1)  # extrapolated past the end
    assert np.allclose(shifted[:, 0], expected)
    assert np.allclose(shifted[:, 1], 0.0)


@pytest.mark.parametrize("fraction", [1.0, 0.5, 0.0])
def test_shift_starts_where_the_robot_is_when_it_has_not_reached_the_stored_plan(fraction: float) -> None:
    # the pipeline stores the plan without its start row; the robot then advances only
    # ``fraction`` of a step (0: it stood still, 0.5: a control cycle of dt / 2)
    plan = np.column_stack([np.arange(SETTINGS.steps + 1) * 0.2, np.zeros(SETTINGS.steps + 1)])
    stored = Trajectory.from_xy(plan[1:], DT)
    robot = Pose2D(0.2 * fraction, 0.0, 0.0)
    shifted = shift_warm_start(stored, robot, DT, SETTINGS.steps)
    assert shifted is not None
    # one step of the old plan ahead of the robot, not one step ahead of the stored plan's start
    assert np.allclose(shifted[:, 0], 0.2 * fraction + 0.2 * np.arange(1, SETTINGS.steps + 1))
    assert np.allclose(shifted[:, 1], 0.0)


def cost_ridge_beside_the_robot(goal_xy: tuple[float, float]) -> CostmapGrid:
    """A long smooth ridge (peak 5) just right of the robot's straight-ahead line, plus C_goal.

    A static stand-in for a person walking beside the robot: the robot at the
    origin facing +x has the goal 90 deg to its right, beyond the ridge's near end.
    """
    x, y = _centres()
    ridge = 5.0 * np.exp(-0.5 * (((x - 1.5) / 1.2) ** 2 + ((y + 0.8) / 0.45) ** 2))
    return CostmapGrid(ridge + np.hypot(x - goal_xy[0], y - goal_xy[1]) / 8.0, RES, ORIGIN)


def _straight_ahead_plan() -> Trajectory:
    """The plan of a robot that has been driving straight ahead (+x) at full speed."""
    xy = np.column_stack([np.arange(SETTINGS.steps + 1) * STEP_MAX, np.zeros(SETTINGS.steps + 1)])
    return Trajectory.from_xy(xy, DT)


def test_warm_started_robot_turns_to_a_goal_beside_it_instead_of_driving_on(planner: CasadiPlanner) -> None:
    """Receding-horizon procrastination (agent-crossing demo): regression test.

    The robot has been driving straight ahead; the goal is 90 deg to its right.
    A warm solve is one trust-region step from the shifted last plan, so it keeps
    the straight prefix and only bends towards the goal later in the horizon;
    the robot follows the straight part, and the next plan does the same. In
    free space the (then convex) problem converges anyway; with the non-convex
    ridge the old planner drove on and around the wrong end, 0.5 m further from
    the goal after 10 cycles. Re-seeding from the cold seeds must turn it.
    """
    goal = Pose2D(0.0, -4.0, 0.0)
    costmap = cost_ridge_beside_the_robot((goal.x, goal.y))
    pose, warm = START, _straight_ahead_plan()
    d0 = float(np.linalg.norm(goal.xy - pose.xy))
    for _ in range(10):  # follow each plan's first step, then re-plan warm from it
        res = planner.plan(costmap, pose, goal, warm_start=warm)
        assert res.found, res.reason
        assert res.trajectory is not None
        assert res.extras["init"] == "warm"
        warm = res.trajectory
        pose = Pose2D(*warm.poses[1])
    bearing = math.atan2(goal.y - pose.y, goal.x - pose.x)
    assert abs(math.remainder(bearing - pose.theta, 2 * math.pi)) < math.radians(30)  # was 90 deg
    assert float(np.linalg.norm(goal.xy - pose.xy)) < d0 - 1.0


def test_reseeding_replaces_a_warm_plan_stuck_in_a_poor_basin() -> None:
    goal = Pose2D(0.0, -4.0, 0.0)
    costmap = cost_ridge_beside_the_robot((goal.x, goal.y))
    on = CasadiPlanner(SETTINGS, ROBOT).plan(costmap, START, goal, warm_start=_straight_ahead_plan())
    off_settings = PlannerSettings(casadi=CasadiSettings(w_goal=2.0, reseed_warm=False))
    off = CasadiPlanner(off_settings, ROBOT).plan(costmap, START, goal, warm_start=_straight_ahead_plan())
    assert on.found and off.found
    assert on.trajectory is not None and off.trajectory is not None
    assert on.extras["init"] == off.extras["init"] == "warm"
    assert on.extras["reseed"] == "won" and off.extras["reseed"] == "not_run"
    assert int(on.extras["sqp_iterations"]) == 2  # the warm step and the re-seeded one
    j = CasadiPlanner(SETTINGS, ROBOT).true_objective
    j_on = j(costmap, START, goal, on.trajectory.xy[1:])
    j_off = j(costmap, START, goal, off.trajectory.xy[1:])
    assert j_on < j_off - SETTINGS.casadi.reseed_margin
    assert verify_trajectory(on.trajectory, costmap, START, ROBOT, DT) is None


def test_no_reseed_solve_while_the_warm_plan_is_good(planner: CasadiPlanner) -> None:
    # the warm path stays one solve per cycle when the warm plan beats every cold seed
    costmap = lethal_disc((2.0, 0.3), 0.4, (5.0, 0.0))
    goal = Pose2D(5.0, 0.0, 0.0)
    res = planner.plan(costmap, START, goal)
    for _ in range(5):
        assert res.found and res.trajectory is not None
        res = planner.plan(costmap, Pose2D(*res.trajectory.poses[1]), goal, warm_start=res.trajectory)
        assert res.extras["reseed"] in ("not_run", "lost")
    assert res.extras["reseed"] == "not_run"


# ------------------------------------------------------------------ failures
def test_robot_boxed_in_by_lethal_cells_gets_no_plan_and_a_reason(planner: CasadiPlanner) -> None:
    res = planner.plan(pocket_in_lethal_field(), START, Pose2D(3.0, 0.0, 0.0))
    assert not res.found
    assert res.trajectory is None
    assert res.cost == math.inf
    assert res.reason.startswith("verification failed")


def test_start_in_a_lethal_region_without_exit_gets_no_plan(planner: CasadiPlanner) -> None:
    x, _ = _centres()
    costmap = CostmapGrid(np.full_like(x, 10.0), RES, ORIGIN, lethal=np.ones(x.shape, dtype=bool))
    res = planner.plan(costmap, START, Pose2D(3.0, 0.0, 0.0))
    assert not res.found
    assert "lethal" in res.reason


def test_nan_in_the_costmap_gives_no_plan(planner: CasadiPlanner) -> None:
    base = free_space((3.0, 0.0))
    cost = base.cost.copy()
    cost[60, 70] = np.nan
    res = planner.plan(CostmapGrid(cost, RES, ORIGIN), START, Pose2D(3.0, 0.0, 0.0))
    assert not res.found
    assert res.reason == "non-finite costmap"


@pytest.mark.parametrize("start, goal", [
    (Pose2D(math.nan, 0.0, 0.0), Pose2D(3.0, 0.0, 0.0)),
    (Pose2D(0.0, 0.0, math.inf), Pose2D(3.0, 0.0, 0.0)),
    (Pose2D(0.0, 0.0, 0.0), Pose2D(3.0, math.nan, 0.0)),
])
def test_non_finite_start_or_goal_gives_no_plan(planner: CasadiPlanner, start: Pose2D, goal: Pose2D) -> None:
    res = planner.plan(free_space(), start, goal)
    assert not res.found
    assert res.reason == "non-finite start or goal"


def test_ipopt_failure_gives_no_plan_naming_the_status() -> None:
    pl = CasadiPlanner(PlannerSettings(casadi=CasadiSettings(w_goal=2.0, max_iter=1)), ROBOT)
    res = pl.plan(lethal_disc((2.0, 0.0), 0.5, (4.0, 0.0)), START, Pose2D(4.0, 0.0, 0.0))
    assert not res.found
    assert "Maximum_Iterations_Exceeded" in res.reason
    assert res.extras["status"] == "Maximum_Iterations_Exceeded"


def test_non_finite_warm_start_is_ignored(planner: CasadiPlanner) -> None:
    xy = np.column_stack([np.linspace(0.0, 2.0, 11), np.zeros(11)])
    xy[4, 1] = np.nan
    bad = Trajectory.from_xy(xy, DT)
    res = planner.plan(free_space((3.0, 0.0)), START, Pose2D(3.0, 0.0, 0.0), warm_start=bad)
    assert res.found, res.reason
    assert res.extras["init"] == "cold"


# ------------------------------------------------------- derivative checks
def _off_kink_points(rng: np.random.Generator, n: int) -> np.ndarray:
    """Points whose bilinear cell fractions stay away from the kinks at cell centres."""
    cells = rng.integers(20, CELLS - 20, size=(n, 2))
    frac = rng.uniform(0.2, 0.8, size=(n, 2))
    return np.array(ORIGIN) + (cells + 0.5 + frac) * RES


def test_local_model_gradient_matches_finite_differences_of_the_costmap() -> None:
    costmap = lethal_disc((0.5, 0.2), 0.4, (3.0, 1.0))
    pts = _off_kink_points(np.random.default_rng(7), 50)
    model = local_cost_model(costmap, pts, trust_region_m=0.6)
    eps = 1e-6
    for k in range(2):
        e = np.zeros(2)
        e[k] = eps
        fd = (costmap.value(pts + e) - costmap.value(pts - e)) / (2 * eps)
        assert np.allclose(model.gradient[:, k], fd, rtol=1e-6, atol=1e-6)
    assert np.allclose(model.value, costmap.value(pts))


def test_local_model_curvature_recovers_a_convex_bowl_and_clips_a_concave_one() -> None:
    pts = _off_kink_points(np.random.default_rng(3), 30)
    bowl = local_cost_model(quadratic_bowl(0.5, 2.0), pts, trust_region_m=1e6)
    assert np.allclose(bowl.curvature[:, 0], 1.0, atol=1e-6)
    assert np.allclose(bowl.curvature[:, 1], 4.0, atol=1e-6)
    dome = local_cost_model(quadratic_bowl(-0.5, -2.0), pts, trust_region_m=0.6)
    grad_norm = np.linalg.norm(dome.gradient, axis=1)
    # negative curvature is replaced by the floor max(1e-3, |g| / trust region)
    assert np.all(dome.curvature > 0.0)
    assert np.allclose(dome.curvature, np.maximum(1e-3, grad_norm / 0.6)[:, None])


def test_nlp_objective_matches_the_true_objective_and_its_finite_differences(
        planner: CasadiPlanner) -> None:
    costmap = smooth_hills()
    rng = np.random.default_rng(11)
    start, goal = Pose2D(0.0, 0.0, 0.3), Pose2D(3.0, 0.5, 0.0)
    xy = np.cumsum(rng.uniform(0.02, 0.15, size=(SETTINGS.steps, 2)) * [1.0, 0.3], axis=0)
    value, grad = planner.model_objective(costmap, start, goal, xy)
    assert value == pytest.approx(planner.true_objective(costmap, start, goal, xy), rel=1e-12)
    eps = 1e-6
    fd = np.zeros_like(xy)
    for i in range(xy.shape[0]):
        for k in range(2):
            e = np.zeros_like(xy)
            e[i, k] = eps
            fd[i, k] = (planner.true_objective(costmap, start, goal, xy + e)
                        - planner.true_objective(costmap, start, goal, xy - e)) / (2 * eps)
    assert np.allclose(grad, fd, rtol=1e-4, atol=1e-6)
