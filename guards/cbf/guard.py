"""The CBF-QP guard: the smallest change to a command that keeps every barrier.

The model and the barrier condition are in :mod:`guards.cbf.barrier`, the obstacles in
:mod:`guards.cbf.obstacles`, the QP solvers in :mod:`guards.cbf.backends`.

QP
==

With ``z_n`` the nominal command clipped to what the base can reach::

    minimise    sum_j w_j (z_j - z_n,j)^2        (w = cbf.weight_v, weight_omega | weight_vy)
    subject to  (ROW) for every obstacle, at lam = 0 and lam = response_lag,
                z_lo <= z <= z_hi.

The box ``[z_lo, z_hi]`` is the robot's limits (``max_speed_mps``,
``max_reverse_mps``, ``max_angular_rps``, the input speed limit), narrowed so that
the filter never speeds the translation up: each of ``v`` (and ``vy``) stays
between 0 and its nominal value. It is then clipped to the reachable interval.
Rows that no point of the box can violate are dropped before solving (they hold
for any solution). The command sent is ``z`` clipped back into the nominal box
(if the base cannot slow down to the nominal within the period, the nominal is
sent and the base's limit does the rest).

Solvers: :mod:`guards.cbf.backends` (``cbf.solver``: ``daqp`` by default, ``osqp``, or any
``qpsolvers:<solver>``). ``daqp`` and ``osqp`` warm-start from the last solution.

Every solution is checked against its own box and rows (violation at most
1e-6) before it is used.

The rows of the last :meth:`CbfQpGuard.apply` are kept in
:attr:`CbfQpGuard.last_problem` (a :class:`~guards.cbf.barrier.BarrierProblem`), so a
caller can check that the command the guard let through satisfies them:
``guard.last_problem.satisfied(result.command)``.


Results
=======

* PASS: the nominal already satisfies every row (to 1e-9): it is let through
  unchanged and no QP is solved.
* LIMIT (``CBF_FILTERED``): the filtered command; ``speed_limit_mps`` is its
  speed.
* STOP: ``CBF_INFEASIBLE`` (the robot is already inside an obstacle's ``r``, or
  no command in the box satisfies every row), ``CBF_UNSOLVED`` (the solver failed
  or raised), ``CBF_UNVERIFIED`` (the solution is not finite or violates its own
  constraints by more than 1e-6). Bad or stale input STOPs with the shared
  checks' reasons (:mod:`guards.input_check`), as the reflex guard does.

Evidence: ``min_h`` (and which obstacle), ``n_obstacles``, ``n_agents``,
``n_rows`` (all barrier rows), ``n_constraints`` (rows in the QP after dropping
redundant ones), ``n_active`` and ``active`` (rows with slack <= 1e-7 at the
solution), ``qp_status``, ``solver``, ``solve_time_s``, ``max_violation``,
``nominal_violation``, ``turn_error_mps`` and the point counts.

Where the stack uses it: see ``docs/guards.md`` ("CBF-QP filter"); it is the
last stage of the guard chain (the registry refuses another order), judging the
candidate command (or a BRAKE's ramp), so the command that leaves the stack is
the one it verified.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import (
    CbfSettings,
    CostmapSettings,
    InputCheckSettings,
    ReflexZoneSettings,
    RobotSettings,
)
from g2nav_safe.obstacle_points import ObstaclePoints
from g2nav_safe.types import ZERO_TWIST, RobotModel, Twist2D
from guards.base import Action, GuardInput, GuardResult, Reason
from guards.cbf.backends import QpBackend, QpResult, make_backend
from guards.cbf.barrier import (
    ACTIVE_TOL,
    PASS_TOL,
    SAME_TOL,
    VERIFY_TOL,
    BarrierProblem,
    barrier_row,
    barrier_value,
)
from guards.cbf.obstacles import Obstacles, agent_obstacles, lidar_obstacles
from guards.chain import limit_command
from guards.input_check import (
    InputProblem,
    check_cloud,
    check_motion,
    check_time,
    internal_error_result,
    stop_result,
)

logger = logging.getLogger(__name__)

__all__ = ["CbfQpGuard", "FilterOutcome"]


class FilterOutcome(NamedTuple):
    """What :meth:`CbfQpGuard.filter_command` decided.

    Attributes:
        action: PASS, LIMIT or STOP.
        reason: CLEAR, CBF_FILTERED, CBF_INFEASIBLE, CBF_UNSOLVED or CBF_UNVERIFIED.
        command: the command to send (zero for STOP).
        evidence: numbers and strings for the audit record.
    """

    action: Action
    reason: Reason
    command: Twist2D
    evidence: dict[str, float | int | str]


def _reach(u_m: float, up: float, down: float) -> tuple[float, float]:
    """Velocities reachable in one period from ``u_m``: ``up``/``down`` are the speed-up/slow-down steps."""
    if u_m >= 0.0:
        return u_m - down, u_m + up
    return u_m - up, u_m + down


class _Boxes(NamedTuple):
    """Bounds of one cycle's QP, per decision variable (``(v, omega)`` or ``(v, vy)``).

    ``nominal`` is the command clipped to ``[lo, hi]``: the robot's limits, narrowed so that
    the translation is never faster than the nominal. ``[z_lo, z_hi]`` is that box clipped to
    the interval ``[r_lo, r_hi]`` the base can reach from ``measured`` in one period
    (infinite without ``cbf.acceleration_limits``).
    """

    nominal: tuple[float, float]
    lo: tuple[float, float]
    hi: tuple[float, float]
    z_lo: tuple[float, float]
    z_hi: tuple[float, float]
    r_lo: tuple[float, float]
    r_hi: tuple[float, float]
    measured: tuple[float, float]
    measured_omega: float = 0.0

    @property
    def nominal_reached(self) -> tuple[float, float]:
        """What the base reaches in one period when sent the nominal."""
        return (min(max(self.nominal[0], self.z_lo[0]), self.z_hi[0]),
                min(max(self.nominal[1], self.z_lo[1]), self.z_hi[1]))


class CbfQpGuard:
    """The CBF-QP safety filter as a guard stage (``"cbf"``); see the module docstring.

    Args:
        settings: the filter's settings (``StackSettings.cbf``).
        robot: model (unicycle or holonomic), limits and footprint.
        costmap: the height band of the LiDAR points that count as obstacles.
        reflex: the rules for registered points and the robot's own body, shared with the reflex guard.
        dt_s: the control period [s] (``1 / control_rate_hz``).
        input_check: input-check limits (stamp ages, non-finite points, minimum frame size)
            (``StackSettings.input_check``; default: its defaults).

    The guard keeps only a warm start and the last cycle's constraint set (reused when the
    same cycle's input is filtered again with another command, as the pipeline does for the
    outgoing command). It never raises.
    """

    name = "cbf"

    def __init__(self, settings: CbfSettings, robot: RobotSettings, costmap: CostmapSettings,
                 reflex: ReflexZoneSettings, dt_s: float, input_check: InputCheckSettings | None = None,
                 *, backend: QpBackend | str | None = None) -> None:
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0.0):
            from g2nav_safe.errors import ConfigError

            raise ConfigError("dt_s", dt_s, "a control period > 0 [s]")
        self.settings = settings
        self.robot = robot
        self.costmap = costmap
        self.reflex = reflex
        self.input_check = InputCheckSettings() if input_check is None else input_check
        self.dt_s = float(dt_s)
        self.holonomic = robot.model == RobotModel.HOLONOMIC.value
        self.backend: QpBackend = (make_backend(settings.solver if backend is None else backend)
                                   if backend is None or isinstance(backend, str) else backend)
        self._warm: NDArray[np.float64] | None = None
        self._problem: BarrierProblem | None = None
        self._cache_key: tuple[Any, ...] | None = None
        self._cache: tuple[Obstacles, dict[str, float | int | str]] | None = None

    def reset(self) -> None:
        """Forget the warm start, the cached constraint set and the last problem."""
        self._warm = None
        self._problem = None
        self._cache_key = None
        self._cache = None

    @property
    def last_problem(self) -> BarrierProblem | None:
        """The barrier rows of the last :meth:`apply` (or :meth:`filter_command`).

        ``None`` before the first call and after an apply that stopped on its input (no rows
        were built). After a PASS the rows are the PASS test's (the nominal's own turning
        bound); after a LIMIT the QP's (the bound of the whole reachable box, which the
        solution was verified against). Either way the command let through satisfies them:
        ``guard.last_problem.satisfied(result.command)`` (to :data:`VERIFY_TOL`). After a STOP
        they are the rows that could not be met (the PASS test's when already inside an obstacle).
        """
        return self._problem

    # -- the guard interface ------------------------------------------------------------------------
    def apply(self, inp: GuardInput) -> GuardResult:
        self._problem = None
        try:
            return self._apply(inp)
        except Exception as exc:  # fail closed, never raise in the loop
            logger.exception("cbf guard raised")
            return internal_error_result(self.name, exc, inp)

    def _apply(self, inp: GuardInput) -> GuardResult:
        problem, obstacles, info = self._obstacles(inp)
        if problem is not None or obstacles is None:
            return stop_result(self.name, problem or InputProblem(Reason.MALFORMED_INPUT, "guard", "no obstacles"),
                               inp)
        limit = float(inp.speed_limit_mps)
        out = self.filter_command(obstacles, inp.command, inp.measured, limit)
        evidence: dict[str, float | int | str] = {**info, **out.evidence}
        if out.action == Action.STOP:
            return GuardResult(self.name, Action.STOP, out.reason, 0.0, ZERO_TWIST, inp.trajectory, evidence)
        if out.action == Action.PASS:
            return GuardResult(self.name, Action.PASS, Reason.CLEAR, limit, inp.command, inp.trajectory, evidence)
        return GuardResult(self.name, Action.LIMIT, out.reason, min(limit, out.command.speed), out.command,
                           inp.trajectory, evidence)

    # -- constraints from the input -----------------------------------------------------------------
    def _obstacles(self, inp: GuardInput) -> tuple[InputProblem | None, Obstacles | None,
                                                    dict[str, float | int | str]]:
        rz = self.reflex
        problem = check_time(inp.time_s)
        if problem is None:
            t = float(inp.time_s)
            problem = check_motion(inp, t, self.input_check.max_odom_age_s)
        if problem is not None:
            return problem, None, {}
        key = (float(inp.time_s), inp.cycle, inp.points_stamp_s, inp.odom_stamp_s)
        refs = (inp.points_xyz, inp.objects, inp.registered_mask)
        if (self._cache is not None and self._cache_key is not None and key == self._cache_key[0]
                and all(a is b for a, b in zip(refs, self._cache_key[1], strict=True))):
            return None, self._cache[0], dict(self._cache[1])
        pc = check_cloud(inp, t, self.input_check)
        if pc.problem is not None or pc.points is None or pc.objects is None:
            return pc.problem or InputProblem(Reason.MALFORMED_INPUT, "points_xyz", "unusable"), None, {}
        shared = inp.obstacles
        if shared is not None and not isinstance(shared, ObstaclePoints):
            return InputProblem(Reason.MALFORMED_INPUT, "obstacles", "not an ObstaclePoints",
                                {"type": type(shared).__name__}), None, {}
        s, table = self.settings, pc.objects
        op = ObstaclePoints.reuse_or_build(shared, inp.points_xyz, inp.registered_mask,
                                           min_height_m=self.costmap.min_height_m,
                                           max_height_m=self.costmap.max_height_m,
                                           self_filter_radius_m=rz.self_filter_radius_m)
        cells, counts = lidar_obstacles(op, table, s.obstacle_range_m, s.cell_m, rz.known_object_margin_m,
                                        rz.mask_trust_margin_m)
        agents = agent_obstacles(table, inp.objects, s.agent_range_m, s.agent_velocity_error_mps)
        obstacles = Obstacles.concat(cells, agents)
        info: dict[str, float | int | str] = {
            "n_points": op.n_points - op.n_nonfinite, "n_dropped_nonfinite": pc.n_dropped,
            "points_in_range": counts.points_in_range, "n_outside_height_band": op.n_outside_band,
            "points_registered": counts.points_registered,
            "n_obstacles": len(cells), "n_agents": len(agents)}
        self._cache_key = (key, refs)
        self._cache = (obstacles, dict(info))
        return None, obstacles, info

    # -- the filter proper --------------------------------------------------------------------------
    def _radii(self, obstacles: Obstacles) -> NDArray[np.float64]:
        s, r = self.settings, self.robot
        extra = r.footprint_radius_m + s.safety_margin_m + (0.0 if self.holonomic else s.lookahead_m)
        return obstacles.radius_m + extra

    def barrier_rows(self, obstacles: Obstacles, turn_error_mps: float = 0.0
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(h, ax, ay, b)`` per obstacle: (ROW) on the controlled point's average velocity.

        Computed with :func:`barrier_value` and :func:`barrier_row` on arrays; the robot's own
        ``turn_error_mps`` (see :meth:`turn_error`) adds to each obstacle's ``delta``.
        """
        s = self.settings
        px = 0.0 if self.holonomic else s.lookahead_m
        dx = px - obstacles.xy[:, 0]
        dy = 0.0 - obstacles.xy[:, 1]
        dist = np.hypot(dx, dy)
        h = barrier_value(dx, dy, self._radii(obstacles))
        ax, ay, b = barrier_row(dx, dy, dist, h, obstacles.velocity[:, 0], obstacles.velocity[:, 1],
                                obstacles.delta + turn_error_mps, s.gamma, self.dt_s)
        return h, np.asarray(ax, dtype=np.float64), np.asarray(ay, dtype=np.float64), np.asarray(b, dtype=np.float64)

    def _boxes(self, cmd: Twist2D, measured: Twist2D) -> _Boxes:
        """The nominal, its box and the reachable part of it, in the decision variables."""
        r, s, dt = self.robot, self.settings, self.dt_s
        rev = r.max_reverse_mps
        v, vmax = float(cmd.v), r.max_speed_mps
        lo0, hi0 = max(min(0.0, v), -rev), min(max(0.0, v), vmax)
        if self.holonomic:
            vy = float(cmd.vy)
            lo = (lo0, max(min(0.0, vy), -vmax))
            hi = (hi0, min(max(0.0, vy), vmax))
            nom = (v, vy)
            meas = (float(measured.v), float(measured.vy))
            steps = ((r.max_accel_mps2 * dt, r.max_decel_mps2 * dt),) * 2
        else:
            w = r.max_angular_rps
            lo, hi = (lo0, -w), (hi0, w)
            nom = (v, float(cmd.omega))
            meas = (float(measured.v), float(measured.omega))
            a = r.max_angular_accel_rps2 * dt
            steps = ((r.max_accel_mps2 * dt, r.max_decel_mps2 * dt), (a, a))
        nominal = (min(max(nom[0], lo[0]), hi[0]), min(max(nom[1], lo[1]), hi[1]))
        if not s.acceleration_limits:
            inf = math.inf
            return _Boxes(nominal, lo, hi, lo, hi, (-inf, -inf), (inf, inf), meas, float(measured.omega))
        r0, r1 = _reach(meas[0], *steps[0]), _reach(meas[1], *steps[1])
        r_lo, r_hi = (r0[0], r1[0]), (r0[1], r1[1])
        z_lo = (min(max(lo[0], r_lo[0]), r_hi[0]), min(max(lo[1], r_lo[1]), r_hi[1]))
        z_hi = (min(max(hi[0], r_lo[0]), r_hi[0]), min(max(hi[1], r_lo[1]), r_hi[1]))
        return _Boxes(nominal, lo, hi, z_lo, z_hi, r_lo, r_hi, meas, float(measured.omega))

    def turn_error(self, bx: _Boxes, command: Twist2D, z: tuple[float, float] | None = None) -> float:
        """Bound on the error of the linear motion model from turning within the period [m/s].

        The point moves at ``R(th(t)) q(t)`` with ``q = (v, l*omega)`` (or ``(v, vy)``) and
        ``th(t)`` the heading turned since the cycle's start; the model uses ``q`` alone.
        ``|R(th) - I| <= |th| <= omega_max t``, so the displacement error over the period is at
        most ``q_max omega_max dt^2 / 2``: a velocity error of ``q_max omega_max dt / 2``. The
        velocity moves between the measured one and the one reached, so ``q_max`` and
        ``omega_max`` are taken over both: at ``z`` when given (the bound for that one
        command), else over the whole reachable box (a bound for every solution). Zero when
        neither the command nor the base turns.
        """
        m0, m1 = abs(bx.measured[0]), abs(bx.measured[1])
        if z is None:
            a0 = max(abs(bx.z_lo[0]), abs(bx.z_hi[0]), m0)
            a1 = max(abs(bx.z_lo[1]), abs(bx.z_hi[1]), m1)
        else:
            a0, a1 = max(abs(z[0]), m0), max(abs(z[1]), m1)
        if self.holonomic:
            w = self.robot.max_angular_rps
            w_max = max(abs(min(max(float(command.omega), -w), w)), abs(bx.measured_omega))
            q_max = math.hypot(a0, a1)
        else:
            w_max = a1
            q_max = math.hypot(a0, self.settings.lookahead_m * a1)
        return q_max * w_max * self.dt_s / 2.0

    def _rows(self, obstacles: Obstacles, bx: _Boxes, turn_error_mps: float
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(h, A, b)``: the rows ``A z >= b`` in the decision variables, at lag 0 and ``response_lag``.

        The point velocity is ``(z0, l*z1)`` (unicycle) or ``(z0, z1)`` (holonomic); for a lag
        ``lam`` the average velocity over the period is ``lam*z_m + (1 - lam)*z``.
        """
        s = self.settings
        h, ax, ay, b = self.barrier_rows(obstacles, turn_error_mps)
        n = ax.shape[0]
        c1 = ay if self.holonomic else ay * s.lookahead_m
        zm0, zm1 = bx.measured
        lag = s.response_lag
        if lag <= 0.0:
            return h, np.column_stack([ax, c1]), b
        k = 1.0 - lag
        A = np.empty((2 * n, 2))
        A[:n, 0], A[:n, 1] = ax, c1
        A[n:, 0], A[n:, 1] = k * ax, k * c1
        return h, A, np.concatenate([b, b - lag * (ax * zm0 + c1 * zm1)])

    def filter_command(self, obstacles: Obstacles, command: Twist2D, measured: Twist2D,
                       speed_limit_mps: float = math.inf) -> FilterOutcome:
        """Filter ``command`` against the barriers of ``obstacles`` (robot frame); never raises for data.

        Args:
            obstacles: discs to keep clear of.
            command: the nominal command (finite; the guard checks it first).
            measured: the measured twist (where the base starts its ramp this period).
            speed_limit_mps: cap on the translational speed [m/s].

        Returns:
            PASS with ``command`` itself, LIMIT with the filtered command, or STOP with zero.
        """
        s = self.settings
        t0 = time.perf_counter()
        cmd_in = command
        command = limit_command(command, speed_limit_mps)
        n_obs = len(obstacles)
        ev: dict[str, float | int | str] = {"model": "holonomic" if self.holonomic else "unicycle",
                                            "solver": self.backend.name}
        bx = self._boxes(command, measured)
        z_n = bx.nominal_reached
        if n_obs == 0:
            self._problem = self._problem_of(np.zeros((0, 2)), np.zeros(0), bx, np.zeros(0), obstacles, 0.0,
                                             "empty")
            ev.update(min_h=math.inf, n_rows=0, n_constraints=0, nominal_violation=-math.inf,
                      qp_status="not_needed", n_active=0, solve_time_s=time.perf_counter() - t0)
            return self._outcome(cmd_in, self._to_command(z_n, command, bx), ev)
        # the nominal, with the turn bound of its own motion
        turn_n = self.turn_error(bx, command, z_n)
        h, A, bb = self._rows(obstacles, bx, turn_n)
        self._problem = self._problem_of(A, bb, bx, h, obstacles, turn_n, "nominal")
        i_min = int(h.argmin())
        ev["min_h"] = float(h[i_min])
        ev["min_h_at"] = obstacles.labels[i_min]
        if h[i_min] < 0.0:
            inside = np.nonzero(h < 0.0)[0]
            ev.update(qp_status="inside_obstacle", n_rows=0, n_constraints=0, n_active=0,
                      solve_time_s=time.perf_counter() - t0,
                      detail=f"already inside the barrier radius of {inside.size} obstacle(s)",
                      inside=",".join(obstacles.labels[i] for i in inside[:5]))
            return FilterOutcome(Action.STOP, Reason.CBF_INFEASIBLE, ZERO_TWIST, ev)
        ev["n_rows"] = int(A.shape[0])
        viol_n = float((bb - A[:, 0] * z_n[0] - A[:, 1] * z_n[1]).max())
        ev["nominal_violation"] = viol_n
        if viol_n <= PASS_TOL:
            ev.update(qp_status="not_needed", n_constraints=0, n_active=0, turn_error_mps=turn_n,
                      solve_time_s=time.perf_counter() - t0)
            return self._outcome(cmd_in, self._to_command(z_n, command, bx), ev)
        # the QP's rows, with the turn bound of every command in the reachable box
        turn = self.turn_error(bx, command)
        ev["turn_error_mps"] = turn
        h, A, bb = self._rows(obstacles, bx, turn)
        self._problem = self._problem_of(A, bb, bx, h, obstacles, turn, "qp")
        # rows no point of the reachable box can violate hold for any solution: leave them out
        (zl0, zl1), (zh0, zh1) = bx.z_lo, bx.z_hi
        a0, a1 = A[:, 0], A[:, 1]
        worst = np.minimum(a0 * zl0, a0 * zh0) + np.minimum(a1 * zl1, a1 * zh1)
        needed = np.nonzero(worst < bb + PASS_TOL)[0]
        ev["n_constraints"] = int(needed.size)
        weights = (np.array([s.weight_v, s.weight_vy]) if self.holonomic
                   else np.array([s.weight_v, s.weight_omega]))
        try:
            res = self.backend.solve(weights, np.array(z_n), A[needed], bb[needed], np.array(bx.z_lo),
                                     np.array(bx.z_hi), self._warm)
        except Exception as exc:  # a solver that raises is a solver that failed
            logger.exception("cbf QP solver raised")
            res = QpResult(None, f"raised {type(exc).__name__}: {str(exc)[:120]}")
        ev["qp_status"] = res.status
        ev["n_active"] = 0
        if res.status == "infeasible":
            ev["solve_time_s"] = time.perf_counter() - t0
            return FilterOutcome(Action.STOP, Reason.CBF_INFEASIBLE, ZERO_TWIST, ev)
        if res.x is None:
            ev["solve_time_s"] = time.perf_counter() - t0
            return FilterOutcome(Action.STOP, Reason.CBF_UNSOLVED, ZERO_TWIST, ev)
        z = np.asarray(res.x, dtype=np.float64).reshape(-1)
        if z.shape != (2,) or not bool(np.isfinite(z).all()):
            ev["solve_time_s"] = time.perf_counter() - t0
            ev["detail"] = f"solution is not a finite 2-vector: {np.array2string(z)[:60]}"
            return FilterOutcome(Action.STOP, Reason.CBF_UNVERIFIED, ZERO_TWIST, ev)
        # verify against every row (also the ones left out) and the box
        z0, z1 = float(z[0]), float(z[1])
        slack = a0 * z0 + a1 * z1 - bb
        viol = max(float(-slack.min()), zl0 - z0, zl1 - z1, z0 - zh0, z1 - zh1)
        ev["max_violation"] = viol
        ev["solve_time_s"] = time.perf_counter() - t0
        if not viol <= VERIFY_TOL:
            ev["detail"] = f"solution violates its constraints by {viol:.3g} > {VERIFY_TOL:g}"
            logger.error("cbf: unverified QP solution (%s): violation %.3g", res.status, viol)
            return FilterOutcome(Action.STOP, Reason.CBF_UNVERIFIED, ZERO_TWIST, ev)
        self._warm = z.copy()
        active = np.nonzero(slack <= ACTIVE_TOL)[0]
        ev["n_active"] = int(active.size)
        ev["active"] = ",".join(obstacles.labels[i % n_obs] + ("@lag" if i >= n_obs else "") for i in active[:5])
        return self._outcome(cmd_in, self._to_command((z0, z1), command, bx), ev)

    def _problem_of(self, A: NDArray[np.float64], b: NDArray[np.float64], bx: _Boxes, h: NDArray[np.float64],
                    obstacles: Obstacles, turn_error_mps: float, stage: str) -> BarrierProblem:
        for arr in (A, b, h):
            arr.setflags(write=False)
        return BarrierProblem(A, b, bx.z_lo, bx.z_hi, bx.r_lo, bx.r_hi, self.holonomic, h, obstacles.labels,
                              float(turn_error_mps), stage)

    def _to_command(self, z: tuple[float, float], command: Twist2D, bx: _Boxes) -> Twist2D:
        """The command closest to the nominal (in its box) with which the base reaches ``z``.

        Per axis: ``z`` strictly inside the reachable interval is sent as it is; ``z`` at its
        upper (lower) end is reached by any command at or above (below) that end, so the
        nominal is sent when it is one of them, else that end. With the nominal's own ``z``
        (no QP needed) this returns the nominal itself.
        """
        c = [0.0, 0.0]
        for j in range(2):
            lo, hi, zj, nom = bx.lo[j], bx.hi[j], z[j], bx.nominal[j]
            if zj >= bx.r_hi[j]:
                c[j] = min(max(nom, max(lo, bx.r_hi[j])), hi)
            elif zj <= bx.r_lo[j]:
                c[j] = min(max(nom, lo), min(hi, bx.r_lo[j]))
            else:
                c[j] = min(max(zj, lo), hi)
        if self.holonomic:
            w = self.robot.max_angular_rps
            return Twist2D(float(c[0]), float(min(max(command.omega, -w), w)), float(c[1]))
        return Twist2D(float(c[0]), float(c[1]), 0.0)

    @staticmethod
    def _outcome(cmd_in: Twist2D, out: Twist2D, ev: dict[str, float | int | str]) -> FilterOutcome:
        same = (abs(out.v - cmd_in.v) <= SAME_TOL and abs(out.omega - cmd_in.omega) <= SAME_TOL
                and abs(out.vy - cmd_in.vy) <= SAME_TOL)
        if same:
            return FilterOutcome(Action.PASS, Reason.CLEAR, cmd_in, ev)
        return FilterOutcome(Action.LIMIT, Reason.CBF_FILTERED, out, ev)
