"""Simulated robot base: kinematics with speed and acceleration limits, and noisy odometry.

The base follows a commanded body twist ``(v, vy, omega)`` through first-order
acceleration limits (the limits of :class:`g2nav_safe.config.RobotSettings`,
Go2-W defaults: 1.0 m/s, 1.0 m/s^2 up, 2.5 m/s^2 down) and integrates exactly
over one step: a unicycle moves on a circular arc, a holonomic base on the
arc of its rotating body velocity (midpoint heading). Odometry integrates the
true body twist corrupted by Gaussian noise, so it drifts as a real wheel/leg
odometry does; the simulator's localisation (the ``map -> odom`` correction)
is exact, see :mod:`g2nav_safe.sim.runner`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from g2nav_safe.config import RobotSettings
from g2nav_safe.errors import InputError
from g2nav_safe.types import Pose2D, Twist2D


@dataclass(frozen=True)
class OdometryNoise:
    """Standard deviations of the odometry's twist noise per step.

    Attributes:
        v_frac: relative noise on the forward/sideways speed [-].
        omega_rps: absolute noise on the yaw rate [rad/s].
        v_mps: absolute noise on the speeds [m/s].
    """

    v_frac: float = 0.02
    omega_rps: float = 0.01
    v_mps: float = 0.005


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _ramp(current: float, target: float, up: float, down: float, dt: float) -> float:
    """Move ``current`` toward ``target`` at most ``up`` (speeding up) or ``down`` (slowing) per second."""
    if abs(target) >= abs(current) and target * current >= 0.0:
        rate = up
    else:
        rate = down
    step = rate * dt
    return current + max(-step, min(step, target - current))


def integrate(pose: Pose2D, v: float, vy: float, omega: float, dt: float) -> Pose2D:
    """Exact pose after ``dt`` at constant body twist (arc for omega != 0)."""
    th = pose.theta
    dth = omega * dt
    if abs(dth) < 1e-9:
        c, s = math.cos(th + 0.5 * dth), math.sin(th + 0.5 * dth)
        dx, dy = (v * c - vy * s) * dt, (v * s + vy * c) * dt
    else:
        # integral of R(th + omega t) [v, vy] dt over [0, dt]
        s0, c0 = math.sin(th), math.cos(th)
        s1, c1 = math.sin(th + dth), math.cos(th + dth)
        dx = (v * (s1 - s0) + vy * (c1 - c0)) / omega
        dy = (-v * (c1 - c0) + vy * (s1 - s0)) / omega
    return Pose2D(float(pose.x + dx), float(pose.y + dy), _wrap(th + dth), pose.frame)


class SimRobot:
    """The true state of the simulated base.

    Args:
        settings: kinematic limits and footprint.
        start: initial pose in the world (``odom``) frame.
        rng: generator for the odometry noise.
        odometry_noise: noise model; ``None`` gives perfect odometry.
    """

    def __init__(self, settings: RobotSettings, start: Pose2D, rng: np.random.Generator,
                 odometry_noise: OdometryNoise | None = OdometryNoise()) -> None:
        self.settings = settings
        self.pose = start
        self.twist = Twist2D(0.0, 0.0, 0.0)
        self.odom_pose = start
        self._rng = rng
        self._noise = odometry_noise
        self._measured = Twist2D(0.0, 0.0, 0.0)

    @property
    def holonomic(self) -> bool:
        return self.settings.model == "holonomic"

    @property
    def radius_m(self) -> float:
        return self.settings.footprint_radius_m

    @property
    def velocity_xy(self) -> np.ndarray:
        """World-frame velocity of the base [m/s]."""
        c, s = math.cos(self.pose.theta), math.sin(self.pose.theta)
        t = self.twist
        return np.array([t.v * c - t.vy * s, t.v * s + t.vy * c])

    @property
    def speed_mps(self) -> float:
        return math.hypot(self.twist.v, self.twist.vy)

    def step(self, command: Twist2D, dt_s: float) -> None:
        """Apply ``command`` for ``dt_s`` through the base's limits.

        Raises:
            InputError: a non-finite command or a non-positive step.
        """
        if not (math.isfinite(command.v) and math.isfinite(command.omega) and math.isfinite(command.vy)):
            raise InputError("command", "finite (v, omega, vy)", f"got {command}")
        if not (dt_s > 0.0 and math.isfinite(dt_s)):
            raise InputError("dt_s", "a finite step > 0 [s]", f"got {dt_s!r}")
        r = self.settings
        v_t = min(max(command.v, -r.max_reverse_mps), r.max_speed_mps)
        vy_t = min(max(command.vy, -r.max_speed_mps), r.max_speed_mps) if self.holonomic else 0.0
        w_t = min(max(command.omega, -r.max_angular_rps), r.max_angular_rps)
        v = _ramp(self.twist.v, v_t, r.max_accel_mps2, r.max_decel_mps2, dt_s)
        vy = _ramp(self.twist.vy, vy_t, r.max_accel_mps2, r.max_decel_mps2, dt_s)
        w = _ramp(self.twist.omega, w_t, r.max_angular_accel_rps2, r.max_angular_accel_rps2, dt_s)
        # the average twist over the step moves the base (trapezoidal in speed)
        prev = self.twist
        v_avg, vy_avg, w_avg = 0.5 * (v + prev.v), 0.5 * (vy + prev.vy), 0.5 * (w + prev.omega)
        self.pose = integrate(self.pose, v_avg, vy_avg, w_avg, dt_s)
        self.twist = Twist2D(v, w, vy)
        before = self._measured if self._noise is not None else prev
        self._measured = m = self._noisy(self.twist)
        # odometry integrates the measured twist the same way (trapezoidal): no drift without noise
        self.odom_pose = integrate(self.odom_pose, 0.5 * (m.v + before.v), 0.5 * (m.vy + before.vy),
                                   0.5 * (m.omega + before.omega), dt_s)

    def _noisy(self, t: Twist2D) -> Twist2D:
        n = self._noise
        if n is None:
            return t
        e = self._rng.standard_normal(5)
        if t.v == 0.0 and t.vy == 0.0 and t.omega == 0.0:
            return t  # a base at rest reports rest (no drift while parked)
        return Twist2D(float(t.v * (1.0 + n.v_frac * e[0]) + n.v_mps * e[1]),
                       float(t.omega + n.omega_rps * e[2]),
                       float(t.vy * (1.0 + n.v_frac * e[3]) + (n.v_mps * e[4] if self.holonomic else 0.0)))

    def odometry(self) -> tuple[Pose2D, Twist2D]:
        """The odometry pose (``odom`` frame, drifting) and the measured body twist."""
        return self.odom_pose, self._measured

    def world_to_odom(self, xy: np.ndarray) -> np.ndarray:
        """World points ``(..., 2)`` expressed in the (drifting) odom frame.

        The simulator's stand-in for localisation: the exact ``map -> odom``
        correction, so a goal given in the world stays where it is while the
        odometry drifts. A point keeps its place relative to the robot.
        """
        p, q = self.pose, self.odom_pose
        d = np.asarray(xy, dtype=float) - np.array([p.x, p.y])
        a = q.theta - p.theta
        c, s = math.cos(a), math.sin(a)
        return np.stack([q.x + c * d[..., 0] - s * d[..., 1], q.y + s * d[..., 0] + c * d[..., 1]], axis=-1)
