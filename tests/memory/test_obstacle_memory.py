"""The obstacle memory: what is remembered, what clears it, and what it looks like from the robot.

Synthetic frames: the sensor sits at (0, 0, 0.45) in the robot frame (the default ``sensor``
section); a return "along the ray through p" at a longer range is ``s + k (p - s)``, k > 1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.errors import InputError
from g2nav_safe.memory import FREE, OBSTACLE, UNKNOWN, ObstacleMemory
from g2nav_safe.obstacle_points import ObstaclePoints
from g2nav_safe.types import Pose2D

SENSOR = np.array([0.0, 0.0, 0.45])
ORIGIN = Pose2D(0.0, 0.0, 0.0)
#: a return far behind the robot, so that a frame is never empty
WALL_BEHIND = np.array([[-6.0, 0.0, 1.0]])


def memory(**changes: object) -> ObstacleMemory:
    return ObstacleMemory.from_settings(from_mapping(StackSettings, {"memory": changes} if changes else {}))


def along(p: tuple[float, float, float], k: float) -> np.ndarray:
    """The point ``k`` times as far as ``p`` from the sensor, on the same ray."""
    return SENSOR + k * (np.asarray(p, dtype=float) - SENSOR)


def frame(*pts: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    rows = [np.asarray(p, dtype=float).reshape(-1, 3) for p in pts]
    return np.concatenate(rows + [WALL_BEHIND])


def remembered_near(m: ObstacleMemory, pose: Pose2D, xy: tuple[float, float], tol: float = 1e-6) -> int:
    """Remembered voxels whose point is within ``tol`` of ``xy`` (robot frame of ``pose``)."""
    pts = m.remembered_xy(pose, 50.0, include_seen_now=True)
    return int(np.count_nonzero(np.hypot(pts[:, 0] - xy[0], pts[:, 1] - xy[1]) <= tol))


BOX = (3.0, 0.0, 0.12)  # the front of a low box, 3 m ahead


def test_a_point_stays_remembered_after_it_leaves_the_field_of_view() -> None:
    m = memory()
    m.update(0.0, ORIGIN, frame(BOX))
    # the robot drives up to 1 m from it: at -7 deg the lowest beam cannot see it any more
    pose = Pose2D(2.0, 0.0, 0.0)
    for i in range(1, 10):
        m.update(0.1 * i, pose, frame())
    assert remembered_near(m, pose, (1.0, 0.0)) == 1
    assert m.view(pose).cell_state(np.array([[1.0, 0.0]]))[0] == OBSTACLE
    # and it is one of the points this frame does not hold (what the stack adds to the cycle)
    rem = m.remembered_xy(pose)
    assert np.any(np.hypot(rem[:, 0] - 1.0, rem[:, 1]) < 1e-9)


def test_a_ray_that_passes_through_the_point_clears_it() -> None:
    m = memory()
    m.update(0.0, ORIGIN, frame(BOX))
    up = m.update(0.1, ORIGIN, frame(along(BOX, 1.5)))  # the box is gone: the ray hits behind it
    assert up.n_cleared_ray == 1
    assert remembered_near(m, ORIGIN, BOX[:2]) == 0
    assert len(m) == 1  # the far return itself (it is in the band too)


def test_a_ray_that_stops_short_or_passes_above_does_not_clear_it() -> None:
    m = memory()
    m.update(0.0, ORIGIN, frame(BOX))
    short = along(BOX, 0.6)                      # something in front of it: it is hidden, not free
    above = along((3.0, 0.0, 0.30), 1.5)         # 3.4 deg higher: passes over the box
    beside = along((3.0, 0.3, 0.12), 1.5)        # 5.7 deg to the side
    for i in range(1, 4):
        up = m.update(0.1 * i, ORIGIN, frame(short, above, beside))
        assert up.n_cleared_ray == 0
    assert remembered_near(m, ORIGIN, BOX[:2]) == 1


def test_the_clearing_ray_must_go_past_the_point_by_the_margin() -> None:
    m = memory(clear_margin_m=0.1)
    box = (2.97, 0.0, 0.12)  # near a cell's far edge: the returns behind it fall in the next cell
    m.update(0.0, ORIGIN, frame(box))
    d = float(np.linalg.norm(np.asarray(box) - SENSOR))
    up = m.update(0.1, ORIGIN, frame(along(box, (d + 0.05) / d)))   # 5 cm past: the box's own depth
    assert up.n_cleared_ray == 0 and remembered_near(m, ORIGIN, box[:2]) == 1
    up = m.update(0.2, ORIGIN, frame(along(box, (d + 0.2) / d)))    # 20 cm past: through it
    assert up.n_cleared_ray == 2 and remembered_near(m, ORIGIN, box[:2]) == 0


def test_age_clears_what_no_ray_reaches() -> None:
    m = memory(max_age_s=5.0)
    m.update(0.0, ORIGIN, frame(BOX))
    pose = Pose2D(2.0, 0.0, 0.0)
    m.update(4.9, pose, frame())
    assert remembered_near(m, pose, (1.0, 0.0)) == 1
    up = m.update(5.2, pose, frame())
    # the box and the first frame's wall behind (at another odom place) are too old
    assert up.n_cleared_age == 2 and len(m) == 1
    assert remembered_near(m, pose, (1.0, 0.0)) == 0


def test_seeing_a_point_again_renews_its_age() -> None:
    m = memory(max_age_s=5.0)
    for t in (0.0, 4.0, 8.0):
        m.update(t, ORIGIN, frame(BOX))
    m.update(12.0, Pose2D(2.0, 0.0, 0.0), frame())
    assert remembered_near(m, Pose2D(2.0, 0.0, 0.0), (1.0, 0.0)) == 1


def test_registered_points_are_not_remembered_but_their_rays_clear() -> None:
    m = memory()
    person = np.array([[2.0, 0.5, 1.0], [2.0, 0.5, 0.5]])
    pts = frame(person)
    reg = np.zeros(len(pts), dtype=bool)
    reg[:2] = True
    m.update(0.0, ORIGIN, pts, reg)
    assert remembered_near(m, ORIGIN, (2.0, 0.5), tol=0.01) == 0
    # a remembered box behind a person: the person's return is short of it, nothing is cleared
    m.update(0.1, ORIGIN, frame(BOX))
    reg2 = np.zeros(2, dtype=bool)
    reg2[0] = True
    m.update(0.2, ORIGIN, np.concatenate([along(BOX, 0.5).reshape(1, 3), WALL_BEHIND]), reg2)
    assert remembered_near(m, ORIGIN, BOX[:2]) == 1
    # a person's return behind it passes through it: cleared, though the person is not remembered
    reg3 = np.array([True, False])
    m.update(0.3, ORIGIN, np.concatenate([along(BOX, 1.5).reshape(1, 3), WALL_BEHIND]), reg3)
    assert remembered_near(m, ORIGIN, BOX[:2]) == 0
    assert len(m) == 1


def test_points_outside_the_band_are_not_obstacles_but_drops_are() -> None:
    m = memory(drop_threshold_m=0.08)
    ground = (4.0, 0.0, 0.0)
    high = (3.0, 1.0, 2.5)        # above costmap.max_height_m (1.8 m)
    hole = (3.0, -1.0, -0.3)      # the floor of a hole
    kerb = (3.0, -2.0, -0.05)     # within the drop threshold: not a drop
    m.update(0.0, ORIGIN, frame(ground, high, hole, kerb))
    assert remembered_near(m, ORIGIN, ground[:2]) == 0
    assert remembered_near(m, ORIGIN, high[:2]) == 0
    assert remembered_near(m, ORIGIN, kerb[:2]) == 0
    assert remembered_near(m, ORIGIN, hole[:2]) == 1
    # and where its ray went below the ground: f = 0.45 / 0.75 of the way, just below z = 0
    assert m.voxels_drop.sum() == 2
    assert np.any(np.all(np.isclose(m.voxels_xyz, [1.8, -0.6, -0.08]), axis=1))
    assert remembered_near(m, ORIGIN, (1.8, -0.6)) == 1
    crossing = m.voxels_xyz[np.argmin(np.hypot(m.voxels_xyz[:, 0] - 1.8, m.voxels_xyz[:, 1] + 0.6)), :2]
    assert m.view(ORIGIN).cell_state(np.array([hole[:2], crossing])).tolist() == [OBSTACLE, OBSTACLE]


def test_drops_are_not_ray_cleared_and_always_join_the_cycle() -> None:
    m = memory()
    hole = (3.0, -1.0, -0.3)
    m.update(0.0, ORIGIN, frame(hole))
    # seen again: its points are not among the frame's band points, so they are still handed on
    assert remembered_near(m, ORIGIN, hole[:2]) == 1
    assert len(m.remembered_xy(ORIGIN)) == 2
    # a ray through both, deeper into the hole: missing ground stays missing
    up = m.update(0.1, ORIGIN, frame(along(hole, 1.2)))
    assert up.n_cleared_ray == 0
    assert remembered_near(m, ORIGIN, hole[:2]) == 1 and remembered_near(m, ORIGIN, (1.8, -0.6)) >= 1
    # while an obstacle seen in this frame is not handed on twice
    m2 = memory()
    m2.update(0.0, ORIGIN, frame(BOX))
    assert remembered_near(m2, ORIGIN, BOX[:2]) == 1 and len(m2.remembered_xy(ORIGIN)) == 0


def test_self_filter_points_are_not_remembered() -> None:
    s = from_mapping(StackSettings, {"reflex_zone": {"self_filter_radius_m": 0.3}})
    m = ObstacleMemory.from_settings(s)
    m.update(0.0, ORIGIN, frame((0.2, 0.0, 0.3)))
    assert len(m) == 1  # the wall behind only


def test_remembered_points_move_with_the_pose_in_the_robot_frame() -> None:
    m = memory()
    p = (3.0, 1.0, 0.12)
    m.update(0.0, ORIGIN, frame(p))
    pose = Pose2D(1.0, 0.0, math.pi / 2)  # 1 m on, turned left: the point is 1 m ahead, 2 m right
    m.update(0.1, pose, np.zeros((0, 3)))
    xy = m.remembered_xy(pose, 10.0)
    assert xy.shape == (2, 2) or xy.shape == (1, 2)
    hit = np.hypot(xy[:, 0] - 1.0, xy[:, 1] + 2.0) < 1e-9
    assert hit.sum() == 1
    # and the odom copy is where it was seen
    assert np.allclose(m.voxels_xyz[np.argmin(np.abs(m.voxels_xyz[:, 2] - 0.12))], p)


def test_the_pose_of_the_frame_places_its_points_in_odom() -> None:
    m = memory()
    pose = Pose2D(5.0, -2.0, math.pi)  # facing -x
    m.update(0.0, pose, frame((2.0, 0.5, 0.3)))
    # 2 m ahead (-x) and 0.5 m left (-y) of (5, -2)
    assert np.any(np.all(np.isclose(m.voxels_xyz, [3.0, -2.5, 0.3]), axis=1))


def test_the_rolling_window_forgets_what_is_far_behind() -> None:
    m = memory(window_m=10.0)
    m.update(0.0, ORIGIN, frame(BOX))
    m.update(0.1, Pose2D(9.0, 0.0, 0.0), frame())
    assert remembered_near(m, Pose2D(9.0, 0.0, 0.0), (-6.0, 0.0)) == 0
    # and points beyond the window are never taken
    m2 = memory(window_m=10.0)
    m2.update(0.0, ORIGIN, np.array([[7.0, 0.0, 1.0]]))
    assert len(m2) == 0


def test_cell_state_codes() -> None:
    m = memory()
    ground = (5.0, 0.0, 0.0)
    m.update(0.0, ORIGIN, frame(BOX, ground))
    view = m.view(ORIGIN)
    # the box, the ground return, a cell the ray to it crossed below 5 cm, one it crossed higher, far away
    xy = np.array([[3.0, 0.0], [5.0, 0.0], [4.75, 0.0], [3.9, 0.0], [0.0, 6.0]])
    assert view.cell_state(xy).tolist() == [OBSTACLE, FREE, FREE, UNKNOWN, UNKNOWN]
    assert view.cell_state(xy).dtype == np.int8
    assert view.resolution_m == pytest.approx(0.1)
    # the same cells seen from another pose: the robot frame moves, the cells do not
    pose = Pose2D(1.0, 1.0, math.pi / 2)
    moved = m.view(pose)
    assert moved.cell_state(np.array([[-0.95, -2.05], [-0.95, -4.05]])).tolist() == [OBSTACLE, FREE]
    # marked free: the disc becomes seen free, a remembered obstacle in it stays an obstacle
    n = view.mark_free_disc((3.0, 0.0), 0.5)
    assert n > 50
    assert view.cell_state(np.array([[3.0, 0.0], [3.0, 0.4], [3.0, 0.7]])).tolist() == [OBSTACLE, FREE, UNKNOWN]
    # non-finite queries are unknown
    assert view.cell_state(np.array([[math.nan, 0.0]])).tolist() == [UNKNOWN]


def test_seen_free_expires() -> None:
    m = memory(free_max_age_s=2.0)
    m.update(0.0, ORIGIN, frame((5.0, 0.0, 0.0)))
    m.update(1.9, ORIGIN, frame())
    assert m.view(ORIGIN).cell_state(np.array([[5.0, 0.0]]))[0] == FREE
    m.update(2.1, ORIGIN, frame())
    assert m.view(ORIGIN).cell_state(np.array([[5.0, 0.0]]))[0] == UNKNOWN
    assert m.view(ORIGIN).free_time(np.array([[5.0, 0.0]]))[0] == 0.0


def test_reset_forgets_everything() -> None:
    m = memory()
    m.update(5.0, ORIGIN, frame(BOX, (5.0, 0.0, 0.0)))
    m.reset()
    assert len(m) == 0 and m.time_s is None
    assert m.view(ORIGIN).cell_state(np.array([[3.0, 0.0], [5.0, 0.0]])).tolist() == [UNKNOWN, UNKNOWN]
    m.update(0.0, ORIGIN, frame())  # time may start again after a reset


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"time_s": math.nan}, "time_s"),
    ({"pose": Pose2D(math.nan, 0.0, 0.0)}, "pose"),
    ({"points_xyz": np.zeros((3, 5))}, "points_xyz"),
    ({"points_xyz": None}, "points_xyz"),
    ({"registered": np.zeros(3, dtype=bool)}, "registered"),
])
def test_bad_input_is_refused_naming_the_field(kwargs: dict[str, object], field: str) -> None:
    m = memory()
    args: dict[str, object] = {"time_s": 0.0, "pose": ORIGIN, "points_xyz": frame(BOX), "registered": None}
    args.update(kwargs)
    with pytest.raises(InputError) as err:
        m.update(**args)  # type: ignore[arg-type]
    assert err.value.field == field
    assert len(m) == 0


def test_time_going_backwards_is_refused_and_changes_nothing() -> None:
    m = memory()
    m.update(1.0, ORIGIN, frame(BOX))
    with pytest.raises(InputError) as err:
        m.update(0.5, ORIGIN, frame(along(BOX, 1.5)))
    assert err.value.field == "time_s"
    assert remembered_near(m, ORIGIN, BOX[:2]) == 1


def test_nonfinite_rows_are_dropped() -> None:
    m = memory()
    m.update(0.0, ORIGIN, frame(BOX, (math.nan, 0.0, 0.3), (math.inf, 1.0, 0.3)))
    assert len(m) == 2


def test_mark_free_disc_refuses_bad_arguments() -> None:
    m = memory()
    with pytest.raises(InputError) as err:
        m.mark_free_disc((math.nan, 0.0), 1.0)
    assert err.value.field == "center_xy_odom"
    with pytest.raises(InputError) as err:
        m.mark_free_disc((0.0, 0.0), -1.0)
    assert err.value.field == "radius_m"
    with pytest.raises(InputError) as err:
        m.view(ORIGIN).cell_state(np.zeros((3, 3)))
    assert err.value.field == "xy_robot"


# -- the remembered rows of ObstaclePoints ---------------------------------------------------------------

def test_remembered_rows_join_the_obstacle_points() -> None:
    cloud = np.array([[1.0, 0.0, 0.5], [2.0, 1.0, 0.5], [3.0, 0.0, 2.5]])
    mask = np.array([True, False, False])
    op = ObstaclePoints.build(cloud, mask, min_height_m=0.05, max_height_m=1.8)
    both = op.with_remembered(np.array([[0.8, 0.1], [math.nan, 0.0], [1.2, -0.1]]))
    assert len(both) == 4 and both.n_remembered == 2
    assert both.rows.tolist() == [0, 1, -1, -1]
    assert both.remembered.tolist() == [False, False, True, True]
    assert both.registered.tolist() == [True, False, False, False]
    assert both.matches(cloud, mask, 0.05, 1.8, 0.0)
    assert np.allclose(both.r2[2:], [0.65, 1.45])
    person = np.array([[1.0, 0.0, 0.0, 0.0, 0.1, 0.0]])  # explains the flagged point, not the remembered ones
    assert both.registered_at(np.arange(4), person, 0.0).tolist() == [True, False, False, False]
    assert "2 remembered" in repr(both)
    assert op.with_remembered(np.zeros((0, 2))) is op
    with pytest.raises(InputError):
        op.with_remembered(np.zeros((2, 3)))


def test_above_the_sensor_only_hidden_voxels_are_handed_on() -> None:
    m = memory()
    head = (3.0, 0.0, 1.6)     # a person's head, unregistered: the rays past it go to the sky
    low = (3.0, 1.0, 0.12)
    m.update(0.0, ORIGIN, frame(head, low))
    m.update(0.1, ORIGIN, frame())
    assert np.any(np.all(np.isclose(m.voxels_xyz, head), axis=1))  # remembered (no ray cleared it) ...
    xy = m.remembered_xy(ORIGIN)
    assert not np.any(np.hypot(xy[:, 0] - 3.0, xy[:, 1]) < 1e-9)  # ... but not handed on
    assert np.any(np.hypot(xy[:, 0] - 3.0, xy[:, 1] - 1.0) < 1e-9)  # below the sensor: handed on
    # hidden behind something nearer: handed on
    m.update(0.2, ORIGIN, frame(along(head, 0.5)))
    xy = m.remembered_xy(ORIGIN)
    assert np.any(np.hypot(xy[:, 0] - 3.0, xy[:, 1]) < 1e-9)


def test_the_trail_of_an_unregistered_moving_thing_is_cleared_by_rays() -> None:
    """A person nobody tracks walks across 3 m ahead; the ground behind each place they left shows it free."""
    from g2nav_safe.sim.lidar import Lidar, LidarSpec
    from g2nav_safe.sim.shapes import DynamicShapes
    from g2nav_safe.sim.world import World

    lidar = Lidar(LidarSpec(range_noise_m=0.0, dropout_prob=0.0), np.random.default_rng(0))
    world = World(())
    m = memory()
    start_y, speed = -3.0, 1.2
    for i in range(60):
        t = 0.1 * i
        shapes = DynamicShapes(xy=np.array([[3.0, start_y + speed * t]]), radius_m=np.array([0.25]),
                               z_m=np.array([[0.0, 1.75]]), velocity_xy=np.array([[0.0, speed]]),
                               kind=("person",), label=("person",), owner=np.array([0]))
        m.update(t, ORIGIN, lidar.scan(world, ORIGIN, shapes).points_xyz)  # no mask: unregistered
    # the person is now at y = +4.1: where they walked (y in [-2.5, 2.5]), nothing below the sensor is left
    xyz = m.voxels_xyz
    trail = (np.abs(xyz[:, 0] - 3.0) < 0.5) & (np.abs(xyz[:, 1]) < 2.5) & (xyz[:, 2] < 0.45)
    assert not trail.any(), xyz[trail]
    # and the cycle is handed nothing of the trail
    xy = m.remembered_xy(ORIGIN)
    assert not ((np.abs(xy[:, 0] - 3.0) < 0.5) & (np.abs(xy[:, 1]) < 2.5)).any()
    assert m.last_update is not None and m.last_update.n_voxels > 0  # the person itself is remembered


def test_a_ground_ray_vouches_only_for_the_ground_just_before_its_return() -> None:
    # a ground return 5 m ahead: its ray is below the band's bottom (0.05 m) over its last ~0.4 m,
    # but a hole there would look the same; only the last free_ray_span_m count as seen free
    m = memory(free_ray_span_m=0.2)
    m.update(0.0, ORIGIN, frame((5.0, 0.0, 0.0)))
    states = m.view(ORIGIN).cell_state(np.array([[5.0, 0.0], [4.65, 0.0]]))
    assert states.tolist() == [FREE, UNKNOWN]
    wide = memory(free_ray_span_m=0.5)
    wide.update(0.0, ORIGIN, frame((5.0, 0.0, 0.0)))
    assert wide.view(ORIGIN).cell_state(np.array([[4.65, 0.0]]))[0] == FREE
