"""Regulated Pure Pursuit: follow a robot-frame trajectory with regulated speed.

The geometry and every speed regulation are pure functions, testable on their
own. The control stack calls :meth:`PurePursuit.target` (pure) and ramps the
result from the command it sent last (:func:`candidate_command`, pure);
:meth:`PurePursuit.compute` is the same with the memory of the last command
kept inside, for using the follower on its own.

Pure pursuit (Coulter 1992) steers a unicycle along the circular arc through
the robot and a lookahead point ``(x, y)`` on the path, at distance ``L`` from
the robot. The arc's curvature is

    k = 2 * y / (x^2 + y^2) = 2 * sin(alpha) / L,   alpha = atan2(y, x),

and the yaw rate that follows it at forward speed ``v`` is ``omega = v * k``.
Regulated Pure Pursuit (Macenski et al., 2023, "Regulated Pure Pursuit for
Robot Path Tracking") scales ``L`` with speed and regulates ``v`` down on tight
curves, near high cost and near the goal; each regulation is one function
below.

Frames: everything is in the robot frame (x forward, y left), trajectories
with row 0 near the robot.
"""

from __future__ import annotations

import enum
import logging
import math

import numpy as np

from g2nav_safe.config import PurePursuitSettings, RobotSettings
from g2nav_safe.errors import InputError
from g2nav_safe.types import ZERO_TWIST, FloatArray, RobotModel, Trajectory, Twist2D

logger = logging.getLogger(__name__)

__all__ = [
    "PurePursuit",
    "PursuitMode",
    "brake_ramp",
    "candidate_command",
    "clamp_twist",
    "cost_speed_limit",
    "curvature_speed_limit",
    "curvature_to_point",
    "goal_speed_limit",
    "lookahead_distance",
    "lookahead_point",
    "rate_limit",
]

# Below this a length, speed or curvature is treated as zero (numerical noise).
_EPS = 1e-9


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


# --------------------------------------------------------------------------- geometry


def lookahead_distance(speed_mps: float, settings: PurePursuitSettings) -> float:
    """Speed-scaled lookahead distance.

    ``L = clip(lookahead_time_s * |v|, min_lookahead_m, max_lookahead_m)``.

    Args:
        speed_mps: current speed [m/s]; its sign is ignored. A non-finite
            speed gives ``min_lookahead_m`` (the most local choice).
        settings: follower settings.

    Returns:
        The lookahead distance ``L`` [m].
    """
    if not math.isfinite(speed_mps):
        return settings.min_lookahead_m
    scaled = settings.lookahead_time_s * abs(speed_mps)
    return float(min(max(scaled, settings.min_lookahead_m), settings.max_lookahead_m))


def _nearest_index(path_xy: FloatArray) -> int:
    return int(np.argmin(np.einsum("ij,ij->i", path_xy, path_xy)))


def _exit_parameter(p: FloatArray, q: FloatArray, radius: float) -> float | None:
    """Largest ``t`` in ``[0, 1]`` with ``|p + t (q - p)| = radius``, or ``None``.

    Solves ``a t^2 + 2 b t + c = 0`` with ``a = |d|^2``, ``b = p.d``,
    ``c = |p|^2 - r^2``, ``d = q - p``; the larger root is where the segment
    leaves the circle.
    """
    d = q - p
    a = float(d @ d)
    if a < _EPS * _EPS:
        return None
    b = float(p @ d)
    c = float(p @ p) - radius * radius
    disc = b * b - a * c
    if disc < 0.0:
        return None
    t = (-b + math.sqrt(disc)) / a
    if t < 0.0 or t > 1.0:
        return None
    return t


def _lookahead(path_xy: FloatArray, distance_m: float) -> tuple[FloatArray, int]:
    """Lookahead point and the index of the path segment it lies on.

    See :func:`lookahead_point`; segment ``i`` joins rows ``i`` and ``i + 1``
    (``0`` for a one-point path).
    """
    n = path_xy.shape[0]
    if n == 1:
        return path_xy[0].copy(), 0
    start = _nearest_index(path_xy)
    r = max(float(distance_m), 0.0)
    for i in range(start, n - 1):
        t = _exit_parameter(path_xy[i], path_xy[i + 1], r)
        if t is not None:
            point = path_xy[i] + t * (path_xy[i + 1] - path_xy[i])
            return point, i
    if float(np.hypot(*path_xy[-1])) <= r:
        return path_xy[-1].copy(), n - 2
    # The path (from its nearest point on) never reaches the circle: it lies
    # wholly outside it, so aim at the nearest point to rejoin it.
    return path_xy[start].copy(), min(start, n - 2)


def lookahead_point(path_xy: FloatArray, distance_m: float) -> FloatArray:
    """The point where the path first leaves the circle of radius ``distance_m``.

    Searching from the path vertex nearest the robot (the origin), each segment
    ``p -> q`` is intersected with the circle ``|x| = L``; the first segment
    whose exit root ``t`` of ``|p + t (q - p)|^2 = L^2`` lies in ``[0, 1]``
    gives the point ``p + t (q - p)``, which is at exactly ``L`` from the
    robot. If the rest of the path lies inside the circle, the last point is
    returned; if it lies wholly outside (the robot is far off the path), the
    nearest vertex is returned so the robot heads back to the path.

    Args:
        path_xy: ``(N, 2)`` path points [m], robot frame, ``N >= 1``.
        distance_m: lookahead distance ``L`` [m].

    Returns:
        ``(2,)`` lookahead point [m].

    Raises:
        InputError: the path is not a non-empty finite ``(N, 2)`` array, or
            ``distance_m`` is NaN.
    """
    path = np.asarray(path_xy, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] < 1:
        raise InputError("path_xy", "an (N, 2) array with N >= 1", f"shape {path.shape}")
    if not np.isfinite(path).all():
        raise InputError("path_xy", "finite coordinates")
    if math.isnan(distance_m):
        raise InputError("distance_m", "a number", "got NaN")
    point, _ = _lookahead(path, distance_m)
    return point


def curvature_to_point(point_xy: FloatArray) -> float:
    """Curvature of the arc from the robot, tangent to its heading, through a point.

    ``k = 2 y / (x^2 + y^2)`` [1/m], positive for a left turn; ``0`` at the origin.
    """
    x, y = float(point_xy[0]), float(point_xy[1])
    d2 = x * x + y * y
    if d2 < _EPS * _EPS:
        return 0.0
    return 2.0 * y / d2


# --------------------------------------------------------------------------- regulation


def curvature_speed_limit(curvature: float, max_speed: float, min_radius_m: float) -> float:
    """Slow down on tight curves.

    With the turning radius ``r = 1 / |k|``:
    ``v = v_max * r / r_min`` when ``r < r_min``, else ``v_max``. So
    ``omega = v * k = v_max / r_min`` is bounded on tight curves.

    Args:
        curvature: path curvature ``k`` [1/m]; a non-finite value gives ``0``.
        max_speed: ``v_max`` [m/s].
        min_radius_m: ``r_min`` [m]; ``0`` disables the regulation.

    Returns:
        The speed limit [m/s].
    """
    if not math.isfinite(curvature):
        return 0.0
    k = abs(curvature)
    if k < _EPS or min_radius_m <= 0.0:
        return float(max_speed)
    radius = 1.0 / k
    if radius < min_radius_m:
        return float(max_speed * radius / min_radius_m)
    return float(max_speed)


def cost_speed_limit(cost_ahead: float, max_speed: float, threshold: float, gain: float,
                     min_speed: float) -> float:
    """Slow down near high cost.

    ``v = v_max / (1 + gain * (c - threshold))`` when ``c > threshold``, else
    ``v_max``; the result is kept in ``[min(v_min, v_max), v_max]``.

    The floor ``v_min`` exists because this is a comfort regulation, not a
    safety one: stopping in front of an obstacle is the guards' job, and a
    regulation that reaches zero would park the robot in high cost forever.

    Args:
        cost_ahead: costmap cost at (or around) the lookahead point; ``inf``
            gives the floor; NaN gives the floor too (the conservative choice).
        max_speed: ``v_max`` [m/s].
        threshold: cost above which the regulation starts.
        gain: slowdown per unit of cost above the threshold [1/cost].
        min_speed: floor ``v_min`` [m/s].

    Returns:
        The speed limit [m/s].
    """
    floor = min(min_speed, max_speed)
    if math.isnan(cost_ahead):
        return float(floor)
    if cost_ahead <= threshold:
        return float(max_speed)
    v = max_speed / (1.0 + gain * (cost_ahead - threshold))
    return float(min(max(v, floor), max_speed))


def goal_speed_limit(dist_to_goal: float, max_speed: float, slowdown_m: float,
                     min_speed: float) -> float:
    """Slow down when approaching the goal.

    ``v = v_max * d / d_slow`` when ``d < d_slow``, else ``v_max``; kept in
    ``[min(v_min, v_max), v_max]`` so the robot still reaches the goal
    tolerance (where :class:`PurePursuit` stops it) instead of creeping.

    Args:
        dist_to_goal: distance to the goal ``d`` [m]; ``inf`` means unknown or
            far (no regulation); NaN gives the floor.
        max_speed: ``v_max`` [m/s].
        slowdown_m: ``d_slow`` [m]; ``0`` disables the regulation.
        min_speed: floor ``v_min`` [m/s].

    Returns:
        The speed limit [m/s].
    """
    floor = min(min_speed, max_speed)
    if math.isnan(dist_to_goal):
        return float(floor)
    if slowdown_m <= 0.0 or dist_to_goal >= slowdown_m:
        return float(max_speed)
    v = max_speed * max(dist_to_goal, 0.0) / slowdown_m
    return float(min(max(v, floor), max_speed))


# --------------------------------------------------------------------------- limits


def _ramp_vector(prev: FloatArray, target: FloatArray, accel: float, decel: float,
                 dt_s: float) -> FloatArray:
    """Move from ``prev`` towards ``target`` for ``dt_s`` on the straight line.

    Along the line ``u(s) = prev + s * e`` (``e`` the unit direction, ``s`` in
    ``[0, |target - prev|]``) the speed ``|u|`` falls until ``s*``, the
    projection of the origin, then rises. The first part is covered at
    ``decel`` and the second at ``accel`` [m/s^2]. In one dimension this is:
    brake to zero at ``decel``, then speed up in the other direction at
    ``accel``.
    """
    delta = target - prev
    length = float(np.hypot(*delta))
    if length < _EPS:
        return target.copy()
    e = delta / length
    s_star = min(max(-float(prev @ e), 0.0), length)
    t_brake = s_star / decel
    if dt_s <= t_brake:
        s = decel * dt_s
    else:
        s = s_star + accel * (dt_s - t_brake)
    if s >= length:
        return target.copy()
    return prev + s * e


def rate_limit(prev: Twist2D, target: Twist2D, dt_s: float, robot: RobotSettings,
               emergency: bool = False) -> Twist2D:
    """Limit the change from ``prev`` to ``target`` over ``dt_s``.

    The translational velocity ``u = (v, vy)`` moves on the straight line
    towards the target; while the speed ``|u|`` falls the rate is
    ``|du/dt| <= max_decel_mps2``, while it rises ``|du/dt| <= max_accel_mps2``
    (so a reversal first brakes at ``max_decel``, then accelerates at
    ``max_accel``). The yaw rate obeys ``|d omega/dt| <= max_angular_accel_rps2``.

    Args:
        prev: command of the previous cycle.
        target: wanted command.
        dt_s: time since ``prev`` [s]; ``0`` returns ``prev``.
        robot: acceleration limits.
        emergency: a guard's STOP: return ``target`` unchanged, no ramp.

    Returns:
        The rate-limited command. Any non-finite input, or a negative
        ``dt_s``, gives the zero twist (there is no sane ramp from garbage).
    """
    if not (prev.is_finite() and target.is_finite() and math.isfinite(dt_s)) or dt_s < 0.0:
        return ZERO_TWIST
    if emergency:
        return target
    u = _ramp_vector(np.array([prev.v, prev.vy]), np.array([target.v, target.vy]),
                     robot.max_accel_mps2, robot.max_decel_mps2, dt_s)
    step = robot.max_angular_accel_rps2 * dt_s
    omega = prev.omega + min(max(target.omega - prev.omega, -step), step)
    return Twist2D(float(u[0]), float(omega), float(u[1]))


def _shrink_to(v: float, vy: float, cap: float) -> tuple[float, float]:
    """Scale ``(v, vy)`` so that ``hypot(v, vy) <= cap`` holds in floating point."""
    speed = math.hypot(v, vy)
    if speed <= cap:
        return v, vy
    if cap <= 0.0:
        return 0.0, 0.0
    factor = cap / speed
    for _ in range(8):
        nv, nvy = v * factor, vy * factor
        if math.hypot(nv, nvy) <= cap:
            return nv, nvy
        factor = math.nextafter(factor, 0.0)
    return 0.0, 0.0


def clamp_twist(t: Twist2D, robot: RobotSettings, speed_limit_mps: float) -> Twist2D:
    """Clamp a command to the robot's limits and a speed limit.

    With ``cap = min(max_speed_mps, speed_limit_mps)``:

    * unicycle: ``v`` in ``[-min(max_reverse_mps, limit), cap]``, ``vy = 0``.
      When ``v`` is reduced, ``omega`` is scaled by the same factor so the
      curvature ``omega / v`` is kept; ``omega`` is then clipped to
      ``+-max_angular_rps`` on its own (that clip alone does not slow ``v``).
    * holonomic: ``v >= -min(max_reverse_mps, limit)`` and
      ``|(v, vy)| <= cap`` (scaled along its direction); ``omega`` clipped.

    The speed limit also caps reversing: a guard's limit bounds the speed in
    every direction. The result never exceeds the limit, whatever the inputs.

    Args:
        t: command to clamp.
        robot: kinematic limits and model.
        speed_limit_mps: extra cap [m/s]; ``inf`` for none, negative values
            count as ``0``.

    Returns:
        The clamped command; the zero twist if any input is NaN (or ``t`` is
        not finite).
    """
    if not t.is_finite() or math.isnan(speed_limit_mps):
        return ZERO_TWIST
    limit = max(speed_limit_mps, 0.0)
    cap = min(robot.max_speed_mps, limit)
    reverse_cap = min(robot.max_reverse_mps, limit)
    w_max = robot.max_angular_rps
    if robot.model == RobotModel.HOLONOMIC.value:
        # clip reversing first, then scale the whole vector so its direction is kept
        v, vy = _shrink_to(max(t.v, -reverse_cap), t.vy, cap)
        omega = t.omega
    else:
        v = min(max(t.v, -reverse_cap), cap)
        vy = 0.0
        omega = t.omega
        if abs(t.v) > _EPS and abs(v) < abs(t.v):
            omega = t.omega * (v / t.v)
    omega = min(max(omega, -w_max), w_max)
    return Twist2D(float(v), float(omega), float(vy))


def candidate_command(last_sent: Twist2D, target: Twist2D, dt_s: float, robot: RobotSettings) -> Twist2D:
    """The command to propose this cycle: ``target`` reached from ``last_sent`` within the ramp.

    :func:`rate_limit` from the command the stack sent last cycle, then
    :func:`clamp_twist` to the robot's limits. Pure; any non-finite input gives
    the zero twist.
    """
    return clamp_twist(rate_limit(last_sent, target, dt_s, robot), robot, math.inf)


def brake_ramp(last_sent: Twist2D, dt_s: float, decel_mps2: float) -> Twist2D:
    """One step of braking to rest from ``last_sent`` at ``decel_mps2`` (a guard's BRAKE).

    The translational speed falls by ``decel_mps2 * dt_s`` (to zero at least);
    ``v``, ``vy`` and ``omega`` are scaled by the same factor, so the last
    command's curvature is kept. A turn in place (speed 0) stops at once, as
    does any non-finite input. ``decel_mps2 = inf`` is a STOP.
    """
    if not (last_sent.is_finite() and math.isfinite(dt_s)) or dt_s < 0.0 or math.isnan(decel_mps2):
        return ZERO_TWIST
    speed = last_sent.speed
    if speed <= _EPS or decel_mps2 == math.inf:
        return ZERO_TWIST
    k = max(speed - decel_mps2 * dt_s, 0.0) / speed
    if k <= 0.0:
        return ZERO_TWIST
    return Twist2D(last_sent.v * k, last_sent.omega * k, last_sent.vy * k)


# --------------------------------------------------------------------------- follower


class PursuitMode(str, enum.Enum):
    """What the follower did in the last cycle (logged on change)."""

    IDLE = "idle"              # no trajectory: ramp to rest
    TRACK = "track"            # following the lookahead point
    ROTATE = "rotate"          # unicycle: turning in place towards the lookahead point
    GOAL = "goal_reached"      # within goal tolerance: ramp to rest
    HALT = "halt"              # speed limit 0 (guard BRAKE/STOP): come to rest
    INVALID = "invalid_input"  # non-finite input: zero at once


def _inputs_valid(trajectory: Trajectory | None, measured: Twist2D, speed_limit_mps: float,
                  cost_ahead: float, goal_distance_m: float) -> bool:
    """The inputs :meth:`PurePursuit.compute` and :meth:`PurePursuit.preview` accept."""
    return (measured.is_finite() and not math.isnan(speed_limit_mps)
            and not math.isnan(cost_ahead) and not math.isnan(goal_distance_m)
            and (trajectory is None or len(trajectory) == 0 or trajectory.is_finite()))


class PurePursuit:
    """Regulated Pure Pursuit with an acceleration ramp.

    Each cycle (robot frame):

    1. ``L = lookahead_distance(|measured|)``; ``p = lookahead_point(path, L)``
       on segment ``i`` of the trajectory.
    2. Unicycle: with ``alpha = atan2(p_y, p_x)``, if
       ``|alpha| > rotate_in_place_angle_rad`` turn in place,
       ``v = 0, omega = sign(alpha) * rotate_in_place_fraction * max_angular_rps``.
       Otherwise ``k = 2 p_y / |p|^2`` and

           v = min(v_plan_i, v_max, v_curv(k), v_cost, v_goal, v_guard,
                   max_angular_rps / |k|),   omega = v * k,

       the last term keeping the arc's curvature when the yaw rate would
       saturate.
    3. Holonomic: translate along ``p / |p|`` at
       ``min(v_plan_i, v_max, v_cost, v_goal, v_guard)`` (no curvature
       regulation: the robot does not drive arcs) and turn with
       ``omega = heading_gain * wrap(theta_i)``, ``theta_i`` the trajectory's
       planned heading on segment ``i`` (its tangent for paths made by
       :meth:`Trajectory.from_xy`).
    4. Within ``goal_tolerance_m`` of the goal, with no trajectory, or with
       ``speed_limit_mps == 0`` the target is the zero twist.
    5. Ramp (:func:`rate_limit`) from the last command, then clamp
       (:func:`clamp_twist`).

    How ``speed_limit_mps`` binds (the guards' actions, see ``guards.base``):

    ============ ============================================ ===========================
    guard action call                                         output
    ============ ============================================ ===========================
    PASS         ``speed_limit_mps=inf``                      ramp; robot limits
    LIMIT        ``speed_limit_mps=c`` (``hard_limit=True``)  ramp, then ``speed <= c``
                                                              at once
    BRAKE        ``speed_limit_mps=0, hard_limit=False``      ramps to rest at
                                                              ``max_decel``, never rises
    STOP         ``speed_limit_mps=0, emergency=True``        zero twist at once
    ============ ============================================ ===========================

    Precisely, with ``s_prev`` the previous command's speed:

    * ``hard_limit=True`` or ``emergency=True``: the output speed is
      ``<= min(speed_limit_mps, max_speed_mps)`` (applied after the ramp).
    * ``hard_limit=False``: the target is clamped to the limit and the ramp
      brings the command down at ``max_decel_mps2``; the output speed is
      ``<= max(speed_limit_mps, s_prev - max_decel_mps2 * dt_s)``, so it never
      rises above the limit, and is at or below the limit once it got there.

    ``|omega| <= max_angular_rps`` always. ``emergency=True`` skips the ramp
    altogether. A non-finite input (trajectory, measured twist, ``dt_s``,
    limit, cost, goal distance) or a negative ``dt_s`` gives the zero twist at
    once, as the guards do for bad data.

    Args:
        settings: follower settings.
        robot: kinematic model and limits.
    """

    def __init__(self, settings: PurePursuitSettings, robot: RobotSettings) -> None:
        self.settings = settings
        self.robot = robot
        self._last: Twist2D | None = None
        self._mode = PursuitMode.IDLE

    @property
    def mode(self) -> PursuitMode:
        """What the last :meth:`compute` did."""
        return self._mode

    @property
    def last_command(self) -> Twist2D | None:
        """The last command returned, ``None`` after :meth:`reset`."""
        return self._last

    def reset(self) -> None:
        """Forget the last command; the next ramp starts from the measured twist."""
        self._last = None
        self._set_mode(PursuitMode.IDLE)

    def _set_mode(self, mode: PursuitMode) -> None:
        if mode is not self._mode:
            logger.info("pure pursuit: %s -> %s", self._mode.value, mode.value)
            self._mode = mode

    def compute(self, trajectory: Trajectory | None, measured: Twist2D, dt_s: float,
                speed_limit_mps: float = math.inf, cost_ahead: float = 0.0,
                goal_distance_m: float = math.inf, emergency: bool = False,
                hard_limit: bool = True) -> Twist2D:
        """One control cycle.

        Args:
            trajectory: plan to follow, robot frame (row 0 near the robot);
                ``None`` or empty: come to rest.
            measured: measured twist; sets the lookahead distance and, after
                :meth:`reset`, the start of the ramp.
            dt_s: time since the last cycle [s].
            speed_limit_mps: the guards' speed cap [m/s] (see the class docstring).
            cost_ahead: costmap cost near the lookahead point (regulation only).
            goal_distance_m: distance to the goal [m]; ``inf`` if not known.
            emergency: a guard's STOP: no ramp, hard cap.
            hard_limit: cap the speed at ``speed_limit_mps`` after the ramp
                (``False``: a command above the limit ramps down at ``max_decel``).

        Returns:
            The command, within the robot's limits and the rule above.
        """
        valid = (math.isfinite(dt_s) and dt_s >= 0.0
                 and _inputs_valid(trajectory, measured, speed_limit_mps, cost_ahead, goal_distance_m))
        if not valid:
            self._set_mode(PursuitMode.INVALID)
            self._last = ZERO_TWIST
            return ZERO_TWIST

        limit = max(speed_limit_mps, 0.0)
        prev = self._last if self._last is not None else clamp_twist(measured, self.robot, math.inf)
        target, mode = self._target(trajectory, measured, limit, cost_ahead, goal_distance_m)
        self._set_mode(mode)
        target = clamp_twist(target, self.robot, limit)

        if emergency:
            out = target
            cap = limit
        else:
            out = rate_limit(prev, target, dt_s, self.robot)
            if hard_limit:
                cap = limit
            else:
                # The ramp may keep the command above the limit while it brakes;
                # this envelope lets it and nothing more.
                cap = max(limit, prev.speed - self.robot.max_decel_mps2 * dt_s)
        out = clamp_twist(out, self.robot, cap)
        self._last = out
        return out

    def target(self, trajectory: Trajectory | None, measured: Twist2D, cost_ahead: float = 0.0,
               goal_distance_m: float = math.inf) -> tuple[Twist2D, PursuitMode]:
        """The command this cycle aims at, before any ramp, and the mode that produced it (pure).

        The regulated target of steps 1-4 of the class docstring, clamped to the
        robot's limits. It neither reads nor changes the last command or the
        mode: the control stack ramps it from the command it last sent
        (:func:`candidate_command`) and hands that candidate to the guards.

        Args:
            trajectory: plan to follow, robot frame; ``None`` or empty: zero.
            measured: measured twist (sets the lookahead distance).
            cost_ahead: hazard cost along the plan ahead of the robot.
            goal_distance_m: distance to the goal [m]; ``inf`` if not known.

        Returns:
            ``(command, mode)``; the zero twist and ``INVALID`` for any non-finite input.
        """
        if not _inputs_valid(trajectory, measured, math.inf, cost_ahead, goal_distance_m):
            return ZERO_TWIST, PursuitMode.INVALID
        target, mode = self._target(trajectory, measured, math.inf, cost_ahead, goal_distance_m)
        return clamp_twist(target, self.robot, math.inf), mode

    def _target(self, trajectory: Trajectory | None, measured: Twist2D, limit: float,
                cost_ahead: float, goal_distance_m: float) -> tuple[Twist2D, PursuitMode]:
        """The unramped command and the mode that produced it."""
        s, robot = self.settings, self.robot
        if limit <= 0.0:
            return ZERO_TWIST, PursuitMode.HALT
        if trajectory is None or len(trajectory) == 0:
            return ZERO_TWIST, PursuitMode.IDLE
        if goal_distance_m <= s.goal_tolerance_m:
            return ZERO_TWIST, PursuitMode.GOAL

        distance = lookahead_distance(measured.speed, s)
        point, seg = _lookahead(trajectory.xy, distance)
        v_max = robot.max_speed_mps
        # the plan's speed up to the lookahead point (its last pose has speed 0 by construction,
        # which must not stall the approach to a goal inside the lookahead circle)
        v_plan = float(np.max(np.abs(trajectory.speeds_mps[:max(seg, 1)])))
        v = min(v_plan, v_max, limit,
                cost_speed_limit(cost_ahead, v_max, s.cost_slowdown_threshold,
                                 s.cost_slowdown_gain, s.min_regulated_speed_mps),
                goal_speed_limit(goal_distance_m, v_max, s.goal_slowdown_m,
                                 s.min_regulated_speed_mps))

        if robot.model == RobotModel.HOLONOMIC.value:
            heading = math.remainder(float(trajectory.poses[seg, 2]), math.tau)
            omega = min(max(s.heading_gain * heading, -robot.max_angular_rps), robot.max_angular_rps)
            norm = float(np.hypot(*point))
            if norm < _EPS:
                return Twist2D(0.0, omega, 0.0), PursuitMode.TRACK
            return (Twist2D(v * float(point[0]) / norm, omega, v * float(point[1]) / norm),
                    PursuitMode.TRACK)

        bearing = math.atan2(float(point[1]), float(point[0]))
        if abs(bearing) > s.rotate_in_place_angle_rad:
            omega = math.copysign(s.rotate_in_place_fraction * robot.max_angular_rps, bearing)
            return Twist2D(0.0, omega, 0.0), PursuitMode.ROTATE
        k = curvature_to_point(point)
        v = min(v, curvature_speed_limit(k, v_max, s.regulated_min_radius_m))
        if abs(k) > _EPS:
            v = min(v, robot.max_angular_rps / abs(k))
        return Twist2D(v, v * k, 0.0), PursuitMode.TRACK
