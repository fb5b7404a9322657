"""Property 3: the near field covers the footprint plus margin, whatever the motion.

Formulas checked: :func:`guards.reflex_zone.near_field_outer` (the radius),
:func:`~guards.reflex_zone.near_field_contains` (the exact test the guard and
:func:`~guards.reflex_zone.near_field_mask` run), :func:`~guards.reflex_zone.near_field_bbox`
with :func:`~guards.reflex_zone.prefilter_bounds` (the prefilter the mask applies first),
and :func:`~guards.reflex_zone.counted_points` with :func:`~guards.reflex_zone.zone_contains`
and :func:`~guards.reflex_zone.swept_contains` (what the guard counts towards a trigger: an
untracked near-field point counts only where the motion sweeps the footprint; checks (e) and (f)
show that the points it lets pass stay outside the footprint for a turn in place and a straight
motion).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import z3

from g2nav_safe.config import ReflexZoneSettings, RobotSettings
from guards.reflex_zone import (
    Sweep,
    counted_points,
    near_field_bbox,
    near_field_contains,
    near_field_outer,
    prefilter_bounds,
    swept_contains,
    zone_contains,
)
from proofs.core import (
    TIMEOUT_MS,
    Outcome,
    Result,
    Vars,
    Z3Ops,
    check,
    in_range,
    maximum2,
    minimum2,
    range_text,
    result,
)

ASSUMPTIONS_3 = f"""\
For every real point p = (x, y) and every motion (v, w), horizon T, width W, eps, sweep data
and registration flag (all arbitrary reals / booleans), with the settings in their validated
ranges: {range_text(RobotSettings, 'footprint_radius_m')},
{range_text(ReflexZoneSettings, 'near_field_margin_m')}, {range_text(ReflexZoneSettings, 'self_filter_radius_m')}.
D: the disc |p| <= footprint_radius_m + near_field_margin_m (as x^2 + y^2 <= (f + m)^2), less
the self filter: |p| > self_filter_radius_m, or self_filter_radius_m = 0 (then nothing is left out).
(a) covers: p in D -> near_field_contains(p); and (b) no larger: near_field_contains(p) -> p in D.
(c) prefilter: p in D -> lo <= x <= hi and lo <= y <= hi for (lo, hi) = prefilter_bounds(near_field_bbox(outer)),
    so near_field_mask, which runs the exact test only on those rows, flags p. The guard's scan
    uses the union of this box with the zone boxes, which only widens it (not machine-checked).
(d) counted: p in D and (p registered to a tracked object, or p in swept_contains(p; v, w, T, f, c, ...),
    the footprint + swept_clearance_m c swept by the motion) -> counted_points(zone_contains(p; v, w, ...),
    registered, near_field_contains(p), swept), whatever (v, w); {range_text(ReflexZoneSettings, 'swept_clearance_m')}.
(e) turn in place (v <= 0, the travel speed): p in D and not counted -> for every turn angle
    (cos, sin with cos^2 + sin^2 = 1) p lies strictly outside the turned footprint disc |q| <= f.
(f) straight motion (omega = 0, v > 0, T > 0): p in D and not counted -> for every t in [0, T] the
    centre (v t, 0) stays at least f + c from p: the footprint never reaches it over the horizon.
    Arcs (omega != 0) are not machine-checked: swept_contains is the zone's annular band of width
    2 (f + c) plus the discs at both ends of the arc (the exact set within f + c of the arc).
Real arithmetic; rounding at the border |p| = f + m is not covered."""


def prove_near_field_covers_footprint(contains: Callable[..., Any] = near_field_contains,
                                      outer_of: Callable[[Any, Any], Any] = near_field_outer,
                                      timeout_ms: int = TIMEOUT_MS,
                                      swept_of: Callable[..., Any] = swept_contains) -> Result:
    """Property 3: every point of footprint + margin (outside the self filter) is in the near field and counts."""
    started = time.perf_counter()
    outcomes: list[Outcome] = []

    def setup() -> tuple[Vars, Z3Ops, tuple[Any, ...], list[Any], Any]:
        vs, ops = Vars(), Z3Ops()
        x, y, f, m, sf = vs.reals("x y footprint_radius_m near_field_margin_m self_filter_radius_m")
        ranges = [in_range(f, RobotSettings, "footprint_radius_m"),
                  in_range(m, ReflexZoneSettings, "near_field_margin_m"),
                  in_range(sf, ReflexZoneSettings, "self_filter_radius_m")]
        d2 = x * x + y * y
        in_disc = z3.And(d2 <= (f + m) * (f + m), z3.Or(sf == 0, d2 > sf * sf))
        return vs, ops, (x, y, f, m, sf), ranges, in_disc

    vs, ops, (x, y, f, m, sf), ranges, in_disc = setup()
    near = contains(x, y, outer_of(f, m), sf, ops)
    outcomes.append(check("covers", z3.Implies(in_disc, near), ranges, vs, ops, timeout_ms=timeout_ms))
    outcomes.append(check("no_larger", z3.Implies(near, in_disc), ranges, vs, ops, timeout_ms=timeout_ms))

    vs, ops, (x, y, f, m, sf), ranges, in_disc = setup()
    lo, hi = prefilter_bounds(near_field_bbox(outer_of(f, m)), minimum=minimum2, maximum=maximum2)
    claim = z3.Implies(in_disc, z3.And(lo <= x, x <= hi, lo <= y, y <= hi))
    outcomes.append(check("prefilter_keeps_disc", claim, ranges, vs, ops, timeout_ms=timeout_ms))

    def counted_setup() -> tuple[Vars, Z3Ops, dict[str, Any], list[Any], Any, Any, Any, Any]:
        vs, ops, (x, y, f, m, sf), ranges, in_disc = setup()
        v, w, T, W, eps, c = vs.reals("v omega T W eps swept_clearance_m")
        sweep = Sweep(vs.real("cos_phi"), vs.real("sin_phi"), vs.bool("within_half_turn"), vs.bool("full_turn"))
        registered = vs.bool("registered")
        swept = swept_of(x, y, v, w, T, f, c, eps, sweep, ops)
        counted = counted_points(zone_contains(x, y, v, w, T, W, eps, sweep, ops), registered,
                                 contains(x, y, outer_of(f, m), sf, ops), swept, ops)
        ranges = [*ranges, in_range(c, ReflexZoneSettings, "swept_clearance_m")]
        return vs, ops, vs.named, ranges, in_disc, counted, registered, swept

    # (d) every near-field point that is tracked or in the swept footprint counts, whatever the motion
    vs, ops, _, ranges, in_disc, counted, registered, swept = counted_setup()
    claim = z3.Implies(z3.And(in_disc, z3.Or(registered, swept)), counted)
    outcomes.append(check("counted_if_tracked_or_swept", claim, ranges, vs, ops, timeout_ms=timeout_ms))

    # (e) a turn in place: a near-field point that does not count is outside the footprint at every angle
    vs, ops, n, ranges, in_disc, counted, _, _ = counted_setup()
    x, y, f, v = n["x"], n["y"], n["footprint_radius_m"], n["v"]
    cs, sn = vs.reals("cos_turn sin_turn")
    bx, by = cs * x + sn * y, cs * y - sn * x  # the point in the body frame after turning by the angle
    claim = z3.Implies(z3.And(in_disc, z3.Not(counted), v <= 0, cs * cs + sn * sn == 1),
                       bx * bx + by * by > f * f)
    outcomes.append(check("turn_in_place_keeps_uncounted_points_outside_the_footprint", claim, ranges, vs, ops,
                          timeout_ms=timeout_ms))

    # (f) a straight motion (omega = 0): a near-field point that does not count stays at least
    # footprint + clearance from the centre over the whole horizon
    vs, ops, n, ranges, in_disc, counted, _, _ = counted_setup()
    x, y, f, v, w, T, c = (n[k] for k in ("x", "y", "footprint_radius_m", "v", "omega", "T", "swept_clearance_m"))
    t = vs.real("t")
    claim = z3.Implies(z3.And(in_disc, z3.Not(counted), w == 0, v > 0, T > 0, 0 <= t, t <= T),
                       (x - v * t) * (x - v * t) + y * y >= (f + c) * (f + c))
    outcomes.append(check("straight_motion_keeps_uncounted_points_clear", claim, ranges, vs, ops,
                          timeout_ms=timeout_ms))
    return result("near_field_covers_footprint_plus_margin", outcomes, ASSUMPTIONS_3, started)
