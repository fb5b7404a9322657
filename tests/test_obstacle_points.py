"""The cycle's shared obstacle points: what they hold, and that every user gets the same result
whether it is handed them or derives them itself (reflex guard, CBF stage, costmap)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.costmap import CostmapBuilder
from g2nav_safe.costmap.obstacles import occupancy_grid
from g2nav_safe.errors import InputError
from g2nav_safe.obstacle_points import ObstaclePoints
from g2nav_safe.types import TrackedObject, Twist2D
from guards.base import Action, GuardInput, Reason
from guards.registry import make_guard

S = from_mapping(StackSettings, {"reflex_zone": {"self_filter_radius_m": 0.2}, "guards": {"stages": ["input"]}})


def cloud(n: int, seed: int = 0, with_bad: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = np.column_stack([rng.uniform(-4, 4, n), rng.uniform(-4, 4, n), rng.uniform(-0.3, 2.6, n)])
    pts[:20, :2] = rng.uniform(-0.15, 0.15, (20, 2))  # the robot's own body
    if with_bad:
        pts[25, 0] = np.nan
        pts[30, 2] = np.inf
    return pts


def crowd(seed: int = 0) -> tuple[TrackedObject, ...]:
    rng = np.random.default_rng(seed)
    return tuple(TrackedObject(i, rng.uniform(-3, 3, 2), rng.normal(0, 0.5, 2), 0.3) for i in range(8))


def build(pts, mask=None, s=S):
    return ObstaclePoints.from_settings(pts, mask, s.costmap, s.reflex_zone)


# ------------------------------------------------------------------ what it holds


def test_it_holds_the_band_points_outside_the_self_filter_with_their_rows():
    pts = cloud(2000, with_bad=True)
    mask = np.zeros(2000, dtype=bool)
    mask[::7] = True
    op = build(pts, mask)
    c, r = S.costmap, S.reflex_zone.self_filter_radius_m
    finite = np.isfinite(pts).all(axis=1)
    band = finite & (pts[:, 2] >= c.min_height_m) & (pts[:, 2] <= c.max_height_m)
    with np.errstate(invalid="ignore"):
        body = band & (pts[:, 0] ** 2 + pts[:, 1] ** 2 <= r * r)
    expect = np.flatnonzero(band & ~body)
    assert op.rows.tolist() == expect.tolist()
    assert op.xy.dtype == np.float64 and op.xy.flags.c_contiguous and op.xy.shape == (expect.size, 2)
    assert np.array_equal(op.xy, pts[expect, :2])
    assert np.array_equal(op.body_xy, pts[np.flatnonzero(body), :2])
    assert np.array_equal(op.r2, op.xy[:, 0] ** 2 + op.xy[:, 1] ** 2)
    assert np.array_equal(op.registered, mask[expect])
    assert (op.n_points, op.n_nonfinite, op.n_self) == (2000, 2, int(body.sum()))
    assert op.n_outside_band == int((finite & ~band).sum())
    assert not op.xy.flags.writeable and pts.flags.writeable  # its own arrays are read-only, never the cloud


def test_a_two_column_cloud_has_no_band_and_is_used_as_it_is():
    xy = np.ascontiguousarray(cloud(500)[:, :2])
    op = ObstaclePoints.build(xy, min_height_m=0.05, max_height_m=2.0)
    assert op.xy is xy and op.n_outside_band == 0 and len(op) == 500
    assert xy.flags.writeable


def test_registered_at_combines_the_mask_and_the_objects_reach():
    pts = np.array([[1.0, 0.0, 0.5], [2.0, 0.0, 0.5], [3.0, 0.0, 0.5]])
    op = ObstaclePoints.build(pts, np.array([True, False, False]), min_height_m=0.0, max_height_m=1.0)
    table = np.array([[2.1, 0.0, 0.0, 0.0, 0.1, 0.0]])
    # the flag of the point 1.0 m from the object's disc counts only with a mask margin of 1.0 m
    assert op.registered_at(np.arange(3), table, 0.05, mask_margin_m=1.0).tolist() == [True, True, False]
    assert op.registered_at(np.arange(3), table, 0.0, mask_margin_m=1.0).tolist() == [True, False, False]
    assert op.registered_at(np.arange(3), table, 0.05, mask_margin_m=0.5).tolist() == [False, True, False]
    assert op.registered_at(np.arange(3), table[:0], 0.05, mask_margin_m=1.0).tolist() == [False] * 3


def test_cells_are_computed_once_per_grid_and_match_the_costmap_formula():
    pts = cloud(3000)
    op = build(pts)
    col, row = op.cells((-8.0, -8.0), 0.1)
    assert op.cells((-8.0, -8.0), 0.1)[0] is col  # kept
    assert np.array_equal(col, np.floor((op.xy[:, 0] + 8.0) / 0.1).astype(np.int64))
    assert np.array_equal(row, np.floor((op.xy[:, 1] + 8.0) / 0.1).astype(np.int64))
    assert op.cells((0.0, 0.0), 0.1)[0] is not col


def test_from_settings_never_raises_for_data_and_build_names_the_field():
    assert build(None) is None
    assert build(np.zeros((5, 1))) is None
    assert build("junk") is None
    with pytest.raises(InputError) as e:
        ObstaclePoints.build(np.zeros((4, 3)), np.zeros(3, dtype=bool), min_height_m=0.0, max_height_m=1.0)
    assert e.value.field == "registered_mask"
    with pytest.raises(InputError) as e:
        ObstaclePoints.build(np.zeros((4,)), min_height_m=0.0, max_height_m=1.0)
    assert e.value.field == "points_xyz"


def test_matches_is_by_identity_and_settings():
    pts = cloud(100)
    op = build(pts)
    c, r = S.costmap, S.reflex_zone
    assert op.matches(pts, None, c.min_height_m, c.max_height_m, r.self_filter_radius_m)
    assert not op.matches(pts.copy(), None, c.min_height_m, c.max_height_m, r.self_filter_radius_m)
    assert not op.matches(pts, np.zeros(100, dtype=bool), c.min_height_m, c.max_height_m, None)
    assert not op.matches(pts, None, c.min_height_m + 0.01, c.max_height_m, None)
    assert not op.matches(pts, None, c.min_height_m, c.max_height_m, 0.0)
    assert op.matches(pts, None, c.min_height_m, c.max_height_m, None)


# ------------------------------------------------------------------ the same result both ways


def guard_input(pts, mask, objects, command, shared) -> GuardInput:
    return GuardInput(time_s=5.0, cycle=3, points_xyz=pts, points_stamp_s=5.0, measured=command,
                      odom_stamp_s=5.0, command=command, objects=objects, registered_mask=mask,
                      obstacles=shared)


def same_result(a, b) -> None:
    assert (a.action, a.reason, a.speed_limit_mps, a.command) == (b.action, b.reason, b.speed_limit_mps, b.command)
    ea = {k: v for k, v in a.evidence.items() if k != "solve_time_s"}
    eb = {k: v for k, v in b.evidence.items() if k != "solve_time_s"}
    assert ea == eb
    ia, ib = a.injection, b.injection
    assert (ia is None) == (ib is None)
    if ia is not None:
        assert np.array_equal(ia.points_xy, ib.points_xy) and np.array_equal(ia.costs, ib.costs)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), v=st.floats(-0.8, 1.2), omega=st.floats(-1.0, 1.0),
       holonomic=st.booleans(), use_mask=st.booleans(), bad=st.booleans())
def test_the_guards_decide_the_same_with_shared_and_derived_points(seed, v, omega, holonomic, use_mask, bad):
    s = dataclasses.replace(S, input_check=dataclasses.replace(S.input_check, drop_nonfinite_points=True),
                            robot=dataclasses.replace(S.robot, model="holonomic" if holonomic else "unicycle"))
    rng = np.random.default_rng(seed)
    pts = cloud(1500, seed, with_bad=bad)
    mask = rng.random(1500) < 0.3 if use_mask else None
    objects = crowd(seed)
    cmd = Twist2D(v, omega, 0.2 if holonomic else 0.0)
    shared = build(pts, mask, s)
    assert shared is not None
    for name in ("reflex", "cbf"):
        g_own, g_shared = make_guard(name, s), make_guard(name, s)
        own = g_own.apply(guard_input(pts, mask, objects, cmd, None))
        with_shared = g_shared.apply(guard_input(pts, mask, objects, cmd, shared))
        assert own.action != Action.STOP or own.reason != Reason.GUARD_ERROR, own.evidence
        same_result(own, with_shared)


def test_a_guard_derives_its_own_points_from_a_mismatched_share_and_refuses_a_wrong_type():
    pts = cloud(1500, 3)
    other = build(cloud(1500, 4))
    for name in ("reflex", "cbf"):
        own = make_guard(name, S).apply(guard_input(pts, None, (), Twist2D(1.0, 0.0), None))
        mismatched = make_guard(name, S).apply(guard_input(pts, None, (), Twist2D(1.0, 0.0), other))
        same_result(own, mismatched)
        bad = make_guard(name, S).apply(guard_input(pts, None, (), Twist2D(1.0, 0.0), "points"))
        assert bad.action == Action.STOP and bad.reason == Reason.MALFORMED_INPUT
        assert bad.evidence["field"] == "obstacles"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_costmap_is_the_same_with_shared_and_derived_points(seed):
    pts = cloud(4000, seed, with_bad=True)
    objects = crowd(seed)
    shared = build(pts)
    a = CostmapBuilder(S.costmap, S.robot)
    b = CostmapBuilder(S.costmap, S.robot)
    own = a.build(np.array([3.0, 1.0]), pts, objects)
    with_shared = b.build(np.array([3.0, 1.0]), pts, objects, obstacles=shared)
    assert np.array_equal(own.cost, with_shared.cost) and np.array_equal(own.lethal, with_shared.lethal)
    for k in own.layers:
        assert np.array_equal(own.layers[k], with_shared.layers[k]), k
    assert a.last_dropped_points == b.last_dropped_points == 2
    # the costmap has no self filter: the robot's own points still mark their cells
    assert shared.n_self > 0
    assert np.array_equal(own.layers["obs"], b.build(np.array([3.0, 1.0]), pts, objects,
                                                      obstacles=build(pts, None, S)).layers["obs"])
    with pytest.raises(InputError):
        b.build(np.array([3.0, 1.0]), pts, objects, obstacles="points")  # type: ignore[arg-type]


def test_the_occupancy_equals_the_direct_formula():
    pts = cloud(5000, 7)
    c = S.costmap
    n = 80
    origin = (-4.0, -4.0)
    occ = occupancy_grid(pts, c.min_height_m, c.max_height_m, origin, 0.1, (n, n))
    band = (pts[:, 2] >= c.min_height_m) & (pts[:, 2] <= c.max_height_m)
    col = np.floor((pts[band, 0] - origin[0]) / 0.1).astype(int)
    row = np.floor((pts[band, 1] - origin[1]) / 0.1).astype(int)
    ok = (col >= 0) & (col < n) & (row >= 0) & (row < n)
    expect = np.zeros((n, n), dtype=bool)
    expect[row[ok], col[ok]] = True
    assert np.array_equal(occ, expect)
