"""Property 3: the near field covers the footprint plus margin, whatever the motion.

Formulas checked: :func:`guards.reflex_zone.near_field_outer` (the radius),
:func:`~guards.reflex_zone.near_field_contains` (the exact test the guard and
:func:`~guards.reflex_zone.near_field_mask` run), :func:`~guards.reflex_zone.near_field_bbox`
with :func:`~guards.reflex_zone.prefilter_bounds` (the prefilter the mask applies first),
and :func:`~guards.reflex_zone.counted_points` with :func:`~guards.reflex_zone.zone_contains`
(what the guard counts towards a trigger).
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
(d) counted: p in D -> counted_points(zone_contains(p; v, w, ...), registered, near_field_contains(p)),
    whatever (v, w) and whether p is registered to a tracked object.
Real arithmetic; rounding at the border |p| = f + m is not covered."""


def prove_near_field_covers_footprint(contains: Callable[..., Any] = near_field_contains,
                                      outer_of: Callable[[Any, Any], Any] = near_field_outer,
                                      timeout_ms: int = TIMEOUT_MS) -> Result:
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

    vs, ops, (x, y, f, m, sf), ranges, in_disc = setup()
    v, w, T, W, eps = vs.reals("v omega T W eps")
    sweep = Sweep(vs.real("cos_phi"), vs.real("sin_phi"), vs.bool("within_half_turn"), vs.bool("full_turn"))
    registered = vs.bool("registered")
    counted = counted_points(zone_contains(x, y, v, w, T, W, eps, sweep, ops), registered,
                             contains(x, y, outer_of(f, m), sf, ops), ops)
    outcomes.append(check("counted_whatever_the_motion", z3.Implies(in_disc, counted), ranges, vs, ops, timeout_ms=timeout_ms))
    return result("near_field_covers_footprint_plus_margin", outcomes, ASSUMPTIONS_3, started)
