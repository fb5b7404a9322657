"""Traversability term: free inside the mask, a ramp outside, resampling and unknown ground."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from g2nav_safe.config import CostmapSettings, RobotSettings
from g2nav_safe.costmap.builder import CostmapBuilder
from g2nav_safe.costmap.traversable import TraversableLayer, resample_mask, trav_cost
from g2nav_safe.errors import InputError
from g2nav_safe.types import TraversableMask

# margin 0: these tests pin the ramp itself; the margin has its own tests below
SETTINGS = CostmapSettings(size_m=8.0, resolution_m=0.1, trav_penalty=3.0, trav_ramp_m=0.5, trav_margin_m=0.0)


def builder(settings: CostmapSettings = SETTINGS) -> CostmapBuilder:
    return CostmapBuilder(settings, RobotSettings())


def same_geometry_mask(b: CostmapBuilder, mask: np.ndarray) -> TraversableMask:
    return TraversableMask(mask, b.resolution_m, b.origin_xy)


def corridor(b: CostmapBuilder, half_width_cells: int = 5) -> np.ndarray:
    m = np.zeros(b.shape, dtype=bool)
    mid = b.shape[0] // 2
    m[mid - half_width_cells: mid + half_width_cells, :] = True
    return m


def test_trav_cost_formula_ramps_then_saturates():
    assert trav_cost(0.0, 3.0, 0.5) == 0.0
    assert math.isclose(trav_cost(0.25, 3.0, 0.5), 1.5)
    assert trav_cost(0.5, 3.0, 0.5) == 3.0
    assert trav_cost(7.0, 3.0, 0.5) == 3.0
    assert trav_cost(np.inf, 3.0, 0.5) == 3.0


def test_traversable_cells_cost_nothing_and_outside_ramps_to_the_penalty():
    b = builder()
    m = corridor(b)
    trav = b.build((1.0, 0.0), traversable=same_geometry_mask(b, m)).layers["trav"]
    assert (trav[m] == 0.0).all()
    mid = b.shape[0] // 2
    top = mid + 5  # first row outside the corridor
    for k in range(5):  # 0.1 .. 0.5 m outside
        assert math.isclose(trav[top + k, 10], 3.0 * min(1.0, (k + 1) * 0.1 / 0.5), rel_tol=1e-12)
    assert trav[top + 8, 10] == 3.0
    assert trav.max() == 3.0


def test_no_mask_means_no_traversability_cost():
    assert not builder().build((1.0, 0.0)).layers["trav"].any()


def test_mask_with_no_traversable_cell_costs_the_full_penalty_everywhere():
    b = builder()
    trav = b.build((1.0, 0.0), traversable=same_geometry_mask(b, np.zeros(b.shape, bool))).layers["trav"]
    assert (trav == 3.0).all()


def test_cells_outside_the_mask_extent_count_as_traversable():
    b = builder()
    # a 2 m x 2 m all-blocked mask ahead of the robot: only its footprint is penalised
    mask = TraversableMask(np.zeros((10, 10), bool), 0.2, (1.0, -1.0))
    trav = b.build((1.0, 0.0), traversable=mask).layers["trav"]
    X, Y = np.meshgrid(b.xs, b.ys)
    inside = (X >= 1.0) & (X < 3.0) & (Y >= -1.0) & (Y < 1.0)
    assert (trav[~inside] == 0.0).all()
    assert trav[inside].min() > 0.0
    # its centre is more than the ramp from any unknown (free) cell
    assert trav[np.argmin(np.abs(b.ys)), np.argmin(np.abs(b.xs - 2.0))] == 3.0


def test_coarser_mask_is_resampled_by_nearest_cell():
    b = builder()
    coarse = np.zeros((8, 8), bool)
    coarse[:, 4:] = True  # x >= 0 traversable at 1 m cells
    resampled = resample_mask(TraversableMask(coarse, 1.0, (-4.0, -4.0)), b.xs, b.ys)
    np.testing.assert_array_equal(resampled, np.broadcast_to(b.xs >= 0.0, b.shape))


def test_integer_masks_are_accepted_as_nonzero_traversable():
    b = builder()
    m = corridor(b)
    a = b.build((0.0, 0.0), traversable=same_geometry_mask(b, m)).layers["trav"]
    c = b.build((0.0, 0.0), traversable=same_geometry_mask(b, m.astype(np.uint8))).layers["trav"]
    np.testing.assert_array_equal(a, c)


@pytest.mark.parametrize("mask, field", [
    (TraversableMask(np.zeros((4,), bool), 0.1, (0.0, 0.0)), "traversable.mask"),
    (TraversableMask(np.zeros((4, 4)), 0.1, (0.0, 0.0)), "traversable.mask"),
    (TraversableMask(np.zeros((4, 4), bool), 0.0, (0.0, 0.0)), "traversable.resolution_m"),
    (TraversableMask(np.zeros((4, 4), bool), 0.1, (np.nan, 0.0)), "traversable.origin_xy"),
])
def test_malformed_mask_raises_input_error_naming_the_field(mask, field):
    with pytest.raises(InputError) as err:
        builder().build((0.0, 0.0), traversable=mask)
    assert err.value.field == field


def test_editing_a_returned_layer_does_not_change_the_next_one():
    b = builder()
    mask = same_geometry_mask(b, corridor(b))
    first = b.build((0.0, 0.0), traversable=mask).layers["trav"]
    expected = first.copy()
    first[:] = -99.0
    np.testing.assert_array_equal(b.build((0.0, 0.0), traversable=mask).layers["trav"], expected)


def test_a_changed_mask_is_not_served_from_the_cache():
    b = builder()
    m = corridor(b)
    b.build((0.0, 0.0), traversable=same_geometry_mask(b, m))
    m2 = m.copy()
    m2[:, :10] = True
    trav = b.build((0.0, 0.0), traversable=same_geometry_mask(b, m2)).layers["trav"]
    assert (trav[:, :10] == 0.0).all()
    m[:, -10:] = True  # edited in place: same object, new content
    trav = b.build((0.0, 0.0), traversable=same_geometry_mask(b, m)).layers["trav"]
    assert (trav[:, -10:] == 0.0).all() and trav[:, 20].max() == 3.0


@given(hnp.arrays(bool, st.tuples(st.integers(1, 30), st.integers(1, 30))),
       st.floats(0.05, 1.0), st.floats(-6.0, 2.0), st.floats(-6.0, 2.0),
       st.floats(0.0, 50.0), st.floats(0.01, 3.0))
def test_trav_layer_is_within_bounds_and_zero_on_traversable_cells(mask, res, ox, oy, penalty, ramp):
    s = CostmapSettings(size_m=6.0, resolution_m=0.2, trav_penalty=penalty, trav_ramp_m=ramp)
    b = builder(s)
    tm = TraversableMask(mask, res, (ox, oy))
    trav = TraversableLayer(b.xs, b.ys, b.resolution_m, penalty, ramp)(tm)
    assert trav.min() >= 0.0 and trav.max() <= penalty
    resampled = resample_mask(tm, b.xs, b.ys)
    assert (trav[resampled] == 0.0).all()
    if penalty > 0:
        assert (trav[~resampled] > 0.0).all()


# ---------------------------------------------------------------- margin (footprint on the ground)


def test_margin_moves_the_ramp_inside_the_region_by_the_margin():
    from dataclasses import replace

    b = builder(replace(SETTINGS, trav_margin_m=0.3))
    m = corridor(b, half_width_cells=10)  # 2 m wide: rows mid-10 .. mid+9
    trav = b.build((1.0, 0.0), traversable=same_geometry_mask(b, m)).layers["trav"]
    mid = b.shape[0] // 2
    # the corridor edge is at row mid+9.5; cells whose centre is >= 0.3 m inside it cost 0
    assert trav[mid, 10] == 0.0 and trav[mid + 6, 10] == 0.0
    # the last three rows inside are within 0.3 m of the edge and now pay, rising outward
    assert 0.0 < trav[mid + 7, 10] < trav[mid + 8, 10] < trav[mid + 9, 10] < 3.0
    assert trav[mid + 9 + 6, 10] == 3.0


def test_margin_wider_than_half_the_path_falls_back_to_the_plain_mask():
    from dataclasses import replace

    b = builder(replace(SETTINGS, trav_margin_m=1.0))
    m = corridor(b, half_width_cells=3)  # 0.7 m wide: erosion by 1 m would remove it all
    trav = b.build((1.0, 0.0), traversable=same_geometry_mask(b, m)).layers["trav"]
    assert (trav[m] == 0.0).all()
    assert trav.max() == 3.0


def test_erode_keeps_cells_at_least_the_margin_from_the_edge():
    from g2nav_safe.costmap.traversable import erode

    m = np.zeros((1, 21), bool)
    m[0, 5:16] = True  # cells 5..15 traversable, edges at 4.5 and 15.5 cells
    e = erode(m, 0.1, 0.2)  # keep centres >= 2 cells from an edge: 6.5 .. 13.5
    assert np.flatnonzero(e[0]).tolist() == list(range(7, 14))
