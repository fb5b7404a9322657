"""Trajectory optimisation as a parametric NLP solved by Ipopt (CasADi).

The planner finds waypoints ``p_1 .. p_N`` (``p_0`` = the start, fixed; ``N`` =
``planner.steps``), spaced ``dt`` (``planner.dt_s``) apart in time, minimising

.. math::

    J(p) = \\frac{w_{map}}{N} \\sum_{i=1}^{N} C(p_i)
         + \\frac{w_{smooth}}{N} \\sum_{i=1}^{N-1} \\frac{|p_{i+1} - 2 p_i + p_{i-1}|^2}{(v_{max} dt)^2}
         + \\frac{w_{goal}}{N R} \\sum_{i=1}^{N} \\left(\\sqrt{|p_i - g|^2 + \\delta^2} - \\delta\\right)
         + w_{heading} \\frac{(n_0 \\cdot (p_1 - p_0))^2}{(v_{max} dt)^2}

subject to

* speed: ``|p_i - p_{i-1}| <= v_max dt`` for ``i = 1..N`` (``robot.max_speed_mps``);
* curvature: ``|p_{i+1} - 2 p_i + p_{i-1}| <= a_lat dt^2`` for ``i = 1..N-1``
  (``casadi.max_lateral_accel_mps2``). The second difference is the acceleration
  times ``dt^2``; bounding it bounds the lateral acceleration ``v^2 kappa`` and so
  the curvature, ``kappa <= a_lat / v^2`` (conservative: it bounds the tangential
  part too). The first step has no previous velocity and is free;
* unicycle only: the first segment does not run backwards,
  ``t_0 . (p_1 - p_0) >= -v_reverse dt`` (``t_0``, ``n_0``: unit start heading and
  its normal; the heading term penalises its sideways offset);
* a trust region ``|p_i - p_i^0|_inf <= r`` (``casadi.trust_region_m``) around the
  linearisation point, as plain variable bounds (no constraint rows).

``C`` is the costmap: the G2-Nav total cost (paper eq. 2-3: goal, obstacles,
social Gaussians, traversability, reflex injection). The terms are scaled to be
dimensionless and of order one: the map term is the mean waypoint cost (as in
:func:`planners.verify.plan_cost`); the smoothness term is the squared second
difference relative to one full-speed step; the goal term is the mean distance
to the goal in units of the horizon's reach ``R = N dt v_max``, a pseudo-Huber
distance (width ``delta`` = :data:`GOAL_HUBER_M`) so every waypoint is pulled
towards the goal with a constant force far away and the waypoints bunch up at a
goal nearer than ``R`` (speed drops to zero).

**Built once, re-parameterised every cycle.** A CasADi interpolant of a 200x200
grid costs about half a second to build, far too much per cycle, so the NLP
never sees the grid. Instead every waypoint carries a convex quadratic model of
the costmap around its linearisation point ``p_i^0``
(:func:`local_cost_model`):

.. math::

    C(p) \\approx c_i + g_i^T (p - p_i^0) + \\tfrac12 (p - p_i^0)^T \\mathrm{diag}(h_i) (p - p_i^0)

with ``c_i, g_i`` the exact bilinear value and gradient
(:meth:`~g2nav_safe.types.CostmapGrid.value_and_gradient`) and ``h_i`` the central
finite difference of that gradient over one cell, clipped to ``>= 0`` (convexity)
and floored at ``|g_i| / r`` (the model's own minimiser then stays in the trust
region). ``p^0, c, g, h``, start, heading and goal are NLP *parameters*, computed
per cycle with vectorised numpy; the NLP (a convex QCQP once the parameters are
fixed) is built once, at construction, with ``expand=True``.

**Sequential re-linearisation (SQP-like).** After each subproblem solve the true
objective (real bilinear costmap) is evaluated; the step is accepted, or rejected
and the trust region halved when the actual decrease is below
:data:`TR_ACCEPT_RATIO` of the model's predicted one; then the model is rebuilt
around the new point. Warm plans run ``casadi.sqp_iterations_warm`` outer
iterations (default 1): the Real-Time Iteration idea (Diehl, Bock, Schloeder
2005), one Newton-type step per control cycle from the previous solution, which
is already near optimal. They use a second Ipopt instance built with
``warm_start_init_point`` and a small ``mu_init``, started from the shifted
multipliers of the last verified plan.

**Initial guesses.** Warm: the caller's previous plan (already in this frame),
re-timed from the point on it nearest the robot (a one-step shift when the robot
followed it for one ``dt``; no shift when it stood still; see
:func:`shift_warm_start`) and extrapolated with its last velocity. Cold, or
when the shifted plan now crosses a lethal cell, or when the warm solve fails or
is not verified: a multi-start. The best of each seed family (unicycle rollouts
with one or two turn rates; polylines through sideways via points; the straight
line to the goal; the polylines and the straight line *from rest*, whose empty
first step lets the plan turn round), ranked by true objective with lethal
waypoints penalised, gets one outer iteration; the best result continues for
the remaining ``casadi.sqp_iterations_cold - 1``. Seeds away from lethal
plateaus matter: the bilinear gradient is zero inside one, so a local model
cannot see a way out.

**Re-seeding the warm start** (``casadi.reseed_warm``). A warm solve is one
trust-region step from the shifted last plan, so on its own it never leaves
that plan's basin. In a non-convex costmap (a person walking beside the robot)
that is receding-horizon procrastination: every plan keeps the straight,
already committed prefix and only bends towards the goal later in the horizon,
the robot follows the prefix, and the next plan does the same, so the robot
drives away from the goal for ever although a cold solve would turn it. So
every warm call also scores the cold seed families (one vectorised batch, about
0.4 ms); if the best raw seed is not worse than the warm result (and differs
from it by at least :data:`RESEED_SAME_M` somewhere), it gets one outer
iteration, and its result replaces the warm one if its true objective is lower
by ``casadi.reseed_margin``. While the warm plan is good the check costs no
solve (``extras["reseed"]``: ``not_run``, ``lost`` or ``won``).

**Checked, not trusted.** A solve counts only when Ipopt reports success; the
result must then pass :func:`planners.verify.verify_trajectory` with
``max_cost = casadi.max_waypoint_cost`` (the value ``0`` switches the cost check
off; lethal cells are always checked). Anything else, including non-finite
inputs and CasADi errors, is ``found=False`` with the reason, never an exception.
"""

from __future__ import annotations

import logging
import math
import time
from typing import NamedTuple

import casadi as ca
import numpy as np

from g2nav_safe.config import PlannerSettings, RobotSettings
from g2nav_safe.types import CostmapGrid, FloatArray, Pose2D, RobotModel, Trajectory
from planners.base import PlanResult
from planners.verify import plan_cost, verify_trajectory

logger = logging.getLogger(__name__)

#: relative margin kept inside the speed and curvature bounds (solver tolerance)
BOUND_MARGIN = 1e-4
#: [m] pseudo-Huber width of the goal term (quadratic inside, linear outside)
GOAL_HUBER_M = 0.1
#: [cost/m^2] smallest curvature of a waypoint's costmap model
CURVATURE_FLOOR = 1e-3
#: [m] outer iterations stop once no waypoint moves more than this
SQP_STEP_TOL_M = 1e-3
#: trust-region ratio test: below this the step is rejected and the region halved
TR_ACCEPT_RATIO = 0.1
#: smallest trust region, as a fraction of ``casadi.trust_region_m``
TR_MIN_FRACTION = 1.0 / 16.0
#: turn rates of the cold-start rollouts, as fractions of the largest one
_ROLLOUT_TURNS = np.linspace(-1.0, 1.0, 7)
#: sideways offsets of the detour seeds' via points, as fractions of the horizon's reach
_DETOUR_OFFSETS = (-0.45, -0.3, -0.2, -0.1, 0.1, 0.2, 0.3, 0.45)
#: speed fractions of the cold-start rollouts
_ROLLOUT_SPEEDS = (1.0, 0.5)
#: objective penalty per lethal waypoint when choosing an initial guess
_LETHAL_PENALTY = 1e3
#: [m] a re-seed is skipped when the best seed lies this close to the warm result at every waypoint
RESEED_SAME_M = 0.1


class LocalCostModel(NamedTuple):
    """Convex quadratic model of a costmap around points ``p^0``.

    Attributes:
        value: ``(N,)`` bilinear cost at ``p^0``.
        gradient: ``(N, 2)`` exact bilinear gradient at ``p^0`` [cost/m].
        curvature: ``(N, 2)`` diagonal Hessian ``(d2C/dx2, d2C/dy2)`` [cost/m^2],
            finite-differenced, then floored at ``max(CURVATURE_FLOOR, |g| / r)``
            (so always > 0: negative curvature is clipped away).
    """

    value: FloatArray
    gradient: FloatArray
    curvature: FloatArray


def local_cost_model(costmap: CostmapGrid, points: FloatArray, trust_region_m: float,
                     step_m: float | None = None) -> LocalCostModel:
    """Build the per-point quadratic costmap model (vectorised, one grid lookup).

    Args:
        costmap: the grid.
        points: ``(N, 2)`` linearisation points [m], costmap frame.
        trust_region_m: trust-region half width [m]; floors the curvature at
            ``|g| / trust_region_m``.
        step_m: finite-difference step [m]; default one cell.

    Returns:
        The model; see :class:`LocalCostModel`.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    h = float(costmap.resolution_m if step_m is None else step_m)
    ex = np.array([h, 0.0])
    ey = np.array([0.0, h])
    stacked = np.concatenate([pts, pts + ex, pts - ex, pts + ey, pts - ey])
    val, grad = costmap.value_and_gradient(stacked)
    n = pts.shape[0]
    g0 = grad[:n]
    hxx = (grad[n:2 * n, 0] - grad[2 * n:3 * n, 0]) / (2.0 * h)
    hyy = (grad[3 * n:4 * n, 1] - grad[4 * n:, 1]) / (2.0 * h)
    floor = np.maximum(CURVATURE_FLOOR, np.linalg.norm(g0, axis=1) / trust_region_m)
    # negative curvature is clipped away (convexity); the floor also bounds the step
    curv = np.maximum(np.column_stack([hxx, hyy]), floor[:, None])
    return LocalCostModel(val[:n], g0, curv)


def shift_warm_start(warm: Trajectory, start: Pose2D, dt_s: float, steps: int) -> FloatArray | None:
    """Last cycle's plan re-timed from the point on it nearest the robot.

    The robot is projected onto the plan's polyline, whose first segment is
    extended back by one segment (the caller stores the plan without its start
    row, so a robot that has not yet reached the first stored point, because
    it stood still or the control cycle is shorter than ``dt_s``, lies on that
    extension); the plan is then sampled (linear in time) ``dt_s, 2 dt_s, ..
    steps dt_s`` after that point and extrapolated past either end with the
    velocity of the end segment. When the robot followed the plan for exactly
    one step this is the plan shifted by one step; when it stood still at the
    plan's (dropped) start it is the plan itself, not a plan that runs ahead
    of the robot.

    Args:
        warm: last cycle's plan, in the current frame.
        start: the robot pose now.
        dt_s: waypoint spacing of the new plan [s].
        steps: number of waypoints wanted.

    Returns:
        ``(steps, 2)`` waypoints [m], or ``None`` if the plan is unusable
        (non-finite, shorter than two poses, times not increasing).
    """
    if not warm.is_finite() or len(warm) < 2:
        return None
    xy, times = warm.xy, warm.times_s
    if np.any(np.diff(times) <= 0):
        return None
    a, b = xy[:-1], xy[1:]
    ab = b - a
    den = np.maximum((ab ** 2).sum(axis=1), 1e-12)
    lo = np.zeros(len(ab))
    lo[0] = -1.0  # the first segment, extended back to where the robot started it
    u = np.clip(((start.xy - a) * ab).sum(axis=1) / den, lo, 1.0)
    proj = a + u[:, None] * ab
    j = int(np.argmin(np.linalg.norm(proj - start.xy, axis=1)))
    tau = times[j] + u[j] * (times[j + 1] - times[j])
    tq = tau + dt_s * np.arange(1, steps + 1)
    out = np.column_stack([np.interp(tq, times, xy[:, 0]), np.interp(tq, times, xy[:, 1])])
    beyond = tq > times[-1]
    if beyond.any():
        vel = (xy[-1] - xy[-2]) / (times[-1] - times[-2])
        out[beyond] = xy[-1] + (tq[beyond] - times[-1])[:, None] * vel
    before = tq < times[0]
    if before.any():
        vel = (xy[1] - xy[0]) / (times[1] - times[0])
        out[before] = xy[0] + (tq[before] - times[0])[:, None] * vel
    return out


class _Solve(NamedTuple):
    xy: FloatArray
    lam_x: FloatArray
    lam_g: FloatArray
    model_f: float
    status: str
    success: bool
    iterations: int


class _Sqp(NamedTuple):
    best: _Solve | None  # lowest true objective among the successful solves
    best_j: float
    status: str  # Ipopt return status of the last solve
    outer: int
    iterations: int
    ipopt_time_s: float
    error: str | None


class CasadiPlanner:
    """Parametric NLP trajectory optimiser solved by Ipopt; see the module docstring.

    Args:
        settings: planner settings (``steps``, ``dt_s`` and the ``casadi`` section).
        robot: kinematic limits (``max_speed_mps``, ``max_reverse_mps``, ``model``).
    """

    name = "casadi"
    reads_costmap = True

    def __init__(self, settings: PlannerSettings, robot: RobotSettings) -> None:
        self._settings = settings
        self._cs = settings.casadi
        self._robot = robot
        self._n = int(settings.steps)
        self._dt = float(settings.dt_s)
        self._step_max = robot.max_speed_mps * self._dt
        self._acc_max = self._cs.max_lateral_accel_mps2 * self._dt ** 2
        self._reach = self._n * self._step_max
        self._unicycle = robot.model == RobotModel.UNICYCLE.value
        self._w_heading = self._cs.w_heading if self._unicycle else 0.0
        self._cold_solver, self._warm_solver, self._model_fn = self._build()
        self._body_rollouts = self._body_rollouts_at_origin()
        self._detour_offsets = np.asarray(_DETOUR_OFFSETS) * self._reach
        self._s_query = self._step_max * np.arange(1, self._n + 1)
        # from rest: step k (k = 0 .. N-1) is min(v_max dt, k a_lat dt^2) long
        self._s_rest = np.cumsum(np.minimum(self._step_max, self._acc_max * np.arange(self._n)))
        self._rest_offsets = np.concatenate([[0.0], self._detour_offsets])
        n = self._n
        self._lbg = np.concatenate([np.full(2 * n - 1, -np.inf),
                                    [-robot.max_reverse_mps * self._dt if self._unicycle else -np.inf]])
        shrink = (1.0 - BOUND_MARGIN) ** 2
        self._ubg = np.concatenate([np.full(n, shrink * self._step_max ** 2),
                                    np.full(n - 1, shrink * self._acc_max ** 2), [np.inf]])
        self._lam: tuple[FloatArray, FloatArray] | None = None
        self._last_found: bool | None = None

    # ------------------------------------------------------------------ build
    def _build(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        n, cs = self._n, self._cs
        x = ca.SX.sym("x", 2 * n)
        start = ca.SX.sym("start", 2)
        heading = ca.SX.sym("heading", 2)  # (cos, sin) of the start heading
        goal = ca.SX.sym("goal", 2)
        p0 = ca.SX.sym("p0", 2 * n)
        c = ca.SX.sym("c", n)
        g = ca.SX.sym("g", 2 * n)
        h = ca.SX.sym("h", 2 * n)
        par = ca.vertcat(start, heading, goal, p0, c, g, h)

        pts = ca.horzcat(start, ca.reshape(x, 2, n))  # 2 x (N+1), column 0 = start
        d = x - p0
        f_map = ca.sum1(c) + ca.dot(g, d) + 0.5 * ca.dot(h, d * d)
        seg = pts[:, 1:] - pts[:, :-1]  # 2 x N
        acc = seg[:, 1:] - seg[:, :-1]  # 2 x (N-1)
        f_smooth = ca.sum2(ca.sum1(acc * acc)) / self._step_max ** 2
        eg = pts[:, 1:] - ca.repmat(goal, 1, n)
        f_goal = ca.sum2(ca.sqrt(ca.sum1(eg * eg) + GOAL_HUBER_M ** 2) - GOAL_HUBER_M) / (n * self._reach)
        normal = ca.vertcat(-heading[1], heading[0])
        lateral = ca.dot(normal, seg[:, 0])
        f_heading = lateral ** 2 / self._step_max ** 2
        f = (cs.w_map / n) * f_map + (cs.w_smooth / n) * f_smooth + cs.w_goal * f_goal \
            + self._w_heading * f_heading

        g_speed = ca.sum1(seg * seg).T  # N
        g_acc = ca.sum1(acc * acc).T  # N-1
        g_fwd = ca.dot(heading, seg[:, 0])
        constraints = ca.vertcat(g_speed, g_acc, g_fwd)
        nlp = {"x": x, "p": par, "f": f, "g": constraints}

        base = {
            "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
            "ipopt.tol": cs.tol, "ipopt.max_iter": cs.max_iter,
            "ipopt.acceptable_tol": max(10.0 * cs.tol, 1e-6),
            "ipopt.mu_strategy": "adaptive",
            "ipopt.hessian_approximation": "exact",
            "expand": True, "error_on_fail": False,
        }
        warm = dict(base)
        warm.update({
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-6,
            "ipopt.warm_start_slack_bound_push": 1e-6,
            "ipopt.warm_start_mult_bound_push": 1e-6,
            "ipopt.mu_init": 1e-4,
        })
        cold_solver = ca.nlpsol("casadi_planner_cold", "ipopt", nlp, base)
        warm_solver = ca.nlpsol("casadi_planner_warm", "ipopt", nlp, warm)
        model_fn = ca.Function("casadi_planner_model", [x, par], [f, ca.gradient(f, x)])
        return cold_solver, warm_solver, model_fn

    # ------------------------------------------------------------- objective
    def _params(self, start: Pose2D, goal: Pose2D, lin: FloatArray, model: LocalCostModel) -> FloatArray:
        return np.concatenate([
            [start.x, start.y, math.cos(start.theta), math.sin(start.theta), goal.x, goal.y],
            lin.ravel(), model.value, model.gradient.ravel(), model.curvature.ravel(),
        ])

    def true_objective(self, costmap: CostmapGrid, start: Pose2D, goal: Pose2D,
                       xy: FloatArray) -> float:
        """The objective ``J`` with the real (bilinear) costmap, for waypoints ``(N, 2)``."""
        return float(self._true_objective_batch(costmap, start, goal, np.asarray(xy)[None])[0])

    def _true_objective_batch(self, costmap: CostmapGrid, start: Pose2D, goal: Pose2D,
                              xy: FloatArray) -> FloatArray:
        """True objective of ``(K, N, 2)`` candidate waypoint sets, vectorised."""
        cs, n = self._cs, self._n
        k = xy.shape[0]
        pts = np.concatenate([np.broadcast_to(start.xy, (k, 1, 2)), xy], axis=1)
        f_map = costmap.value(xy).sum(axis=1)
        seg = np.diff(pts, axis=1)
        acc = np.diff(seg, axis=1)
        f_smooth = (acc ** 2).sum(axis=(1, 2)) / self._step_max ** 2
        eg = np.linalg.norm(xy - goal.xy, axis=2)
        f_goal = (np.sqrt(eg ** 2 + GOAL_HUBER_M ** 2) - GOAL_HUBER_M).sum(axis=1) / (n * self._reach)
        normal = np.array([-math.sin(start.theta), math.cos(start.theta)])
        f_heading = (seg[:, 0] @ normal) ** 2 / self._step_max ** 2
        return ((cs.w_map / n) * f_map + (cs.w_smooth / n) * f_smooth + cs.w_goal * f_goal
                + self._w_heading * f_heading)

    def model_objective(self, costmap: CostmapGrid, start: Pose2D, goal: Pose2D,
                        xy: FloatArray) -> tuple[float, FloatArray]:
        """Value and gradient ``(N, 2)`` of the NLP objective linearised at ``xy``, at ``xy``.

        First-order consistency of the outer iterations: these equal the true
        objective and its gradient (up to the bilinear kinks), which the tests
        check against finite differences.
        """
        lin = np.asarray(xy, dtype=float).reshape(self._n, 2)
        model = local_cost_model(costmap, lin, self._cs.trust_region_m)
        f, grad = self._model_fn(lin.ravel(), self._params(start, goal, lin, model))
        return float(f), np.asarray(grad, dtype=float).reshape(self._n, 2)

    # -------------------------------------------------------- initial guesses
    def _straight_guess(self, start: Pose2D, goal: Pose2D) -> FloatArray:
        delta = goal.xy - start.xy
        dist = float(np.linalg.norm(delta))
        if dist < 1e-9:
            return np.tile(start.xy, (self._n, 1))
        step = min(self._step_max, dist / self._n)
        s = step * np.arange(1, self._n + 1)
        return start.xy + s[:, None] * (delta / dist)

    def _detours(self, start: Pose2D, goal: Pose2D, from_rest: bool = False) -> FloatArray:
        """Polylines start -> via point -> goal, stopping at the goal: ``(K, N, 2)``.

        Via points sit halfway along the (reach-clipped) straight line, offset
        sideways by fractions of the reach; they seed plans that pass an
        obstacle, which constant-curvature rollouts represent badly. At full
        speed from the first step by default; ``from_rest``: the first step
        stands still and the speed then ramps up at ``a_lat`` (and the straight
        line, offset 0, is included). Those seeds turn the robot round: their
        first segment is empty, so the heading term and the "not backwards"
        constraint do not penalise a polyline that leaves the start sideways or
        backwards, and the ramp keeps the second differences within the bound.
        """
        delta = goal.xy - start.xy
        dist = float(np.linalg.norm(delta))
        if dist < 1e-9:
            return np.empty((0, self._n, 2))
        axis = delta / dist
        normal = np.array([-axis[1], axis[0]])
        mid = start.xy + 0.5 * min(dist, self._reach) * axis
        offsets, s_query = (self._rest_offsets, self._s_rest) if from_rest else (self._detour_offsets,
                                                                                  self._s_query)
        via = mid + offsets[:, None] * normal  # (K, 2)
        leg1 = via - start.xy
        len1 = np.linalg.norm(leg1, axis=1, keepdims=True)  # (K, 1), > 0: mid is not the start
        len2 = np.linalg.norm(goal.xy - via, axis=1, keepdims=True)
        s = np.minimum(s_query[None, :], len1 + len2)[..., None]  # (K, N, 1), stop at the goal
        on1 = start.xy + (np.minimum(s, len1[:, None]) / len1[:, None]) * leg1[:, None, :]
        f2 = np.clip(s - len1[:, None], 0.0, None) / np.maximum(len2[:, None], 1e-12)
        return np.where(s <= len1[:, None], on1, via[:, None, :] + f2 * (goal.xy - via)[:, None, :])

    def _rollouts(self, start: Pose2D) -> FloatArray:
        """Unicycle rollouts from the start pose: ``(K, N, 2)``.

        Constant speed, one turn rate for the first half of the horizon and
        another for the second (arcs and swerves); every rollout keeps
        ``v * omega <= a_lat``, so it satisfies the NLP's constraints.
        """
        c, si = math.cos(start.theta), math.sin(start.theta)
        rot = np.array([[c, si], [-si, c]])  # row vectors: body -> frame
        return start.xy + self._body_rollouts @ rot

    def _body_rollouts_at_origin(self) -> FloatArray:
        """The rollouts of :meth:`_rollouts` from the origin facing +x (computed once)."""
        n, dt = self._n, self._dt
        half = np.arange(n) < n // 2
        out = []
        for frac in _ROLLOUT_SPEEDS:
            v = frac * self._robot.max_speed_mps
            omega_max = min(self._cs.max_lateral_accel_mps2 / v, self._robot.max_angular_rps)
            w1, w2 = np.meshgrid(_ROLLOUT_TURNS * omega_max, _ROLLOUT_TURNS * omega_max)
            omega = np.where(half, w1.reshape(-1, 1), w2.reshape(-1, 1))  # (K, N)
            # heading at the middle of each step (midpoint rule)
            theta = dt * (np.cumsum(omega, axis=1) - 0.5 * omega)
            step = v * dt * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
            out.append(np.cumsum(step, axis=1))
        return np.concatenate(out)

    def _shift_multipliers(self) -> tuple[FloatArray, FloatArray] | None:
        if self._lam is None:
            return None
        n = self._n
        lam_x, lam_g = self._lam
        lx = np.concatenate([lam_x[2:], lam_x[-2:]])
        sp, ac, fw = lam_g[:n], lam_g[n:2 * n - 1], lam_g[2 * n - 1:]
        lg = np.concatenate([sp[1:], sp[-1:], ac[1:], ac[-1:], fw])
        return lx, lg

    # ------------------------------------------------------------------ solve
    def _solve_once(self, solver: ca.Function, costmap: CostmapGrid, start: Pose2D, goal: Pose2D,
                    lin: FloatArray, radius: float,
                    lam: tuple[FloatArray, FloatArray] | None) -> _Solve:
        model = local_cost_model(costmap, lin, radius)
        flat = lin.ravel()
        args = {"x0": flat, "p": self._params(start, goal, lin, model),
                "lbx": flat - radius, "ubx": flat + radius, "lbg": self._lbg, "ubg": self._ubg}
        if lam is not None:
            args["lam_x0"], args["lam_g0"] = lam
        sol = solver(**args)
        stats = solver.stats()
        return _Solve(
            xy=np.asarray(sol["x"], dtype=float).reshape(self._n, 2),
            lam_x=np.asarray(sol["lam_x"], dtype=float).ravel(),
            lam_g=np.asarray(sol["lam_g"], dtype=float).ravel(),
            model_f=float(sol["f"]),
            status=str(stats.get("return_status", "unknown")),
            success=bool(stats.get("success", False)),
            iterations=int(stats.get("iter_count", 0)),
        )

    def _sqp(self, solver: ca.Function, costmap: CostmapGrid, start: Pose2D, goal: Pose2D,
             lin: FloatArray, lam: tuple[FloatArray, FloatArray] | None, outer: int,
             j_lin: float = math.inf) -> _Sqp:
        """Up to ``outer`` re-linearisations from ``lin`` with the trust-region ratio test.

        ``j_lin`` is the true objective at ``lin`` when ``lin`` is feasible
        (``inf`` otherwise: the first step is then accepted unconditionally).
        """
        cs = self._cs
        radius = cs.trust_region_m
        best: _Solve | None = None
        best_j = math.inf
        iterations, k, status = 0, 0, "not_run"
        t_ipopt = 0.0
        try:
            for k in range(1, outer + 1):
                ts = time.perf_counter()
                res = self._solve_once(solver, costmap, start, goal, lin, radius, lam)
                t_ipopt += time.perf_counter() - ts
                iterations += res.iterations
                status = res.status
                if not res.success:
                    break
                j_new = self.true_objective(costmap, start, goal, res.xy)
                if j_new < best_j:
                    best, best_j = res, j_new
                predicted = j_lin - res.model_f
                if (math.isfinite(j_lin) and predicted > 1e-12
                        and (j_lin - j_new) / predicted < TR_ACCEPT_RATIO):
                    # the model promised more than the costmap gave: shrink, stay put
                    radius *= 0.5
                    if radius < TR_MIN_FRACTION * cs.trust_region_m:
                        break
                    continue
                step = float(np.max(np.abs(res.xy - lin)))
                lin, j_lin = res.xy, j_new
                lam = (res.lam_x, res.lam_g)
                solver = self._warm_solver
                if step < SQP_STEP_TOL_M:
                    break
        except RuntimeError as exc:  # CasADi raises for evaluation errors
            return _Sqp(best, best_j, "exception", k, iterations, t_ipopt,
                        f"casadi error: {str(exc).splitlines()[0]}")
        return _Sqp(best, best_j, status, k, iterations, t_ipopt, None)

    def _seeds(self, costmap: CostmapGrid, start: Pose2D, goal: Pose2D) -> list[tuple[float, FloatArray]]:
        """The best seed of each family and its score (true objective, lethal waypoints penalised).

        Families: unicycle rollouts, detours at full speed, the straight line,
        detours and the straight line from rest. All candidates are scored in
        one vectorised batch.
        """
        fams = [self._rollouts(start), self._detours(start, goal), self._straight_guess(start, goal)[None],
                self._detours(start, goal, from_rest=True)]
        fams = [f for f in fams if len(f)]
        cands = np.concatenate(fams)
        score = self._true_objective_batch(costmap, start, goal, cands)
        score = score + _LETHAL_PENALTY * costmap.is_lethal(cands).sum(axis=1)
        seeds = []
        lo = 0
        for fam in fams:
            i = lo + int(np.argmin(score[lo:lo + len(fam)]))
            seeds.append((float(score[i]), cands[i]))
            lo += len(fam)
        return seeds

    def _cold(self, costmap: CostmapGrid, start: Pose2D, goal: Pose2D) -> list[_Sqp]:
        """Multi-start: one outer iteration from each seed family, then continue the best."""
        seeds = [seed for _, seed in self._seeds(costmap, start, goal)]
        runs = [self._sqp(self._cold_solver, costmap, start, goal, seed, None, 1) for seed in seeds]
        ok = [r for r in runs if r.best is not None]
        outer = self._cs.sqp_iterations_cold
        first = min(ok, key=lambda r: r.best_j).best if ok else None
        if first is not None and outer > 1:
            runs.append(self._sqp(self._warm_solver, costmap, start, goal, first.xy,
                                  (first.lam_x, first.lam_g), outer - 1,
                                  self.true_objective(costmap, start, goal, first.xy)))
        return runs

    def _challenge(self, costmap: CostmapGrid, start: Pose2D, goal: Pose2D, warm: _Sqp) -> _Sqp | None:
        """Re-seeding: a cold seed's solve that may replace a warm solve stuck in a poor basin.

        The warm solve is one local (trust-region) step from the shifted last
        plan, so it stays in that plan's basin for ever: in a non-convex costmap
        (a person walking beside the robot, a wall) the shift keeps the committed
        straight prefix and the plan can keep bending towards the goal "later",
        a plan the robot follows away from the goal. The cheap check: the cold
        seed families are scored by true objective (vectorised numpy, well under
        a millisecond); if the best raw seed is not worse than the warm result,
        the warm plan is no better than an unoptimised guess, so that seed gets
        one outer iteration with the cold solver. Its result replaces the warm
        one (see :meth:`_verified`) only if its true objective is lower by
        ``casadi.reseed_margin`` (hysteresis: no flip-flopping between two
        near-equal plans). A losing challenger is returned with ``best=None``
        so its Ipopt time and iterations are still counted.

        Returns:
            ``None`` when the check did not call for a solve (or re-seeding is
            off or the warm solve failed: the cold multi-start then runs anyway).
        """
        if not self._cs.reseed_warm or warm.best is None:
            return None
        score, seed = min(self._seeds(costmap, start, goal), key=lambda s: s[0])
        if score > warm.best_j:
            return None  # the warm plan beats every unoptimised guess: keep it
        if float(np.max(np.abs(seed - warm.best.xy))) < RESEED_SAME_M:
            return None  # the best guess is the warm plan's own basin: nothing to learn
        run = self._sqp(self._cold_solver, costmap, start, goal, seed, None, 1)
        if run.best_j >= warm.best_j - self._cs.reseed_margin:
            return run._replace(best=None, best_j=math.inf)
        return run

    def _fail(self, reason: str, t0: float, iterations: int = 0,
              extras: dict[str, float | str] | None = None) -> PlanResult:
        self._lam = None
        if self._last_found is not False:
            logger.info("casadi planner: no plan (%s)", reason)
        self._last_found = False
        return PlanResult(False, None, math.inf, iterations, time.perf_counter() - t0, self.name,
                          reason, dict(extras or {}))

    def _verified(self, runs: list[_Sqp], costmap: CostmapGrid,
                  start: Pose2D) -> tuple[Trajectory | None, _Solve | None, str]:
        """The best successful solve of ``runs`` as a verified trajectory, or why there is none."""
        ok = sorted((r for r in runs if r.best is not None), key=lambda r: r.best_j)
        if not ok:
            last = runs[-1] if runs else None
            if last is not None and last.error is not None:
                return None, None, last.error
            return None, None, f"ipopt failed: {last.status if last else 'not run'}"
        max_cost = self._cs.max_waypoint_cost if self._cs.max_waypoint_cost > 0 else None
        first_why = ""
        for run in ok:  # lowest true objective first; the first verified one wins
            best = run.best
            assert best is not None
            traj = Trajectory.from_xy(np.vstack([start.xy, best.xy]), self._dt, frame=costmap.frame,
                                      start_theta=start.theta)
            why = verify_trajectory(traj, costmap, start, self._robot, self._dt, max_cost=max_cost)
            if why is None:
                return traj, best, "ok"
            first_why = first_why or why
        return None, None, f"verification failed: {first_why}"

    def plan(self, costmap: CostmapGrid, start: Pose2D, goal: Pose2D,
             warm_start: Trajectory | None = None) -> PlanResult:
        """Plan ``settings.steps`` waypoints from ``start`` towards ``goal`` (costmap frame).

        A warm start is tried first, challenged by the best cold seed when that
        seed is not worse (re-seeding, see the module docstring); if the warm
        start is unusable, or no solve of it is verified, the cold multi-start
        runs in the same call.

        Args:
            costmap: the cost grid (any origin and resolution).
            start: the robot pose; row 0 of the plan.
            goal: the goal (its heading is not used).
            warm_start: last cycle's plan, already expressed in this frame.

        Returns:
            A :class:`PlanResult`; ``found`` only for a successful, verified solve.
            ``iterations`` counts Ipopt iterations over all solves of the call.
        """
        t0 = time.perf_counter()
        if not (start.is_finite() and goal.is_finite()):
            return self._fail("non-finite start or goal", t0)
        if not (np.isfinite(costmap.cost).all() and math.isfinite(costmap.resolution_m)
                and costmap.resolution_m > 0 and np.isfinite(costmap.origin_xy).all()):
            return self._fail("non-finite costmap", t0)

        lin: FloatArray | None = None
        if warm_start is not None:
            lin = shift_warm_start(warm_start, start, self._dt, self._n)
            if lin is not None and costmap.is_lethal(lin).any() and not costmap.is_lethal(start.xy):
                lin = None  # the old plan now runs into an obstacle: start afresh
        runs: list[_Sqp] = []
        traj: Trajectory | None = None
        best: _Solve | None = None
        reason = "not run"
        init = "cold"
        reseed = "not_run"
        if lin is not None:
            init = "warm"
            runs.append(self._sqp(self._warm_solver, costmap, start, goal, lin, self._shift_multipliers(),
                                  self._cs.sqp_iterations_warm))
            challenger = self._challenge(costmap, start, goal, runs[0])
            if challenger is not None:
                runs.append(challenger)
            traj, best, reason = self._verified(runs, costmap, start)
            if challenger is not None:
                reseed = "won" if best is not None and best is challenger.best else "lost"
            if traj is None:
                logger.debug("warm solve rejected (%s); retrying cold", reason)
                init = "warm_then_cold"
        if traj is None:
            cold = self._cold(costmap, start, goal)
            traj, best, reason = self._verified(cold, costmap, start)
            runs.extend(cold)

        iterations = sum(r.iterations for r in runs)
        extras: dict[str, float | str] = {
            "status": next((r.status for r in runs if best is not None and r.best is best),
                           runs[-1].status if runs else "not_run"),
            "sqp_iterations": sum(r.outer for r in runs),
            "ipopt_time_s": sum(r.ipopt_time_s for r in runs),
            "init": init,
            "reseed": reseed,
        }
        if traj is None or best is None:
            return self._fail(reason, t0, iterations, extras)
        self._lam = (best.lam_x, best.lam_g)
        if self._last_found is not True:
            logger.info("casadi planner: plan found")
        self._last_found = True
        return PlanResult(True, traj, plan_cost(costmap, traj), iterations, time.perf_counter() - t0,
                          self.name, "ok", extras)

    def reset(self) -> None:
        """Forget the warm-start multipliers."""
        self._lam = None
        self._last_found = None
