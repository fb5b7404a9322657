"""Properties of the reflex zone, the near field and the guard, on random samples.

Where a property needs it, sampled points keep a margin of at least 1e-9 (or
more, stated) from the zone's boundary, so that rounding cannot decide.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from g2nav_safe.types import Twist2D
from guards.base import Action, Reason
from guards.reflex_zone import ReflexZoneGuard, near_field_mask, reflex_zone_mask
from tests.guards.inputs import COSTMAP, NEAR_FIELD_M, ROBOT, RZ, make_input, tracked

speeds = st.floats(0.01, 5.0)
horizons = st.floats(0.1, 10.0)
widths = st.floats(0.05, 5.0)
epsilons = st.floats(0.01, 1.0)
yaw_rates = st.floats(-10.0, 10.0)
coords = st.floats(-30.0, 30.0)
unit = st.floats(1e-6, 1.0 - 1e-6)


def reference_zone(x: float, y: float, v: float, w: float, T: float, W: float,
                   eps: float) -> tuple[bool, float]:
    """The zone literally as written (sqrt, atan2 mod 2*pi), and the point's distance to its boundary.

    The distance is a lower bound good enough to keep samples off the boundary:
    the smallest of the radial, lateral and angular (arc length) margins.
    """
    if v <= 0:
        return False, math.inf
    if w == 0.0 or abs(w) < eps:
        margin = min(abs(x), abs(v * T - x), abs(W / 2 - abs(y)))
        return (0 < x < v * T and abs(y) < W / 2), margin
    R = v / w
    r = abs(R)
    d = math.hypot(x, y - R)
    th = math.atan2(x, r - y * math.copysign(1.0, w)) % (2 * math.pi)
    phi = abs(w) * T
    band = abs(d - r) < W / 2
    margin = abs(abs(d - r) - W / 2)
    if phi >= 2 * math.pi:
        return band, margin
    margin = min(margin, d * min(abs(th), abs(phi - th), abs(2 * math.pi - th)))
    return (band and 0 < th < phi), margin


def path_point(v: float, w: float, t: float) -> tuple[float, float]:
    """Centre of a robot at constant ``(v, w)`` after ``t``: ``((v/w) sin(wt), (v/w)(1 - cos(wt)))``.

    Series for small ``w*t`` (``v/w`` would overflow for tiny ``w``).
    """
    a = w * t
    if abs(a) < 1e-4:
        return v * t * (1 - a * a / 6), v * t * (a / 2) * (1 - a * a / 12)
    return (v / w) * math.sin(a), (v / w) * (1.0 - math.cos(a))


def mask1(x: float, y: float, v: float, w: float, T: float, W: float, eps: float) -> bool:
    return bool(reflex_zone_mask(np.array([[x, y]]), v, w, T, W, eps)[0])


def inside_point(v: float, w: float, T: float, W: float, eps: float, a: float,
                 b: float) -> tuple[float, float]:
    """A point strictly inside the zone, at fractions ``a`` along and ``b`` across it."""
    if w == 0.0 or abs(w) < eps:
        return a * v * T, (b - 0.5) * W
    r = abs(v / w)
    phi = min(abs(w) * T, 2 * math.pi)
    th = a * phi
    lo = max(r - W / 2, 0.0)
    rho = lo + b * (r + W / 2 - lo)
    x, yc = rho * math.sin(th), r - rho * math.cos(th)
    return x, yc if w > 0 else -yc


# --- the zone -----------------------------------------------------------------------------------------

@settings(max_examples=300, deadline=None)
@given(coords, coords, speeds, yaw_rates, horizons, widths, epsilons)
@example(1.0, 0.2, 1.0, 0.3, 1.5, 0.8, 0.05)
@example(-0.3, 0.1, 1.0, 3.0, 1.5, 0.8, 0.05)
def test_zone_is_mirror_symmetric(x, y, v, w, T, W, eps):
    assert mask1(x, y, v, w, T, W, eps) == mask1(x, -y, v, -w, T, W, eps)


@settings(max_examples=200, deadline=None)
@given(speeds, yaw_rates, horizons, widths, epsilons, st.integers(0, 2**32 - 1))
@example(1.0, 0.6, 1.5, 0.8, 0.05, 0)
@example(0.5, 5.0, 1.5, 0.8, 0.05, 1)       # sweep beyond a full turn
@example(1.0, -2.5, 1.5, 0.8, 0.05, 2)      # sweep beyond half a turn, turning right
def test_zone_matches_the_papers_formula_off_the_boundary(v, w, T, W, eps, seed):
    rng = np.random.default_rng(seed)
    reach = v * T + W
    pts = rng.uniform(-reach, reach, (400, 2))
    got = reflex_zone_mask(pts, v, w, T, W, eps)
    for (x, y), g in zip(pts, got, strict=True):
        want, margin = reference_zone(float(x), float(y), v, w, T, W, eps)
        if margin > 1e-9:
            assert g == want, (x, y)


@settings(max_examples=300, deadline=None)
@given(speeds, yaw_rates, horizons, widths, epsilons, unit, unit, st.floats(1.0, 3.0), st.floats(1.0, 3.0))
@example(1.0, 3.0, 1.0, 0.8, 0.05, 0.99, 0.5, 1.2, 1.0)   # grows across half a turn
@example(1.0, 3.0, 2.0, 0.8, 0.05, 0.99, 0.5, 1.1, 1.0)   # grows across a full turn
def test_point_inside_stays_inside_when_horizon_or_width_grows(v, w, T, W, eps, a, b, kT, kW):
    x, y = inside_point(v, w, T, W, eps, a, b)
    _, margin = reference_zone(x, y, v, w, T, W, eps)
    assume(margin > 1e-9)
    assert mask1(x, y, v, w, T, W, eps)
    assert mask1(x, y, v, w, T * kT, W, eps)
    assert mask1(x, y, v, w, T, W * kW, eps)
    assert mask1(x, y, v, w, T * kT, W * kW, eps)


@settings(max_examples=300, deadline=None)
@given(speeds, yaw_rates, horizons, widths, epsilons, unit)
@example(1.0, 4.0, 1.5, 0.8, 0.05, 0.9)       # |omega|*T = 6 rad: past half a turn
@example(1.0, -9.0, 1.0, 0.8, 0.05, 0.5)      # several turns, turning right
def test_zone_contains_the_predicted_centre_path_when_turning(v, w, T, W, eps, f):
    assume(abs(w) >= eps)
    t = f * T
    assume(v * t > 1e-9 and v * (T - t) > 1e-9)
    x, y = path_point(v, w, t)
    assert mask1(x, y, v, w, T, W, eps)


@settings(max_examples=300, deadline=None)
@given(speeds, horizons, widths, epsilons, st.floats(-1.0, 1.0), unit)
@example(1.0, 1.5, 0.8, 0.05, 0.0, 0.5)
def test_rectangle_contains_the_predicted_path_when_the_drift_fits(v, T, W, eps, k, f):
    # |omega| < eps; the rectangle holds the path iff the lateral drift stays inside it
    w = k * eps * (1 - 1e-9)
    assume(v * abs(w) * T * T / 2 < W / 2 * (1 - 1e-6) and abs(w) * T <= math.pi)
    t = f * T
    assume(v * t > 1e-9 and v * (T - t) > 1e-9)
    x, y = path_point(v, w, t)
    assert mask1(x, y, v, w, T, W, eps)


@settings(max_examples=300, deadline=None)
@given(st.floats(0.1, 2.0), st.floats(0.2, 3.0), st.floats(0.2, 2.0), st.floats(1e-7, 1e-5), st.booleans(),
       st.floats(-1.0, 4.0), st.floats(-1.0, 1.0))
def test_arc_tends_to_the_rectangle_as_the_yaw_rate_vanishes(v, T, W, w, left, fx, fy):
    w = w if left else -w
    x, y = fx * v * T, fy * W
    _, margin = reference_zone(x, y, v, 0.0, T, W, 1.0)
    assume(margin > 1e-3)
    arc = mask1(x, y, v, w, T, W, abs(w) / 2)      # eps below |omega|: the arc formula
    box = mask1(x, y, v, w, T, W, 1.0)             # eps above it: the rectangle
    assert arc == box


@settings(max_examples=300, deadline=None)
@given(st.floats(-30.0, 0.0), coords, speeds, yaw_rates, horizons, widths, epsilons)
@example(0.0, 0.0, 1.0, 2.0, 1.5, 0.8, 0.05)
@example(-0.0, 0.1, 1.0, 1.0, math.pi, 0.8, 0.05)   # |omega|*T = pi exactly
@example(0.0, 0.9, 0.3, 1.0, math.pi, 5.0, 0.05)    # x = 0 on the far side of the turn centre
def test_no_point_with_x_at_or_behind_zero_is_inside_up_to_half_a_turn(x, y, v, w, T, W, eps):
    # The paper's "nothing behind the robot" holds for the rectangle always and for the arc
    # exactly while |omega|*T <= pi: inside the zone x = d*sin(theta) with 0 < theta < |omega|*T.
    assume(abs(w) < eps or abs(w) * T <= math.pi)
    assert not mask1(x, y, v, w, T, W, eps)


@settings(max_examples=200, deadline=None)
@given(speeds, yaw_rates, horizons, widths, epsilons, unit)
def test_beyond_half_a_turn_the_zone_reaches_behind_the_robot(v, w, T, W, eps, f):
    # ... and the bound is tight: past pi the centre line itself has x < 0
    phi = abs(w) * T
    assume(abs(w) >= eps and math.pi * (1 + 1e-6) < phi)
    r = v / abs(w)
    end = min(phi, 2 * math.pi)
    th = math.pi + f * (end - math.pi)
    assume(r * min(th - math.pi, end - th) > 1e-9 and r * abs(math.sin(th)) > 1e-12)
    x, yc = r * math.sin(th), r * (1 - math.cos(th))
    y = yc if w > 0 else -yc
    assert x < 0 and mask1(x, y, v, w, T, W, eps)


# --- the near field -----------------------------------------------------------------------------------

@settings(max_examples=300, deadline=None)
@given(st.floats(0.05, 3.0), st.floats(0.0, 2.0), st.floats(-math.pi, math.pi), st.floats(0.0, 1.0))
def test_near_field_is_exactly_the_disc_of_footprint_plus_margin(fp, margin, ang, f):
    outer = fp + margin
    rho_in, rho_out = f * outer * (1 - 1e-9), outer * (1 + 1e-9) + f
    pts = np.array([[rho_in * math.cos(ang), rho_in * math.sin(ang)],
                    [rho_out * math.cos(ang), rho_out * math.sin(ang)]])
    assert near_field_mask(pts, fp, margin).tolist() == [True, False]


# --- the guard ----------------------------------------------------------------------------------------

twists = st.builds(Twist2D, st.floats(-2.0, 2.0), st.floats(-3.0, 3.0), st.just(0.0))


@settings(max_examples=150, deadline=None)
@given(twists, twists, st.floats(-math.pi, math.pi), st.floats(0.0, 0.999), st.booleans())
@example(Twist2D(0.0, 0.0), Twist2D(0.0, 0.0), 0.0, 0.5, False)
@example(Twist2D(0.0, 2.0), Twist2D(0.0, 2.0), 1.57, 0.95, True)
def test_near_field_holds_the_robot_whatever_its_motion(command, measured, ang, f, is_tracked):
    g = ReflexZoneGuard(RZ, ROBOT, COSTMAP)
    # a tracked point anywhere in the near field; an untracked one within footprint + swept
    # clearance (beyond it, only where the motion sweeps: tests/guards/test_near_field_motion.py)
    rho = f * (NEAR_FIELD_M if is_tracked else ROBOT.footprint_radius_m + RZ.swept_clearance_m)
    c = np.array([rho * math.cos(ang), rho * math.sin(ang)])
    n = RZ.min_points
    pts = np.column_stack([np.full(n, c[0]), np.full(n, c[1]), np.full(n, 0.8)])  # body height
    mask = np.full(RZ.min_points, is_tracked)
    objects = (tracked(1, float(c[0]), float(c[1]), 0.1),) if is_tracked else ()
    res = g.apply(make_input(pts, command=command, measured=measured, registered_mask=mask, objects=objects))
    assert res.action == Action.BRAKE and res.reason == Reason.NEAR_FIELD_INTRUSION


@settings(max_examples=150, deadline=None)
@given(st.floats(0.2, 2.0), st.floats(-3.0, 3.0), st.booleans(), unit)
@example(1.0, 0.0, False, 0.5)
@example(0.8, 2.5, True, 0.9)
def test_guard_brakes_for_a_point_on_the_path_forward_or_reverse(speed, w, reverse, f):
    # the predicted centre path under the commanded (v, omega), including reverse arcs
    v = -speed if reverse else speed
    T = RZ.horizon_s
    t = f * T
    x, y = path_point(v, w, t)
    assume(math.hypot(x, y) > NEAR_FIELD_M + 0.01)  # beyond the near field: only the zone can see it
    g = ReflexZoneGuard(dataclasses.replace(RZ, min_points=1), ROBOT, COSTMAP)
    res = g.apply(make_input(np.array([[x, y, 0.5]]), command=Twist2D(v, w)))
    assert res.action == Action.BRAKE and res.reason == Reason.UNREGISTERED_POINTS_IN_ZONE
