"""Regulated Pure Pursuit: geometry, regulations, limits and the follower."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from g2nav_safe.config import PurePursuitSettings, RobotSettings
from g2nav_safe.errors import ConfigError, InputError
from g2nav_safe.types import ZERO_TWIST, Trajectory, Twist2D
from planners.pure_pursuit import (
    PurePursuit,
    PursuitMode,
    brake_ramp,
    candidate_command,
    clamp_twist,
    cost_speed_limit,
    curvature_speed_limit,
    curvature_to_point,
    goal_speed_limit,
    lookahead_distance,
    lookahead_point,
    rate_limit,
)

PP = PurePursuitSettings()
UNICYCLE = RobotSettings()
HOLONOMIC = RobotSettings(model="holonomic")
DT = 0.1
TOL = 1e-9


# ----------------------------------------------------------------- scenes


def straight_ahead(length_m: float = 5.0, speed_mps: float = 1.0) -> Trajectory:
    """Straight path along +x from the robot, planned at ``speed_mps``."""
    dt = 0.2
    n = round(length_m / (speed_mps * dt)) + 1
    xy = np.column_stack([np.arange(n) * speed_mps * dt, np.zeros(n)])
    return Trajectory.from_xy(xy, dt)


def arc(radius_m: float, left: bool = True, length_m: float = 3.0, speed_mps: float = 1.0) -> Trajectory:
    """Circular arc from the robot, tangent to its heading, densely sampled."""
    s = np.linspace(0.0, length_m, 301)
    sign = 1.0 if left else -1.0
    xy = np.column_stack([radius_m * np.sin(s / radius_m), sign * radius_m * (1 - np.cos(s / radius_m))])
    traj = Trajectory.from_xy(xy, 0.2)
    return Trajectory(traj.poses, traj.times_s, np.full(len(traj), speed_mps))


def from_points(xy, speed_mps: float = 1.0, theta: float | None = None) -> Trajectory:
    xy = np.asarray(xy, dtype=float)
    traj = Trajectory.from_xy(xy, 0.2)
    poses = traj.poses.copy()
    if theta is not None:
        poses[:, 2] = theta
    return Trajectory(poses, traj.times_s, np.full(len(traj), speed_mps))


def run(pp: PurePursuit, traj: Trajectory | None, cycles: int = 60, **kw) -> list[Twist2D]:
    """Run the follower for ``cycles`` with the measured twist equal to the last command."""
    out: list[Twist2D] = []
    measured = ZERO_TWIST
    for _ in range(cycles):
        measured = pp.compute(traj, measured, DT, **kw)
        out.append(measured)
    return out


def moving_follower(v: float = 1.0, robot: RobotSettings = UNICYCLE) -> PurePursuit:
    """A follower whose last command is straight ahead at ``v``."""
    pp = PurePursuit(PP, robot)
    cmds = run(pp, straight_ahead(speed_mps=v), cycles=40)
    assert cmds[-1].v == pytest.approx(v)
    return pp


# ----------------------------------------------------------------- geometry


def test_lookahead_distance_scales_with_speed_and_is_clamped():
    assert lookahead_distance(1.0, PP) == pytest.approx(1.0)
    assert lookahead_distance(-1.2, PP) == pytest.approx(1.2)
    assert lookahead_distance(0.0, PP) == PP.min_lookahead_m
    assert lookahead_distance(10.0, PP) == PP.max_lookahead_m
    assert lookahead_distance(math.nan, PP) == PP.min_lookahead_m


def test_lookahead_point_interpolates_on_the_segment_crossing_the_circle():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(lookahead_point(path, 1.5), [1.5, 0.0], atol=1e-12)
    diagonal = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    np.testing.assert_allclose(lookahead_point(diagonal, 2.0), [math.sqrt(2), math.sqrt(2)], atol=1e-12)


@st.composite
def outgoing_polylines(draw):
    """A polyline from the origin whose last point is outside ``radius``; and the radius."""
    n = draw(st.integers(2, 12))
    steps = draw(st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)), min_size=n, max_size=n))
    xy = np.vstack([[0.0, 0.0], np.cumsum(np.array(steps), axis=0)])
    far = float(np.max(np.hypot(xy[:, 0], xy[:, 1])))
    radius = draw(st.floats(0.05, 3.0))
    if far <= radius + 1e-3:
        xy = np.vstack([xy, [radius + 1.0, 0.0]])
    return xy, radius


def _distance_to_polyline(point, xy) -> float:
    best = math.inf
    for p, q in itertools.pairwise(xy):
        d = q - p
        t = 0.0 if d @ d == 0 else float(np.clip((point - p) @ d / (d @ d), 0.0, 1.0))
        best = min(best, float(np.hypot(*(p + t * d - point))))
    return best


@settings(deadline=None)
@given(outgoing_polylines())
@example((np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.0], [3.0, 0.0]]), 1.0))  # repeated point
def test_lookahead_point_is_on_the_path_at_exactly_the_lookahead_distance(case):
    xy, radius = case
    point = lookahead_point(xy, radius)
    assert math.hypot(*point) == pytest.approx(radius, rel=1e-9, abs=1e-9)
    assert _distance_to_polyline(point, xy) < 1e-9


def test_lookahead_point_is_the_last_point_when_the_path_lies_inside_the_circle():
    path = np.array([[0.0, 0.0], [0.3, 0.1], [0.5, 0.2]])
    np.testing.assert_array_equal(lookahead_point(path, 1.0), [0.5, 0.2])


def test_lookahead_search_starts_at_the_path_point_nearest_the_robot():
    # The path first leaves the circle behind the robot, then returns next to it.
    path = np.array([[0.5, 0.0], [-1.5, 0.0], [-1.5, 0.1], [0.05, 0.1], [3.0, 0.1]])
    np.testing.assert_allclose(lookahead_point(path, 1.0), [math.sqrt(1 - 0.01), 0.1], atol=1e-12)


def test_lookahead_point_is_the_nearest_point_when_the_path_is_outside_the_circle():
    path = np.array([[2.0, 3.0], [2.0, 2.0], [3.0, 2.0]])
    np.testing.assert_array_equal(lookahead_point(path, 0.5), [2.0, 2.0])


def test_lookahead_point_rejects_malformed_input():
    with pytest.raises(InputError):
        lookahead_point(np.zeros((0, 2)), 1.0)
    with pytest.raises(InputError):
        lookahead_point(np.array([[0.0, math.nan]]), 1.0)
    with pytest.raises(InputError):
        lookahead_point(np.zeros((2, 2)), math.nan)


def test_curvature_to_point_is_that_of_the_arc_through_the_point():
    assert curvature_to_point(np.array([2.0, 0.0])) == 0.0
    assert curvature_to_point(np.array([0.0, 0.0])) == 0.0
    # Every point of the circle of radius R tangent to the heading has k = 1/R.
    radius = 2.0
    for angle in (0.3, 1.0, 2.5):
        point = np.array([radius * math.sin(angle), radius * (1 - math.cos(angle))])
        assert curvature_to_point(point) == pytest.approx(1.0 / radius)
        assert curvature_to_point(point * [1.0, -1.0]) == pytest.approx(-1.0 / radius)


# ----------------------------------------------------------------- regulation


def test_curvature_limit_scales_speed_by_radius_below_the_minimum_radius():
    assert curvature_speed_limit(1.0 / 0.45, 1.0, 0.9) == pytest.approx(0.5)
    assert curvature_speed_limit(-1.0 / 0.45, 1.0, 0.9) == pytest.approx(0.5)
    assert curvature_speed_limit(1.0 / 2.0, 1.0, 0.9) == 1.0
    assert curvature_speed_limit(0.0, 1.0, 0.9) == 1.0
    assert curvature_speed_limit(5.0, 1.0, 0.0) == 1.0  # disabled
    assert curvature_speed_limit(math.inf, 1.0, 0.9) == 0.0


def test_cost_limit_slows_above_threshold_and_keeps_the_floor():
    assert cost_speed_limit(3.0, 1.0, 4.0, 0.08, 0.15) == 1.0
    assert cost_speed_limit(14.0, 1.0, 4.0, 0.08, 0.15) == pytest.approx(1.0 / 1.8)
    assert cost_speed_limit(1e6, 1.0, 4.0, 0.08, 0.15) == 0.15
    assert cost_speed_limit(math.inf, 1.0, 4.0, 0.08, 0.15) == 0.15
    assert cost_speed_limit(math.nan, 1.0, 4.0, 0.08, 0.15) == 0.15
    # the floor never lifts the limit above v_max
    assert cost_speed_limit(1e6, 0.1, 4.0, 0.08, 0.15) == 0.1


def test_goal_limit_slows_linearly_inside_the_slowdown_distance():
    assert goal_speed_limit(2.0, 1.0, 1.0, 0.15) == 1.0
    assert goal_speed_limit(math.inf, 1.0, 1.0, 0.15) == 1.0
    assert goal_speed_limit(0.5, 1.0, 1.0, 0.15) == pytest.approx(0.5)
    assert goal_speed_limit(0.05, 1.0, 1.0, 0.15) == 0.15
    assert goal_speed_limit(0.05, 1.0, 0.0, 0.15) == 1.0  # disabled


# ----------------------------------------------------------------- limits


def test_rate_limit_brakes_through_zero_then_accelerates():
    # 0.1 m/s left at 2.5 m/s^2 takes 0.04 s; the other 0.06 s accelerate at 1 m/s^2.
    out = rate_limit(Twist2D(0.1, 0.0), Twist2D(-1.0, 0.0), DT, RobotSettings(max_reverse_mps=1.0))
    assert out.v == pytest.approx(-0.06)


def test_rate_limit_emergency_returns_the_target_unchanged():
    target = Twist2D(0.0, 0.3)
    assert rate_limit(Twist2D(1.0, -1.0), target, DT, UNICYCLE, emergency=True) == target


def test_rate_limit_gives_zero_for_nonfinite_or_negative_time():
    assert rate_limit(Twist2D(1.0, 0.0), Twist2D(1.0, 0.0), math.nan, UNICYCLE) == ZERO_TWIST
    assert rate_limit(Twist2D(1.0, 0.0), Twist2D(1.0, 0.0), -0.1, UNICYCLE) == ZERO_TWIST
    assert rate_limit(Twist2D(math.nan, 0.0), Twist2D(1.0, 0.0), DT, UNICYCLE) == ZERO_TWIST
    assert rate_limit(Twist2D(1.0, 0.0), Twist2D(1.0, math.inf), DT, UNICYCLE) == ZERO_TWIST


speeds = st.floats(-3.0, 3.0)
rates = st.floats(-5.0, 5.0)


@settings(deadline=None)
@given(prev=st.tuples(speeds, rates, speeds), target=st.tuples(speeds, rates, speeds),
       dt=st.floats(0.0, 1.0))
@example(prev=(1.0, 0.0, 0.0), target=(0.0, 0.0, 1.0), dt=0.1)
@example(prev=(0.5, 0.0, 0.0), target=(-0.5, 0.0, 0.0), dt=0.3)
def test_rate_limit_respects_accel_decel_and_angular_accel(prev, target, dt):
    robot = HOLONOMIC
    p, t = Twist2D(*prev), Twist2D(*target)
    out = rate_limit(p, t, dt, robot)
    # the speed can neither fall faster than max_decel nor rise faster than max_accel
    assert out.speed >= p.speed - robot.max_decel_mps2 * dt - TOL
    assert out.speed <= p.speed + robot.max_accel_mps2 * dt + TOL
    step = math.hypot(out.v - p.v, out.vy - p.vy)
    assert step <= max(robot.max_accel_mps2, robot.max_decel_mps2) * dt + TOL
    assert abs(out.omega - p.omega) <= robot.max_angular_accel_rps2 * dt + TOL
    # it moves towards the target and gets there when given time
    assert step <= math.hypot(t.v - p.v, t.vy - p.vy) + TOL
    if dt == 1.0:
        far = rate_limit(p, t, 100.0, robot)
        assert far == pytest.approx(t)


def test_clamp_twist_keeps_curvature_when_it_slows_a_unicycle():
    out = clamp_twist(Twist2D(2.0, 1.0, 0.7), UNICYCLE, 0.5)
    assert out == Twist2D(0.5, 0.25, 0.0)
    # the yaw-rate clip alone does not slow the robot
    assert clamp_twist(Twist2D(0.5, 3.0), UNICYCLE, math.inf) == Twist2D(0.5, UNICYCLE.max_angular_rps)


def test_clamp_twist_speed_limit_also_caps_reversing():
    robot = RobotSettings(max_reverse_mps=0.5)
    assert clamp_twist(Twist2D(-1.0, 0.0), robot, math.inf).v == -0.5
    assert clamp_twist(Twist2D(-1.0, 0.0), robot, 0.2).v == -0.2
    assert clamp_twist(Twist2D(-1.0, 0.0), UNICYCLE, math.inf).v == 0.0


def test_clamp_twist_scales_holonomic_velocity_along_its_direction():
    out = clamp_twist(Twist2D(3.0, 0.0, 4.0), HOLONOMIC, 0.5)
    assert out.speed == pytest.approx(0.5)
    assert out.vy / out.v == pytest.approx(4.0 / 3.0)


@pytest.mark.parametrize("twist, limit", [
    (Twist2D(math.nan, 0.0), 1.0), (Twist2D(0.5, math.nan), 1.0), (Twist2D(0.5, 0.0, math.inf), 1.0),
    (Twist2D(0.5, 0.2), math.nan),
])
def test_clamp_twist_gives_zero_for_nan_input(twist, limit):
    assert clamp_twist(twist, UNICYCLE, limit) == ZERO_TWIST
    assert clamp_twist(twist, HOLONOMIC, limit) == ZERO_TWIST


big = st.floats(-1e6, 1e6)


@settings(deadline=None)
@given(t=st.tuples(big, big, big), limit=st.one_of(st.floats(-1.0, 10.0), st.just(math.inf)),
       holonomic=st.booleans())
@example(t=(0.3, 0.0, 0.1), limit=0.1 * 3, holonomic=True)
def test_clamp_twist_never_exceeds_the_limits(t, limit, holonomic):
    robot = HOLONOMIC if holonomic else RobotSettings(max_reverse_mps=0.3)
    out = clamp_twist(Twist2D(*t), robot, limit)
    cap = min(robot.max_speed_mps, max(limit, 0.0))
    assert out.speed <= cap
    assert out.v >= -robot.max_reverse_mps
    assert abs(out.omega) <= robot.max_angular_rps
    if not holonomic:
        assert out.vy == 0.0


# ----------------------------------------------------------------- follower: unicycle


def test_straight_path_gives_zero_yaw_rate_and_speed_at_the_limit():
    pp = PurePursuit(PP, UNICYCLE)
    cmds = run(pp, straight_ahead(), speed_limit_mps=0.6)
    assert cmds[-1] == Twist2D(0.6, 0.0, 0.0)
    assert all(c.omega == 0.0 for c in cmds)
    assert pp.mode is PursuitMode.TRACK
    # without a guard limit it reaches the robot's maximum
    assert run(PurePursuit(PP, UNICYCLE), straight_ahead())[-1].v == pytest.approx(UNICYCLE.max_speed_mps)


def test_planned_speed_near_the_lookahead_bounds_the_speed():
    cmds = run(PurePursuit(PP, UNICYCLE), straight_ahead(speed_mps=0.4))
    assert cmds[-1].v == pytest.approx(0.4)


@pytest.mark.parametrize("left", [True, False])
def test_curve_turns_the_robot_towards_its_side(left):
    last = run(PurePursuit(PP, UNICYCLE), arc(3.0, left=left))[-1]
    assert last.v > 0.5
    assert (last.omega > 0.1) if left else (last.omega < -0.1)
    assert last.omega / last.v == pytest.approx((1.0 if left else -1.0) / 3.0, rel=1e-2)


def test_curvature_limit_slows_on_tight_curves():
    wide = run(PurePursuit(PP, UNICYCLE), arc(5.0))[-1]
    tight = run(PurePursuit(PP, UNICYCLE), arc(0.5))[-1]
    assert wide.v == pytest.approx(1.0)
    # r = 0.5 < r_min = 0.9: v = v_max * r / r_min
    assert tight.v == pytest.approx(0.5 / PP.regulated_min_radius_m, rel=1e-2)
    assert tight.omega == pytest.approx(tight.v / 0.5, rel=1e-2)


def test_high_cost_ahead_slows_the_robot():
    clear = run(PurePursuit(PP, UNICYCLE), straight_ahead(), cost_ahead=0.0)[-1]
    costly = run(PurePursuit(PP, UNICYCLE), straight_ahead(), cost_ahead=14.0)[-1]
    assert clear.v == pytest.approx(1.0)
    assert costly.v == pytest.approx(1.0 / 1.8)


def test_goal_approach_slows_and_stops_within_tolerance():
    near = run(PurePursuit(PP, UNICYCLE), straight_ahead(), goal_distance_m=0.5)[-1]
    assert near.v == pytest.approx(0.5)
    pp = moving_follower(1.0)
    cmds = run(pp, straight_ahead(), cycles=5, goal_distance_m=PP.goal_tolerance_m * 0.5)
    assert pp.mode is PursuitMode.GOAL
    assert cmds[-1] == ZERO_TWIST
    assert cmds[0].v == pytest.approx(1.0 - UNICYCLE.max_decel_mps2 * DT)  # ramped, not cut


@pytest.mark.parametrize("end, sign", [((-3.0, 0.5), 1.0), ((-3.0, -0.5), -1.0), ((0.3, 3.0), 1.0)])
def test_point_behind_or_far_aside_rotates_in_place(end, sign):
    traj = from_points(np.linspace([0.0, 0.0], end, 40))
    pp = PurePursuit(PP, UNICYCLE)
    cmds = run(pp, traj, cycles=20)
    assert pp.mode is PursuitMode.ROTATE
    assert all(c.v == 0.0 for c in cmds)
    expected = sign * PP.rotate_in_place_fraction * UNICYCLE.max_angular_rps
    assert cmds[-1].omega == pytest.approx(expected)
    # the yaw rate ramps up at the angular acceleration limit
    assert abs(cmds[0].omega) == pytest.approx(UNICYCLE.max_angular_accel_rps2 * DT)


def test_rotate_in_place_threshold_is_configurable():
    # the path leaves the lookahead circle at a bearing of about 70 degrees
    traj = from_points(np.linspace([0.0, 0.0], [1.0, 2.75], 40))
    assert run(PurePursuit(PP, UNICYCLE), traj)[-1].v == 0.0
    wide = PurePursuitSettings(rotate_in_place_angle_rad=math.radians(80.0))
    last = run(PurePursuit(wide, UNICYCLE), traj)[-1]
    assert last.v > 0.0 and last.omega > 0.0


def test_rotate_in_place_settings_are_validated():
    with pytest.raises(ConfigError):
        PurePursuitSettings(rotate_in_place_angle_rad=2.0)  # beyond pi/2 a point behind would be chased forward
    with pytest.raises(ConfigError):
        PurePursuitSettings(rotate_in_place_fraction=0.0)


def test_rate_limits_are_respected_over_a_sequence():
    rng = np.random.default_rng(7)
    robot = UNICYCLE
    pp = PurePursuit(PP, robot)
    scenes = [straight_ahead(), arc(0.6), arc(1.5, left=False), None,
              from_points(np.linspace([0.0, 0.0], [-2.0, 1.0], 30)), straight_ahead(speed_mps=0.3)]
    prev = ZERO_TWIST
    traj = scenes[0]
    for i in range(300):
        if i % 7 == 0:
            traj = scenes[int(rng.integers(len(scenes)))]
        cmd = pp.compute(traj, prev, DT, cost_ahead=float(rng.uniform(0, 20)))
        speeding_up = abs(cmd.v) > abs(prev.v) and cmd.v * prev.v >= 0
        allowed = (robot.max_accel_mps2 if speeding_up else robot.max_decel_mps2) * DT
        assert abs(cmd.v - prev.v) <= allowed + TOL
        assert abs(cmd.omega - prev.omega) <= robot.max_angular_accel_rps2 * DT + TOL
        prev = cmd


def test_emergency_stop_is_immediate():
    pp = moving_follower(1.0)
    out = pp.compute(straight_ahead(), Twist2D(1.0, 0.0), DT, speed_limit_mps=0.0, emergency=True)
    assert out == ZERO_TWIST
    assert pp.mode is PursuitMode.HALT


def test_brake_ramps_down_at_max_decel_and_never_rises():
    pp = moving_follower(1.0)
    cmds = run(pp, straight_ahead(), cycles=8, speed_limit_mps=0.0, hard_limit=False)
    decel_step = UNICYCLE.max_decel_mps2 * DT
    expected = [max(1.0 - decel_step * (i + 1), 0.0) for i in range(8)]
    np.testing.assert_allclose([c.v for c in cmds], expected, atol=1e-12)
    assert cmds[-1] == ZERO_TWIST


def test_hard_limit_caps_the_speed_at_once():
    pp = moving_follower(1.0)
    out = pp.compute(straight_ahead(), Twist2D(1.0, 0.0), DT, speed_limit_mps=0.3)
    assert out.v == pytest.approx(0.3)


def test_soft_limit_from_below_never_rises_above_the_limit():
    cmds = run(PurePursuit(PP, UNICYCLE), straight_ahead(), speed_limit_mps=0.35, hard_limit=False)
    assert max(c.v for c in cmds) <= 0.35
    assert cmds[-1].v == pytest.approx(0.35)


def test_missing_trajectory_ramps_to_rest_unless_emergency():
    pp = moving_follower(1.0)
    first = pp.compute(None, Twist2D(1.0, 0.0), DT)
    assert first.v == pytest.approx(1.0 - UNICYCLE.max_decel_mps2 * DT)
    assert pp.mode is PursuitMode.IDLE
    assert pp.compute(None, first, DT, emergency=True) == ZERO_TWIST


def test_reset_starts_the_ramp_from_the_measured_twist():
    pp = moving_follower(1.0)
    pp.reset()
    assert pp.last_command is None
    out = pp.compute(straight_ahead(), Twist2D(0.2, 0.0), DT)
    assert out.v == pytest.approx(0.2 + UNICYCLE.max_accel_mps2 * DT)


@pytest.mark.parametrize("kwargs", [
    {"measured": Twist2D(math.nan, 0.0)},
    {"dt_s": math.nan},
    {"dt_s": -0.1},
    {"speed_limit_mps": math.nan},
    {"cost_ahead": math.nan},
    {"goal_distance_m": math.nan},
    {"trajectory": from_points([[0.0, 0.0], [math.nan, 0.0], [1.0, 0.0]])},
])
def test_nonfinite_input_gives_zero_at_once(kwargs):
    pp = moving_follower(1.0)
    args = {"trajectory": straight_ahead(), "measured": Twist2D(1.0, 0.0), "dt_s": DT} | kwargs
    assert pp.compute(**args) == ZERO_TWIST
    assert pp.mode is PursuitMode.INVALID


# ----------------------------------------------------------------- follower: holonomic


def test_holonomic_moves_sideways_without_turning_for_a_path_to_the_left():
    traj = from_points(np.linspace([0.0, 0.0], [0.0, 3.0], 31), theta=0.0)
    pp = PurePursuit(PP, HOLONOMIC)
    last = run(pp, traj)[-1]
    assert last.vy == pytest.approx(HOLONOMIC.max_speed_mps)
    assert abs(last.v) < 1e-9 and last.omega == 0.0


def test_holonomic_follows_an_offset_parallel_path_without_turning():
    xs = np.linspace(0.0, 5.0, 51)
    traj = from_points(np.column_stack([xs, np.full_like(xs, 0.3)]))
    last = run(PurePursuit(PP, HOLONOMIC), traj)[-1]
    assert last.v > 0.0 and last.vy > 0.0 and last.omega == 0.0
    assert last.speed == pytest.approx(HOLONOMIC.max_speed_mps)


def test_holonomic_turns_towards_the_planned_heading():
    traj = from_points(np.linspace([0.0, 0.0], [3.0, 0.0], 31), theta=0.4)
    last = run(PurePursuit(PP, HOLONOMIC), traj)[-1]
    assert last.omega == pytest.approx(PP.heading_gain * 0.4)


# ----------------------------------------------------------------- follower: invariants


@st.composite
def cycles(draw):
    """A random follower run: model, trajectory, and per-cycle inputs."""
    n = draw(st.integers(1, 15))
    pts = draw(st.lists(st.tuples(st.floats(-4, 4), st.floats(-4, 4)), min_size=n, max_size=n))
    speed = draw(st.floats(0.0, 3.0))
    traj = from_points(np.vstack([[0.0, 0.0], pts]), speed_mps=speed, theta=draw(st.floats(-7, 7)))
    steps = draw(st.lists(st.tuples(
        st.one_of(st.floats(0.0, 3.0), st.just(math.inf)),   # speed limit
        st.floats(0.0, 0.5),                                 # dt
        st.floats(0.0, 50.0),                                # cost ahead
        st.one_of(st.floats(0.0, 5.0), st.just(math.inf)),   # goal distance
        st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5)),  # measured
        st.booleans(),                                       # emergency
    ), min_size=1, max_size=12))
    return draw(st.booleans()), traj, steps


@settings(deadline=None)
@given(cycles())
def test_hard_limited_output_never_exceeds_the_speed_limit_nor_robot_limits(case):
    holonomic, traj, steps = case
    robot = HOLONOMIC if holonomic else RobotSettings(max_reverse_mps=0.4)
    pp = PurePursuit(PP, robot)
    for limit, dt, cost, goal, measured, emergency in steps:
        out = pp.compute(traj, Twist2D(*measured), dt, speed_limit_mps=limit, cost_ahead=cost,
                         goal_distance_m=goal, emergency=emergency)
        assert out.speed <= min(limit, robot.max_speed_mps)
        assert abs(out.omega) <= robot.max_angular_rps
        assert holonomic or out.vy == 0.0


@settings(deadline=None)
@given(cycles())
def test_soft_limited_output_only_ramps_down_towards_the_limit(case):
    holonomic, traj, steps = case
    robot = HOLONOMIC if holonomic else UNICYCLE
    pp = PurePursuit(PP, robot)
    prev_speed = 0.0
    for limit, dt, cost, goal, _, _ in steps:
        out = pp.compute(traj, ZERO_TWIST, dt, speed_limit_mps=limit, cost_ahead=cost,
                         goal_distance_m=goal, hard_limit=False)
        assert out.speed <= max(min(limit, robot.max_speed_mps),
                                prev_speed - robot.max_decel_mps2 * dt) + TOL
        assert abs(out.omega) <= robot.max_angular_rps
        prev_speed = out.speed


def test_target_gives_the_unramped_target_and_keeps_the_state():
    pp = moving_follower(0.5)
    before, mode = pp.last_command, pp.mode
    target, tmode = pp.target(straight_ahead(), Twist2D(0.5, 0.0), cost_ahead=0.0)
    assert target == Twist2D(1.0, 0.0, 0.0) and tmode is PursuitMode.TRACK  # not 0.5 + accel * dt
    assert pp.last_command == before and pp.mode is mode  # pure: no state read or written
    assert pp.target(None, Twist2D(0.5, 0.0)) == (ZERO_TWIST, PursuitMode.IDLE)
    assert pp.target(straight_ahead(), Twist2D(math.nan, 0.0)) == (ZERO_TWIST, PursuitMode.INVALID)
    assert pp.target(straight_ahead(), Twist2D(0.5, 0.0), goal_distance_m=0.0)[1] is PursuitMode.GOAL


def test_candidate_is_the_target_reached_from_the_last_sent_command_within_the_ramp():
    robot = RobotSettings()
    dt = 0.1
    target = Twist2D(1.0, 0.0, 0.0)
    c = candidate_command(Twist2D(0.5, 0.0), target, dt, robot)
    assert c.v == pytest.approx(min(1.0, 0.5 + robot.max_accel_mps2 * dt))
    down = candidate_command(Twist2D(1.0, 0.0), ZERO_TWIST, dt, robot)
    assert down.v == pytest.approx(1.0 - robot.max_decel_mps2 * dt)
    assert candidate_command(Twist2D(math.nan, 0.0), target, dt, robot) == ZERO_TWIST


@given(v=st.floats(-1.0, 1.0), w=st.floats(-2.0, 2.0), vy=st.floats(-1.0, 1.0),
       dt=st.floats(0.0, 0.5), decel=st.floats(0.1, 10.0))
def test_brake_ramp_slows_by_the_deceleration_and_keeps_the_curvature(v, w, vy, dt, decel):
    last = Twist2D(v, w, vy)
    out = brake_ramp(last, dt, decel)
    assert out.speed <= max(last.speed - decel * dt, 0.0) + 1e-12
    if out.speed > 0.0:
        k = out.speed / last.speed
        assert out.v == pytest.approx(v * k) and out.omega == pytest.approx(w * k)
    assert abs(out.omega) <= abs(w) + 1e-12
    assert brake_ramp(last, dt, math.inf) == ZERO_TWIST


def test_brake_ramp_of_bad_input_is_zero():
    assert brake_ramp(Twist2D(math.nan, 0.0), 0.1, 2.5) == ZERO_TWIST
    assert brake_ramp(Twist2D(1.0, 0.0), -0.1, 2.5) == ZERO_TWIST
    assert brake_ramp(Twist2D(1.0, 0.0), 0.1, math.nan) == ZERO_TWIST
    assert brake_ramp(Twist2D(0.0, 1.0), 0.1, 2.5) == ZERO_TWIST  # a turn in place stops at once
