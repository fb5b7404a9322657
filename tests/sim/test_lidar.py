"""LiDAR ray casting: geometry of the returns, occlusion, height bands, ground, noise, seeding, speed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from g2nav_safe.bench import bench_lidar, bench_scene
from g2nav_safe.errors import InputError
from g2nav_safe.geometry import to_odom_frame
from g2nav_safe.sim.lidar import (
    HIT_GROUND,
    HIT_NONE,
    HIT_STATIC,
    Lidar,
    LidarSpec,
    cast_rays,
)
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.world import Drop, Post, Segment, World
from g2nav_safe.types import Frame, Pose2D

#: exact geometry: no noise, no dropouts, a fixed pattern, no blind zone
CLEAN = LidarSpec(range_noise_m=0.0, dropout_prob=0.0, non_repetitive=False, range_min_m=0.0)
ORIGIN = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
WALL_5M = World([Segment((5.0, -20.0), (5.0, 20.0))])


def cylinders(xy, radius=0.3, z=(0.0, 1.7)) -> DynamicShapes:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    m = xy.shape[0]
    radius = np.broadcast_to(np.asarray(radius, dtype=float), (m,)).copy()
    z = np.broadcast_to(np.asarray(z, dtype=float), (m, 2)).copy()
    return DynamicShapes(xy, radius, z, np.zeros((m, 2)), ("person",) * m, ("person",) * m,
                         np.arange(m, dtype=np.int64))


def scan(world: World, shapes: DynamicShapes, pose: Pose2D = ORIGIN, spec: LidarSpec = CLEAN, seed: int = 0):
    return Lidar(spec, np.random.default_rng(seed)).scan(world, pose, shapes)


# ---------------------------------------------------------------- geometry


def test_a_wall_5_m_ahead_gives_static_points_at_x_5():
    f = scan(WALL_5M, DynamicShapes.empty())
    wall = f.hit == HIT_STATIC
    assert wall.sum() > 1000
    np.testing.assert_allclose(f.points_xyz[wall, 0], 5.0, atol=1e-9)
    assert f.points_xyz[wall, 2].min() >= -1e-9 and f.points_xyz[wall, 2].max() <= 2.5 + 1e-9
    # nothing behind the sensor but the ground
    assert (f.points_xyz[f.hit != HIT_GROUND, 0] > 0).all()
    assert f.points_xyz.dtype == np.float64 and f.hit.dtype == np.int64 and f.ranges_2d is None


def test_a_cylinder_shadows_the_wall_behind_it_and_its_points_carry_its_index():
    shapes = cylinders([[3.0, 0.0], [3.0, 2.0]], radius=[0.3, 0.2])
    f = scan(WALL_5M, shapes)
    p = f.points_xyz
    for i, (c, r) in enumerate(zip(shapes.xy, shapes.radius_m)):
        on = f.hit == i
        assert on.sum() > 20
        # side hits: on the cylinder's surface, within its height band
        np.testing.assert_allclose(np.hypot(p[on, 0] - c[0], p[on, 1] - c[1]), r, atol=1e-9)
        assert p[on, 2].min() >= -1e-9 and p[on, 2].max() <= 1.7 + 1e-9
    # the shadow of cylinder 0 on the wall: |y| < 5 * 0.3 / 3 (minus a margin) holds no wall point
    wall = f.hit == HIT_STATIC
    assert not (wall & (np.abs(p[:, 1]) < 0.45)).any()
    assert (wall & (np.abs(p[:, 1]) > 0.6) & (np.abs(p[:, 1]) < 1.0)).sum() > 20  # beside the shadow


def test_downward_rays_hit_the_ground_at_the_expected_range():
    spec = CLEAN
    f = scan(World(), DynamicShapes.empty(), spec=spec)
    assert (f.hit == HIT_GROUND).all()
    np.testing.assert_allclose(f.points_xyz[:, 2], 0.0, atol=1e-9)
    lo, hi = (math.radians(v) for v in spec.vfov_deg)
    el = lo + (np.arange(spec.n_elevations) + 0.5) * (hi - lo) / spec.n_elevations
    down = el[(el < 0) & (spec.mount_height_m / np.sin(-np.minimum(el, -1e-12)) <= spec.range_max_m)]
    assert 0 < down.size < (el < 0).sum()  # the flattest downward ray reaches the ground beyond 40 m
    assert len(f) == down.size * spec.n_azimuths
    horiz = np.hypot(f.points_xyz[:, 0], f.points_xyz[:, 1])
    expected = np.sort(spec.mount_height_m / np.tan(-down))
    np.testing.assert_allclose(np.unique(np.round(horiz, 9)), np.round(expected, 9), atol=1e-8)
    assert horiz.min() > spec.mount_height_m / math.tan(math.radians(7.0))


def test_points_are_in_the_robot_frame_of_a_rotated_translated_pose():
    spec = dataclasses.replace(CLEAN, mount_x_m=0.3)
    pose = Pose2D(2.0, 3.0, math.pi / 2, Frame.ODOM)   # facing odom +y
    world = World([Segment((-20.0, 8.0), (20.0, 8.0))])  # 5 m ahead of the robot origin
    f = scan(world, cylinders([[0.0, 3.0]]), pose=pose, spec=spec)   # odom -x: 2 m to the robot's left
    wall = f.hit == HIT_STATIC
    np.testing.assert_allclose(f.points_xyz[wall, 0], 5.0, atol=1e-9)
    person = f.points_xyz[f.hit == 0]
    np.testing.assert_allclose(np.hypot(person[:, 0], person[:, 1] - 2.0), 0.3, atol=1e-9)
    # back in odom every static return lies on the world's geometry at its height
    odom = to_odom_frame(pose, f.points_xyz[wall, :2])
    np.testing.assert_allclose(odom[:, 1], 8.0, atol=1e-9)


def test_static_returns_lie_on_the_world_geometry_in_a_general_scene():
    world, shapes = bench_scene(n_shapes=20, seed=4)
    pose = Pose2D(-3.3, 0.7, 2.1, Frame.ODOM)
    f = scan(world, shapes, pose=pose)
    odom = to_odom_frame(pose, f.points_xyz[:, :2])
    stat = np.flatnonzero(f.hit == HIT_STATIC)
    assert stat.size > 1000
    for i in stat[::50]:
        z = f.points_xyz[i, 2]
        assert abs(world.clearance(odom[i], 0.0, (z - 1e-6, z + 1e-6))) < 1e-6
    for k in range(len(shapes)):
        on = f.hit == k
        if on.any():
            np.testing.assert_allclose(np.hypot(*(odom[on] - shapes.xy[k]).T), shapes.radius_m[k], atol=1e-9)


def test_a_shape_above_the_highest_ray_is_not_hit():
    # at 1 m the highest ray (52 deg) reaches 0.45 + 1.25 * tan(52 deg) = 2.05 m at the far side
    high = cylinders([[1.0, 0.0]], radius=0.25, z=(2.2, 3.0))
    assert not (scan(World(), high).hit == 0).any()
    # the same shape 3 m away is within reach of the upper rays
    far = cylinders([[3.0, 0.0]], radius=0.25, z=(2.2, 3.0))
    f = scan(World(), far)
    assert (f.hit == 0).sum() > 0
    assert f.points_xyz[f.hit == 0, 2].min() >= 2.2 - 1e-9


def test_a_pipe_blocks_only_the_rays_at_its_height():
    pipe = World([Segment((3.0, -5.0), (3.0, 5.0), z_min_m=0.35, z_max_m=0.55, label="pipe"),
                  Segment((6.0, -10.0), (6.0, 10.0))])
    f = scan(pipe, DynamicShapes.empty())
    p = f.points_xyz
    on_pipe = (f.hit == HIT_STATIC) & np.isclose(p[:, 0], 3.0)
    on_wall = (f.hit == HIT_STATIC) & np.isclose(p[:, 0], 6.0)
    assert on_pipe.sum() > 50 and on_wall.sum() > 50
    assert p[on_pipe, 2].min() >= 0.35 - 1e-9 and p[on_pipe, 2].max() <= 0.55 + 1e-9
    # rays over the pipe reach the wall behind it
    assert (on_wall & (np.abs(p[:, 1]) < 3.0)).sum() > 50


def test_a_low_box_is_seen_on_its_top_face_by_rays_going_down():
    # a 0.3 m high box 4 m ahead: rays at -7 deg pass its front at 0.45 - 3.5 tan 7 = 0.02 m ... some
    # rays enter from above through its top, which a side-only model would miss
    box = cylinders([[4.5, 0.0]], radius=1.0, z=(0.0, 0.3))
    f = scan(World(), box)
    on = f.hit == 0
    top = on & np.isclose(f.points_xyz[:, 2], 0.3)
    assert top.sum() > 0
    assert (np.hypot(f.points_xyz[top, 0] - 4.5, f.points_xyz[top, 1]) <= 1.0 + 1e-9).all()
    # and no ground point inside the box's footprint
    g = f.hit == HIT_GROUND
    assert not (g & (np.hypot(f.points_xyz[:, 0] - 4.5, f.points_xyz[:, 1]) < 1.0 - 1e-6)).any()


def assert_scan_is_the_exact_cast(f, spec, seed, world, pose, shapes):
    """``f`` (a scan with a fresh generator of ``seed``) holds :func:`cast_rays`' hits of its pattern."""
    az, el = Lidar(spec, np.random.default_rng(seed))._pattern()   # the same pattern again
    a_grid, e_grid = np.meshgrid(az, el)
    d_robot = np.stack([np.cos(e_grid) * np.cos(a_grid), np.cos(e_grid) * np.sin(a_grid), np.sin(e_grid)],
                       -1).reshape(-1, 3)
    d_odom = np.column_stack([to_odom_frame(Pose2D(0, 0, pose.theta), d_robot[:, :2]), d_robot[:, 2]])
    origin = np.array([pose.x, pose.y, spec.mount_height_m])
    rng_m, hit = cast_rays(world, shapes, origin, d_odom, spec.range_max_m)
    ok = hit != HIT_NONE
    np.testing.assert_array_equal(f.hit, hit[ok])
    np.testing.assert_allclose(f.points_xyz, origin * [0, 0, 1] + rng_m[ok, None] * d_robot[ok], atol=1e-9)


def test_fast_scan_equals_the_exact_cast_of_every_ray():
    world, people = bench_scene(n_shapes=50, seed=2)
    rng = np.random.default_rng(7)
    m = 30
    lo = rng.uniform(0.0, 1.5, m)
    others = DynamicShapes(np.column_stack([rng.uniform(-19, 19, m), rng.uniform(-2.6, 2.6, m)]),
                           rng.uniform(0.05, 0.6, m), np.column_stack([lo, lo + rng.uniform(0.05, 1.0, m)]),
                           np.zeros((m, 2)), ("bag",) * m, ("bag",) * m, np.arange(m, dtype=np.int64))
    shapes = DynamicShapes.concat([people, others])
    recast = 0
    for trial in range(12):
        spec = dataclasses.replace(CLEAN, mode="2d" if trial % 4 == 3 else "3d", non_repetitive=True)
        pose = Pose2D(rng.uniform(-18, 18), rng.uniform(-2.5, 2.5), rng.uniform(-3, 3), Frame.ODOM)
        lidar = Lidar(spec, np.random.default_rng(trial))
        f = lidar.scan(world, pose, shapes)
        recast += lidar.last_recast_rays
        assert_scan_is_the_exact_cast(f, spec, trial, world, pose, shapes)
    assert recast > 0  # the exact fall-back was exercised


# ---------------------------------------------------------------- drops (holes, kerb drops)

#: long enough that the Mid-360's lowest rays (ground at 4.1 m, 5.4 m) reach its floor
HOLE = Drop(((3.5, -1.5), (9.0, -1.5), (9.0, 1.5), (3.5, 1.5)), depth_m=0.3)
IN_HOLE = (3.5, -1.5, 9.0, 1.5)


def inside(p, x0, y0, x1, y1, margin=1e-9):
    return (p[:, 0] > x0 + margin) & (p[:, 0] < x1 - margin) & (p[:, 1] > y0 + margin) & (p[:, 1] < y1 - margin)


def test_a_hole_has_no_ground_at_z_0_but_its_floor_and_far_wall():
    f = scan(World(drops=[HOLE]), DynamicShapes.empty())
    p = f.points_xyz
    assert (f.hit == HIT_GROUND).all()
    level = np.abs(p[:, 2]) < 1e-9
    assert not (level & inside(p, *IN_HOLE)).any()           # the ground is missing there
    below = p[:, 2] < -1e-9
    floor = below & (np.abs(p[:, 2] + 0.3) < 1e-9)
    assert floor.sum() > 10 and inside(p[floor], *IN_HOLE, margin=-1e-9).all()
    wall = below & ~floor                                                 # on the outline, between floor and 0
    assert wall.sum() > 10
    on_outline = (np.abs(p[wall, 0] - 9.0) < 1e-9) | (np.abs(np.abs(p[wall, 1]) - 1.5) < 1e-9)
    assert on_outline.all() and (p[wall, 2] > -0.3 - 1e-9).all()
    # without the hole the same rays return from z = 0 in it
    flat = scan(World(), DynamicShapes.empty())
    assert (inside(flat.points_xyz, *IN_HOLE)).sum() > 10


def test_a_bottomless_drop_returns_only_from_its_far_wall():
    pit = Drop(HOLE.vertices, depth_m=math.inf)
    f = scan(World(drops=[pit]), DynamicShapes.empty())
    p = f.points_xyz
    assert not inside(p, *IN_HOLE, margin=1e-6).any()
    below = p[:, 2] < -1e-9
    assert below.sum() > 10
    assert ((np.abs(p[below, 0] - 9.0) < 1e-9) | (np.abs(np.abs(p[below, 1]) - 1.5) < 1e-9)).all()


def test_a_shallow_kerb_drop_moves_the_ground_returns_down_and_further():
    road = Drop(((5.0, -30.0), (30.0, -30.0), (30.0, 30.0), (5.0, 30.0)), depth_m=0.15, label="road")
    f = scan(World(drops=[road]), DynamicShapes.empty())
    p = f.points_xyz
    on_road = p[:, 0] > 5.0 + 1e-6
    assert on_road.sum() > 100
    # the road's floor, or the kerb face seen across from the near side (x = 5)
    assert (np.abs(p[on_road, 2] + 0.15) < 1e-9).all()
    near = p[~on_road]
    assert ((np.abs(near[:, 2]) < 1e-9) | ((np.abs(near[:, 0] - 5.0) < 1e-9) & (near[:, 2] < 0.0))).all()
    # the road's floor lies further than the flat ground would: each elevation's returns move out
    flat = scan(World(), DynamicShapes.empty())
    assert np.hypot(*p[on_road, :2].T).max() > np.hypot(*flat.points_xyz[flat.points_xyz[:, 0] > 5.0, :2].T).max()


def test_fast_scan_equals_the_exact_cast_with_drops_and_shapes():
    world = World([Segment((8.0, -5.0), (8.0, 5.0)), Segment((0.0, -3.0), (7.0, -3.0), z_max_m=0.15)],
                  [Post((2.0, 2.5), 0.2, z_max_m=0.15)],
                  drops=[HOLE, Drop(((-6.0, -4.0), (-2.0, -4.0), (-4.0, 4.0)), depth_m=math.inf),
                         Drop(((0.5, 1.0), (6.0, 1.0), (6.0, 4.0), (0.5, 4.0)), depth_m=0.15)])
    shapes = cylinders([[2.0, -0.5], [-3.0, 1.0], [3.5, 0.2]], radius=[0.3, 0.3, 0.1], z=(0.0, 1.7))
    for trial in range(4):
        spec = dataclasses.replace(CLEAN, non_repetitive=True)
        pose = Pose2D(0.3 * trial, 0.1 * trial, 0.4 * trial, Frame.ODOM)
        f = Lidar(spec, np.random.default_rng(trial)).scan(world, pose, shapes)
        assert_scan_is_the_exact_cast(f, spec, trial, world, pose, shapes)
        assert (f.points_xyz[:, 2] < -1e-6).any()


def test_a_vertical_ray_over_a_hole_returns_from_its_floor():
    world = World(drops=[HOLE])
    rng_m, hit = cast_rays(world, None, [5.0, 0.0, 0.45], [[0, 0, -1], [0, 0, -1]], 40.0)
    np.testing.assert_allclose(rng_m, 0.75)
    assert (hit == HIT_GROUND).all()
    rng_m, hit = cast_rays(World(drops=[Drop(HOLE.vertices, math.inf)]), None, [5.0, 0.0, 0.45], [[0, 0, -1]], 40.0)
    assert rng_m[0] == math.inf and hit[0] == HIT_NONE


# ---------------------------------------------------------------- ranges and noise


def test_range_max_is_respected():
    far_wall = World([Segment((30.0, -50.0), (30.0, 50.0))])
    short = dataclasses.replace(CLEAN, range_max_m=20.0)
    f = scan(far_wall, DynamicShapes.empty(), spec=short)
    assert not (f.hit == HIT_STATIC).any()
    assert np.linalg.norm(f.points_xyz - [0, 0, short.mount_height_m], axis=1).max() <= 20.0
    assert (scan(far_wall, DynamicShapes.empty()).hit == HIT_STATIC).any()   # 40 m default sees it


def test_range_min_hides_very_near_returns():
    spec = dataclasses.replace(CLEAN, range_min_m=1.0)
    f = scan(World(), cylinders([[0.5, 0.0]], radius=0.2), spec=spec)
    assert not (f.hit == 0).any()
    assert np.linalg.norm(f.points_xyz - [0, 0, spec.mount_height_m], axis=1).min() >= 1.0


def test_dropouts_remove_about_dropout_prob_of_the_returns():
    full = len(scan(WALL_5M, DynamicShapes.empty()))
    spec = dataclasses.replace(CLEAN, dropout_prob=0.2)
    counts = [len(scan(WALL_5M, DynamicShapes.empty(), spec=spec, seed=s)) for s in range(5)]
    ratio = np.mean(counts) / full
    assert 0.78 < ratio < 0.82


def test_range_noise_has_the_given_sigma():
    spec = dataclasses.replace(CLEAN, range_noise_m=0.05)
    f = scan(WALL_5M, DynamicShapes.empty(), spec=spec)
    wall = f.hit == HIT_STATIC
    p = f.points_xyz[wall] - [0, 0, spec.mount_height_m]
    r = np.linalg.norm(p, axis=1)
    true_r = 5.0 * r / p[:, 0]   # the ray's range to the plane x = 5
    err = r - true_r
    assert abs(err.mean()) < 0.005 and 0.045 < err.std() < 0.055


# ---------------------------------------------------------------- seeding and pattern


def test_same_seed_gives_identical_frames_and_another_seed_does_not():
    world, shapes = bench_scene(n_shapes=10)
    spec = LidarSpec()
    a = scan(world, shapes, spec=spec, seed=11)
    b = scan(world, shapes, spec=spec, seed=11)
    np.testing.assert_array_equal(a.points_xyz, b.points_xyz)
    np.testing.assert_array_equal(a.hit, b.hit)
    c = scan(world, shapes, spec=spec, seed=12)
    assert a.points_xyz.shape != c.points_xyz.shape or not np.array_equal(a.points_xyz, c.points_xyz)


def test_non_repetitive_pattern_moves_between_frames():
    lidar = Lidar(dataclasses.replace(CLEAN, non_repetitive=True), np.random.default_rng(0))
    f1 = lidar.scan(World(), ORIGIN, DynamicShapes.empty())
    f2 = lidar.scan(World(), ORIGIN, DynamicShapes.empty())
    assert f1.angle_min_rad != f2.angle_min_rad
    assert not np.isin(np.round(f1.points_xyz[:, 0], 9), np.round(f2.points_xyz[:, 0], 9)).all()
    fixed = Lidar(CLEAN, np.random.default_rng(0))
    g1 = fixed.scan(World(), ORIGIN, DynamicShapes.empty())
    g2 = fixed.scan(World(), ORIGIN, DynamicShapes.empty())
    np.testing.assert_array_equal(g1.points_xyz, g2.points_xyz)


# ---------------------------------------------------------------- 2d mode


def test_2d_mode_gives_a_laser_scan_with_inf_where_nothing():
    spec = dataclasses.replace(CLEAN, mode="2d")
    f = scan(WALL_5M, cylinders([[-2.0, 0.0]], radius=0.3, z=(0.7, 0.8)), spec=spec)  # a table top above the plane
    assert f.ranges_2d is not None and f.ranges_2d.shape == (720,)
    assert f.angle_min_rad == pytest.approx(-math.pi) and f.angle_increment_rad == pytest.approx(math.pi / 360)
    ang = f.angle_min_rad + np.arange(720) * f.angle_increment_rad
    true_r = 5.0 / np.cos(ang)
    ahead = (np.cos(ang) > 0) & (np.abs(5.0 * np.tan(ang)) <= 20.0) & (true_r <= spec.range_max_m)
    assert ahead.sum() > 300
    np.testing.assert_allclose(f.ranges_2d[ahead], true_r[ahead], rtol=1e-9)
    assert np.isinf(f.ranges_2d[~ahead]).all()   # beyond range, off the wall's end, or behind: the
    # table top behind the robot is above the scan plane
    assert len(f) == np.isfinite(f.ranges_2d).sum()
    np.testing.assert_allclose(f.points_xyz[:, 2], spec.mount_height_m)
    assert (f.hit == HIT_STATIC).all()


def test_2d_mode_sees_a_person_and_drops_beams():
    spec = dataclasses.replace(CLEAN, mode="2d", dropout_prob=0.5)
    f = scan(World(), cylinders([[2.0, 0.0]]), spec=spec)
    finite = np.isfinite(f.ranges_2d)
    assert 0 < finite.sum() < 60
    np.testing.assert_allclose(np.hypot(f.points_xyz[:, 0] - 2.0, f.points_xyz[:, 1]), 0.3, atol=1e-9)


# ---------------------------------------------------------------- validation and speed


@pytest.mark.parametrize("change, field", [
    ({"mode": "4d"}, "lidar.mode"),
    ({"mount_height_m": 0.0}, "lidar.mount_height_m"),
    ({"vfov_deg": (10.0, 5.0)}, "lidar.vfov_deg"),
    ({"vfov_deg": (-95.0, 5.0)}, "lidar.vfov_deg"),
    ({"n_elevations": 0}, "lidar.n_elevations"),
    ({"n_azimuths": 2.5}, "lidar.n_azimuths"),
    ({"range_max_m": 0.05}, "lidar.range_max_m"),
    ({"dropout_prob": 1.5}, "lidar.dropout_prob"),
    ({"range_noise_m": math.nan}, "lidar.range_noise_m"),
    ({"rate_hz": 0.0}, "lidar.rate_hz"),
])
def test_bad_spec_raises_input_error_naming_the_field(change, field):
    with pytest.raises(InputError) as err:
        LidarSpec(**change)
    assert err.value.field == field


def test_bad_scan_inputs_raise_input_error():
    lidar = Lidar(CLEAN, np.random.default_rng(0))
    with pytest.raises(InputError, match="pose"):
        lidar.scan(World(), Pose2D(math.inf, 0.0, 0.0), DynamicShapes.empty())
    with pytest.raises(InputError, match="shapes"):
        lidar.scan(World(), ORIGIN, [])
    bad = dataclasses.replace(cylinders([[1.0, 0.0]]), radius_m=np.array([math.nan]))
    with pytest.raises(InputError, match="shapes"):
        lidar.scan(World(), ORIGIN, bad)
    with pytest.raises(InputError, match="rng"):
        Lidar(CLEAN, 42)


def test_cast_rays_reports_misses_and_min_range():
    rng_m, hit = cast_rays(WALL_5M, None, [0, 0, 1.0], [[1, 0, 0], [-1, 0, 0], [0, 0, -1]], 40.0)
    assert hit.tolist() == [HIT_STATIC, HIT_NONE, HIT_GROUND]
    np.testing.assert_allclose(rng_m, [5.0, math.inf, 1.0])
    rng_m, hit = cast_rays(WALL_5M, None, [0, 0, 1.0], [[1, 0, 0]], 40.0, min_range_m=6.0)
    assert hit.tolist() == [HIT_NONE]
    post = World(posts=[Post((2.0, 0.0), 0.5)])
    rng_m, hit = cast_rays(post, None, [0, 0, 1.0], [[1, 0, 0]], 40.0)
    assert hit.tolist() == [HIT_STATIC] and rng_m[0] == pytest.approx(1.5)


def test_bench_lidar_reports_the_scan_it_timed():
    # timings are measured by `g2nav-safe bench`, not asserted here
    out = bench_lidar(runs=2)
    assert out["rays_3d"] == 20000 and out["rays_2d"] == 720 and out["points_3d"] > 1000


# ---------------------------------------------------------------- open space: the frame is never empty


def test_a_replayed_crowd_starts_with_ground_in_the_frame(replay_data):
    """In open space the frame holds the ground; a replay's start is never inside a recorded person
    (biwi_hotel seed 0 used to start 0.1 m from a standing person's centre, with an empty frame)."""
    from g2nav_safe.config import StackSettings
    from g2nav_safe.sim.runner import RunOptions, Simulation
    from g2nav_safe.sim.scenarios import REPLAY_START_CLEAR_M, replay_scenario

    for scene in sorted(replay_data):
        for seed in (0, 1, 2, 4):
            sim = Simulation(replay_scenario(scene, seed=seed), StackSettings(), RunOptions(seed=seed))
            f = sim.lidar.scan(sim.scenario.world, sim.robot.pose, sim.shapes)
            assert (f.hit == HIT_GROUND).sum() > 1000, (scene, seed)
            if len(sim.shapes):
                gap = np.hypot(*(sim.shapes.xy - sim.robot.pose.xy).T).min()
                assert gap >= REPLAY_START_CLEAR_M - 0.3, (scene, seed, gap)
