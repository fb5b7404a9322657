"""Costmap builder: geometry, the reflex injection, fail-closed input, bounds of every term."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from g2nav_safe.config import CostmapSettings, RobotSettings
from g2nav_safe.costmap import (
    TERM_NAMES,
    CostmapBuilder,
    build_costmap,
    combine,
    lethal_floor,
    term_bounds,
    total_bounds,
)
from g2nav_safe.errors import InputError
from g2nav_safe.types import CostInjection, Frame, TrackedObject, TraversableMask


def builder(**kw) -> CostmapBuilder:
    return CostmapBuilder(CostmapSettings(**kw), RobotSettings())


def wall_points(x: float, y0: float, y1: float, z: float = 0.8) -> np.ndarray:
    ys = np.arange(y0, y1, 0.05)
    return np.column_stack([np.full_like(ys, x), ys, np.full_like(ys, z)])


# --- geometry and API -------------------------------------------------------------------

def test_default_grid_is_160_cells_centred_on_the_robot():
    grid = builder().build((3.0, 0.0))
    assert grid.shape == (160, 160)
    assert grid.resolution_m == 0.1
    assert grid.frame is Frame.ROBOT
    xmin, xmax, ymin, ymax = grid.extent
    assert (xmin, xmax, ymin, ymax) == (-8.0, 8.0, -8.0, 8.0)
    np.testing.assert_array_equal(grid.world_to_cell(np.array([0.0, 0.0])), [80, 80])


def test_benchmark_grid_is_200_cells():
    assert builder(size_m=20.0, resolution_m=0.1).build((0.0, 0.0)).shape == (200, 200)


def test_grid_carries_every_unweighted_layer_and_a_lethal_mask():
    grid = builder().build((3.0, 1.0), wall_points(2.0, -1.0, 1.0))
    assert set(grid.layers) == set(TERM_NAMES)
    for name, layer in grid.layers.items():
        assert layer.shape == grid.shape and layer.dtype == np.float64, name
    assert grid.cost.dtype == np.float64
    assert grid.lethal is not None and grid.lethal.dtype == bool and grid.lethal.any()


def test_total_cost_is_the_combination_of_the_layers():
    b = builder()
    obj = [TrackedObject(1, np.array([2.0, 0.0]), np.array([-0.5, 0.0]), score=-1.0),
           TrackedObject(2, np.array([1.0, 2.0]), np.array([0.0, 0.0]), score=4.0)]
    inj = CostInjection(np.array([[1.0, -1.0]]), np.array([5.0]), 0.4)
    grid = b.build((5.0, 0.0), wall_points(2.0, -2.0, 2.0), obj, injection=inj)
    L = grid.layers
    expected = combine(L["goal"], L["obs"], L["obj"], L["trav"], L["reflex"], grid.lethal, b.settings)
    np.testing.assert_array_equal(grid.cost, expected)


def test_x_is_forward_and_y_is_left_on_the_grid():
    b = builder()
    grid = b.build((0.0, 0.0), np.array([[2.0, 0.0, 0.5], [0.0, 3.0, 0.5]]))
    assert grid.is_lethal(np.array([[2.0, 0.0], [0.0, 3.0]])).all()
    row_ahead, col_ahead = grid.world_to_cell(np.array([2.0, 0.0]))
    assert col_ahead > 80 and row_ahead == 80  # ahead = larger column
    row_left, col_left = grid.world_to_cell(np.array([0.0, 3.0]))
    assert row_left > 80 and col_left == 80    # left = larger row


def test_build_costmap_equals_a_builder_call():
    s, r = CostmapSettings(), RobotSettings()
    pts = wall_points(1.5, -1.0, 1.0)
    a = build_costmap(s, r, (4.0, 1.0), pts)
    b = CostmapBuilder(s, r).build((4.0, 1.0), pts)
    np.testing.assert_array_equal(a.cost, b.cost)
    np.testing.assert_array_equal(a.lethal, b.lethal)


def test_social_context_never_changes_the_obstacle_layer():
    b = builder()
    pts = wall_points(2.0, -2.0, 2.0)
    plain = b.build((4.0, 0.0), pts)
    leaders = [TrackedObject(i, np.array([2.0, y]), np.array([-1.0, 0.0]), score=-1.0)
               for i, y in enumerate((-1.0, 0.0, 1.0))]
    social = b.build((4.0, 0.0), pts, leaders)
    np.testing.assert_array_equal(plain.layers["obs"], social.layers["obs"])
    np.testing.assert_array_equal(plain.lethal, social.lethal)


# --- reflex injection -------------------------------------------------------------------

def test_injection_puts_its_cost_on_the_disc_around_each_point():
    b = builder()
    inj = CostInjection(np.array([[1.05, 0.05]]), np.array([6.0]), 0.3)
    reflex = b.build((0.0, 0.0), injection=inj).layers["reflex"]
    X, Y = np.meshgrid(b.xs, b.ys)
    inside = np.hypot(X - 1.05, Y - 0.05) / 0.1 <= 3.0 + 1e-9
    assert inside.sum() == 29  # cells within 3 cells of a cell centre
    np.testing.assert_array_equal(reflex, np.where(inside, 6.0, 0.0))


def test_overlapping_injection_discs_take_the_maximum():
    b = builder()
    inj = CostInjection(np.array([[1.0, 0.0], [1.2, 0.0]]), np.array([2.0, 5.0]), 0.4)
    reflex = b.build((0.0, 0.0), injection=inj).layers["reflex"]
    overlap = b.build((0.0, 0.0), injection=inj).world_to_cell(np.array([1.1, 0.0]))
    assert reflex[overlap[0], overlap[1]] == 5.0
    assert set(np.unique(reflex)) == {0.0, 2.0, 5.0}


def test_injection_costs_are_clipped_to_the_reflex_range():
    b = builder(reflex_cost_max=8.0)
    inj = CostInjection(np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([100.0, -3.0]), 0.2)
    reflex = b.build((0.0, 0.0), injection=inj).layers["reflex"]
    assert reflex.max() == 8.0 and reflex.min() == 0.0


def test_injection_smaller_than_a_cell_still_marks_the_cell_holding_it():
    b = builder()
    inj = CostInjection(np.array([[1.03, -0.47]]), np.array([4.0]), 0.0)
    grid = b.build((0.0, 0.0), injection=inj)
    r, c = grid.world_to_cell(np.array([1.03, -0.47]))
    assert grid.layers["reflex"][r, c] == 4.0
    assert np.count_nonzero(grid.layers["reflex"]) == 1


def test_injection_off_the_grid_is_ignored():
    inj = CostInjection(np.array([[30.0, 0.0]]), np.array([4.0]), 0.5)
    assert not builder().build((0.0, 0.0), injection=inj).layers["reflex"].any()


def test_empty_injection_adds_nothing():
    inj = CostInjection(np.empty((0, 2)), np.empty(0), 0.4)
    assert not builder().build((0.0, 0.0), injection=inj).layers["reflex"].any()


@pytest.mark.parametrize("inj, field", [
    (CostInjection(np.zeros((2, 3)), np.zeros(2), 0.4), "injection.points_xy"),
    (CostInjection(np.zeros((2, 2)), np.zeros(3), 0.4), "injection.costs"),
    (CostInjection(np.array([[np.nan, 0.0]]), np.zeros(1), 0.4), "injection.points_xy"),
    (CostInjection(np.zeros((1, 2)), np.array([np.inf]), 0.4), "injection.costs"),
    (CostInjection(np.zeros((1, 2)), np.ones(1), -0.1), "injection.radius_m"),
    (CostInjection(np.zeros((1, 2)), np.ones(1), float("nan")), "injection.radius_m"),
])
def test_malformed_injection_raises_input_error_naming_the_field(inj, field):
    with pytest.raises(InputError) as err:
        builder().build((0.0, 0.0), injection=inj)
    assert err.value.field == field


# --- fail-closed input ------------------------------------------------------------------

@pytest.mark.parametrize("goal", [(np.nan, 0.0), (0.0, np.inf), (1.0, 2.0, 3.0), (1.0,), "ab", None])
def test_bad_goal_raises_input_error_naming_goal_xy(goal):
    with pytest.raises(InputError) as err:
        builder().build(goal)
    assert err.value.field == "goal_xy"


def test_goal_outside_the_grid_is_accepted():
    grid = builder(goal_metric="euclidean").build((100.0, -40.0))
    assert np.isfinite(grid.cost).all()
    assert grid.layers["goal"].max() == 1.0


def test_failed_build_does_not_touch_the_dropped_point_count():
    b = builder()
    b.build((0.0, 0.0), np.array([[np.nan, 0.0, 0.0]]))
    assert b.last_dropped_points == 1
    with pytest.raises(InputError):
        b.build((np.nan, 0.0), np.zeros((4, 3)))
    assert b.last_dropped_points == 1


def test_wrong_settings_types_are_rejected():
    with pytest.raises(InputError):
        CostmapBuilder(RobotSettings(), RobotSettings())  # type: ignore[arg-type]
    with pytest.raises(InputError):
        CostmapBuilder(CostmapSettings(), CostmapSettings())  # type: ignore[arg-type]


# --- properties: every term within its bounds, the total within total_bounds ----------

settings_st = st.builds(
    CostmapSettings,
    size_m=st.sampled_from([4.0, 6.0]),
    resolution_m=st.sampled_from([0.1, 0.15, 0.25]),
    w_goal=st.floats(0.0, 10.0),
    w_obs=st.floats(0.5, 50.0),
    w_obj=st.floats(0.0, 10.0),
    trav_penalty=st.floats(0.0, 10.0),
    reflex_cost_max=st.floats(0.0, 20.0),
)
coord = st.floats(-5.0, 5.0)
points_st = hnp.arrays(np.float64, st.tuples(st.integers(0, 150), st.just(3)),
                       elements=st.floats(-4.0, 4.0))
objects_st = st.lists(
    st.builds(lambda i, p, v, s: TrackedObject(i, np.array(p), np.array(v), score=s),
              st.integers(0, 99), st.tuples(coord, coord),
              st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0)),
              st.one_of(st.none(), st.floats(-1.0, 5.0))),
    max_size=8)
mask_st = st.one_of(st.none(), st.builds(
    TraversableMask,
    hnp.arrays(bool, st.tuples(st.integers(1, 20), st.integers(1, 20))),
    st.floats(0.1, 1.0), st.tuples(st.floats(-5.0, 1.0), st.floats(-5.0, 1.0))))
injection_st = st.one_of(st.none(), st.integers(0, 4).flatmap(lambda k: st.builds(
    CostInjection,
    hnp.arrays(np.float64, (k, 2), elements=coord),
    hnp.arrays(np.float64, (k,), elements=st.floats(-5.0, 40.0)),
    st.floats(0.0, 1.0))))


@given(settings_st, st.tuples(st.floats(-30, 30), st.floats(-30, 30)), points_st, objects_st,
       mask_st, injection_st)
def test_every_term_and_the_total_stay_within_their_documented_bounds(
        settings, goal, points, objects, mask, injection):
    grid = CostmapBuilder(settings, RobotSettings()).build(goal, points, objects, mask, injection)
    for name, (lo, hi) in term_bounds(settings).items():
        layer = grid.layers[name]
        assert layer.min() >= lo and layer.max() <= hi, name
    lo, hi = total_bounds(settings)
    assert grid.cost.min() >= lo and grid.cost.max() <= hi
    assert np.isfinite(grid.cost).all()


@given(settings_st, st.floats(-1.5, 1.5), objects_st,
       st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-2.0, 2.0)), min_size=1, max_size=6))
def test_obstacle_cells_never_fall_below_the_lethal_floor_even_under_leaders(
        settings, wall_x, others, leader_spots):
    b = CostmapBuilder(settings, RobotSettings())
    pts = wall_points(wall_x, -2.0, 2.0)
    # leaders (score -1) standing on and walking along the wall, so their trails cover it
    leaders = [TrackedObject(100 + i, np.array([wall_x, y]), np.array([vx, 0.0]), score=-1.0)
               for i, (vx, y) in enumerate(leader_spots)]
    grid = b.build((3.0, 0.0), pts, leaders + others)
    assert grid.lethal.any()
    assert grid.cost[grid.lethal].min() >= lethal_floor(settings)


def test_a_leader_on_a_wall_cannot_cancel_it():
    s = CostmapSettings(w_obj=100.0, w_obs=1.0)
    b = CostmapBuilder(s, RobotSettings())
    pts = wall_points(2.0, -1.0, 1.0)
    v = np.array([-1.0, 0.0])
    # trail centre p - leader_trail_s * v sits on the wall at (2, 0)
    leader = TrackedObject(1, np.array([2.0, 0.0]) + s.leader_trail_s * v, v, score=-1.0)
    grid = b.build((4.0, 0.0), pts, [leader])
    r, c = grid.world_to_cell(np.array([2.0, 0.0]))
    assert grid.layers["obj"][r, c] < -0.9  # the attraction is really there
    assert grid.lethal[r, c] and grid.cost[r, c] >= lethal_floor(s)
    assert math.isclose(grid.cost[r, c], s.w_goal * grid.layers["goal"][r, c] + s.w_obs)


finite = st.floats(allow_nan=False, allow_infinity=False)


@given(st.tuples(finite, finite), hnp.arrays(np.float64, st.tuples(st.integers(0, 20), st.just(3)),
                                             elements=finite),
       st.lists(st.builds(lambda p, v, s: TrackedObject(1, np.array(p), np.array(v), score=s),
                          st.tuples(finite, finite), st.tuples(finite, finite),
                          st.one_of(st.none(), finite)), max_size=4),
       st.integers(0, 3).flatmap(lambda k: st.builds(
           CostInjection, hnp.arrays(np.float64, (k, 2), elements=finite),
           hnp.arrays(np.float64, (k,), elements=finite), st.floats(0.0, 1e300))))
def test_extreme_but_finite_inputs_still_give_a_bounded_finite_costmap(goal, points, objects, injection):
    s = CostmapSettings(size_m=4.0, resolution_m=0.2)
    grid = CostmapBuilder(s, RobotSettings()).build(goal, points, objects, injection=injection)
    lo, hi = total_bounds(s)
    assert np.isfinite(grid.cost).all()
    assert grid.cost.min() >= lo and grid.cost.max() <= hi


def test_goal_distance_reads_the_navigation_function_in_metres():
    from g2nav_safe.config import CostmapSettings, RobotSettings
    from g2nav_safe.costmap import CostmapBuilder

    b = CostmapBuilder(CostmapSettings(), RobotSettings())
    grid = b.build(np.array([30.0, 0.0]))
    d = b.goal_distance_m(grid, np.array([[0.0, 0.0], [2.0, 0.0], [-2.0, 0.0]]))
    # geodesic on free ground: the straight distance up to the graph's metric error (< 3 %)
    assert d[0] == pytest.approx(30.0, rel=0.03)
    assert d[1] == pytest.approx(d[0] - 2.0, abs=0.15)
    assert d[2] == pytest.approx(d[0] + 2.0, abs=0.15)


def test_goal_distance_is_infinite_where_the_goal_term_saturates_and_euclidean_without_a_field():
    from g2nav_safe.config import CostmapSettings, RobotSettings
    from g2nav_safe.costmap import CostmapBuilder

    b = CostmapBuilder(CostmapSettings(), RobotSettings())
    # a closed box of points round the robot: nothing inside reaches the goal
    t = np.linspace(0, 2 * np.pi, 400)
    ring = np.column_stack([2.0 * np.cos(t), 2.0 * np.sin(t), np.full_like(t, 0.5)])
    grid = b.build(np.array([30.0, 0.0]), ring)
    assert np.isinf(b.goal_distance_m(grid, np.zeros(2)))
    e = CostmapBuilder(CostmapSettings(goal_metric="euclidean"), RobotSettings())
    g = e.build(np.array([30.0, 40.0]))
    assert e.goal_distance_m(g, np.zeros(2)) == pytest.approx(50.0)
