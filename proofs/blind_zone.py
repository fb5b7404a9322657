"""Property 7: the LiDAR's blind zone, and why an obstacle once seen stays in memory until a ray clears it.

Formulas checked (the code's, :mod:`g2nav_safe.memory.blind_zone`): :func:`blind_radius`,
:func:`blind_radius_above`, :func:`observable`, :func:`top_edge_tan` and :func:`ray_clears`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import z3

from g2nav_safe.config import SensorSettings
from g2nav_safe.memory.blind_zone import (
    blind_radius,
    blind_radius_above,
    observable,
    ray_clears,
    top_edge_tan,
)
from proofs.core import TIMEOUT_MS, Outcome, Result, Vars, Z3Ops, check, in_range, range_text, result

ASSUMPTIONS_7 = f"""\
Sensor at height H above flat ground z = 0, {range_text(SensorSettings, 'mount_height_m')}; its beams have every
elevation e with tan(e) = t in [tl, th], tl < th (tl, th: the tangents of sensor.lowest_elevation_deg and
sensor.highest_elevation_deg, which the settings keep ordered); the beam of tangent t is at height
H + r*t at horizontal distance r >= 0 from the sensor. Obstacles are vertical: a column at distance r
occupied over heights [a, b]. Real arithmetic; occlusion by other things, the range limit (applied
separately in BlindZone.observable) and beam spacing are not modelled (the pattern is taken as dense).
(a) boundary: for tl < 0 and 0 <= h < H: H + r*tl <= h  <->  r >= blind_radius(h).
(b) blind_inside: for tl < 0, h >= 0, 0 <= r < blind_radius(h): every beam t in [tl, th] is above h at r,
    so an obstacle standing on the ground lower than or as tall as h is neither seen nor crossed there.
(c) seen_beyond: for tl < 0, h >= 0, r > 0 with r >= blind_radius(h) and H + r*th >= 0 (the highest beam
    has not reached the ground before r; always true for th >= 0): the beam t* = top_edge_tan(r, 0, h) is
    in [tl, th] and meets the column [0, h] (0 <= H + r*t* <= h), and observable(r, 0, h).
(d) observable_exact: for r > 0 and any band z_lo <= z_hi: observable(r, z_lo, z_hi) -> the beam
    top_edge_tan(r, z_lo, z_hi) is in [tl, th] and crosses the band at r; and any beam t in [tl, th] that
    crosses the band at r -> observable(r, z_lo, z_hi).
(e) overhang_inside: for th > 0, z_lo > H, 0 <= r < blind_radius_above(z_lo): every beam is below z_lo at r.
(f) clearing_needs_a_ray_through: a column at r occupied over [a, b], and a beam t that returns at
    horizontal distance g, where a beam whose height at r lies in [a, b] returns no later than r (its
    first hit); then ray_clears(r, g, t, z_lo, z_hi) is false for every clearing band [z_lo, z_hi]
    within [a, b]: no ray clears the part of a column the obstacle occupies.
Together: an obstacle taller than h that was observed once (from r >= blind_radius(h), (c)) cannot be
cleared while it stands there (f), and inside the blind radius no beam even reaches its height (b):
an obstacle memory that clears only by ray_clears keeps it until a ray really passes where it stood.
(That g2nav_safe.memory clears only that way is its own tests' business, not this proof's.)"""


def prove_blind_zone_geometry(radius: Callable[..., Any] = blind_radius,
                              seen: Callable[..., Any] = observable,
                              aim: Callable[..., Any] = top_edge_tan,
                              clears: Callable[..., Any] = ray_clears,
                              radius_above: Callable[..., Any] = blind_radius_above,
                              timeout_ms: int = TIMEOUT_MS) -> Result:
    """Property 7: the blind radius is the exact boundary, beams beyond it see, and clearing needs a ray through."""
    started = time.perf_counter()
    outcomes: list[Outcome] = []

    def setup() -> tuple[Vars, Z3Ops, Any, Any, Any, Any, list[Any]]:
        vs, ops = Vars(), Z3Ops()
        H, tl, th, r = vs.reals("H tl th r")
        return vs, ops, H, tl, th, r, [in_range(H, SensorSettings, "mount_height_m"), tl < th, r >= 0]

    vs, ops, H, tl, th, r, base = setup()
    h = vs.real("h")
    rb = radius(h, H, tl, ops)
    assume = [*base, tl < 0, h >= 0, h < H]
    outcomes.append(check("boundary", (H + r * tl <= h) == (r >= rb), assume, vs, ops, timeout_ms=timeout_ms))

    vs, ops, H, tl, th, r, base = setup()
    h, t = vs.reals("h t")
    assume = [*base, tl < 0, h >= 0, r < radius(h, H, tl, ops), tl <= t, t <= th]
    outcomes.append(check("blind_inside", H + r * t > h, assume, vs, ops, timeout_ms=timeout_ms))

    vs, ops, H, tl, th, r, base = setup()
    h = vs.real("h")
    t_star = aim(r, 0.0, h, H, tl, th, ops)
    z_star = H + r * t_star
    assume = [*base, tl < 0, h >= 0, r > 0, r >= radius(h, H, tl, ops), H + r * th >= 0]
    claim = z3.And(tl <= t_star, t_star <= th, z_star >= 0, z_star <= h, seen(r, 0.0, h, H, tl, th, ops))
    outcomes.append(check("seen_beyond", claim, assume, vs, ops, timeout_ms=timeout_ms))

    vs, ops, H, tl, th, r, base = setup()
    z_lo, z_hi, t = vs.reals("z_lo z_hi t")
    t_star = aim(r, z_lo, z_hi, H, tl, th, ops)
    z_star = H + r * t_star
    assume = [*base, r > 0, z_lo <= z_hi]
    witness = z3.Implies(seen(r, z_lo, z_hi, H, tl, th, ops),
                         z3.And(tl <= t_star, t_star <= th, z_lo <= z_star, z_star <= z_hi))
    outcomes.append(check("observable_exact[witness]", witness, assume, vs, ops, timeout_ms=timeout_ms))
    crossing = z3.And(tl <= t, t <= th, z_lo <= H + r * t, H + r * t <= z_hi)
    outcomes.append(check("observable_exact[complete]", z3.Implies(crossing, seen(r, z_lo, z_hi, H, tl, th, ops)),
                          assume, vs, ops, timeout_ms=timeout_ms))

    vs, ops, H, tl, th, r, base = setup()
    z_lo, t = vs.reals("z_lo t")
    assume = [*base, th > 0, z_lo > H, r < radius_above(z_lo, H, th, ops), tl <= t, t <= th]
    outcomes.append(check("overhang_inside", H + r * t < z_lo, assume, vs, ops, timeout_ms=timeout_ms))

    vs, ops, H, tl, th, r, base = setup()
    a, b, t, g, z_lo, z_hi = vs.reals("a b t g z_lo z_hi")
    z = H + r * t
    first_hit = z3.Implies(z3.And(a <= z, z <= b), g <= r)   # a beam inside the obstacle at r has returned by r
    assume = [*base, a <= b, a <= z_lo, z_lo <= z_hi, z_hi <= b, first_hit]
    outcomes.append(check("clearing_needs_a_ray_through", z3.Not(clears(r, g, t, z_lo, z_hi, H, ops)), assume, vs,
                          ops, timeout_ms=timeout_ms))
    return result("blind_zone_geometry", outcomes, ASSUMPTIONS_7, started)
