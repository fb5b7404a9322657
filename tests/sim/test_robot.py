"""Simulated robot base: acceleration limits, speed clamp, exact arcs, unicycle constraint, odometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.config import RobotSettings
from g2nav_safe.errors import InputError
from g2nav_safe.sim.robot import OdometryNoise, SimRobot, integrate
from g2nav_safe.types import Frame, Pose2D, Twist2D

ORIGIN = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)


def robot(settings: RobotSettings | None = None, start: Pose2D = ORIGIN, noise: OdometryNoise | None = None,
          seed: int = 0) -> SimRobot:
    return SimRobot(settings or RobotSettings(), start, np.random.default_rng(seed), noise)


def relative(pose: Pose2D, xy: np.ndarray) -> np.ndarray:
    """``xy`` in the body frame of ``pose``."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    d = np.asarray(xy, dtype=float) - pose.xy
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


# ------------------------------------------------------------------ limits


def test_a_step_command_from_rest_ramps_at_max_accel():
    r = robot(RobotSettings(max_accel_mps2=1.0))
    r.step(Twist2D(1.0, 0.0), 0.1)
    assert r.twist.v == pytest.approx(0.1, abs=1e-12)
    assert r.speed_mps == pytest.approx(0.1, abs=1e-12)
    # trapezoidal: the base moved at the average speed 0.05 m/s over the step
    assert r.pose.x == pytest.approx(0.005, abs=1e-12)
    speeds = []
    for _ in range(11):
        r.step(Twist2D(1.0, 0.0), 0.1)
        speeds.append(r.twist.v)
    np.testing.assert_allclose(speeds[:9], 0.2 + 0.1 * np.arange(9), atol=1e-9)
    assert speeds[-1] == pytest.approx(1.0, abs=1e-12)  # and stays at the target


def test_braking_uses_max_decel_and_stops_exactly():
    r = robot(RobotSettings(max_accel_mps2=1.0, max_decel_mps2=2.5))
    r.twist = Twist2D(1.0, 0.0)
    r.step(Twist2D(0.0, 0.0), 0.1)
    assert r.twist.v == pytest.approx(0.75, abs=1e-12)
    for _ in range(3):
        r.step(Twist2D(0.0, 0.0), 0.1)
    assert r.twist.v == pytest.approx(0.0, abs=1e-12)
    r.step(Twist2D(0.0, 0.0), 0.1)
    assert r.twist.v == 0.0  # no overshoot into reverse


def test_speed_is_clamped_to_max_speed():
    r = robot(RobotSettings(max_speed_mps=0.8, max_accel_mps2=5.0))
    for _ in range(20):
        r.step(Twist2D(3.0, 0.0), 0.1)
    assert r.speed_mps == pytest.approx(0.8, abs=1e-12)
    x0 = r.pose.x
    r.step(Twist2D(3.0, 0.0), 0.1)
    assert r.pose.x - x0 == pytest.approx(0.08, abs=1e-12)


def test_reverse_is_clamped_to_max_reverse():
    r = robot(RobotSettings(max_reverse_mps=0.0))
    for _ in range(10):
        r.step(Twist2D(-1.0, 0.0), 0.1)
    assert r.twist.v == 0.0 and r.pose.x == 0.0


def test_yaw_rate_is_clamped_and_ramped():
    r = robot(RobotSettings(max_angular_rps=1.5, max_angular_accel_rps2=4.0))
    r.step(Twist2D(0.0, 10.0), 0.1)
    assert r.twist.omega == pytest.approx(0.4, abs=1e-12)
    for _ in range(10):
        r.step(Twist2D(0.0, 10.0), 0.1)
    assert r.twist.omega == pytest.approx(1.5, abs=1e-12)


# ------------------------------------------------------------------ kinematics


def test_integrate_is_the_exact_arc():
    # quarter circle of radius 2 from the origin facing +x, turning left
    p = integrate(ORIGIN, 1.0, 0.0, 0.5, math.pi)
    assert (p.x, p.y) == pytest.approx((2.0, 2.0), abs=1e-12)
    assert p.theta == pytest.approx(math.pi / 2.0, abs=1e-12)
    assert p.frame is Frame.ODOM
    # a straight line for omega = 0
    q = integrate(Pose2D(1.0, 1.0, math.pi / 2.0, Frame.ODOM), 0.5, 0.0, 0.0, 2.0)
    assert (q.x, q.y) == pytest.approx((1.0, 2.0), abs=1e-12)


def test_constant_twist_for_a_full_circle_returns_to_the_start():
    v, w, n = 0.5, 1.0, 63
    dt = 2.0 * math.pi / (w * n)
    start = Pose2D(1.0, -2.0, 0.3, Frame.ODOM)
    r = robot(start=start)
    r.twist = Twist2D(v, w)  # already moving: no ramp
    centre = start.xy + (v / w) * np.array([-math.sin(start.theta), math.cos(start.theta)])
    for _ in range(n):
        r.step(Twist2D(v, w), dt)
        # every pose is on the circle (an Euler or midpoint step would spiral off it)
        assert float(np.hypot(*(r.pose.xy - centre))) == pytest.approx(v / w, abs=1e-12)
    assert (r.pose.x, r.pose.y) == pytest.approx((start.x, start.y), abs=1e-9)
    assert math.remainder(r.pose.theta - start.theta, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_a_unicycle_ignores_the_sideways_command():
    r = robot(RobotSettings(model="unicycle"))
    for _ in range(10):
        r.step(Twist2D(0.0, 0.0, 0.5), 0.1)
    assert r.twist.vy == 0.0
    assert (r.pose.x, r.pose.y, r.pose.theta) == (0.0, 0.0, 0.0)
    # a holonomic base does move sideways under the same command
    h = robot(RobotSettings(model="holonomic"))
    for _ in range(10):
        h.step(Twist2D(0.0, 0.0, 0.5), 0.1)
    assert h.twist.vy == pytest.approx(0.5)
    assert h.pose.y > 0.2 and abs(h.pose.x) < 1e-12


# ------------------------------------------------------------------ odometry


def test_odometry_drifts_but_world_to_odom_keeps_the_goal_relative_to_the_robot():
    start = Pose2D(2.0, 1.0, 0.4, Frame.ODOM)
    r = robot(start=start, noise=OdometryNoise(v_frac=0.05, omega_rps=0.05, v_mps=0.02), seed=3)
    for k in range(300):
        r.step(Twist2D(0.8, 0.4 * math.sin(0.05 * k)), 0.1)
    odom, measured = r.odometry()
    assert odom.is_finite() and measured.is_finite()
    drift = float(np.hypot(*(odom.xy - r.pose.xy)))
    assert drift > 0.05, "noisy odometry must drift away from the true pose"
    for goal in (np.array([14.0, -3.0]), np.array([-5.0, 8.0]), r.pose.xy + [1.0, 0.0]):
        g_odom = r.world_to_odom(goal)
        np.testing.assert_allclose(relative(odom, g_odom), relative(r.pose, goal), atol=1e-9)
    # many points at once, same answer
    pts = np.array([[14.0, -3.0], [-5.0, 8.0]])
    np.testing.assert_allclose(r.world_to_odom(pts), [r.world_to_odom(p) for p in pts], atol=1e-12)


def test_perfect_odometry_follows_the_true_pose_at_constant_twist():
    r = robot(noise=None)
    r.twist = Twist2D(1.0, 0.3)
    for _ in range(50):
        r.step(Twist2D(1.0, 0.3), 0.1)
    odom, measured = r.odometry()
    assert (odom.x, odom.y, odom.theta) == pytest.approx((r.pose.x, r.pose.y, r.pose.theta), abs=1e-12)
    assert measured == r.twist


def test_perfect_odometry_follows_the_true_pose_while_accelerating():
    r = robot(noise=None)
    for _ in range(50):
        r.step(Twist2D(1.0, 0.3), 0.1)
    odom, _ = r.odometry()
    assert (odom.x, odom.y, odom.theta) == pytest.approx((r.pose.x, r.pose.y, r.pose.theta), abs=1e-9)


def test_a_parked_base_reports_rest_and_does_not_drift():
    r = robot(noise=OdometryNoise(v_frac=0.1, omega_rps=0.1, v_mps=0.1))
    for _ in range(20):
        r.step(Twist2D(0.0, 0.0), 0.1)
    odom, measured = r.odometry()
    assert measured == Twist2D(0.0, 0.0, 0.0)
    assert (odom.x, odom.y, odom.theta) == (0.0, 0.0, 0.0)


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize("command", [Twist2D(math.nan, 0.0), Twist2D(0.5, math.inf), Twist2D(0.5, 0.0, -math.inf)])
def test_a_non_finite_command_is_refused_naming_command(command):
    r = robot()
    with pytest.raises(InputError) as err:
        r.step(command, 0.1)
    assert err.value.field == "command"
    assert "command" in str(err.value)
    assert r.pose == ORIGIN  # nothing moved


@pytest.mark.parametrize("dt", [0.0, -0.1, math.nan])
def test_a_bad_step_is_refused(dt):
    with pytest.raises(InputError) as err:
        robot().step(Twist2D(0.5, 0.0), dt)
    assert err.value.field == "dt_s"
