"""Costmap bounds: the documented term ranges, the combination and the lethal floor."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from g2nav_safe.config import CostmapSettings
from g2nav_safe.costmap.bounds import (
    LETHAL_COST,
    TERM_NAMES,
    combine,
    lethal_floor,
    term_bounds,
    total_bounds,
)

weights = st.builds(
    CostmapSettings,
    w_goal=st.floats(0.0, 100.0),
    w_obs=st.floats(0.01, 1000.0),
    w_obj=st.floats(0.0, 100.0),
    trav_penalty=st.floats(0.0, 1000.0),
    reflex_cost_max=st.floats(0.0, 1000.0),
)


def test_term_bounds_are_the_documented_ranges():
    s = CostmapSettings(trav_penalty=2.5, reflex_cost_max=7.0)
    b = term_bounds(s)
    assert set(b) == set(TERM_NAMES)
    assert b["goal"] == (0.0, 1.0)
    assert b["obs"] == (0.0, LETHAL_COST) == (0.0, 1.0)
    assert b["obj"] == (-1.0, 5.0)
    assert b["trav"] == (0.0, 2.5)
    assert b["reflex"] == (0.0, 7.0)


def test_total_bounds_follow_the_closed_form():
    s = CostmapSettings(w_goal=2.0, w_obs=10.0, w_obj=3.0, trav_penalty=4.0, reflex_cost_max=8.0)
    lo, hi = total_bounds(s)
    assert lo == -3.0
    assert hi == 2.0 + 10.0 + 3.0 * 5.0 + 4.0 + 8.0


def test_lethal_floor_is_obstacle_weight_times_lethal_cost():
    assert lethal_floor(CostmapSettings(w_obs=12.5)) == 12.5 * LETHAL_COST


def test_combine_is_the_weighted_sum_on_free_cells():
    s = CostmapSettings(w_goal=2.0, w_obs=10.0, w_obj=3.0)
    total = combine(0.5, 0.2, -0.5, 1.0, 2.0, False, s)
    assert total == 2.0 * 0.5 + 10.0 * 0.2 + 3.0 * -0.5 + 1.0 + 2.0


def test_combine_drops_negative_social_cost_on_lethal_cells_only():
    s = CostmapSettings()
    obj = np.array([-1.0, -1.0, 2.0, 2.0])
    lethal = np.array([True, False, True, False])
    total = combine(np.zeros(4), np.ones(4), obj, np.zeros(4), np.zeros(4), lethal, s)
    np.testing.assert_array_equal(total, s.w_obs + s.w_obj * np.array([0.0, -1.0, 2.0, 2.0]))


def test_combine_accepts_a_caller_supplied_maximum_for_symbolic_use():
    calls = []

    def recording_max(a, b):
        calls.append((a, b))
        return max(a, b)

    s = CostmapSettings()
    total = combine(0.0, 1.0, -0.7, 0.0, 0.0, 1, s, maximum=recording_max)
    assert calls == [(-0.7, 0.0)]
    assert total == s.w_obs


@given(weights, st.floats(0, 1), st.floats(0, 1), st.floats(-1, 5), st.floats(0, 1), st.floats(0, 1),
       st.booleans())
def test_combined_cost_stays_within_total_bounds(s, goal, obs, obj, trav_frac, reflex_frac, lethal):
    trav = trav_frac * s.trav_penalty
    reflex = reflex_frac * s.reflex_cost_max
    if lethal:
        obs = LETHAL_COST
    lo, hi = total_bounds(s)
    total = combine(goal, obs, obj, trav, reflex, lethal, s, maximum=max)
    assert lo <= total <= hi
    if lethal:
        assert total >= lethal_floor(s)
