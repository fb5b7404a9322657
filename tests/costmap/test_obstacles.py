"""Obstacle term: height filter, lethal footprint in exact cell units, decay, distances."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import ndimage

from g2nav_safe.config import CostmapSettings, RobotSettings
from g2nav_safe.costmap.bounds import LETHAL_COST
from g2nav_safe.costmap.builder import CostmapBuilder
from g2nav_safe.costmap.obstacles import (
    as_points,
    distance_to_cells,
    drop_nonfinite,
    obstacle_cost,
    occupancy_grid,
)
from g2nav_safe.errors import InputError


def builder(size_m=8.0, res=0.1, footprint=0.35, **kw) -> CostmapBuilder:
    return CostmapBuilder(CostmapSettings(size_m=size_m, resolution_m=res, **kw),
                          RobotSettings(footprint_radius_m=footprint))


def point_at_cell(b: CostmapBuilder, row: int, col: int, z: float = 0.5) -> np.ndarray:
    return np.array([[b.xs[col], b.ys[row], z]])


def test_footprint_radius_of_whole_cells_is_lethal_exactly_to_that_ring():
    # 0.3 m at 0.05 m is 6 cells, although 0.3 / 0.05 == 5.999999999999999 in floating point
    b = builder(size_m=4.0, res=0.05, footprint=0.3)
    r, c = 40, 40
    grid = b.build((0.0, 0.0), point_at_cell(b, r, c))
    assert grid.lethal[r, c + 6] and grid.lethal[r - 6, c] and grid.lethal[r, c - 6]
    assert not grid.lethal[r, c + 7] and not grid.lethal[r + 7, c]
    assert grid.lethal[r + 4, c + 4]        # sqrt(32) = 5.66 cells
    assert not grid.lethal[r + 4, c + 5]    # sqrt(41) = 6.40 cells
    assert grid.layers["obs"][r, c + 6] == LETHAL_COST
    assert grid.layers["obs"][r, c + 7] < LETHAL_COST


def test_lethal_region_is_the_disc_of_cells_within_the_footprint():
    b = builder(footprint=0.35)
    r, c = 30, 50
    grid = b.build((0.0, 0.0), point_at_cell(b, r, c))
    rows, cols = np.indices(b.shape)
    inside = np.hypot(rows - r, cols - c) <= 3.5
    np.testing.assert_array_equal(grid.lethal, inside)


def test_cost_decays_exponentially_beyond_the_footprint_and_vanishes_beyond_inflation():
    s_kw = {"inflation_radius_m": 0.5, "cost_scaling_per_m": 4.0}
    b = builder(footprint=0.3, **s_kw)
    r, c = 40, 20
    obs = b.build((0.0, 0.0), point_at_cell(b, r, c)).layers["obs"]
    for k in range(4, 9):  # 0.4 .. 0.8 m: inside the decay band (0.3, 0.8]
        assert math.isclose(obs[r, c + k], math.exp(-4.0 * (k * 0.1 - 0.3)), rel_tol=1e-9)
    assert obs[r, c + 9] == 0.0
    assert np.all(np.diff(obs[r, c + 3: c + 9]) < 0)


def test_height_filter_drops_floor_and_overhead_points():
    b = builder(min_height_m=0.05, max_height_m=1.8)
    floor = point_at_cell(b, 10, 10, z=0.0)
    overhead = point_at_cell(b, 20, 20, z=2.5)
    body = point_at_cell(b, 60, 60, z=1.0)
    grid = b.build((0.0, 0.0), np.vstack([floor, overhead, body]))
    assert not grid.lethal[10, 10] and grid.layers["obs"][10, 10] == 0.0
    assert not grid.lethal[20, 20] and grid.layers["obs"][20, 20] == 0.0
    assert grid.lethal[60, 60]


def test_height_band_limits_are_inclusive():
    occ = occupancy_grid(np.array([[0.05, 0.05, 0.05], [0.25, 0.05, 1.8]]), 0.05, 1.8,
                         (0.0, 0.0), 0.1, (4, 4))
    assert occ[0, 0] and occ[0, 2]


def test_points_off_the_grid_are_ignored():
    b = builder(size_m=8.0)
    far = np.array([[4.2, 0.0, 0.5], [0.0, -4.05, 0.5], [100.0, 100.0, 0.5]])
    grid = b.build((0.0, 0.0), far)
    assert not grid.lethal.any()
    # documented: off-grid points are ignored, so their inflation does not reach in either
    assert grid.layers["obs"].max() == 0.0


def test_no_points_means_no_obstacle_cost():
    b = builder()
    for pts in (None, np.empty((0, 3))):
        grid = b.build((1.0, 0.0), pts)
        assert not grid.lethal.any() and grid.layers["obs"].max() == 0.0


@pytest.mark.parametrize("bad", [np.zeros((5, 2)), np.zeros(3), np.zeros((2, 3, 1)), [["a", "b", "c"]]])
def test_malformed_points_raise_input_error_naming_the_field(bad):
    with pytest.raises(InputError) as err:
        builder().build((0.0, 0.0), bad)
    assert err.value.field == "points_xyz"


def test_nonfinite_point_rows_are_dropped_and_counted():
    b = builder()
    pts = np.array([[1.0, 0.0, 0.5], [np.nan, 0.0, 0.5], [0.0, np.inf, 0.5], [-1.0, -1.0, 0.5]])
    grid = b.build((0.0, 0.0), pts)
    assert b.last_dropped_points == 2
    assert grid.is_lethal(np.array([[1.0, 0.0], [-1.0, -1.0]])).all()
    assert np.isfinite(grid.cost).all()
    b.build((0.0, 0.0), pts[[0, 3]])
    assert b.last_dropped_points == 0


def test_drop_nonfinite_keeps_finite_rows_in_order():
    pts = np.array([[1.0, 2.0, 3.0], [np.nan, 0.0, 0.0], [4.0, 5.0, 6.0]])
    kept, dropped = drop_nonfinite(as_points(pts))
    assert dropped == 1
    np.testing.assert_array_equal(kept, pts[[0, 2]])


def test_obstacle_cost_formula_at_the_band_edges():
    # r = 3 cells, reach = 8 cells, res 0.1 m, k = 5 / m
    assert obstacle_cost(3.0, 3.0, 8.0, 0.1, 5.0) == LETHAL_COST
    assert math.isclose(obstacle_cost(4.0, 3.0, 8.0, 0.1, 5.0), math.exp(-0.5))
    assert math.isclose(obstacle_cost(8.0, 3.0, 8.0, 0.1, 5.0), math.exp(-2.5))
    assert obstacle_cost(8.01, 3.0, 8.0, 0.1, 5.0) == 0.0
    assert obstacle_cost(np.inf, 3.0, 8.0, 0.1, 5.0) == 0.0


@given(hnp.arrays(bool, st.tuples(st.integers(1, 40), st.integers(1, 40))), st.floats(0.0, 15.0))
def test_truncated_distance_transform_matches_scipy_up_to_its_limit(targets, max_cells):
    d = distance_to_cells(targets, max_cells)
    if not targets.any():
        assert np.isinf(d).all()
        return
    ref = ndimage.distance_transform_edt(~targets)
    exact = ref <= max_cells + 1e-9
    np.testing.assert_array_equal(d[exact], ref[exact])
    finite = np.isfinite(d)
    np.testing.assert_array_equal(d[finite], ref[finite])  # whatever is reported is exact
    assert (ref[~finite] > max_cells).all()


@given(hnp.arrays(np.float64, st.tuples(st.integers(0, 200), st.just(3)),
                  elements=st.floats(-6.0, 6.0)))
def test_obstacle_layer_is_bounded_and_lethal_exactly_at_lethal_cost(pts):
    b = builder(size_m=6.0, res=0.15)
    grid = b.build((0.0, 0.0), pts)
    obs = grid.layers["obs"]
    assert obs.min() >= 0.0 and obs.max() <= LETHAL_COST
    np.testing.assert_array_equal(grid.lethal, obs == LETHAL_COST)
