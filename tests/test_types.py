"""Core types: the costmap grid's interpolation and gradient, trajectories."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from g2nav_safe.errors import InputError
from g2nav_safe.types import CostmapGrid, Trajectory


def random_grid(seed: int, n: int = 40, res: float = 0.1) -> CostmapGrid:
    rng = np.random.default_rng(seed)
    return CostmapGrid(rng.random((n, n)) * 5.0, res, (-n * res / 2, -n * res / 2))


def test_value_at_cell_centre_is_the_cell_value():
    g = random_grid(0)
    xs, ys = g.cell_centres()
    np.testing.assert_allclose(g.value(np.stack([xs[5, 7], ys[5, 7]])), g.cost[5, 7])


@given(st.integers(0, 1000), st.floats(-1.7, 1.7), st.floats(-1.7, 1.7))
def test_gradient_matches_finite_differences_of_the_interpolant(seed, x, y):
    g = random_grid(seed)
    # stay away from cell-centre lines, where the bilinear interpolant has kinks
    u = (x - g.origin_xy[0]) / g.resolution_m - 0.5
    w = (y - g.origin_xy[1]) / g.resolution_m - 0.5
    h = 1e-6
    if min(abs(u - round(u)), abs(w - round(w))) * g.resolution_m < 10 * h:
        return
    p = np.array([x, y])
    _, grad = g.value_and_gradient(p)
    fd = np.array([(g.value(p + [h, 0]) - g.value(p - [h, 0])) / (2 * h),
                   (g.value(p + [0, h]) - g.value(p - [0, h])) / (2 * h)])
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-5)


def test_value_off_grid_is_clamped_with_zero_gradient_across_the_border():
    g = random_grid(3)
    v, grad = g.value_and_gradient(np.array([100.0, 0.0]))
    assert np.isfinite(v) and grad[0] == 0.0


def test_is_lethal_off_grid_is_false_and_on_marked_cell_true():
    g = random_grid(1)
    lethal = np.zeros(g.shape, dtype=bool)
    lethal[10, 12] = True
    g = CostmapGrid(g.cost, g.resolution_m, g.origin_xy, lethal=lethal)
    xs, ys = g.cell_centres()
    pts = np.array([[xs[10, 12], ys[10, 12]], [50.0, 50.0], [xs[10, 13], ys[10, 13]]])
    assert g.is_lethal(pts).tolist() == [True, False, False]


def test_trajectory_rejects_mismatched_shapes_naming_the_field():
    with pytest.raises(InputError, match="times_s"):
        Trajectory(np.zeros((3, 3)), np.zeros(2), np.zeros(3))


def test_trajectory_from_xy_headings_follow_segments():
    t = Trajectory.from_xy(np.array([[0, 0], [1, 0], [1, 1]], float), 0.5)
    np.testing.assert_allclose(t.poses[:, 2], [0.0, np.pi / 2, np.pi / 2])
    np.testing.assert_allclose(t.speeds_mps, [2.0, 2.0, 0.0])
    assert t.length_m() == pytest.approx(2.0)
