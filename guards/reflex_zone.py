"""The reflex zone (G2-Nav appendix, eq. 1), the near field, and the reflex guard.

The reflex zone is the band of width ``W`` swept over a horizon ``T`` along the
robot's predicted path under a constant twist ``(v, omega)``. In the robot
frame (x forward, y left):

* straight, ``|omega| < eps``: the rectangle ``{0 < x < v*T, |y| < W/2}``;
* turning: with the turn centre at ``(0, R)``, ``R = v/omega``, ``r = |R|``,
  the annular sector ``{0 < theta < |omega|*T, | sqrt(x^2 + (y - R)^2) - r | < W/2}``,
  ``theta = atan2(x, r - y*sgn(omega))`` the angle turned along the path.

Unregistered LiDAR points (not explained by a tracked object) inside the zone
mean something perception has not seen is in the robot's way: the guard brakes,
and injects cost at those points into the next costmap so the planner goes
around. The near field (a disc of footprint + margin) covers what the zone
cannot: a stopped or turning-in-place robot.

Speed: the masks prefilter the whole cloud with a bounding box (two scalar
comparisons over the flat array) and evaluate the exact test on the candidates
only; a 20k-point frame costs a few copies of the array.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from functools import reduce
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import CostmapSettings, InputCheckSettings, ReflexZoneSettings, RobotSettings
from g2nav_safe.errors import InputError
from g2nav_safe.obstacle_points import ObstaclePoints
from g2nav_safe.types import ZERO_TWIST, CostInjection, Twist2D
from guards.base import Action, GuardInput, GuardResult, Reason
from guards.input_check import (
    InputProblem,
    check_cloud,
    check_motion,
    check_time,
    internal_error_result,
    stop_result,
)
from guards.predicted_contact import predicted_contact

logger = logging.getLogger(__name__)

__all__ = [
    "NUMPY_OPS",
    "ReflexZoneGuard",
    "Sweep",
    "ZoneBox",
    "arc_contains",
    "as_points",
    "box_contains",
    "counted_points",
    "near_field_contains",
    "near_field_mask",
    "near_field_outer",
    "prefilter",
    "prefilter_bounds",
    "reflex_zone_mask",
    "swept_contains",
    "zone_bbox",
    "zone_contains",
    "zone_exact",
    "zone_is_box",
    "zone_sweep",
]

TWO_PI = 2.0 * math.pi
# Bounding boxes are grown by this much (plus a relative part) so that rounding
# in the prefilter can never drop a point the exact test accepts.
_BBOX_PAD_M = 1e-9


# --- geometry ------------------------------------------------------------------------------------------

class ZoneBox(NamedTuple):
    """Axis-aligned box ``[xmin, xmax] x [ymin, ymax]`` [m]."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    def union(self, other: ZoneBox) -> ZoneBox:
        return ZoneBox(min(self.xmin, other.xmin), max(self.xmax, other.xmax),
                       min(self.ymin, other.ymin), max(self.ymax, other.ymax))


def as_points(points_xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(N, k >= 2)`` points as a C-contiguous float64 array (the input itself when it is one).

    Raises:
        InputError: not an ``(N, >=2)`` array.
    """
    pts = np.asarray(points_xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise InputError("points_xy", "an (N, >=2) array of x, y [m]", f"shape {pts.shape}")
    return pts if pts.flags.c_contiguous else np.ascontiguousarray(pts)


def _check_params(**values: float) -> None:
    for name, value in values.items():
        if not math.isfinite(value):
            raise InputError(name, "a finite number", f"got {value!r}")


# --- the pure formulas ---------------------------------------------------------------------------------
#
# The zone, the near field and the counting rule are written once, as pure functions of plain
# arithmetic (+ - * /, abs, comparisons) and a small ``ops`` backend for the logic: ``and_``,
# ``or_``, ``not_`` and ``branch(cond, then, else_)`` (a choice on a parameter; ``then`` and
# ``else_`` are called lazily). The masks below run them on numpy arrays with NUMPY_OPS; the z3
# proofs in ``proofs/`` run the very same functions on symbolic reals with a z3 backend.

class _NumpyOps:
    """Elementwise logic on numpy arrays and Python scalars (the backend the guard runs)."""

    @staticmethod
    def and_(*terms: Any) -> Any:
        return reduce(np.logical_and, terms)

    @staticmethod
    def or_(*terms: Any) -> Any:
        return reduce(np.logical_or, terms)

    @staticmethod
    def not_(term: Any) -> Any:
        return np.logical_not(term)

    @staticmethod
    def branch(cond: Any, then: Callable[[], Any], else_: Callable[[], Any]) -> Any:
        """``then()`` if the scalar ``cond`` holds, else ``else_()`` (only one of them is evaluated)."""
        return then() if cond else else_()


#: The numpy backend of the pure zone and near-field formulas.
NUMPY_OPS = _NumpyOps()


class Sweep(NamedTuple):
    """The arc's sweep angle ``phi = |omega|*T`` as the zone test uses it (no angle itself).

    ``cos_phi``, ``sin_phi``: its cosine and sine; ``within_half_turn``: ``phi <= pi``;
    ``full_turn``: ``phi >= 2*pi``.
    """

    cos_phi: Any
    sin_phi: Any
    within_half_turn: Any
    full_turn: Any


def zone_sweep(omega: float, horizon_s: float) -> Sweep:
    """:class:`Sweep` of ``phi = |omega| * horizon_s`` (floats)."""
    phi = abs(omega) * horizon_s
    return Sweep(math.cos(phi), math.sin(phi), phi <= math.pi, phi >= TWO_PI)


def zone_is_box(omega: Any, eps: Any, ops: Any = NUMPY_OPS) -> Any:
    """The zone is the rectangle: ``omega == 0`` or ``|omega| < eps``."""
    return ops.or_(omega == 0.0, abs(omega) < eps)


def box_contains(x: Any, y: Any, length: Any, half_width: Any, ops: Any = NUMPY_OPS) -> Any:
    """Rectangle test ``0 < x < length and |y| < half_width``."""
    return ops.and_(x > 0.0, x < length, abs(y) < half_width)


def arc_contains(x: Any, y: Any, r: Any, left: Any, half_width: Any, sweep: Sweep,
                 ops: Any = NUMPY_OPS) -> Any:
    """Annular-sector test about the turn centre ``(0, r)`` (left turn) or ``(0, -r)`` (right turn).

    With ``den = r - y*sgn(omega)`` and ``(x, den) = d*(sin(theta), cos(theta))``:

    * ``|d - r| < W/2`` as ``d^2 < (r + W/2)^2`` and, if ``r >= W/2``, ``d^2 > (r - W/2)^2``;
    * ``0 < theta < phi`` (theta in [0, 2*pi)): for ``phi <= pi``, ``x > 0`` and
      ``d*sin(phi - theta) = sin(phi)*den - cos(phi)*x > 0``; for ``pi < phi < 2*pi`` the
      complement of the wedge ``[phi, 2*pi)`` and the ray ``theta = 0``: not (``x <= 0`` and
      ``d*sin(phi - theta) <= 0``); for ``phi >= 2*pi`` every angle.

    Args:
        x, y: point(s) in the zone's frame [m].
        r: turn radius ``|v/omega|`` [m].
        left: ``omega > 0``.
        half_width: ``W/2`` [m].
        sweep: the sweep angle's :class:`Sweep`.
        ops: logic backend.
    """
    den = ops.branch(left, lambda: r - y, lambda: r + y)  # r - y*sgn(omega): the paper's atan2 denominator
    d2 = x * x + den * den
    outer = r + half_width
    inner = r - half_width
    band = ops.and_(d2 < outer * outer,
                    ops.branch(r >= half_width, lambda: d2 > inner * inner, lambda: True))
    ahead = sweep.sin_phi * den - sweep.cos_phi * x  # = d*sin(phi - theta)

    def within() -> Any:
        return ops.branch(sweep.within_half_turn,
                          lambda: ops.and_(x > 0.0, ahead > 0.0),
                          lambda: ops.not_(ops.and_(x <= 0.0, ahead <= 0.0)))

    return ops.and_(band, ops.branch(sweep.full_turn, lambda: True, within))


def zone_contains(x: Any, y: Any, v: Any, omega: Any, horizon_s: Any, width_m: Any, eps: Any,
                  sweep: Sweep, ops: Any = NUMPY_OPS) -> Any:
    """The reflex zone's exact test (see :func:`reflex_zone_mask`) as one pure formula.

    Empty for ``v <= 0``, ``T <= 0`` or ``W <= 0``; the rectangle :func:`box_contains`
    (length ``v*T``) when :func:`zone_is_box`; otherwise the annular sector
    :func:`arc_contains` with ``r = |v/omega|``. ``sweep`` must be the :class:`Sweep` of
    ``|omega|*T`` (:func:`zone_sweep`); it is only used for the arc.
    """
    hw = 0.5 * width_m

    def moving() -> Any:
        return ops.branch(zone_is_box(omega, eps, ops),
                          lambda: box_contains(x, y, v * horizon_s, hw, ops),
                          lambda: arc_contains(x, y, abs(v / omega), omega > 0.0, hw, sweep, ops))

    return ops.branch(ops.or_(v <= 0.0, horizon_s <= 0.0, hw <= 0.0), lambda: False, moving)


def near_field_outer(footprint_radius_m: Any, margin_m: Any) -> Any:
    """Outer radius of the near field: footprint plus margin [m]."""
    return footprint_radius_m + margin_m


def near_field_contains(x: Any, y: Any, outer_m: Any, self_filter_radius_m: Any,
                        ops: Any = NUMPY_OPS) -> Any:
    """Near-field test ``self_filter < |p| <= outer`` (no lower bound for a self filter of 0)."""
    d2 = x * x + y * y
    return ops.and_(d2 <= outer_m * outer_m,
                    ops.branch(self_filter_radius_m > 0.0,
                               lambda: d2 > self_filter_radius_m * self_filter_radius_m, lambda: True))


def swept_contains(x: Any, y: Any, v: Any, omega: Any, horizon_s: Any, footprint_radius_m: Any,
                   clearance_m: Any, eps: Any, sweep: Sweep, ops: Any = NUMPY_OPS) -> Any:
    """The footprint plus ``clearance_m`` swept by the motion ``(v, omega)`` over the horizon.

    The disc of radius ``R = footprint + clearance`` about the centre path as the zone models
    it (the rectangle's axis, or the arc), as three parts: the disc where the robot is now, the
    disc where the path ends after ``horizon_s`` (``(v*T, 0)``, or ``(r sin(phi), +-r (1 - cos(phi)))``
    on the arc) and the reflex zone of the same motion with width ``2 R`` (:func:`zone_contains`):
    the points within ``R`` of the path whose nearest path point lies between its ends. A turn
    in place (``v <= 0``: the zone is empty, both discs are the one at the centre) sweeps the
    disc alone: a circular footprint turning about its centre covers no new ground.
    Coordinates in the travel frame (reverse mirrored, as for the zone).
    """
    rad = footprint_radius_m + clearance_m
    still = ops.or_(v <= 0.0, horizon_s <= 0.0)
    is_box = zone_is_box(omega, eps, ops)

    def turn_radius() -> Any:
        return abs(v / omega)

    end_x = ops.branch(still, lambda: 0.0 * v,
                       lambda: ops.branch(is_box, lambda: v * horizon_s, lambda: turn_radius() * sweep.sin_phi))
    end_y = ops.branch(still, lambda: 0.0 * v,
                       lambda: ops.branch(is_box, lambda: 0.0 * v,
                                          lambda: ops.branch(omega > 0.0,
                                                             lambda: turn_radius() * (1.0 - sweep.cos_phi),
                                                             lambda: turn_radius() * (sweep.cos_phi - 1.0))))
    here = x * x + y * y <= rad * rad
    dx, dy = x - end_x, y - end_y
    there = dx * dx + dy * dy <= rad * rad
    return ops.or_(here, there, zone_contains(x, y, v, omega, horizon_s, 2.0 * rad, eps, sweep, ops))


def counted_points(in_zone: Any, registered: Any, in_near_field: Any, in_swept: Any = True,
                   ops: Any = NUMPY_OPS) -> Any:
    """Points that count towards a trigger: unregistered zone points, and near-field points that
    are registered to a tracked object or lie in the motion's swept footprint (:func:`swept_contains`).

    ``in_swept=True`` (the default): every near-field point counts.
    """
    near = ops.and_(in_near_field, ops.or_(registered, in_swept))
    return ops.or_(ops.and_(in_zone, ops.not_(registered)), near)


def _is_box(omega: float, eps: float) -> bool:
    return bool(zone_is_box(omega, eps))


def _as_mask(result: Any, shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """A pure formula's result (an array, or a scalar for a constant answer) as a writable bool array."""
    out = np.asarray(result, dtype=bool)
    return out if out.shape == shape else np.broadcast_to(out, shape).copy()


def zone_bbox(v: float, omega: float, horizon_s: float, width_m: float, eps: float) -> ZoneBox | None:
    """Bounding box of the zone (its own frame), padded; ``None`` if the zone is empty.

    For the arc this is the exact box of the annular sector: ``x = rho*sin(t)``
    and ``y' = r - rho*cos(t)`` are linear in ``rho`` and take their extremes
    over ``t`` at the sector's ends or at the multiples of pi/2 inside it.
    """
    hw = 0.5 * width_m
    if v <= 0.0 or horizon_s <= 0.0 or hw <= 0.0:
        return None
    if _is_box(omega, eps):
        length = v * horizon_s
        pad = _BBOX_PAD_M * (1.0 + length + hw)
        return ZoneBox(-pad, length + pad, -hw - pad, hw + pad)
    r = abs(v / omega)
    phi = abs(omega) * horizon_s
    rho_out = r + hw
    rho_in = max(r - hw, 0.0)
    if phi >= TWO_PI:
        angles = [0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi]
    else:
        angles = [0.0, phi] + [k * 0.5 * math.pi for k in (1, 2, 3) if k * 0.5 * math.pi < phi]
    xs = [rho * math.sin(t) for t in angles for rho in (rho_in, rho_out)]
    ys = [r - rho * math.cos(t) for t in angles for rho in (rho_in, rho_out)]
    pad = _BBOX_PAD_M * (1.0 + rho_out)
    ymin, ymax = min(ys) - pad, max(ys) + pad
    if omega < 0.0:  # computed for a left turn; a right turn is its mirror image in y
        ymin, ymax = -ymax, -ymin
    return ZoneBox(min(xs) - pad, max(xs) + pad, ymin, ymax)


def zone_exact(xs: NDArray[np.float64], ys: NDArray[np.float64], v: float, omega: float,
               horizon_s: float, width_m: float, eps: float,
               want_distance: bool = False) -> tuple[NDArray[np.bool_], NDArray[np.float64] | None]:
    """Exact zone test on (few) candidate points, in the zone's own frame.

    The test is :func:`zone_contains` (the formula the z3 proofs check). The arc
    test is the paper's, evaluated without sqrt and atan2 where the same set can be
    had from products (identical up to rounding at the border):

    * ``|d - r| < W/2`` as ``(r - W/2)^2 < d^2 < (r + W/2)^2`` (no lower bound if ``r < W/2``);
    * with ``(x, r - y*sgn(omega)) = d*(sin(theta), cos(theta))`` and ``phi = |omega|*T``,
      ``0 < theta < phi`` (theta in [0, 2*pi)) is, for ``phi <= pi``,
      ``x > 0 and sin(phi)*(r - y') - cos(phi)*x > 0`` (i.e. ``sin(phi - theta) > 0``);
      for ``pi < phi < 2*pi`` it is the complement of the wedge ``[phi, 2*pi)``
      plus the ray ``theta = 0``: not (``x <= 0`` and ``sin(phi - theta) <= 0``);
      for ``phi >= 2*pi`` every angle.

    Args:
        xs, ys: ``(K,)`` candidate coordinates [m] in the zone's frame.
        v, omega, horizon_s, width_m, eps: as in :func:`reflex_zone_mask`.
        want_distance: also return the distance along the predicted path to
            each point inside [m] (``x`` for the box, ``r*theta`` for the arc
            with ``theta = atan2(...) mod 2*pi``; ``inf`` outside).

    Returns:
        ``(inside, distance)``; ``distance`` is ``None`` unless asked for.
    """
    hw = 0.5 * width_m
    if v <= 0.0 or horizon_s <= 0.0 or hw <= 0.0:
        return np.zeros(xs.shape, dtype=bool), (np.full(xs.shape, np.inf) if want_distance else None)
    inside = _as_mask(zone_contains(xs, ys, v, omega, horizon_s, width_m, eps, zone_sweep(omega, horizon_s)),
                      xs.shape)
    if _is_box(omega, eps):
        return inside, (np.where(inside, xs, np.inf) if want_distance else None)
    if not want_distance:
        return inside, None
    r = abs(v / omega)
    den = r - ys if omega > 0.0 else r + ys
    theta = np.arctan2(xs, den)
    theta[theta < 0.0] += TWO_PI
    return inside, np.where(inside, r * theta, np.inf)


def prefilter_bounds(box: ZoneBox, minimum: Callable[[Any, Any], Any] = min,
                     maximum: Callable[[Any, Any], Any] = max) -> tuple[Any, Any]:
    """``(lo, hi)``: :func:`prefilter` keeps the rows with x and y both in ``[lo, hi]``."""
    return minimum(box.xmin, box.ymin), maximum(box.xmax, box.ymax)


def prefilter(points: NDArray[np.float64], box: ZoneBox) -> NDArray[np.intp]:
    """Indices of the rows of ``points`` (``(N, k >= 2)``, C-contiguous) that may lie in ``box``.

    A superset: x and y both in ``[min(xmin, ymin), max(xmax, ymax)]``. Two
    scalar comparisons over the flat array (no float temporaries); for
    ``k = 2`` the row test reads the ``(N, 2)`` bool result through a 2-byte
    view (both bytes 1 <=> 0x0101), so the cloud is read about twice.
    """
    lo, hi = prefilter_bounds(box)
    flat = points.reshape(-1)
    ok = flat >= lo
    ok &= flat <= hi
    if points.shape[1] == 2:
        return np.flatnonzero(ok.view(np.uint16) == 0x0101)
    ok2 = ok.reshape(points.shape)
    return np.flatnonzero(ok2[:, 0] & ok2[:, 1])


def near_field_bbox(outer_m: float) -> ZoneBox:
    """Padded bounding box of the near-field disc of radius ``outer_m``."""
    pad = _BBOX_PAD_M * (1.0 + abs(outer_m))
    return ZoneBox(-outer_m - pad, outer_m + pad, -outer_m - pad, outer_m + pad)


def near_field_exact(xs: NDArray[np.float64], ys: NDArray[np.float64], outer_m: float,
                     self_filter_radius_m: float) -> NDArray[np.bool_]:
    """Exact near-field test on candidate points (:func:`near_field_contains`; see :func:`near_field_mask`)."""
    return _as_mask(near_field_contains(xs, ys, outer_m, self_filter_radius_m), xs.shape)


def reflex_zone_mask(points_xy: NDArray[np.float64], v: float, omega: float, horizon_s: float = 1.5,
                     width_m: float = 0.8, eps: float = 0.05) -> NDArray[np.bool_]:
    """Which points lie in the reflex zone of a robot moving at ``(v, omega)``.

    The zone of G2-Nav (appendix eq. 1), robot frame (x forward, y left):

    * ``|omega| < eps``: the rectangle ``{0 < x < v*T, |y| < W/2}``;
    * otherwise the annular sector
      ``{0 < theta < |omega|*T, | sqrt(x^2 + (y - v/omega)^2) - |v/omega| | < W/2}``,
      ``theta = atan2(x, |v/omega| - y*sgn(omega))``.

    Deviations from the paper's formula, each on purpose:

    * ``v <= 0`` gives an empty zone. The formula is for forward motion; the
      reflex guard handles reverse by mirroring x (and the sign of the turn)
      before calling the geometry, and a robot that does not translate is
      covered by the near field (:func:`near_field_mask`), not by this zone.
    * ``theta`` is taken in ``[0, 2*pi)`` (``atan2 mod 2*pi``) instead of
      ``(-pi, pi]``: with ``(-pi, pi]`` a sweep ``|omega|*T > pi`` would drop the
      part of the predicted path beyond half a turn. For ``|omega|*T >= 2*pi``
      the zone is the whole annulus.
    * ``omega == 0`` always gives the rectangle, whatever ``eps``.

    Properties (each tested):

    * the zone contains the predicted centre path
      ``x(t) = (v/w) sin(w t)``, ``y(t) = (v/w)(1 - cos(w t))``, ``t in (0, T)``,
      when ``|omega| >= eps``; for ``0 < |omega| < eps`` the rectangle contains it
      only if the lateral drift ``v*|omega|*T^2/2 < W/2`` and ``|omega|*T <= pi``
      (the stack settings check the drift at ``omega = eps``);
    * no point with ``x <= 0`` is inside the rectangle; for the arc this holds
      exactly when ``|omega|*T <= pi`` (inside the zone ``x = d*sin(theta)``,
      ``0 < theta < |omega|*T``). Beyond half a turn the zone curls back behind
      the robot, as the predicted path itself does;
    * mirror symmetry: ``(x, y, omega)`` and ``(x, -y, -omega)`` give the same answer;
    * monotone: a point inside stays inside when ``T`` or ``W`` grows.

    Non-finite points are never inside (the guard rejects or drops them first).

    Args:
        points_xy: ``(N, >=2)`` points in the robot frame [m]; further columns are ignored.
        v: forward speed [m/s].
        omega: yaw rate [rad/s], positive counter-clockwise.
        horizon_s: prediction horizon T [s].
        width_m: zone width W [m].
        eps: yaw rate below which the zone is the rectangle [rad/s].

    Returns:
        ``(N,)`` bool mask.

    Raises:
        InputError: ``points_xy`` is not ``(N, >=2)``, or a parameter is not finite.
    """
    xy = as_points(points_xy)
    _check_params(v=v, omega=omega, horizon_s=horizon_s, width_m=width_m, eps=eps)
    v, omega, horizon_s, width_m, eps = float(v), float(omega), float(horizon_s), float(width_m), float(eps)
    mask = np.zeros(xy.shape[0], dtype=bool)
    box = zone_bbox(v, omega, horizon_s, width_m, eps)
    if box is None or xy.shape[0] == 0:
        return mask
    idx = prefilter(xy, box)
    if idx.size:
        cand = xy.take(idx, axis=0)
        inside, _ = zone_exact(cand[:, 0], cand[:, 1], v, omega, horizon_s, width_m, eps)
        mask[idx[inside]] = True
    return mask


def near_field_mask(points_xy: NDArray[np.float64], footprint_radius_m: float, margin_m: float,
                    self_filter_radius_m: float = 0.0) -> NDArray[np.bool_]:
    """Points within ``footprint + margin`` of the robot centre, whatever the robot does.

    The near field ``{self_filter < |p| <= footprint_radius_m + margin_m}`` does
    not depend on ``(v, omega)``: it covers a robot that is stopped or turning in
    place, for which the reflex zone is empty or thin. Points at or inside
    ``self_filter_radius_m`` are the robot's own body and are left out (radius
    0: nothing is left out). A self-filter radius at or beyond ``footprint +
    margin`` leaves the near field empty.

    Args:
        points_xy: ``(N, >=2)`` points in the robot frame [m].
        footprint_radius_m: robot footprint radius [m].
        margin_m: clearance around the footprint [m].
        self_filter_radius_m: points at or inside this radius are ignored [m].

    Returns:
        ``(N,)`` bool mask.

    Raises:
        InputError: bad shape or a non-finite parameter.
    """
    xy = as_points(points_xy)
    _check_params(footprint_radius_m=footprint_radius_m, margin_m=margin_m,
                  self_filter_radius_m=self_filter_radius_m)
    outer = near_field_outer(float(footprint_radius_m), float(margin_m))
    mask = np.zeros(xy.shape[0], dtype=bool)
    if outer < 0.0 or xy.shape[0] == 0:
        return mask
    idx = prefilter(xy, near_field_bbox(outer))
    if idx.size:
        cand = xy.take(idx, axis=0)
        mask[idx[near_field_exact(cand[:, 0], cand[:, 1], outer, float(self_filter_radius_m))]] = True
    return mask


# --- the guard -----------------------------------------------------------------------------------------

class _TravelFrame(NamedTuple):
    """How robot-frame points map into the frame where the motion is "forward".

    ``mirror``: reverse motion of a unicycle, ``x -> -x`` (and the turn sign flips).
    ``cos_a, sin_a``: otherwise a rotation by ``-heading`` (holonomic, ``vy != 0``).
    """

    speed: float
    mirror: bool
    heading_rad: float
    cos_a: float
    sin_a: float
    turn_sign: float

    def to_zone(self, xs: NDArray[np.float64], ys: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                                              NDArray[np.float64]]:
        if self.mirror:
            return -xs, ys
        if self.heading_rad == 0.0:
            return xs, ys
        return self.cos_a * xs + self.sin_a * ys, self.cos_a * ys - self.sin_a * xs

    def box_to_robot(self, box: ZoneBox) -> ZoneBox:
        if self.mirror:
            return ZoneBox(-box.xmax, -box.xmin, box.ymin, box.ymax)
        if self.heading_rad == 0.0:
            return box
        c, s = self.cos_a, self.sin_a
        corners = [(x, y) for x in (box.xmin, box.xmax) for y in (box.ymin, box.ymax)]
        xs = [c * x - s * y for x, y in corners]
        ys = [s * x + c * y for x, y in corners]
        return ZoneBox(min(xs), max(xs), min(ys), max(ys))


def _travel_frame(command: Twist2D, measured: Twist2D, last_sent: Twist2D | None = None) -> _TravelFrame:
    speed = max(math.hypot(measured.v, measured.vy), math.hypot(command.v, command.vy))
    if last_sent is not None and last_sent.is_finite():
        # the chain may send a BRAKE ramp from the last command: the zone covers that speed too
        speed = max(speed, math.hypot(last_sent.v, last_sent.vy))
    ref = command if (command.v != 0.0 or command.vy != 0.0) else measured
    if ref.vy == 0.0:
        mirror = ref.v < 0.0
        return _TravelFrame(speed, mirror, math.pi if mirror else 0.0, 1.0, 0.0, -1.0 if mirror else 1.0)
    heading = math.atan2(ref.vy, ref.v)
    return _TravelFrame(speed, False, heading, math.cos(heading), math.sin(heading), 1.0)


def _turn_in_place(command: Twist2D) -> bool:
    """The command turns without translating (``v = vy = 0``, ``omega != 0``)."""
    return command.v == 0.0 and command.vy == 0.0 and command.omega != 0.0 and command.is_finite()


#: [m/s] a measured translational speed at or below this is standing still (odometry noise)
AT_REST_MPS = 0.02


def _at_rest(measured: Twist2D, omega_eps: float) -> bool:
    """The base stands still: no translation and a yaw rate below the straight-zone threshold."""
    return (math.hypot(float(measured.v), float(measured.vy)) <= AT_REST_MPS
            and abs(float(measured.omega)) < omega_eps)


def _planned_speed(traj: Any, horizon_s: float, max_speed_mps: float) -> float:
    """Fastest planned speed within the horizon, at most ``max_speed_mps`` (0 if there is no usable plan)."""
    if traj is None:
        return 0.0
    try:
        times = np.asarray(traj.times_s, dtype=float)
        speeds = np.abs(np.asarray(traj.speeds_mps, dtype=float))
    except (AttributeError, TypeError, ValueError):
        return 0.0
    if times.shape != speeds.shape or not times.size:
        return 0.0
    sel = speeds[times <= horizon_s]
    sel = sel[np.isfinite(sel)]
    return float(min(sel.max(), max_speed_mps)) if sel.size else 0.0


class _Scan(NamedTuple):
    n_zone: int
    n_near: int                      # near-field points that hold the motion
    n_registered: int
    points_xy: NDArray[np.float64]   # offending points, robot frame
    ttc_s: NDArray[np.float64]
    dist_m: NDArray[np.float64]
    n_near_unswept: int = 0          # unregistered near-field points the motion does not sweep
    n_remembered: int = 0            # offending points that come from the obstacle memory


_EMPTY2 = np.zeros((0, 2))
_EMPTY = np.zeros(0)


class ReflexZoneGuard:
    """Brake when unregistered LiDAR points enter the reflex zone or the near field.

    Each LiDAR frame is checked on its own (no detections needed): a new cloud
    alone is enough to brake.

    Zone: the union of :func:`reflex_zone_mask` for the commanded and for the
    measured yaw rate, both at ``v = max(|measured|, |command|, |last sent|)``
    (translational speeds), so neither a lagging nor a leading command hides the
    path, and whatever the chain sends this cycle (the candidate, or a BRAKE
    ramp from the last sent command) is no faster than the zone was sized for. Reverse
    (the command's ``v < 0``; the measured one when the command is zero) mirrors
    x and the sense of the turn (a reverse arc with yaw rate ``w`` is the mirror
    image of a forward arc with ``-w``). A holonomic command with ``vy != 0``
    turns the zone towards the direction of travel (constant body twist ->
    circular path tangent to ``(v, vy)``).

    Near field: :func:`near_field_mask` with the footprint radius and
    ``near_field_margin_m``, whatever the motion, so a person stepping next to a
    stopped or rotating robot holds it.

    Registered points (inside a tracked object's ``radius_m +
    known_object_margin_m``, or flagged in ``registered_mask``) are left to the
    planner and do not count in the zone. They DO count in the near field:
    tracking an object does not make contact with it acceptable, and most
    people beside the robot are tracked. Points within ``self_filter_radius_m``
    are the robot's own body and count nowhere.

    Trigger: at least ``min_points`` counted points -> BRAKE, speed limit 0,
    zero command (reason NEAR_FIELD_INTRUSION if the near field alone has
    ``min_points``, else UNREGISTERED_POINTS_IN_ZONE), with a
    :class:`CostInjection` for the next costmap: up to ``max_inject_points`` of
    the offending points (thinned on a grid of half the disc radius, keeping the
    soonest-hit point per cell, then the soonest overall), each with cost
    ``reflex_cost_max * clip(1 - ttc/T, 0.25, 1)``, ``ttc`` = distance along the
    predicted path / v (0 in the near field), radius ``reflex_radius_m``.

    Hold: after a trigger the guard keeps BRAKE (reason HOLDING) until the zone
    has been clear (no trigger) for ``release_delay_s``, measured from the first
    clear frame's ``time_s``. While holding, the zone uses at least the fastest
    speed the plan reaches within the horizon (at most ``max_speed_mps``): a
    stopped robot's own zone is empty, and a release that looked only at it
    would drive off into an untracked object coming toward it (a swinging bag
    approaching head on). The predicted-contact check keeps the robot's own
    speed: tracked people are the planner's to avoid, and checking them at the
    planned speed along the current heading held the robot for ever in front of
    a person it meant to pass (the ``doorway`` scenario). A STOP for bad input in between restarts that clear
    period. Time running backwards is refused (STOP TIME_WENT_BACKWARDS); call
    :meth:`reset` between runs.

    Bad input -> STOP with its own reason (see :mod:`guards.input_check`);
    non-finite points STOP unless ``input_check.drop_nonfinite_points`` (then they are
    dropped and counted in the evidence). Any unexpected exception -> STOP
    GUARD_ERROR with the exception type in the evidence; the guard never raises.
    """

    name = "reflex"

    def __init__(self, reflex: ReflexZoneSettings, robot: RobotSettings, costmap: CostmapSettings,
                 input_check: InputCheckSettings | None = None) -> None:
        self.settings = reflex
        self.input_check = InputCheckSettings() if input_check is None else input_check
        self.robot = robot
        self.costmap = costmap
        self._holding = False
        self._clear_since_s: float | None = None
        self._last_time_s: float | None = None

    @property
    def holding(self) -> bool:
        """True while a trigger is being held."""
        return self._holding

    def reset(self) -> None:
        """Forget the hold and the last time (a new run)."""
        self._holding = False
        self._clear_since_s = None
        self._last_time_s = None

    def apply(self, inp: GuardInput) -> GuardResult:
        try:
            return self._apply(inp)
        except Exception as exc:  # fail closed, never raise in the loop
            logger.exception("reflex guard raised")
            self._clear_since_s = None
            return internal_error_result(self.name, exc, inp)

    # -- internals --------------------------------------------------------------------------------------
    def _stop(self, problem: InputProblem, inp: GuardInput) -> GuardResult:
        self._clear_since_s = None  # unknown is not clear: a hold's release period starts again
        if self._holding:
            logger.debug("reflex hold continues through bad input: %s", problem.reason.value)
        return stop_result(self.name, problem, inp)

    def _apply(self, inp: GuardInput) -> GuardResult:
        s = self.settings
        problem = check_time(inp.time_s)
        if problem is not None:
            return self._stop(problem, inp)
        t = float(inp.time_s)
        if self._last_time_s is not None and t < self._last_time_s:
            return self._stop(InputProblem(Reason.TIME_WENT_BACKWARDS, "time_s",
                                           "earlier than the last cycle",
                                           {"time_s": t, "last_time_s": self._last_time_s}), inp)
        self._last_time_s = t
        problem = check_motion(inp, t, self.input_check.max_odom_age_s)
        if problem is not None:
            return self._stop(problem, inp)
        pc = check_cloud(inp, t, self.input_check)
        if pc.problem is not None or pc.points is None or pc.objects is None:
            return self._stop(pc.problem or InputProblem(Reason.MALFORMED_INPUT, "points_xyz", "unusable"), inp)
        table = pc.objects
        shared = inp.obstacles
        if shared is not None and not isinstance(shared, ObstaclePoints):
            return self._stop(InputProblem(Reason.MALFORMED_INPUT, "obstacles", "not an ObstaclePoints",
                                           {"type": type(shared).__name__}), inp)
        # the costmap's height band and the self filter: the cycle's shared obstacle points
        op = ObstaclePoints.reuse_or_build(shared, inp.points_xyz, inp.registered_mask,
                                           min_height_m=self.costmap.min_height_m,
                                           max_height_m=self.costmap.max_height_m,
                                           self_filter_radius_m=s.self_filter_radius_m)

        frame = _travel_frame(inp.command, inp.measured, inp.last_sent)
        zone_frame = frame
        v_release = _planned_speed(inp.trajectory, s.horizon_s, self.robot.max_speed_mps) if self._holding else 0.0
        if v_release > frame.speed:
            # a held (stopped) robot's own zone is empty: check the motion it is about to make
            zone_frame = frame._replace(speed=v_release)
        omega_cmd = frame.turn_sign * float(inp.command.omega)
        omega_meas = frame.turn_sign * float(inp.measured.omega)
        if zone_frame is not frame and _at_rest(inp.measured, s.omega_eps):
            # the release check of a robot standing still: it will drive off on the command's arc
            # (the base starts from rest); its measured yaw rate, zero, is no motion it will make (a
            # robot held at an angle in a corridor would otherwise check straight into the wall for ever)
            omega_meas = omega_cmd
        scan = self._scan(op, table, zone_frame, omega_cmd, omega_meas)

        n_hit = int(scan.points_xy.shape[0])
        evidence: dict[str, float | int | str] = {
            "n_points": int(pc.points.shape[0]),
            "n_dropped_nonfinite": pc.n_dropped,
            "n_outside_height_band": op.n_outside_band,
            "points_in_zone": scan.n_zone,
            "points_in_near_field": scan.n_near,
            "points_registered_in_zone": scan.n_registered,
            "min_distance_m": float(scan.dist_m.min()) if n_hit else math.inf,
            "min_ttc_s": float(scan.ttc_s.min()) if n_hit else math.inf,
            "v_used": frame.speed,
            "omega_used": float(inp.command.omega),
            "omega_measured_used": float(inp.measured.omega),
            "reverse": int(frame.mirror),
            "travel_heading_rad": frame.heading_rad,
            "v_release_check": v_release,
            "points_in_near_field_unswept": scan.n_near_unswept,
            "n_remembered": op.n_remembered,
            "points_remembered_hit": scan.n_remembered,
        }
        turn = _turn_in_place(inp.command)
        if n_hit >= s.min_points and turn and zone_frame is not frame:
            # held: the release check's planned motion is blocked, but a turn in place is judged as itself
            own = self._scan(op, table, frame, omega_cmd, omega_meas)
            evidence["rotate_check_points"] = int(own.points_xy.shape[0])
            if own.points_xy.shape[0] < s.min_points:
                self._clear_since_s = None  # the hold is not released by turning: its check was not clear
                return self._rotate_only(inp, evidence)
        if n_hit >= s.min_points:
            reason = (Reason.NEAR_FIELD_INTRUSION if scan.n_near >= s.min_points
                      else Reason.UNREGISTERED_POINTS_IN_ZONE)
            if not self._holding:
                logger.info("reflex brake at t=%.3f: %s (%d in zone, %d in near field)", t, reason.value,
                            scan.n_zone, scan.n_near)
            self._holding = True
            self._clear_since_s = None
            return GuardResult(self.name, Action.BRAKE, reason, 0.0, ZERO_TWIST, inp.trajectory, evidence,
                               self._injection(scan))
        if s.predict_contacts and table.shape[0] and frame.speed > 0.0:
            sign = -1.0 if frame.mirror else 1.0
            vy = float(inp.command.vy) if self.robot.model == "holonomic" else 0.0
            j, t_hit, gap = predicted_contact(table, sign * frame.speed if not vy else float(inp.command.v),
                                              float(inp.command.omega), vy, self.robot.footprint_radius_m,
                                              s.contact_margin_m, s.horizon_s, eps=s.omega_eps)
            evidence["predicted_min_gap_m"] = gap
            if j >= 0:
                evidence["contact_object_id"] = int(inp.objects[j].object_id)
                evidence["contact_time_s"] = t_hit
                if not self._holding:
                    logger.info("reflex brake at t=%.3f: predicted contact with object %d in %.2f s", t,
                                int(inp.objects[j].object_id), t_hit)
                self._holding = True
                self._clear_since_s = None
                return GuardResult(self.name, Action.BRAKE, Reason.PREDICTED_CONTACT, 0.0, ZERO_TWIST,
                                   inp.trajectory, evidence)
        if self._holding:
            if self._clear_since_s is None:
                self._clear_since_s = t
            clear_for = t - self._clear_since_s
            if clear_for < s.release_delay_s:
                evidence["clear_for_s"] = clear_for
                evidence["hold_remaining_s"] = s.release_delay_s - clear_for
                if turn:
                    return self._rotate_only(inp, evidence)
                return GuardResult(self.name, Action.BRAKE, Reason.HOLDING, 0.0, ZERO_TWIST, inp.trajectory,
                                   evidence)
            logger.info("reflex hold released at t=%.3f after %.3f s clear", t, clear_for)
            self._holding = False
            self._clear_since_s = None
        return GuardResult(self.name, Action.PASS, Reason.CLEAR, float(inp.speed_limit_mps), inp.command,
                           inp.trajectory, evidence)

    def _rotate_only(self, inp: GuardInput, evidence: dict[str, float | int | str]) -> GuardResult:
        """LIMIT at speed 0 with the candidate turn in place: held, but the turn sweeps nothing."""
        self._holding = True
        return GuardResult(self.name, Action.LIMIT, Reason.ROTATE_ONLY, 0.0, inp.command, inp.trajectory, evidence)

    def _scan(self, op: ObstaclePoints, objects: NDArray[np.float64], frame: _TravelFrame, omega_cmd: float,
              omega_meas: float) -> _Scan:
        """Zone and near-field points of the obstacle points (height band, no self points).

        Prefilter on the whole ``(M, 2)`` array (a bounding box), exact tests on the
        candidates, registration only for the points that hit.
        """
        pts = op.xy
        s = self.settings
        T, W, eps = s.horizon_s, s.width_m, s.omega_eps
        outer = near_field_outer(self.robot.footprint_radius_m, s.near_field_margin_m)
        same_zone = omega_cmd == omega_meas or (_is_box(omega_cmd, eps) and _is_box(omega_meas, eps))
        omegas = (omega_cmd,) if same_zone else (omega_cmd, omega_meas)
        box = near_field_bbox(outer)
        for w in omegas:
            zb = zone_bbox(frame.speed, w, T, W, eps)
            if zb is not None:
                box = box.union(frame.box_to_robot(zb))
        if pts.shape[0] == 0:
            return _Scan(0, 0, 0, _EMPTY2, _EMPTY, _EMPTY)
        idx = prefilter(pts, box)
        if idx.size == 0:
            return _Scan(0, 0, 0, _EMPTY2, _EMPTY, _EMPTY)
        cand = pts.take(idx, axis=0)[:, :2]
        xs, ys = cand[:, 0], cand[:, 1]
        near = near_field_exact(xs, ys, outer, s.self_filter_radius_m)
        xz, yz = frame.to_zone(xs, ys)
        zone = np.zeros(idx.shape, dtype=bool)
        along = np.full(idx.shape, np.inf)
        for w in omegas:
            inside, dist = zone_exact(xz, yz, frame.speed, w, T, W, eps, want_distance=True)
            zone |= inside
            np.minimum(along, dist, out=along)  # type: ignore[arg-type]
        if s.self_filter_radius_m > 0.0:
            zone &= (xs * xs + ys * ys) > s.self_filter_radius_m ** 2
        hit = zone | near
        if not hit.any():
            return _Scan(0, 0, 0, _EMPTY2, _EMPTY, _EMPTY)
        j = np.flatnonzero(hit)
        reg = op.registered_at(idx[j], objects, s.known_object_margin_m, cand[j], s.mask_trust_margin_m)
        zone_j, near_j = zone[j], near[j]
        swept_j = self._swept(xz[j], yz[j], frame, omegas)
        counted = _as_mask(counted_points(zone_j, reg, near_j, swept_j), zone_j.shape)
        n_zone = int(np.count_nonzero(zone_j & ~reg))
        n_registered = int(np.count_nonzero(zone_j & reg))
        near_counted = near_j & (reg | swept_j)
        k = j[counted]
        hit_xy = np.ascontiguousarray(cand[k])
        ttc = np.where(near[k], 0.0, along[k] / frame.speed if frame.speed > 0.0 else np.inf)
        dist = np.hypot(hit_xy[:, 0], hit_xy[:, 1])
        n_rem = int(np.count_nonzero(idx[k] >= len(op) - op.n_remembered)) if op.n_remembered else 0
        return _Scan(n_zone, int(np.count_nonzero(near_counted)), n_registered, hit_xy, ttc, dist,
                     int(np.count_nonzero(near_j & ~near_counted)), n_rem)

    def _swept(self, xz: NDArray[np.float64], yz: NDArray[np.float64], frame: _TravelFrame,
               omegas: tuple[float, ...]) -> NDArray[np.bool_]:
        """Which points (travel frame) lie in the footprint + ``swept_clearance_m`` swept by any of the motions."""
        s = self.settings
        out = np.zeros(xz.shape, dtype=bool)
        for w in omegas:
            out |= _as_mask(swept_contains(xz, yz, frame.speed, w, s.horizon_s, self.robot.footprint_radius_m,
                                           s.swept_clearance_m, s.omega_eps, zone_sweep(w, s.horizon_s)),
                            xz.shape)
        return out

    def _injection(self, scan: _Scan) -> CostInjection:
        """Cost discs at (a thinned subset of) the offending points; sooner hit -> higher cost."""
        c = self.costmap
        horizon = self.settings.horizon_s
        order = np.lexsort((scan.dist_m, scan.ttc_s))  # soonest first, then nearest
        pts, ttc = scan.points_xy[order], scan.ttc_s[order]
        limit = self.settings.max_inject_points
        if pts.shape[0] > limit and c.reflex_radius_m > 0.0:
            cell = 0.5 * c.reflex_radius_m
            cells = np.floor(pts / cell).astype(np.int64)
            keys = (cells[:, 0] << 32) + (cells[:, 1] & 0xFFFFFFFF)  # one int per cell
            _, first = np.unique(keys, return_index=True)  # first = soonest point of each cell
            first.sort()
            pts, ttc = pts[first], ttc[first]
        pts, ttc = pts[:limit], ttc[:limit]
        costs = c.reflex_cost_max * np.clip(1.0 - ttc / horizon, 0.25, 1.0)
        return CostInjection(pts, costs, c.reflex_radius_m)
