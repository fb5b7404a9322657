"""The CBF-QP safety filter: the smallest change to a command that keeps every barrier.

Model
=====

Everything is in the robot frame at the cycle's time ``k`` (x forward, y left, the
robot at the origin). One control period lasts ``dt = 1 / control_rate_hz``.

*Controlled point.* A unicycle ``(v, omega)`` cannot move its centre sideways, so
the barrier is put on the look-ahead point ``p = c + l (cos th, sin th)`` at
``l = cbf.lookahead_m`` in front of the centre ``c``; at ``th = 0`` its velocity is
``u = (v, l*omega)``, linear in the command (the standard feedback linearisation
of the unicycle). A holonomic base ``(v, vy)`` is controlled at its centre:
``p = c``, ``u = (v, vy)`` (robot frame, i.e. the body velocity rotated by the
heading). ``omega`` of a holonomic command passes through (clipped to the limit).

*Barriers.* One per obstacle ``i`` with centre ``o_i``, velocity ``w_i`` and radius
``rho_i``::

    d_i = p - o_i,     h_i = |d_i|^2 - r_i^2,
    r_i = rho_i + robot.footprint_radius_m + cbf.safety_margin_m (+ l for the unicycle).

``h_i >= 0`` keeps the footprint disc around the *centre* clear of the obstacle
by the margin: ``|c - o_i| >= |p - o_i| - l >= r_i - l`` (the ``+ l`` pays for
the look-ahead offset). Obstacles come from two sources:

* LiDAR structure: the points in the costmap height band, within
  ``cbf.obstacle_range_m``, minus the registered points (flagged in
  ``registered_mask`` or within ``radius + reflex_zone.known_object_margin_m`` of
  a tracked object) and the robot's own body (``reflex_zone.self_filter_radius_m``),
  thinned on a grid of ``cbf.cell_m``: one disc per occupied cell, centred on
  the cell's centroid, with the radius of the farthest point from it (the disc
  covers every point of the cell). ``w = 0``, ``delta = 0``.
* Tracked agents (``GuardInput.objects``) within ``cbf.agent_range_m``: position,
  radius and predicted velocity ``w_pred`` (the tracker's, constant over the
  period), with a bound ``delta = cbf.agent_velocity_error_mps`` on the error
  ``|w - w_pred|`` of the velocity the agent actually keeps over the period.

*Discrete-time barrier condition* (Agrawal & Sreenath 2017, "Discrete Control
Barrier Functions for Safety-Critical Control of Discrete Systems with
Application to Bipedal Robot Navigation", RSS; the continuous-time theory is
Ames et al. 2019, "Control Barrier Functions: Theory and Applications", ECC):
with ``0 < gamma <= 1``,

    h(x_{k+1}) >= (1 - gamma) h(x_k)                                        (DCBF)

makes ``{h >= 0}`` forward invariant (``h_k >= 0`` implies ``h_{k+1} >= 0``) and
bounds the approach to its boundary by a geometric decay. With constant robot
velocity ``u`` and agent velocity ``w`` over the period, ``d`` moves by
``(u - w) dt`` and, exactly,

    h_{k+1} = |d + (u - w) dt|^2 - r^2 = h + 2 dt d.(u - w) + dt^2 |u - w|^2
            >= h + 2 dt d.(u - w).

With ``w = w_pred + e``, ``|e| <= delta``, Cauchy-Schwarz gives
``d.(u - w) >= d.(u - w_pred) - |d| delta``, so the **linear** constraint

    2 dt d.(u - w_pred) - 2 dt |d| delta >= -gamma h                        (ROW)

implies (DCBF) for every agent velocity within the bound. :func:`barrier_row`
writes (ROW) as ``ax*ux + ay*uy >= b``; :func:`barrier_value` is ``h`` and
:func:`next_barrier` the exact ``h_{k+1}``. They use plain arithmetic only, so
``proofs/`` can call them on z3 reals.

*Actuation.* ``u`` in (ROW) is the point's *average* velocity over the period.
A real base does not jump to the command: it moves from the measured velocity
``u_m`` towards it within its acceleration limits. The filter's decision
variable ``z`` is the velocity reached at the end of the period (per axis inside
``u_m + [-max_decel*dt, +max_accel*dt]``, ``max_angular_accel`` for ``omega``,
when ``cbf.acceleration_limits``), and the average velocity is
``u = lam * u_m + (1 - lam) * z`` for some lag ``lam`` in ``[0, cbf.response_lag]``
(``lam = 1/2``: a linear ramp over the period, as the simulated base and Pure
Pursuit's ramp). (ROW) is linear in ``u``, so imposing it at both ends,
``lam = 0`` and ``lam = response_lag``, imposes it for every lag in between.

*Turning within the period.* The point's velocity is ``R(th(t)) q(t)`` with
``q = (v, l*omega)`` (or ``(v, vy)``) and ``th(t)`` the heading turned since the
cycle's start; the model uses ``q`` alone. Since ``|R(th) - I| <= |th| <= omega_max t``,
the displacement error over the period is at most ``q_max omega_max dt^2 / 2``, i.e.
a velocity error of ``q_max omega_max dt / 2`` (:meth:`CbfQpGuard.turn_error`), which is
added to every obstacle's ``delta``: for the PASS test with the nominal's own motion,
for the QP with the bound over the whole reachable box (so it holds for any solution).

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

Solvers: ``daqp`` (default; a dense dual active-set solver, exact at this size:
two variables, tens of rows) or OSQP (``cbf.solver: osqp``) with
``eps_abs = eps_rel = 1e-9`` and polishing. The OSQP problem is set up once with a
**fixed sparsity pattern**: a dense ``(rows, 2)`` constraint matrix with every
entry stored (unused rows have zero coefficients and infinite bounds), so that
the in-place ``update(Ax=...)`` always writes the same positions; dropping
structural zeros would make an in-place update silently use stale data. A cycle
that needs more rows than allocated sets the problem up again with twice as
many. Both warm-start from the last solution.

Every solution is checked against its own box and rows (violation at most
1e-6) before it is used.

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

Where the pipeline uses it: see ``docs/guards.md`` ("CBF-QP filter"); the
stack applies the filter to the command Pure Pursuit outputs, as the last step,
so the command that leaves the stack is the verified one.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import CbfSettings, CostmapSettings, ReflexZoneSettings, RobotSettings
from g2nav_safe.types import ZERO_TWIST, RobotModel, Twist2D
from guards.base import Action, GuardInput, GuardResult, Reason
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

__all__ = [
    "PASS_TOL",
    "VERIFY_TOL",
    "CbfQpGuard",
    "FilterOutcome",
    "Obstacles",
    "barrier_row",
    "barrier_value",
    "next_barrier",
    "thin_points",
]

#: a nominal command whose worst row is violated by at most this much passes unchanged [m^2]
PASS_TOL = 1e-9
#: a QP solution may violate its own box or rows by at most this much [m^2, m/s, rad/s]
VERIFY_TOL = 1e-6
#: a row with slack at most this much at the solution counts as active
ACTIVE_TOL = 1e-7
#: commands closer than this (each component) count as unchanged
SAME_TOL = 1e-9
_INF_BOUND = 1e30


# --- the barrier formulas (plain arithmetic: numpy arrays and z3 reals work too) -----------------------

def barrier_value(dx: Any, dy: Any, r: Any) -> Any:
    """The barrier ``h = |d|^2 - r^2`` of relative position ``d = (dx, dy) = p - o`` and radius ``r``.

    ``h >= 0`` exactly when the controlled point is at least ``r`` from the obstacle's centre.
    """
    return dx * dx + dy * dy - r * r


def next_barrier(dx: Any, dy: Any, ux: Any, uy: Any, wx: Any, wy: Any, dt: Any, r: Any) -> Any:
    """The exact barrier after one period: ``|d + (u - w) dt|^2 - r^2``.

    Assumes the controlled point's velocity ``u`` and the obstacle's velocity ``w`` are
    constant over the period ``dt`` (then ``d`` moves by ``(u - w) dt``).
    """
    ex = dx + (ux - wx) * dt
    ey = dy + (uy - wy) * dt
    return ex * ex + ey * ey - r * r


def barrier_row(dx: Any, dy: Any, dist: Any, h: Any, wx: Any, wy: Any, delta: Any, gamma: Any,
                dt: Any) -> tuple[Any, Any, Any]:
    """The linear constraint ``ax*ux + ay*uy >= b`` on the controlled point's velocity ``u``.

    It is (ROW) of the module docstring, ``2 dt d.(u - w_pred) - 2 dt |d| delta >= -gamma h``::

        ax = 2 dt dx,   ay = 2 dt dy,   b = 2 dt (dx wx + dy wy) + 2 dt dist delta - gamma h.

    Args:
        dx, dy: ``d = p - o``, the controlled point relative to the obstacle's centre [m].
        dist: ``|d|`` [m]; any ``dist >= |d|`` is also sound (a larger robust term).
        h: ``barrier_value(dx, dy, r)`` [m^2].
        wx, wy: the obstacle's predicted velocity ``w_pred`` [m/s].
        delta: bound on ``|w - w_pred|`` for the velocity ``w`` the obstacle keeps over the period [m/s], >= 0.
        gamma: decay rate of the discrete barrier condition, in ``(0, 1]``.
        dt: the period [s], > 0.

    Guarantee (assuming ``u`` and ``w`` constant over ``dt``, ``|w - w_pred| <= delta``,
    ``gamma`` in ``(0, 1]``, ``dist = |d| >= 0``): a ``u`` with ``ax*ux + ay*uy >= b`` gives
    ``next_barrier(dx, dy, ux, uy, wx', wy', dt, r) >= (1 - gamma) * h`` for the true ``w'``,
    hence ``h >= 0`` implies ``h_{k+1} >= 0``.
    """
    ax = 2 * dt * dx
    ay = 2 * dt * dy
    b = 2 * dt * (dx * wx + dy * wy) + 2 * dt * dist * delta - gamma * h
    return ax, ay, b


# --- obstacles -----------------------------------------------------------------------------------------

class Obstacles(NamedTuple):
    """Discs the robot must keep clear of (robot frame).

    Attributes:
        xy: ``(K, 2)`` centres [m].
        radius_m: ``(K,)`` radii of the discs themselves (without the robot) [m].
        velocity: ``(K, 2)`` predicted velocities [m/s].
        delta: ``(K,)`` bounds on the velocity error [m/s].
        labels: ``K`` names for the evidence (``agent<id>`` or ``cell(x,y)``).
    """

    xy: NDArray[np.float64]
    radius_m: NDArray[np.float64]
    velocity: NDArray[np.float64]
    delta: NDArray[np.float64]
    labels: tuple[str, ...]

    @staticmethod
    def empty() -> Obstacles:
        return Obstacles(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0), ())

    @staticmethod
    def concat(a: Obstacles, b: Obstacles) -> Obstacles:
        return Obstacles(np.vstack([a.xy, b.xy]), np.concatenate([a.radius_m, b.radius_m]),
                         np.vstack([a.velocity, b.velocity]), np.concatenate([a.delta, b.delta]),
                         a.labels + b.labels)

    def __len__(self) -> int:  # type: ignore[override]
        return int(self.xy.shape[0])


def thin_points(points_xy: NDArray[np.float64], cell_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One covering disc per occupied grid cell: ``(centres (K, 2), radii (K,))``.

    The centre is the centroid of the cell's points and the radius the distance to the
    farthest of them, so every input point lies in its cell's disc.
    """
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return np.zeros((0, 2)), np.zeros(0)
    cells = np.floor(pts / cell_m).astype(np.int64)
    keys = (cells[:, 0] << 32) + (cells[:, 1] & 0xFFFFFFFF)
    _, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    cx = np.bincount(inv, weights=pts[:, 0]) / counts
    cy = np.bincount(inv, weights=pts[:, 1]) / counts
    dist = np.hypot(pts[:, 0] - cx[inv], pts[:, 1] - cy[inv])
    radius = np.zeros(counts.shape[0])
    np.maximum.at(radius, inv, dist)
    return np.column_stack([cx, cy]), radius


# --- solvers -------------------------------------------------------------------------------------------

class _QpResult(NamedTuple):
    x: NDArray[np.float64] | None
    status: str   # "solved", "infeasible" or the solver's own word for a failure


class _DaqpBackend:
    """daqp: dense dual active-set QP solver (exact for small dense problems)."""

    name = "daqp"

    def __init__(self) -> None:
        import daqp

        self._daqp = daqp

    def solve(self, weights: NDArray[np.float64], target: NDArray[np.float64], A: NDArray[np.float64],
              b: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64],
              warm: NDArray[np.float64] | None) -> _QpResult:
        H = np.diag(weights)
        f = -weights * target
        m = A.shape[0]
        bupper = np.concatenate([hi, np.full(m, _INF_BOUND)])
        blower = np.concatenate([lo, b])
        sense = np.zeros(m + 2, dtype=np.int32)
        kw: dict[str, Any] = {"primal_tol": 1e-12}
        if warm is not None:
            kw["primal_start"] = np.clip(warm, lo, hi)
        x, _, exitflag, _ = self._daqp.solve(H, f, np.ascontiguousarray(A), bupper, blower, sense, **kw)
        if exitflag == 1:
            return _QpResult(np.asarray(x, dtype=np.float64), "solved")
        if exitflag == -1:
            return _QpResult(None, "infeasible")
        return _QpResult(None, f"daqp exitflag {exitflag}")


class _OsqpBackend:
    """OSQP with a fixed sparsity pattern, updated in place.

    The constraint matrix is ``[I_2; A; 0]`` with ``rows`` allocated rows, stored dense
    (every entry, zeros included) in CSC order, so ``update(Ax=...)`` always writes
    the full data array in the same order. Set up with all-ones data (nothing can be
    dropped as a zero), then overwritten by the first update.
    """

    name = "osqp"

    def __init__(self) -> None:
        import osqp
        from scipy import sparse

        self._osqp = osqp
        self._sparse = sparse
        self._prob: Any = None
        self._rows = 0
        major = int(str(getattr(osqp, "__version__", "1")).split(".")[0] or 1)
        self._settings: dict[str, Any] = {"eps_abs": 1e-9, "eps_rel": 1e-9, "verbose": False,
                                          "max_iter": 20000}
        self._solve_kw: dict[str, Any] = {}
        if major >= 1:
            self._settings.update(polishing=True, warm_starting=True, polish_refine_iter=5)
            self._solve_kw["raise_error"] = False  # a failed solve is reported by status, not raised
        else:
            self._settings.update(polish=True, warm_start=True, polish_refine_iter=5)

    def _setup(self, rows: int) -> None:
        n = rows + 2
        sp = self._sparse
        A = sp.csc_matrix((np.ones(2 * n), np.tile(np.arange(n), 2), np.array([0, n, 2 * n])), shape=(n, 2))
        P = sp.csc_matrix((np.ones(2), np.array([0, 1]), np.array([0, 1, 2])), shape=(2, 2))
        prob = self._osqp.OSQP()
        prob.setup(P=P, q=np.zeros(2), A=A, l=np.full(n, -np.inf), u=np.full(n, np.inf), **self._settings)
        self._prob, self._rows = prob, rows

    def solve(self, weights: NDArray[np.float64], target: NDArray[np.float64], A: NDArray[np.float64],
              b: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64],
              warm: NDArray[np.float64] | None) -> _QpResult:
        m = A.shape[0]
        if self._prob is None or m > self._rows:
            self._setup(max(16, 2 * self._rows, 1 << max(m - 1, 0).bit_length()))
        n = self._rows + 2
        full = np.zeros((n, 2))
        full[0, 0] = full[1, 1] = 1.0
        full[2:2 + m] = A
        lower = np.full(n, -np.inf)
        upper = np.full(n, np.inf)
        lower[:2], upper[:2] = lo, hi
        lower[2:2 + m] = b
        self._prob.update(Px=np.asarray(weights, dtype=np.float64), q=-weights * target,
                          Ax=full.ravel(order="F"), l=lower, u=upper)
        if warm is not None:
            self._prob.warm_start(x=np.clip(warm, lo, hi))
        res = self._prob.solve(**self._solve_kw)
        status = str(res.info.status).lower()
        if status == "solved":
            return _QpResult(np.asarray(res.x, dtype=np.float64), "solved")
        if "primal infeasible" in status:
            return _QpResult(None, "infeasible")
        return _QpResult(None, f"osqp {status}")


def _make_backend(solver: str) -> _DaqpBackend | _OsqpBackend:
    if solver == "daqp":
        try:
            return _DaqpBackend()
        except ImportError:
            logger.warning("cbf: daqp is not installed; using OSQP (tight tolerances, polished)")
    return _OsqpBackend()


# --- the filter ----------------------------------------------------------------------------------------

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
        reflex: input-check limits (stamp ages, non-finite points, minimum frame size) and the
            rules for registered points and the robot's own body, shared with the reflex guard.
        dt_s: the control period [s] (``1 / control_rate_hz``).

    The guard keeps only a warm start and the last cycle's constraint set (reused when the
    same cycle's input is filtered again with another command, as the pipeline does for the
    outgoing command). It never raises.
    """

    name = "cbf"

    def __init__(self, settings: CbfSettings, robot: RobotSettings, costmap: CostmapSettings,
                 reflex: ReflexZoneSettings, dt_s: float) -> None:
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0.0):
            from g2nav_safe.errors import ConfigError

            raise ConfigError("dt_s", dt_s, "a control period > 0 [s]")
        self.settings = settings
        self.robot = robot
        self.costmap = costmap
        self.reflex = reflex
        self.dt_s = float(dt_s)
        self.holonomic = robot.model == RobotModel.HOLONOMIC.value
        self.backend = _make_backend(settings.solver)
        self._warm: NDArray[np.float64] | None = None
        self._cache_key: tuple[Any, ...] | None = None
        self._cache: tuple[Obstacles, dict[str, float | int | str]] | None = None

    def reset(self) -> None:
        """Forget the warm start and the cached constraint set."""
        self._warm = None
        self._cache_key = None
        self._cache = None

    # -- the guard interface ------------------------------------------------------------------------
    def apply(self, inp: GuardInput) -> GuardResult:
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
            problem = check_motion(inp, t, rz.max_odom_age_s)
        if problem is not None:
            return problem, None, {}
        key = (float(inp.time_s), inp.cycle, inp.points_stamp_s, inp.odom_stamp_s)
        refs = (inp.points_xyz, inp.objects, inp.registered_mask)
        if (self._cache is not None and self._cache_key is not None and key == self._cache_key[0]
                and all(a is b for a, b in zip(refs, self._cache_key[1], strict=True))):
            return None, self._cache[0], dict(self._cache[1])
        pc = check_cloud(inp, t, rz)
        if pc.problem is not None or pc.points is None or pc.objects is None:
            return pc.problem or InputProblem(Reason.MALFORMED_INPUT, "points_xyz", "unusable"), None, {}
        s = self.settings
        pts = pc.points
        reg = pc.registered
        table = pc.objects
        # near enough to matter (a cheap test on the whole cloud first)
        xy = pts[:, :2]
        r2 = xy[:, 0] * xy[:, 0] + xy[:, 1] * xy[:, 1]
        near = r2 <= s.obstacle_range_m * s.obstacle_range_m
        if rz.self_filter_radius_m > 0.0:
            near &= r2 > rz.self_filter_radius_m * rz.self_filter_radius_m
        idx = np.flatnonzero(near)
        n_band_out = 0
        if pts.shape[1] >= 3 and idx.size:
            z = pts[idx, 2]
            band = (z >= self.costmap.min_height_m) & (z <= self.costmap.max_height_m)
            n_band_out = int(band.size - np.count_nonzero(band))
            idx = idx[band]
        cand = xy[idx]
        registered = reg[idx] if reg is not None else np.zeros(idx.shape, dtype=bool)
        if table.shape[0] and cand.shape[0]:
            reach = table[:, 4] + rz.known_object_margin_m
            dx = cand[:, 0:1] - table[:, 0]
            dy = cand[:, 1:2] - table[:, 1]
            registered = registered | ((dx * dx + dy * dy) <= reach * reach).any(axis=1)
        free = cand[~registered]
        centres, radii = thin_points(free, s.cell_m)
        cells = Obstacles(centres, radii, np.zeros_like(centres), np.zeros(radii.shape[0]),
                          tuple(f"cell({c[0]:.2f},{c[1]:.2f})" for c in centres))
        agents = Obstacles.empty()
        if table.shape[0]:
            keep = np.hypot(table[:, 0], table[:, 1]) <= s.agent_range_m
            rows = np.flatnonzero(keep)
            agents = Obstacles(table[rows, 0:2].copy(), table[rows, 4].copy(), table[rows, 2:4].copy(),
                               np.full(rows.size, s.agent_velocity_error_mps),
                               tuple(f"agent{int(inp.objects[i].object_id)}" for i in rows))
        obstacles = Obstacles.concat(cells, agents)
        info: dict[str, float | int | str] = {
            "n_points": int(pts.shape[0]), "n_dropped_nonfinite": pc.n_dropped,
            "points_in_range": int(cand.shape[0]), "n_outside_height_band": n_band_out,
            "points_registered": int(np.count_nonzero(registered)),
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
            ev.update(min_h=math.inf, n_rows=0, n_constraints=0, nominal_violation=-math.inf,
                      qp_status="not_needed", n_active=0, solve_time_s=time.perf_counter() - t0)
            return self._outcome(cmd_in, self._to_command(z_n, command, bx), ev)
        # the nominal, with the turn bound of its own motion
        turn_n = self.turn_error(bx, command, z_n)
        h, A, bb = self._rows(obstacles, bx, turn_n)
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
            res = _QpResult(None, f"raised {type(exc).__name__}: {str(exc)[:120]}")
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
