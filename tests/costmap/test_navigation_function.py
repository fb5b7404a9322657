"""Geodesic goal term (a navigation function): around walls, Euclidean in free space, bounded."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from g2nav_safe.config import CostmapSettings, RobotSettings, StackSettings, from_mapping
from g2nav_safe.costmap.builder import CostmapBuilder
from g2nav_safe.costmap.goal import (
    NavigationFunction,
    auto_coarse_factor,
    geodesic_norm_m,
    goal_layer,
    goal_norm_m,
)
from g2nav_safe.errors import ConfigError
from g2nav_safe.types import CostmapGrid, Pose2D
from tests.world_scenes import SCENES

STACK = StackSettings()
ORIGIN = Pose2D(0.0, 0.0, 0.0)


def builder(**kw) -> CostmapBuilder:
    return CostmapBuilder(CostmapSettings(**kw), RobotSettings())


def wall_points(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    n = math.ceil(math.hypot(x1 - x0, y1 - y0) / 0.05) + 1
    s = np.linspace(0.0, 1.0, n)
    return np.column_stack([x0 + s * (x1 - x0), y0 + s * (y1 - y0), np.full(n, 0.8)])


def box_points(cx: float, cy: float, half: float) -> np.ndarray:
    c = [(cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half), (cx - half, cy + half)]
    return np.vstack([wall_points(*c[k], *c[(k + 1) % 4]) for k in range(4)])


def scene_grid(name: str, pose: Pose2D = ORIGIN):
    scene = SCENES[name]
    pts, objects = scene.observe(pose)
    goal = scene.goal_in_robot_frame(pose)
    return build_at(goal, pts, objects), goal


def build_at(goal, pts=None, objects=()):
    return CostmapBuilder(STACK.costmap, STACK.robot).build(goal, pts, objects)


def goal_surface(grid) -> CostmapGrid:
    """The goal layer alone as a grid, for its bilinear value and gradient."""
    return CostmapGrid(grid.layers["goal"], grid.resolution_m, grid.origin_xy, lethal=grid.lethal)


def shifted_euclidean(b: CostmapBuilder, goal) -> np.ndarray:
    """``(|x - g| - d_off) / d_norm``: what the geodesic term is in free space."""
    X, Y = np.meshgrid(b.xs, b.ys)
    offset = max(0.0, math.hypot(*goal) - b.goal_norm_m / 2.0)
    return (np.hypot(X - goal[0], Y - goal[1]) - offset) / b.goal_norm_m


def descend(surface: CostmapGrid, start, goal, step_m: float = 0.05, max_steps: int = 400) -> np.ndarray:
    """A plain gradient walk on the goal layer: fixed steps along -grad C_goal."""
    p = np.asarray(start, dtype=float)
    path = [p.copy()]
    for _ in range(max_steps):
        _, grad = surface.value_and_gradient(p)
        norm = float(np.hypot(*grad))
        if norm < 1e-12 or math.hypot(*(p - goal)) < 0.3:
            break
        p = p - step_m * grad / norm
        path.append(p.copy())
    return np.array(path)


# --- around obstacles ---------------------------------------------------------------

def test_the_geodesic_goes_around_the_wall_ahead():
    grid, goal = scene_grid("wall-ahead")
    b = CostmapBuilder(STACK.costmap, STACK.robot)
    geo = goal_surface(grid).value(np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 2.6], [3.5, 0.0]]))
    euc = CostmapGrid(shifted_euclidean(b, goal), grid.resolution_m, grid.origin_xy).value(
        np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 2.6], [3.5, 0.0]]))
    d_norm = b.goal_norm_m
    # in the wall's shadow the path round the end is far longer than the straight 6 m: 7.2 m
    # grazing the lethal disc at the wall's end, 7.6 m with a coarse cell of clearance
    assert (geo[0] - euc[0]) * d_norm > 0.9
    assert 7.1 < geo[0] * d_norm < 7.8
    assert (geo[1] - euc[1]) * d_norm > 1.5
    # so a point beside the wall is nearer than one right in front of it, though farther
    # in a straight line
    assert euc[2] > euc[1] and geo[2] < geo[1]
    # past the wall the way is clear: Euclidean within a coarse cell
    assert abs(geo[3] - euc[3]) * d_norm <= 0.4


@pytest.mark.parametrize("y0", [-0.5, 0.3, 1.0, -2.0])
def test_a_gradient_walk_on_the_goal_term_goes_round_the_wall_without_touching_it(y0):
    # The robot starts off the scene's axis of symmetry: on it, any navigation function has
    # a saddle in front of the wall (the two ways round are equally long) and a pure
    # gradient walk stops there; a real robot is never exactly on that line.
    pose = Pose2D(0.0, y0, 0.0)
    grid, goal = scene_grid("wall-ahead", pose)
    path = descend(goal_surface(grid), (0.0, 0.0), goal)
    assert not grid.is_lethal(path).any()
    assert path[:, 0].max() > 3.0  # robot frame x = odom x (theta = 0): past the wall at 2.5
    assert math.hypot(*(path[-1] - goal)) < 0.5


def test_a_gradient_walk_goes_through_the_gap():
    grid, goal = scene_grid("gap")
    path = descend(goal_surface(grid), (0.0, 0.0), goal)
    assert not grid.is_lethal(path).any()
    assert math.hypot(*(path[-1] - goal)) < 0.5


def test_lethal_cells_and_an_enclosed_region_get_the_maximum_cost():
    b = builder()
    grid = b.build((6.0, 0.0), box_points(-4.0, 4.0, 1.0))
    goal = grid.layers["goal"]
    assert goal[grid.lethal].min() == 1.0
    X, Y = np.meshgrid(b.xs, b.ys)
    inside = (np.abs(X + 4.0) < 0.9) & (np.abs(Y - 4.0) < 0.9)
    assert (inside & ~grid.lethal).any()  # the room has free floor...
    assert goal[inside].min() == 1.0  # ...that no path reaches
    outside = ~grid.lethal & ~((np.abs(X + 4.0) < 1.5) & (np.abs(Y - 4.0) < 1.5))
    assert goal[outside].max() < 1.0


def test_a_goal_in_a_closed_room_is_unreachable_from_outside():
    b = builder()
    grid = b.build((4.0, 4.0), box_points(4.0, 4.0, 1.0))
    goal = goal_surface(grid)
    assert goal.value(np.array([0.0, 0.0])) == 1.0
    assert goal.value(np.array([4.0, 4.0])) < 0.05


def test_a_wall_across_the_whole_map_is_passed_outside_the_map():
    # the map ends at +-8 m; beyond it is unknown space, taken as free
    b = builder()
    grid = b.build((6.0, 0.0), wall_points(3.0, -9.0, 3.0, 9.0))
    c = goal_surface(grid).value(np.array([0.0, 0.0]))
    assert c < 1.0
    # round the end of the wall: at least 2 * hypot(3, 8) instead of 6 m
    assert c * b.goal_norm_m > 2 * math.hypot(3.0, 8.0) - 0.1


def test_a_goal_inside_an_obstacle_still_draws_the_robot_to_it():
    pts, _ = SCENES["wall-ahead"].observe(ORIGIN)
    grid = build_at(np.array([2.5, 0.0]), pts)
    assert grid.is_lethal(np.array([2.5, 0.0]))
    v = goal_surface(grid).value(np.array([[0.0, 0.0], [1.0, 0.0], [1.8, 0.0]]))
    assert v[0] < 1.0 and v[0] > v[1] > v[2]


# --- free space ---------------------------------------------------------------------

@pytest.mark.parametrize("goal", [(6.0, 0.0), (3.0, -2.0), (-5.0, 5.0), (0.05, 0.05), (7.9, -7.9),
                                  (30.0, 10.0), (100.0, -40.0), (-60.0, 1.0), (1e6, 3e5)])
def test_in_free_space_it_is_the_euclidean_distance(goal):
    b = builder()
    layer = b.build(goal).layers["goal"]
    expected = shifted_euclidean(b, goal)
    X, Y = np.meshgrid(b.xs, b.ys)
    dist = np.hypot(X - goal[0], Y - goal[1])
    err = (layer - expected) * b.goal_norm_m  # [m]
    coarse = 0.4
    assert err.min() >= -1e-9  # never below the straight line
    # near the robot (the planning horizon) within a coarse cell
    assert err[np.hypot(X, Y) <= 4.0].max() <= coarse
    # everywhere: a coarse cell plus the 16-connected graph's 2.7 % metric error
    assert np.all(err <= coarse + 0.0275 * dist)
    assert layer.max() < 1.0  # no saturation on a free map: a slope everywhere


@given(st.floats(0.0, 2 * math.pi), st.floats(0.0, 6.0))
def test_in_free_space_it_falls_along_any_straight_line_to_the_goal(angle, log_dist):
    b = builder()
    goal = 10.0 ** log_dist * np.array([math.cos(angle), math.sin(angle)])
    surface = goal_surface(b.build(goal))
    u = goal / np.linalg.norm(goal)
    # from the robot towards the goal until the edge of the map or one coarse cell short
    # of the goal (the interpolated bowl's bottom lies within a cell of it)
    s = np.arange(0.0, min(float(np.linalg.norm(goal)) - 0.4, 7.9), 0.01)
    vals = surface.value(s[:, None] * u)
    assert np.all(np.diff(vals) <= 1e-12)


def test_a_far_goal_still_slopes_the_whole_map_at_a_constant_rate():
    b = builder()
    for dist in (20.0, 100.0, 1e5, 1e12, 1e300):
        layer = b.build((dist, 0.0)).layers["goal"]
        row = layer[80]
        assert np.all(np.diff(row) < 0.0)  # falls towards the goal
        slope = -np.diff(row) / b.resolution_m
        # 1 / d_norm per metre, whatever the goal distance
        np.testing.assert_allclose(slope, 1.0 / b.goal_norm_m, rtol=0.03)
        assert 0.0 < layer.min() and layer.max() < 1.0


# --- bounds and robustness ----------------------------------------------------------

@given(shape=st.tuples(st.integers(3, 45), st.integers(3, 45)), factor=st.integers(1, 5),
       resolution=st.sampled_from([0.05, 0.1, 0.25]),
       lethal=st.data(), goal=st.tuples(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)))
def test_the_cost_is_within_zero_and_one_on_any_obstacle_field(shape, factor, resolution, lethal, goal):
    mask = lethal.draw(hnp.arrays(bool, shape, elements=st.booleans()))
    origin = (-shape[1] * resolution / 2.0, -shape[0] * resolution / 2.0)
    nav = NavigationFunction(shape, origin, resolution, factor)
    cost = nav.cost(mask, np.array(goal))
    assert cost.shape == shape and cost.dtype == np.float64
    assert np.isfinite(cost).all()
    assert cost.min() >= 0.0 and cost.max() <= 1.0
    assert np.all(cost[mask] == 1.0)
    dist = nav.distance_m(mask, np.array(goal))
    assert np.all(cost[np.isinf(dist)] == 1.0)  # unreachable: the maximum
    assert not np.isnan(dist).any()


@given(st.tuples(st.floats(-30, 30), st.floats(-30, 30)),
       hnp.arrays(np.float64, st.tuples(st.integers(0, 200), st.just(3)), elements=st.floats(-4.0, 4.0)))
def test_builder_goal_layer_is_bounded_on_random_point_clouds(goal, points):
    b = builder(size_m=8.0, resolution_m=0.1)
    grid = b.build(goal, points)
    layer = grid.layers["goal"]
    assert layer.min() >= 0.0 and layer.max() <= 1.0
    assert np.all(layer[grid.lethal] == 1.0)


def test_rebuilding_reuses_nothing_from_the_previous_cycle():
    b = builder()
    walls = np.vstack([wall_points(2.5, -1.5, 2.5, 1.5), box_points(-4.0, 4.0, 1.0)])
    first = b.build((6.0, 0.0), walls).layers["goal"]
    b.build((-50.0, 20.0))  # a free map, far goal
    b.build((1.0, 1.0), wall_points(-3.0, -6.0, 5.0, 2.0))
    again = b.build((6.0, 0.0), walls).layers["goal"]
    fresh = builder().build((6.0, 0.0), walls).layers["goal"]
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, fresh)


@pytest.mark.parametrize("factor", [1, 3, 4, 5])
def test_any_coarse_factor_and_a_grid_not_divisible_by_it(factor):
    shape = (57, 61)  # neither side a multiple of 3, 4 or 5
    res = 0.1
    nav = NavigationFunction(shape, (-3.05, -2.85), res, factor)
    goal = np.array([2.0, 1.0])
    xs = -3.05 + (np.arange(61) + 0.5) * res
    ys = -2.85 + (np.arange(57) + 0.5) * res
    X, Y = np.meshgrid(xs, ys)
    dist = np.hypot(X - goal[0], Y - goal[1])
    err = nav.distance_m(None, goal) - dist
    assert err.min() >= -1e-9 and np.all(err <= nav.coarse_m + 0.0275 * dist)
    wall = (np.abs(X - 0.5) < 0.35) & (np.abs(Y) < 1.5)
    cost = nav.cost(wall, goal)
    assert cost.shape == shape and cost.min() >= 0.0 and cost.max() <= 1.0
    # behind the wall from the goal: the path goes round
    assert nav.distance_m(wall, goal)[28, 10] > np.hypot(xs[10] - 2.0, ys[28] - 1.0) + 0.2


# --- settings and the builder -------------------------------------------------------

def test_geodesic_is_the_default_and_its_norm_is_the_grid_diagonal():
    s = CostmapSettings()
    assert s.goal_metric == "geodesic" and s.goal_coarse_factor == 0
    b = builder(size_m=16.0, resolution_m=0.1)
    assert math.isclose(b.goal_norm_m, geodesic_norm_m(16.0)) and math.isclose(b.goal_norm_m, 16 * math.sqrt(2))
    assert b._nav is not None and b._nav.factor == 4 and math.isclose(b._nav.coarse_m, 0.4)


def test_the_euclidean_metric_is_the_old_formula():
    b = builder(goal_metric="euclidean")
    assert math.isclose(b.goal_norm_m, goal_norm_m(16.0))
    pts = wall_points(2.5, -1.5, 2.5, 1.5)
    layer = b.build((6.0, 0.0), pts).layers["goal"]
    np.testing.assert_array_equal(layer, goal_layer(b.xs, b.ys, np.array([6.0, 0.0]), goal_norm_m(16.0)))


def test_the_coarse_factor_follows_resolution_and_footprint():
    assert auto_coarse_factor(0.1, 0.35) == 4
    assert auto_coarse_factor(0.05, 0.35) == 8
    assert auto_coarse_factor(0.1, 0.15) == 2  # a thin lethal band: smaller coarse cells
    assert auto_coarse_factor(1.0, 0.35) == 1
    assert CostmapBuilder(CostmapSettings(goal_coarse_factor=2), RobotSettings())._nav.factor == 2


@pytest.mark.parametrize("key, value", [("goal_metric", "astar"), ("goal_coarse_factor", -1),
                                        ("goal_coarse_factor", 65), ("goal_coarse_factor", 2.5)])
def test_bad_goal_settings_are_rejected_naming_the_field(key, value):
    with pytest.raises(ConfigError) as exc:
        from_mapping(StackSettings, {"costmap": {key: value}})
    assert exc.value.field == f"costmap.{key}"


def test_navigation_function_rejects_a_mask_of_the_wrong_shape():
    nav = NavigationFunction((20, 20), (-1.0, -1.0), 0.1, 4)
    with pytest.raises(ValueError):
        nav.cost(np.ones((10, 10), dtype=bool), np.array([0.5, 0.5]))
