"""Euclidean goal term: zero at the goal, monotone in distance, normalised by the half-diagonal.

The geodesic (default) goal term is tested in ``test_navigation_function.py``.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from g2nav_safe.config import CostmapSettings, RobotSettings
from g2nav_safe.costmap.builder import CostmapBuilder
from g2nav_safe.costmap.goal import goal_cost, goal_layer, goal_norm_m

coord = st.floats(-50.0, 50.0)


def test_goal_norm_is_the_half_diagonal_of_the_grid():
    assert math.isclose(goal_norm_m(16.0), 8.0 * math.sqrt(2.0))
    b = CostmapBuilder(CostmapSettings(size_m=16.0, resolution_m=0.1, goal_metric="euclidean"),
                       RobotSettings())
    assert math.isclose(b.goal_norm_m, math.hypot(8.0, 8.0))


def test_goal_cost_is_zero_at_the_goal_and_saturates_at_one():
    assert goal_cost(0.0, 10.0) == 0.0
    assert goal_cost(5.0, 10.0) == 0.5
    assert goal_cost(10.0, 10.0) == 1.0
    assert goal_cost(1e6, 10.0) == 1.0


@given(st.floats(0.0, 1e3), st.floats(0.0, 1e3), st.floats(0.1, 100.0))
def test_goal_cost_is_monotone_in_distance(d1, d2, norm):
    near, far = min(d1, d2), max(d1, d2)
    assert goal_cost(near, norm) <= goal_cost(far, norm)


@given(coord, coord)
def test_goal_layer_is_bounded_and_matches_the_formula(gx, gy):
    xs = -4.0 + (np.arange(40) + 0.5) * 0.2
    layer = goal_layer(xs, xs, np.array([gx, gy]), goal_norm_m(8.0))
    assert layer.shape == (40, 40)
    assert layer.min() >= 0.0 and layer.max() <= 1.0
    X, Y = np.meshgrid(xs, xs)
    expected = np.minimum(1.0, np.hypot(X - gx, Y - gy) / goal_norm_m(8.0))
    np.testing.assert_allclose(layer, expected, rtol=1e-12, atol=1e-12)


def test_goal_layer_decreases_towards_a_goal_ahead():
    xs = -4.0 + (np.arange(40) + 0.5) * 0.2
    layer = goal_layer(xs, xs, np.array([3.1, 0.0]), goal_norm_m(8.0))  # a cell centre
    row = layer[20]  # the row just left of the x axis
    goal_col = int(np.argmin(row))
    assert math.isclose(xs[goal_col], 3.1)
    before, after = row[: goal_col + 1], row[goal_col:]
    # descending up to the goal (strictly where not saturated at 1), rising past it
    assert np.all(np.diff(before) <= 0) and np.all(np.diff(before)[before[1:] < 1.0] < 0)
    assert np.all(np.diff(after) > 0)


def test_goal_far_outside_the_grid_still_gives_a_slope_towards_it():
    xs = -4.0 + (np.arange(40) + 0.5) * 0.2
    layer = goal_layer(xs, xs, np.array([9.0, 0.0]), goal_norm_m(8.0))
    assert layer[20, -1] < layer[20, 0]
