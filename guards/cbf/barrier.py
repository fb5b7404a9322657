"""The discrete-time barrier formulas of the CBF-QP filter, and the rows of one cycle's problem.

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

"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.types import Twist2D

__all__ = ["ACTIVE_TOL", "PASS_TOL", "SAME_TOL", "VERIFY_TOL", "BarrierProblem", "barrier_row",
           "barrier_value", "next_barrier"]

#: a nominal command whose worst row is violated by at most this much passes unchanged [m^2]
PASS_TOL = 1e-9
#: a QP solution may violate its own box or rows by at most this much [m^2, m/s, rad/s]
VERIFY_TOL = 1e-6
#: a row with slack at most this much at the solution counts as active
ACTIVE_TOL = 1e-7
#: commands closer than this (each component) count as unchanged
SAME_TOL = 1e-9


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



# --- one cycle's problem -------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class BarrierProblem:
    """The barrier rows the filter built in one cycle, on its decision variables.

    The decision variable ``z`` is the velocity the base reaches at the end of the period:
    ``(v, omega)`` for a unicycle, ``(v, vy)`` for a holonomic base. A command ``c`` sent
    to the base reaches ``z = clip(c, reach_lo, reach_hi)`` per component (the interval
    the base can reach from the measured velocity in one period; infinite without
    ``cbf.acceleration_limits``): :meth:`reached`.

    Attributes:
        A: ``(m, 2)`` row coefficients; the rows are ``A @ z >= b``: (ROW) for every
            obstacle at lag 0 (rows ``0..K-1``) and, with ``cbf.response_lag > 0``, at that
            lag (rows ``K..2K-1``).
        b: ``(m,)`` right-hand sides.
        lo, hi: the decision box ``z_lo <= z <= z_hi`` of the QP (the robot's limits, no
            faster than the nominal, within reach).
        reach_lo, reach_hi: the reachable interval of ``z``.
        holonomic: which decision variables (``(v, vy)`` when true, else ``(v, omega)``).
        h: ``(K,)`` the barrier value of each obstacle at the cycle's start [m^2].
        labels: ``K`` obstacle names (``agent<id>``, ``cell(x,y)``).
        turn_error_mps: the turning bound added to every obstacle's ``delta`` in these rows.
        stage: ``"nominal"`` (the PASS test's rows, with the nominal's own turning bound),
            ``"qp"`` (the QP's rows, with the bound of the whole reachable box) or
            ``"empty"`` (no obstacle: no rows).
    """

    A: NDArray[np.float64]
    b: NDArray[np.float64]
    lo: tuple[float, float]
    hi: tuple[float, float]
    reach_lo: tuple[float, float]
    reach_hi: tuple[float, float]
    holonomic: bool
    h: NDArray[np.float64]
    labels: Sequence[str]
    turn_error_mps: float
    stage: str

    def __len__(self) -> int:
        return int(self.A.shape[0])

    def reached(self, command: Twist2D) -> tuple[float, float]:
        """The decision variables ``z`` the base reaches when sent ``command``."""
        second = command.vy if self.holonomic else command.omega
        c = (float(command.v), float(second))
        return (min(max(c[0], self.reach_lo[0]), self.reach_hi[0]),
                min(max(c[1], self.reach_lo[1]), self.reach_hi[1]))

    def slack(self, command: Twist2D) -> NDArray[np.float64]:
        """``A @ z - b`` per row for the ``z`` ``command`` reaches (>= 0: the row holds)."""
        z0, z1 = self.reached(command)
        out: NDArray[np.float64] = self.A[:, 0] * z0 + self.A[:, 1] * z1 - self.b
        return out

    def violation(self, command: Twist2D) -> float:
        """The largest row violation ``max(b - A @ z)`` (``-inf`` with no rows)."""
        s = self.slack(command)
        return float(-s.min()) if s.size else -np.inf

    def satisfied(self, command: Twist2D, tol: float = VERIFY_TOL) -> bool:
        """Every row holds for ``command`` to within ``tol``: ``A @ z >= b - tol``."""
        return bool(self.violation(command) <= tol)

    def row_label(self, i: int) -> str:
        """The obstacle of row ``i`` (``"@lag"`` appended for a lag row)."""
        k = len(self.labels)
        return self.labels[i % k] + ("@lag" if i >= k else "") if k else str(i)
