"""Static world: validation, clearance and nearest points with height bands, ground regions, masks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.errors import InputError
from g2nav_safe.geometry import to_odom_frame
from g2nav_safe.sim.world import MAX_STEP_M, REGION_TRAVERSABLE, Drop, Post, Region, Segment, World
from g2nav_safe.types import Frame, Pose2D


def rect(x0: float, y0: float, x1: float, y1: float, kind: str) -> Region:
    return Region(((x0, y0), (x1, y0), (x1, y1), (x0, y1)), kind)


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize("make, field", [
    (lambda: Segment((0.0, 0.0), (math.nan, 1.0)), "segment.b"),
    (lambda: Segment((0.0, 0.0), (0.0, 0.0)), "segment.b"),
    (lambda: Segment((0.0, 0.0), (1.0, 0.0), z_min_m=1.0, z_max_m=1.0), "segment.z_max_m"),
    (lambda: Segment((0.0, 0.0), (1.0, 0.0), z_min_m=math.inf), "segment.z_min_m"),
    (lambda: Post((0.0, 0.0), 0.0), "post.radius_m"),
    (lambda: Post((0.0, 0.0), -1.0), "post.radius_m"),
    (lambda: Post((0.0, math.inf), 0.2), "post.centre"),
    (lambda: Post((0.0, 0.0), 0.2, z_min_m=2.0, z_max_m=1.0), "post.z_max_m"),
    (lambda: Region(((0.0, 0.0), (1.0, 0.0)), "floor"), "region.vertices"),
    (lambda: Region(((0.0, 0.0), (1.0, 0.0), (1.0, math.nan)), "floor"), "region.vertices[2]"),
    (lambda: Region(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), "lava"), "region.kind"),
    (lambda: World(default_ground="lava"), "world.default_ground"),
    (lambda: World(segments=[Post((0.0, 0.0), 0.2)]), "world.segments[0]"),
    (lambda: World.polygon([(0.0, 0.0), (1.0, 0.0)]), "polygon.vertices"),
    (lambda: World.box(0.0, 0.0, 0.0, 1.0), "box"),
    (lambda: Drop(((0.0, 0.0), (1.0, 0.0)), 0.3), "drop.vertices"),
    (lambda: Drop(((0.0, 0.0), (1.0, 0.0), (2.0, 0.0)), 0.3), "drop.vertices"),
    (lambda: Drop(((0.0, 0.0), (1.0, 0.0), (1.0, math.inf)), 0.3), "drop.vertices[2]"),
    (lambda: Drop(5, 0.3), "drop.vertices"),
    (lambda: Drop(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), 0.0), "drop.depth_m"),
    (lambda: Drop(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), -0.2), "drop.depth_m"),
    (lambda: Drop(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), math.nan), "drop.depth_m"),
    (lambda: Drop(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), "deep"), "drop.depth_m"),
    (lambda: Drop(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), True), "drop.depth_m"),
    (lambda: World(drops=[Region(((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), "floor")]), "world.drops[0]"),
])
def test_bad_inputs_raise_input_error_naming_the_field(make, field):
    with pytest.raises(InputError) as err:
        make()
    assert err.value.field == field


def test_bad_queries_raise_input_error():
    w = World(World.box(0, 0, 1, 1))
    with pytest.raises(InputError, match="xy"):
        w.clearance([[0.0, math.nan]])
    with pytest.raises(InputError, match="xy"):
        w.clearance(np.zeros((3, 3)))
    with pytest.raises(InputError, match="z_band"):
        w.clearance([0.0, 0.0], z_band=(1.0, 0.0))
    with pytest.raises(InputError, match="radius_m"):
        w.clearance([0.0, 0.0], radius_m=-0.1)
    with pytest.raises(InputError, match="pose"):
        w.traversable_mask(Pose2D(math.nan, 0.0, 0.0), 4.0, 0.1)
    with pytest.raises(InputError, match="resolution_m"):
        w.traversable_mask(Pose2D(0.0, 0.0, 0.0), 4.0, 0.0)


def test_inputs_are_normalised_to_floats_and_arrays_are_read_only():
    seg = Segment(np.array([0, 0]), [3, 4])
    assert seg.a == (0.0, 0.0) and seg.b == (3.0, 4.0) and seg.length_m == 5.0
    w = World([seg], [Post((1, 1), 0.5)])
    assert w.seg_a.shape == (1, 2) and w.seg_z.shape == (1, 2) and w.post_r.shape == (1,)
    with pytest.raises(ValueError):
        w.seg_a[0, 0] = 9.0
    empty = World()
    assert empty.seg_a.shape == (0, 2) and empty.post_xy.shape == (0, 2) and empty.post_z.shape == (0, 2)


def test_polygon_is_closed_and_box_has_four_walls():
    segs = World.polygon([(0, 0), (4, 0), (4, 3)], z_max_m=1.0, label="rail")
    assert len(segs) == 3
    assert segs[-1].b == segs[0].a
    assert all(s.z_max_m == 1.0 and s.label == "rail" for s in segs)
    box = World.box(2, 3, -1, 1)  # corners in any order
    assert len(box) == 4
    ends = {p for s in box for p in (s.a, s.b)}
    assert ends == {(-1.0, 1.0), (2.0, 1.0), (2.0, 3.0), (-1.0, 3.0)}


# ---------------------------------------------------------------- clearance


def test_clearance_of_a_disc_to_a_segment_by_hand():
    w = World([Segment((0.0, 0.0), (4.0, 0.0))])
    assert w.clearance([2.0, 1.0], 0.3) == pytest.approx(0.7)       # perpendicular foot inside
    assert w.clearance([7.0, 4.0], 0.0) == pytest.approx(5.0)       # nearest is the end (4, 0)
    assert w.clearance([1.0, 0.1], 0.3) == pytest.approx(-0.2)      # overlap is negative


def test_clearance_of_a_disc_to_a_post_by_hand():
    w = World(posts=[Post((0.0, 0.0), 0.5)])
    assert w.clearance([3.0, 4.0], 0.5) == pytest.approx(4.0)
    assert w.clearance([0.2, 0.0], 0.1) == pytest.approx(-0.4)       # centre inside the post


def test_clearance_takes_the_nearest_shape_and_is_vectorised():
    w = World([Segment((0.0, 0.0), (0.0, 10.0))], [Post((5.0, 5.0), 1.0)])
    pts = np.array([[1.0, 5.0], [4.5, 5.0], [20.0, 5.0], [2.5, 5.0]])
    got = w.clearance(pts, 0.2)
    assert got.shape == (4,)
    np.testing.assert_allclose(got, [0.8, -0.7, 14.0 - 0.2, 1.5 - 0.2])
    for p, g in zip(pts, got):
        assert w.clearance(p, 0.2) == pytest.approx(g)


def test_height_bands_select_the_shapes_that_count():
    pipe = Segment((0.0, 0.0), (4.0, 0.0), z_min_m=0.35, z_max_m=0.55, label="pipe")
    sign = Post((0.0, 5.0), 0.2, z_min_m=1.8, z_max_m=2.2)
    w = World([pipe], [sign])
    assert w.clearance([2.0, 1.0], 0.0, z_band=(0.6, 1.0)) == math.inf   # band above the pipe
    assert w.clearance([2.0, 1.0], 0.0, z_band=(0.0, 0.7)) == pytest.approx(1.0)
    assert w.clearance([2.0, 1.0], 0.0, z_band=(0.55, 0.9)) == math.inf  # touching is no overlap
    # the sign over the path only counts for a tall band
    assert w.clearance([0.0, 4.0], 0.0, z_band=(0.0, 1.0)) == pytest.approx(4.0)
    assert w.clearance([0.0, 4.0], 0.0, z_band=(0.0, 2.0)) == pytest.approx(0.8)


def test_no_shape_gives_infinite_clearance_and_nan_nearest_points():
    w = World(regions=[rect(0, 0, 1, 1, "floor")])
    assert w.clearance([[0.0, 0.0], [1.0, 1.0]]).tolist() == [math.inf, math.inf]
    pts, dist = w.nearest_point(np.zeros((3, 2)), (0.0, 1.0))
    assert pts.shape == (3, 2) and np.isnan(pts).all() and np.isinf(dist).all()
    pts, dist = w.nearest_point(np.zeros((0, 2)), (0.0, 1.0))
    assert pts.shape == (0, 2) and dist.shape == (0,)


def test_nearest_points_lie_on_the_shapes_at_the_reported_distance():
    rng = np.random.default_rng(3)
    w = World(World.box(-5, -5, 5, 5) + (Segment((-2.0, 1.0), (3.0, -1.0)),), [Post((2.0, 2.0), 0.7)])
    q = rng.uniform(-6, 6, (400, 2))
    pts, dist = w.nearest_point(q, (0.0, 0.7))
    outside = np.hypot(q[:, 0] - 2.0, q[:, 1] - 2.0) > 0.7
    np.testing.assert_allclose(np.hypot(*(q - pts).T)[outside], dist[outside], atol=1e-12)
    # every nearest point is on a wall or on the post's circle
    on_post = np.isclose(np.hypot(pts[:, 0] - 2.0, pts[:, 1] - 2.0), 0.7)
    _, d_seg = World(w.segments).nearest_point(pts, (0.0, 0.7))
    assert (on_post | (np.abs(d_seg) < 1e-9)).all()
    # and none of the shapes is nearer than the reported distance (brute force over a dense sampling)
    s = np.linspace(0, 1, 201)
    samples = np.vstack([np.outer(1 - s, g.a) + np.outer(s, g.b) for g in w.segments] +
                        [np.column_stack([2 + 0.7 * np.cos(2 * np.pi * s), 2 + 0.7 * np.sin(2 * np.pi * s)])])
    brute = np.min(np.hypot(q[:, None, 0] - samples[None, :, 0], q[:, None, 1] - samples[None, :, 1]), axis=1)
    assert (dist[outside] <= brute[outside] + 1e-12).all()
    inside = ~outside
    np.testing.assert_allclose(dist[inside], np.hypot(q[inside, 0] - 2, q[inside, 1] - 2) - 0.7)


# ---------------------------------------------------------------- ground


def overlapping_regions() -> World:
    return World(regions=[rect(-10, -10, 10, 10, "grass"),   # a lawn
                          rect(-10, -1, 10, 1, "path"),       # a path across it
                          rect(2, -3, 4, 3, "road")],         # a road crossing the path
                 default_ground="car-park")


def test_later_regions_are_drawn_over_earlier_ones():
    w = overlapping_regions()
    pts = np.array([[0.0, 5.0], [0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [20.0, 0.0]])
    assert w.region_at(pts) == ["grass", "path", "road", "road", "car-park"]
    assert w.traversable_at(pts).tolist() == [False, True, False, False, False]
    assert w.region_at([0.0, 0.0]) == "path"
    assert bool(w.traversable_at([0.0, 0.0])) is True
    # the same regions in another order paint another answer
    w2 = World(regions=list(reversed(w.regions)), default_ground="car-park")
    assert w2.region_at([3.0, 0.0]) == "grass"


def test_outside_every_region_is_the_default_ground():
    assert World(default_ground="floor").traversable_at(np.array([[100.0, -3.0]])).tolist() == [True]
    assert World(default_ground="grass").traversable_at(np.array([[100.0, -3.0]])).tolist() == [False]
    assert set(REGION_TRAVERSABLE) == {"floor", "path", "grass", "car-park", "road"}


def test_concave_polygon_even_odd():
    # a U shape: the notch between the arms is outside
    u = Region(((0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)), "road")
    w = World(regions=[u])
    got = w.traversable_at(np.array([[0.5, 2.0], [1.5, 2.0], [2.5, 2.0], [1.5, 0.5]]))
    assert got.tolist() == [False, True, False, False]


def test_mask_geometry_matches_the_costmap_convention():
    w = overlapping_regions()
    m = w.traversable_mask(Pose2D(0.0, 0.0, 0.0, Frame.ODOM), 16.0, 0.1)
    assert m.mask.shape == (160, 160) and m.mask.dtype == np.bool_
    assert m.origin_xy == pytest.approx((-8.0, -8.0)) and m.resolution_m == 0.1 and m.frame == Frame.ROBOT
    # row = y, column = x: the road at x in [2, 4] is a vertical band of columns
    col = lambda x: int((x + 8.0) / 0.1)
    row = lambda y: int((y + 8.0) / 0.1)
    assert not m.mask[row(0.0), col(3.0)] and m.mask[row(0.0), col(0.0)] and not m.mask[row(5.0), col(0.0)]


def test_mask_is_in_the_robot_frame_of_a_rotated_robot():
    # a road 2..4 m to the odom +y of a robot at (10, 5) that faces +y (theta = 90 deg)
    w = World(regions=[rect(8.0, 7.0, 12.0, 9.0, "road")], default_ground="floor")
    m = w.traversable_mask(Pose2D(10.0, 5.0, math.pi / 2, Frame.ODOM), 12.0, 0.1)
    x0, y0 = m.origin_xy

    def at(x: float, y: float) -> bool:
        return bool(m.mask[int((y - y0) / 0.1), int((x - x0) / 0.1)])

    assert not at(3.0, 0.0)      # robot +x (odom +y): the road
    assert not at(3.0, 1.5)      # robot +y is odom -x: x = 8.5, still on the road
    assert at(3.0, 2.5)          # odom x = 7.5: off the road
    assert at(0.0, 3.0)          # odom -x of the robot: floor
    assert at(-3.0, 0.0)         # behind the robot (odom -y): floor
    blocked = np.argwhere(~m.mask)
    xs = x0 + (blocked[:, 1] + 0.5) * 0.1
    ys = y0 + (blocked[:, 0] + 0.5) * 0.1
    assert xs.min() == pytest.approx(2.05) and xs.max() == pytest.approx(3.95)
    assert ys.min() == pytest.approx(-1.95) and ys.max() == pytest.approx(1.95)


def test_mask_agrees_with_point_queries_at_cell_centres():
    w = World(regions=[rect(-20, -20, 20, 20, "grass"), rect(-20, -1.3, 20, 1.7, "path"),
                       Region(((0, 0), (5, 0), (5, 5), (2, 7), (0, 5)), "road"),
                       Region(((3, 3), (8, 3), (8, 8)), "floor"),
                       Region(((-6.1, -5.2), (-1.3, -4.9), (-0.7, -1.1), (-3.0, -3.0)), "car-park")])
    for pose in (Pose2D(0.123, -0.377, 0.61, Frame.ODOM), Pose2D(2.71, 1.41, -2.3, Frame.ODOM)):
        m = w.traversable_mask(pose, 16.0, 0.1)
        n = m.mask.shape[0]
        c = m.origin_xy[0] + (np.arange(n) + 0.5) * 0.1
        gx, gy = np.meshgrid(c, c)
        ref = w.traversable_at(to_odom_frame(pose, np.stack([gx, gy], -1).reshape(-1, 2))).reshape(n, n)
        np.testing.assert_array_equal(m.mask, ref)
        assert 0.1 < m.mask.mean() < 0.9  # the comparison is not trivial


def test_mask_of_a_far_away_region_is_the_default():
    w = World(regions=[rect(100, 100, 110, 110, "road")])
    assert w.traversable_mask(Pose2D(0.0, 0.0, 0.3, Frame.ODOM), 8.0, 0.2).mask.all()


# ---------------------------------------------------------------- bounds


def test_bounds_cover_segments_posts_and_regions():
    w = World([Segment((0.0, 0.0), (4.0, 1.0))], [Post((6.0, -2.0), 0.5)], [rect(-3, -1, -2, 7, "grass")])
    assert w.bounds() == pytest.approx((-3.0, -2.5, 6.5, 7.0))
    w = World([Segment((0.0, 0.0), (4.0, 1.0))], drops=[Drop(((5.0, 5.0), (9.0, 5.0), (9.0, 8.0)), 0.3)])
    assert w.bounds() == pytest.approx((0.0, 0.0, 9.0, 8.0))
    assert World().bounds() == (0.0, 0.0, 0.0, 0.0)


# ---------------------------------------------------------------- drops


def square_drop(x0, y0, x1, y1, depth, label="hole"):
    return Drop(((x0, y0), (x1, y0), (x1, y1), (x0, y1)), depth, label)


def test_drop_is_normalised_and_may_be_bottomless():
    d = Drop([np.array([0, 0]), [2, 0], (2, 1)], 1)
    assert d.vertices == ((0.0, 0.0), (2.0, 0.0), (2.0, 1.0)) and d.depth_m == 1.0 and d.label == "hole"
    assert Drop(d.vertices, math.inf).depth_m == math.inf
    w = World(drops=[d])
    assert w.drops == (d,) and w.drop_depth.shape == (1,)
    with pytest.raises(ValueError):
        w.drop_depth[0] = 2.0


def test_drop_depth_at_points_the_deepest_drop_wins_and_kind_is_unchanged():
    w = World(regions=[rect(-10, -10, 10, 10, "path")],
              drops=[square_drop(0, 0, 4, 2, 0.15, "kerb"), square_drop(1, 0.5, 2, 1.5, 0.6), square_drop(6, 0, 7, 1,
                                                                                                     math.inf)])
    d = w.drop_depth_at([[0.5, 1.0], [1.5, 1.0], [6.5, 0.5], [5.0, 5.0]])
    np.testing.assert_array_equal(d, [0.15, 0.6, math.inf, 0.0])
    assert w.drop_depth_at([1.5, 1.0]) == 0.6
    assert w.traversable_at([1.5, 1.0]) and w.region_at([1.5, 1.0]) == "path"
    with pytest.raises(InputError, match="xy"):
        w.drop_depth_at([[math.nan, 0.0]])


def test_drop_clearance_by_hand_and_shallow_drops_do_not_count():
    w = World(drops=[square_drop(0, 0, 4, 2, 0.5), square_drop(10, 0, 14, 2, MAX_STEP_M)])
    c = w.drop_clearance([[-1.0, 1.0], [1.0, 1.0], [2.0, 1.0], [12.0, 1.0], [7.0, 1.0]], radius_m=0.3)
    # outside 1 m from the edge; inside 1 m (the nearest edge) from it; over the 0.08 m step (not a
    # fall) 8 m from the hole; 3 m from it
    np.testing.assert_allclose(c, [0.7, -1.3, -1.3, 7.7, 2.7])
    assert w.drop_clearance([12.0, 1.0], 0.3, min_depth_m=0.05) == pytest.approx(-1.3)
    assert World().drop_clearance([0.0, 0.0], 0.3) == math.inf
    with pytest.raises(InputError, match="radius_m"):
        w.drop_clearance([0.0, 0.0], radius_m=-1.0)
    with pytest.raises(InputError, match="min_depth_m"):
        w.drop_clearance([0.0, 0.0], min_depth_m=math.nan)
