"""The social-force crowd: simulated pedestrians that walk waypoints and avoid each other, walls and the robot.

Each agent ``a`` (position ``x_a`` [m], velocity ``v_a`` [m/s], radius ``r_a`` [m],
heading ``h_a``, the unit vector of ``v_a``) obeys the social-force model of
Helbing & Molnár (1995), "Social force model for pedestrian dynamics", Phys.
Rev. E 51(5):4282, with the exponential, radius-aware interaction of Helbing,
Farkas & Vicsek (2000), "Simulating dynamical features of escape panic", Nature
407:487. All forces are per unit mass [m/s²]; the sums run over the other active
agents ``b`` and, for agents that react to it, the robot (radius ``R``, with its
own ``A_R``, ``B_R`` in place of ``A``, ``B``; it counts twice with ``A_R / 2``, at
its position and where its velocity takes it in ``robot_lookahead_s``, so people
also give way to a robot that drives at them)::

    dv_a/dt = (v0_a e_a - v_a) / tau                                        driving term     (HM95 eq. 2)
            + sum_b [w(phi_ab) A exp((r_ab - d_ab) / B) + k max(0, r_ab - d_ab)] n_ab
                                                                          repulsion, contact (HFV00 eq. 2)
            + sum_b s A exp((r_ab - d_ab) / B_E) max(0, cos phi_ab) u_ab t_a   evasion
            + A_W exp((r_a - d_aW) / B_W) n_aW                               nearest wall     (HFV00 eq. 3)
            + K_g max(0, |c_g - x_a| - rho_g) (c_g - x_a) / |c_g - x_a|      group cohesion
    dx_a/dt = v_a,   |v_a| <= f_max v0_a                                     speed cap        (HM95 eq. 5)

with ``e_a`` the unit vector to the current waypoint, ``d_ab`` the centre distance,
``r_ab = r_a + r_b``, ``n_ab = (x_a - x_b) / d_ab``, ``t_a`` the unit vector to the
right of ``h_a``, ``cos phi_ab = -n_ab . h_a`` (``b`` ahead: positive) and the
anisotropy ``w(phi) = lambda + (1 - lambda)(1 + cos phi) / 2`` (HM95's
angle-dependent weight, in the form of Helbing & Johansson 2009, "Pedestrian,
crowd and evacuation dynamics", Encycl. Complexity Syst. Sci.).

The evasion term is not in HM95: the circular repulsion acts late and, for an
exact head-on encounter, only along the line of approach, where the model
deadlocks. It pushes sideways, away from what is ahead
(``u_ab = clip(n_ab . t_a / beta + 1, -1, 1)``), and to the right when the other
is dead ahead: the side preference of right-hand traffic that HM95 discuss for
lane formation. The group term is the attraction to the centroid ``c_g`` of
Moussaïd et al. (2010), "The walking behaviour of pedestrian social groups",
PLoS ONE 5(4):e10047, here with a dead zone of radius ``rho_g``.

Integration is semi-implicit Euler per sub-step ``h`` (at most
``max_substep_s``): the relaxation term is implicit (stable for any ``h / tau``),
the interaction forces explicit, and the new velocity moves the position::

    v' = (v + h (v0 e / tau + F(x, v))) / (1 + h / tau),   v' <- v' min(1, f_max v0 / |v'|)
    x' = x + h v'

After the position update an agent that would cut into a wall is put back at
``d_aW = r_a`` and loses its velocity component into the wall, so walls are not
crossed even under crowd pressure. The static geometry is queried once per
:meth:`Crowd.step` call (nearest point and normal); the sub-steps use the wall's
tangent plane through that point.

Scripted agents (:mod:`g2nav_safe.sim.crowd.scripted`) move exactly along their
polyline at their desired speed and feel no force; they still repel the others. An
agent waits, visible, at its start until its ``start_time_s``; after its final
waypoint a non-looping agent is removed (inactive). The random generator is used only for a small start jitter of the
force-driven agents, so a run is a deterministic function of the specs and the seed.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError
from g2nav_safe.sim.checks import check_number, finite_pair
from g2nav_safe.sim.crowd.scripted import ScriptedPaths
from g2nav_safe.sim.crowd.specs import AgentSpec, SocialForceParams, WallGeometry
from g2nav_safe.sim.shapes import DynamicShapes, FloatArray

logger = logging.getLogger(__name__)

#: source columns of the robot in the pair matrices: now, and ``robot_lookahead_s`` ahead
_ROBOT_COLUMNS = 2

__all__ = ["ROBOT_AT_REST_MPS", "Crowd"]


#: a robot slower than this [m/s] is at rest: people stop at its body instead of walking through
#: it (the metrics' at-fault speed: contact with a robot at rest is never its fault)
ROBOT_AT_REST_MPS = 0.05


class Crowd:
    """A vectorised social-force crowd (model and integration in the module docstring).

    State after construction is at time 0; ``step(dt_s, t_s, ...)`` advances it from
    ``t_s`` to ``t_s + dt_s``. Agent ``i`` is ``specs[i]`` for the whole run; an agent
    that reached its final waypoint stays in the arrays with ``active[i] = False``.

    Args:
        specs: the agents.
        world: static geometry with ``nearest_point(xy, z_band=...)`` (see :class:`WallGeometry`),
            or ``None`` for no walls.
        params: model parameters (defaults if ``None``).
        rng: random generator for the start jitter of force-driven agents; ``None`` = no jitter.
    """

    def __init__(self, specs: Sequence[AgentSpec], world: WallGeometry | None = None,
                 params: SocialForceParams | None = None, rng: np.random.Generator | None = None) -> None:
        self.specs: tuple[AgentSpec, ...] = tuple(specs)
        for i, s in enumerate(self.specs):
            if not isinstance(s, AgentSpec):
                raise InputError(f"specs[{i}]", "an AgentSpec", type(s).__name__)
        if world is not None and not callable(getattr(world, "nearest_point", None)):
            raise InputError("world", "an object with nearest_point(xy, z_band) or None",
                             type(world).__name__)
        if params is not None and not isinstance(params, SocialForceParams):
            raise InputError("params", "SocialForceParams or None", type(params).__name__)
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise InputError("rng", "a numpy.random.Generator or None", type(rng).__name__)
        self.world = world
        self.params = params or SocialForceParams()
        p = self.params
        specs = self.specs
        n = len(specs)
        self._n = n
        self._x = np.array([s.start for s in specs], dtype=np.float64).reshape(n, 2)
        self._v = np.zeros((n, 2))
        self._r = np.array([s.radius_m for s in specs], dtype=np.float64)
        self._height_m = np.array([s.height_m for s in specs], dtype=np.float64)
        self._v0 = np.array([s.desired_speed_mps for s in specs], dtype=np.float64)
        self._vmax = self._v0 * p.max_speed_factor
        self._v0_per_tau = self._v0 / p.relaxation_time_s
        self._t_start = np.array([s.start_time_s for s in specs], dtype=np.float64)
        self._scripted = np.array([s.scripted for s in specs], dtype=bool)
        self._reactive = np.array([s.reactive_to_robot and not s.scripted for s in specs], dtype=bool)
        self._loop = np.array([s.loop for s in specs], dtype=bool)
        self._active = np.ones(n, dtype=bool)
        self._dynamic = ~self._scripted
        self._last_start_s = float(self._t_start.max()) if n else 0.0
        self._labels = tuple(s.label for s in specs)

        n_wp_max = max((len(s.waypoints) for s in specs), default=1)
        self._wps = np.zeros((n, n_wp_max, 2))
        for i, s in enumerate(specs):
            self._wps[i, : len(s.waypoints)] = s.waypoints
            self._wps[i, len(s.waypoints):] = s.waypoints[-1]
        self._n_wp = np.array([len(s.waypoints) for s in specs], dtype=np.int64)
        self._wp_idx = np.zeros(n, dtype=np.int64)
        self._rows = np.arange(n)
        self._goal = self._wps[:, 0].copy()  # current waypoint of each agent

        # groups: ids -> 0..G-1; -1 = none; a group of one has no cohesion
        ids = sorted({s.group for s in specs if s.group is not None})
        index = {g: k for k, g in enumerate(ids)}
        self._group = np.array([index[s.group] if s.group is not None else -1 for s in specs], dtype=np.int64)
        self._n_groups = len(ids)

        first_goal = self._wps[:, 0] - self._x if n else np.zeros((0, 2))
        norm = np.hypot(first_goal[:, 0], first_goal[:, 1])
        ahead = norm > 1e-9
        self._heading = np.where(ahead[:, None], first_goal / np.where(ahead, norm, 1.0)[:, None],
                                 np.array([1.0, 0.0]))

        self._scripted_idx = np.flatnonzero(self._scripted)
        self._paths = (ScriptedPaths([specs[i] for i in self._scripted_idx]) if self._scripted_idx.size
                       else None)

        if rng is not None and p.start_noise_m > 0.0:
            jitter = rng.normal(0.0, p.start_noise_m, size=(n, 2))
            self._x[~self._scripted] += jitter[~self._scripted]

        bag_idx = [i for i, s in enumerate(specs) if s.bag is not None]
        bags = [b for b in (specs[i].bag for i in bag_idx) if b is not None]
        self._bag_idx = np.array(bag_idx, dtype=np.int64)
        self._bag_side = np.array([-1.0 if b.side == "right" else 1.0 for b in bags], dtype=np.float64)
        self._bag_offset = np.array([b.offset_m for b in bags], dtype=np.float64)
        self._bag_radius = np.array([b.radius_m for b in bags], dtype=np.float64)
        self._bag_z = np.array([b.z_m for b in bags], dtype=np.float64).reshape(-1, 2)
        self._bag_amp = np.array([b.swing_amplitude_m for b in bags], dtype=np.float64)
        self._bag_omega = np.array([2.0 * math.pi * b.swing_hz for b in bags], dtype=np.float64)
        # golden-angle phase offsets so that the bags of a crowd do not swing in step
        self._bag_phase0 = np.mod(self._bag_idx * 2.399963229728653, 2.0 * math.pi)

        # pair-force buffers: columns are the agents, then the robot
        m = n + _ROBOT_COLUMNS
        self._src = np.ones((m, 3))  # x, y, 1
        self._right = np.array([1.0, -1.0])
        self._lin = np.zeros((4 * n, 3))
        self._lin[:n, 0] = -1.0  # rows giving x_a - x_b
        self._lin[n: 2 * n, 1] = -1.0  # rows giving y_a - y_b
        self._proj = np.zeros((4 * n, m))
        self._buf = np.zeros((6, n, m))
        self._rsum = np.zeros((n, m))
        self._rsum[:, :n] = self._r[:, None] + self._r[None, :]
        self._rsum_robot_m = math.nan  # robot radius the robot columns of _rsum were made for
        self._strength_col = np.full(m, p.agent_strength_mps2)
        self._strength_col[n:] = p.robot_strength_mps2 / _ROBOT_COLUMNS
        self._evasion_col = p.evasion_strength * self._strength_col
        self._inv_range_col = np.full(m, 1.0 / p.agent_range_m)
        self._inv_range_col[n:] = 1.0 / p.robot_range_m
        self._overlap_floor_m = -60.0 * min(p.agent_range_m, p.robot_range_m, p.evasion_range_m)
        self._ani0 = p.anisotropy + 0.5 * (1.0 - p.anisotropy)  # w = ani0 + ani1 cos(phi)
        self._ani1 = 0.5 * (1.0 - p.anisotropy)
        self._floor = np.zeros((n, m))
        self._floor_key: tuple[bytes, bool] | None = None
        self._centroid = np.zeros((n, n))
        self._centroid_key: bytes | None = None

        self._time_s = 0.0
        self._wall_normal = np.zeros((n, 2))
        self._any_wall = False
        self._wall_offset = np.full(n, -np.inf)
        self._wall_normal_per_range = np.zeros((n, 2))
        self._wall_log_offset = np.full(n, -np.inf)
        self._log_wall_strength = math.log(p.wall_strength_mps2) if p.wall_strength_mps2 > 0.0 else -math.inf
        self._wall_query_xy = self._x.copy()  # where each agent was at its last wall query
        self._wall_slack_m = np.full(n, -np.inf)  # re-query once it has moved this far (-inf: now)
        logger.debug("crowd of %d agents (%d scripted, %d groups), walls: %s", n, self._scripted_idx.size,
                     self._n_groups, world is not None)

    # ----------------------------------------------------------------- state
    @property
    def n_agents(self) -> int:
        return self._n

    @property
    def positions(self) -> FloatArray:
        """``(N, 2)`` agent centres [m] (odom); inactive agents keep their last position."""
        return self._x.copy()

    @property
    def velocities(self) -> FloatArray:
        """``(N, 2)`` agent velocities [m/s] (zero for inactive and waiting agents)."""
        return self._v.copy()

    @property
    def radii(self) -> FloatArray:
        """``(N,)`` body radii [m]."""
        return self._r.copy()

    @property
    def active(self) -> NDArray[np.bool_]:
        """``(N,)`` True while an agent is in the scene (also while it waits for its start time)."""
        return self._active.copy()

    @property
    def waypoint_index(self) -> NDArray[np.int64]:
        """``(N,)`` index of the waypoint each agent is heading for."""
        return self._wp_idx.copy()

    @property
    def time_s(self) -> float:
        """Time of the current state [s]."""
        return self._time_s

    # ------------------------------------------------------------------ step
    def step(self, dt_s: float, t_s: float, robot_xy: Any, robot_velocity_xy: Any,
             robot_radius_m: float) -> None:
        """Advance the crowd from ``t_s`` to ``t_s + dt_s``.

        Sub-steps of at most ``params.max_substep_s``; the robot is moved along
        ``robot_velocity_xy`` within the step.

        Args:
            dt_s: step length [s], > 0.
            t_s: time at the start of the step [s].
            robot_xy: robot centre ``(2,)`` [m] (odom) at ``t_s``, or ``None`` for no robot.
            robot_velocity_xy: robot velocity ``(2,)`` [m/s] (odom).
            robot_radius_m: robot footprint radius [m].

        Raises:
            InputError: a non-finite or non-positive ``dt_s``, a bad robot state, or a
                ``world.nearest_point`` answer of the wrong shape.
        """
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0.0):
            raise InputError("crowd.step.dt_s", "a finite number > 0", repr(dt_s))
        if not (isinstance(t_s, (int, float)) and math.isfinite(t_s)):
            raise InputError("crowd.step.t_s", "a finite number", repr(t_s))
        if robot_xy is None:
            robot = None
        else:
            rx, ry = finite_pair(robot_xy, "crowd.step.robot_xy")
            rvx, rvy = finite_pair(robot_velocity_xy, "crowd.step.robot_velocity_xy")
            rr = check_number(robot_radius_m, "crowd.step.robot_radius_m", 0.0, 10.0)
            robot = (rx, ry, rvx, rvy, rr)
        if self._n == 0:
            self._time_s = t_s + dt_s
            return
        n_sub = max(1, math.ceil(dt_s / self.params.max_substep_s - 1e-9))
        h = dt_s / n_sub
        self._query_walls()
        for k in range(n_sub):
            tk = t_s + k * h
            robot_k = None if robot is None else (robot[0] + robot[2] * k * h, robot[1] + robot[3] * k * h,
                                                  robot[4], robot[2], robot[3])
            self._substep(h, tk, robot_k)
        self._time_s = t_s + dt_s

    def _query_walls(self) -> None:
        """Refresh the nearest wall point of the agents that may have come near a wall.

        The distance to static geometry changes at most as fast as an agent moves, so an
        agent that was ``d`` from the nearest wall and has moved less than
        ``d - r - wall_requery_margin_m`` since is still more than the margin away from
        every wall: its wall force is negligible and no wall can be touched, and it is
        not queried again. Agents near walls are queried on every step.
        """
        if self.world is None:
            return
        p = self.params
        x = self._x
        moved = np.hypot(x[:, 0] - self._wall_query_xy[:, 0], x[:, 1] - self._wall_query_xy[:, 1])
        need = self._active & (moved >= self._wall_slack_m)
        if not need.any():
            return
        idx = np.flatnonzero(need)
        xq = x[idx]
        pts, dist = self.world.nearest_point(xq, z_band=(p.wall_z_min_m, p.wall_z_max_m))
        pts = np.asarray(pts, dtype=np.float64)
        dist = np.asarray(dist, dtype=np.float64)
        k = idx.shape[0]
        if pts.shape != (k, 2) or dist.shape != (k,):
            raise InputError("world.nearest_point", f"arrays of shape ({k}, 2) and ({k},) for {k} points",
                             f"got {pts.shape} and {dist.shape}")
        away = xq - pts
        norm = np.hypot(away[:, 0], away[:, 1])
        valid = (norm > 1e-9) & (dist < np.inf)  # NaN compares False
        inv = np.where(valid, 1.0 / np.where(valid, norm, 1.0), 0.0)
        normal = np.where(valid[:, None], away * inv[:, None], 0.0)
        # on the tangent plane d_aW(x) = x . n_a - p_a . n_a; keep r_a + p_a . n_a (-inf: no wall)
        offset = np.where(valid, self._r[idx] + (np.where(valid[:, None], pts, 0.0) * normal).sum(axis=1),
                          -np.inf)
        inv_range = 1.0 / p.wall_range_m
        self._wall_normal[idx] = normal
        self._wall_offset[idx] = offset
        self._wall_normal_per_range[idx] = normal * inv_range
        self._wall_log_offset[idx] = offset * inv_range + self._log_wall_strength
        self._wall_query_xy[idx] = xq
        self._wall_slack_m[idx] = np.where(np.isnan(dist), -np.inf,
                                           dist - self._r[idx] - p.wall_requery_margin_m)
        self._any_wall = bool(np.isfinite(self._wall_offset).any())

    def _substep(self, h: float, t_s: float, robot: tuple[float, float, float, float, float] | None) -> None:
        movers = self._dynamic & self._active
        if t_s < self._last_start_s:
            movers &= t_s >= self._t_start
        if movers.any():
            self._move_agents(h, movers, robot)
        if self._paths is not None:
            x, v = self._x, self._v
            idx = self._scripted_idx
            xy, vel, arrived = self._paths.evaluate(t_s + h)
            live = self._active[idx]
            x[idx[live]] = xy[live]
            v[idx[live]] = vel[live]
            gone = idx[live & arrived]
            if gone.size:
                self._active[gone] = False
                v[gone] = 0.0
                logger.debug("scripted agents %s arrived at t=%.2f s", gone.tolist(), t_s + h)

    def _pair_floor(self, robot_present: bool) -> FloatArray:
        """``(N, N+2)`` lower bound of the pair distances: ``inf`` where column ``b`` exerts no force on row ``a``.

        Columns are the agents, then the robot (now and looked ahead). Elsewhere the
        floor is 1 um, which keeps coincident centres finite. Recomputed only when the
        set of active agents or the presence of the robot changes.
        """
        key = (self._active.tobytes(), robot_present)
        if key != self._floor_key:
            n = self._n
            floor = np.full((n, n + _ROBOT_COLUMNS), 1e-6)
            floor[self._rows, self._rows] = np.inf
            floor[:, :n][:, ~self._active] = np.inf
            floor[~self._reactive, n:] = np.inf
            if not robot_present:
                floor[:, n:] = np.inf
            self._floor = floor
            self._floor_key = key
        return self._floor

    def _centroid_operator(self) -> FloatArray:
        """``(N, N)`` matrix ``G`` with ``(G @ x)[a] = c_g(a) - x_a`` over the active members of a's group.

        Rows of agents without a group, inactive agents and groups with a single
        active member are zero. Recomputed only when the set of active agents changes.
        """
        key = self._active.tobytes()
        if key != self._centroid_key:
            n = self._n
            member = self._active & (self._group >= 0)
            same = (self._group[:, None] == self._group[None, :]) & member[:, None] & member[None, :]
            count = same.sum(axis=1)
            op = same / np.maximum(count, 1)[:, None]
            op[self._rows, self._rows] -= 1.0
            op[count < 2] = 0.0
            self._centroid = op if n else np.zeros((0, 0))
            self._centroid_key = key
        return self._centroid

    def _move_agents(self, h: float, movers: NDArray[np.bool_],
                     robot: tuple[float, float, float, float, float] | None) -> None:
        """One sub-step of the force-driven agents ``movers`` (all rows are computed, movers are written).

        Written for speed: a few whole-array operations, the pair sums as one matrix product.
        """
        p = self.params
        n = self._n
        x, v, r = self._x, self._v, self._r

        speed = np.hypot(v[:, 0], v[:, 1])
        heading = self._heading  # kept while an agent stands (nearly) still
        np.divide(v, speed[:, None], out=heading, where=(speed > 0.1)[:, None])

        to_goal = self._goal - x
        goal_dist = np.hypot(to_goal[:, 0], to_goal[:, 1])
        drive = to_goal * (self._v0_per_tau / np.maximum(goal_dist, 1e-9))[:, None]

        # agents and the robot as one set of sources: columns n, n+1 are the robot
        src = self._src
        src[:n, :2] = x
        if robot is not None:
            src[n, :2] = robot[:2]
            src[n + 1, 0] = robot[0] + robot[3] * p.robot_lookahead_s
            src[n + 1, 1] = robot[1] + robot[4] * p.robot_lookahead_s
            if robot[2] != self._rsum_robot_m:
                self._rsum[:, n:] = (r + robot[2])[:, None]
                self._rsum_robot_m = robot[2]
        # one matrix product over the sources' homogeneous coordinates (x_b, y_b, 1) gives, per pair,
        # x_a - x_b, y_a - y_b, h_a . (x_b - x_a) and -t_a . (x_b - x_a) / beta (t_a: right of h_a)
        right = heading[:, ::-1] * self._right  # t_a = (h_y, -h_x)
        lin = self._lin  # rows (-1, 0, x_a), (0, -1, y_a), (h_a, -h_a . x_a), (-t_a, t_a . x_a) / beta
        lin[: 2 * n, 2].reshape(2, n)[:] = x.T
        inv_bias = 1.0 / p.evasion_bias
        lin[2 * n: 3 * n, :2] = heading
        hx = heading * x
        lin[2 * n: 3 * n, 2] = -(hx[:, 0] + hx[:, 1])
        np.multiply(right, -inv_bias, out=lin[3 * n:, :2])
        tx = right * x
        lin[3 * n:, 2] = (tx[:, 0] + tx[:, 1]) * inv_bias
        proj = self._proj
        np.matmul(lin, src.T, out=proj)
        dx, dy, cos_phi, side = proj[:n], proj[n: 2 * n], proj[2 * n: 3 * n], proj[3 * n:]

        buf = self._buf  # (N, N+2) work arrays, reused: no allocation per sub-step
        tmp = buf[5]
        d = np.multiply(dx, dx, out=buf[0])
        d += np.multiply(dy, dy, out=tmp)
        np.sqrt(d, out=d)
        # no force where the mask says so (d = inf); coincident centres: no direction, no NaN
        np.maximum(d, self._pair_floor(robot is not None), out=d)
        inv_d = np.divide(1.0, d, out=buf[1])
        overlap = np.subtract(self._rsum, d, out=buf[2])
        # far pairs: a floor keeps exp out of its slow subnormal range (at most exp(-60) ~ 1e-26);
        # masked pairs (d = inf) get no force anyway through 1 / d = 0
        np.maximum(overlap, self._overlap_floor_m, out=overlap)
        mag = np.multiply(overlap, self._inv_range_col, out=buf[3])
        np.exp(mag, out=mag)
        mag *= self._strength_col
        # cos(phi_ab) = -n_ab . h_a (b ahead: > 0), u_ab = n_ab . t_a / beta + 1 (b dead ahead: 1)
        cos_phi *= inv_d
        side *= inv_d
        radial = np.multiply(cos_phi, self._ani1, out=buf[4])
        radial += self._ani0
        radial *= mag
        if overlap.max() > 0.0:
            np.maximum(overlap, 0.0, out=tmp)
            tmp *= p.contact_stiffness_per_s2
            radial += tmp
        radial *= inv_d
        qs = radial @ src  # columns: sum_b q_ab x_b, sum_b q_ab y_b, sum_b q_ab
        force = x * qs[:, 2:3] - qs[:, :2]  # sum_b radial_ab n_ab
        # evasion: sideways along t_a, away from what is ahead (to the right if it is dead ahead)
        side += 1.0
        np.minimum(side, 1.0, out=side)
        np.maximum(side, -1.0, out=side)
        np.maximum(cos_phi, 0.0, out=cos_phi)
        side *= cos_phi
        np.multiply(overlap, 1.0 / p.evasion_range_m, out=tmp)
        side *= np.exp(tmp, out=tmp)
        lateral = side @ self._evasion_col  # s A_b per column
        force += right * lateral[:, None]
        force += drive

        # the nearest wall, on its tangent plane through the queried point (no contact term:
        # the position update below never lets an agent into a wall)
        if self._any_wall and p.wall_strength_mps2 > 0.0:
            # ln A_W + (r_a - d_aW) / B_W, floored against subnormals; -inf rows (no wall) give 0
            w_arg = self._wall_log_offset - (x * self._wall_normal_per_range).sum(axis=1)
            w_mag = np.exp(np.maximum(w_arg, -60.0, out=w_arg))
            force += self._wall_normal * w_mag[:, None]

        # group cohesion towards the centroid of the group's active members
        if self._n_groups:
            to_c = self._centroid_operator() @ x  # c_g(a) - x_a, zero rows for agents without a group
            cd = np.hypot(to_c[:, 0], to_c[:, 1])
            pull = p.group_stiffness_per_s2 * np.maximum(cd - p.group_radius_m, 0.0) / np.maximum(cd, 1e-9)
            force += to_c * pull[:, None]

        # semi-implicit Euler: implicit relaxation, explicit interactions, then the speed cap
        v_new = v + h * force
        v_new *= 1.0 / (1.0 + h / p.relaxation_time_s)
        sp = np.hypot(v_new[:, 0], v_new[:, 1])
        if (sp > self._vmax).any():
            v_new *= np.minimum(1.0, self._vmax / sp)[:, None]
        x_new = x + h * v_new

        if self._any_wall:
            wn = self._wall_normal
            push = self._wall_offset - (x_new * wn).sum(axis=1)  # r_a - d_aW after the move
            if (push > 0.0).any():
                np.maximum(push, 0.0, out=push)
                x_new += wn * push[:, None]
                into = np.minimum((v_new * wn).sum(axis=1), 0.0) * (push > 0.0)
                v_new -= wn * into[:, None]

        if robot is not None and math.hypot(robot[3], robot[4]) < ROBOT_AT_REST_MPS:
            # bodies: nobody walks INTO a robot at rest (reactive or not). A moving robot is not
            # a wall: contact with it is an overlap, which the metrics count as the robot's
            # (moving) fault, as the issue defines at-fault contact
            rc = np.array([robot[0], robot[1]])
            reach = self._r + robot[2]
            d_old = np.hypot(x[:, 0] - rc[0], x[:, 1] - rc[1])
            rel = x_new - rc
            d_new = np.hypot(rel[:, 0], rel[:, 1])
            blocked = movers & (d_new < reach) & (d_old >= reach - 1e-9)
            if blocked.any():
                nrm = rel[blocked] / np.maximum(d_new[blocked], 1e-9)[:, None]
                # just outside contact, so rounding never reads as an overlap
                x_new[blocked] = rc + nrm * (reach[blocked] + 1e-6)[:, None]
                inward = np.minimum((v_new[blocked] * nrm).sum(axis=1), 0.0)
                v_new[blocked] -= nrm * inward[:, None]

        if movers.all():
            self._x = x = x_new  # the new arrays replace the state (no copy)
            self._v = v = v_new
        else:
            m = movers[:, None]
            np.copyto(x, x_new, where=m)
            np.copyto(v, v_new, where=m)

        # waypoints reached: advance, wrap for looping agents, remove at the destination
        to_goal = self._goal - x
        reached = movers & (np.hypot(to_goal[:, 0], to_goal[:, 1]) <= p.waypoint_tolerance_m)
        if reached.any():
            nxt = self._wp_idx + 1
            end = reached & (nxt >= self._n_wp)
            self._wp_idx = np.where(reached, np.where(end & self._loop, 0, np.minimum(nxt, self._n_wp - 1)),
                                    self._wp_idx)
            self._goal = self._wps[self._rows, self._wp_idx]
            done = end & ~self._loop
            if done.any():
                self._active[done] = False
                v[done] = 0.0
                logger.debug("agents %s reached their destination", np.flatnonzero(done).tolist())

    # ---------------------------------------------------------------- shapes
    def shapes(self, t_s: float) -> DynamicShapes:
        """Cylinders of the active persons and their bags at the current state (odom).

        Args:
            t_s: time [s] for the bag swing phase (normally :attr:`time_s`).

        Returns:
            Persons first (kind ``"person"``, ``owner`` = agent index), then bags (kind
            ``"bag"``, ``owner`` = carrier index, velocity = carrier velocity + swing velocity).
        """
        if not (isinstance(t_s, (int, float)) and math.isfinite(t_s)):
            raise InputError("crowd.shapes.t_s", "a finite number", repr(t_s))
        idx = np.flatnonzero(self._active)
        persons = DynamicShapes(
            xy=self._x[idx].copy(), radius_m=self._r[idx].copy(),
            z_m=np.column_stack([np.zeros(idx.size), self._height_m[idx]]),
            velocity_xy=self._v[idx].copy(), kind=("person",) * idx.size,
            label=tuple(self._labels[i] for i in idx), owner=idx.astype(np.int64))
        if not self._bag_idx.size:
            return persons
        live = self._active[self._bag_idx]
        if not live.any():
            return persons
        b = self._bag_idx[live]
        x, v = self._x[b], self._v[b]
        speed = np.hypot(v[:, 0], v[:, 1])
        walking = speed > 0.1
        heading = np.where(walking[:, None], v / np.where(walking, speed, 1.0)[:, None], self._heading[b])
        left = np.column_stack([-heading[:, 1], heading[:, 0]])
        side = left * self._bag_side[live][:, None]
        q = np.clip(speed / self._v0[b], 0.0, 1.0)
        omega = self._bag_omega[live]
        phi = omega * t_s + self._bag_phase0[live]
        amp = self._bag_amp[live] * q
        fwd = amp * np.sin(phi)
        out = self._bag_offset[live] + 0.5 * amp * np.sin(phi) ** 2
        fwd_rate = amp * omega * np.cos(phi)
        out_rate = 0.5 * amp * omega * np.sin(2.0 * phi)
        bags = DynamicShapes(
            xy=x + fwd[:, None] * heading + out[:, None] * side,
            radius_m=self._bag_radius[live].copy(), z_m=self._bag_z[live].copy(),
            velocity_xy=v + fwd_rate[:, None] * heading + out_rate[:, None] * side,
            kind=("bag",) * b.size, label=("bag",) * b.size, owner=b.astype(np.int64))
        return DynamicShapes.concat([persons, bags])
