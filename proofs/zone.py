"""Properties 1, 2 and 6: the reflex zone holds the predicted path; it is mirror-symmetric and
monotone; it is exactly the documented set.

The formula checked is :func:`guards.reflex_zone.zone_contains`, the function the guard's
:func:`~guards.reflex_zone.zone_exact` runs (through :func:`~guards.reflex_zone.reflex_zone_mask`
and the guard's scan), evaluated here on z3 reals with :class:`proofs.core.Z3Ops`.

Angles without trigonometry: an angle ``a`` in ``(0, 2*pi)`` is represented by the cosine
and sine ``(cb, sb)`` of its half ``b = a/2``, a point of the unit circle with ``sb > 0``
(``b`` in ``(0, pi)``); then ``cos a = cb^2 - sb^2`` and ``sin a = 2*sb*cb``. On ``[0, pi]``
the cosine is strictly decreasing, so for two such angles ``a < a'`` exactly when
``cb > cb'``, and ``a <= pi`` exactly when ``cb >= 0``. These are the only facts about
angles the proofs use, plus, for the near-straight box case, ``sin a < a`` and
``1 - cos a <= a^2/2`` for ``a > 0``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import z3

from g2nav_safe.config import ReflexZoneSettings
from guards.reflex_zone import Sweep, zone_contains, zone_is_box
from proofs.core import TIMEOUT_MS, Outcome, Result, Vars, Z3Ops, check, range_text, result, unit

ZonePredicate = Callable[..., Any]


def _half_angle(vars_: Vars, name: str) -> tuple[Any, Any, list[Any]]:
    """``(cos, sin)`` of the half of an angle in ``(0, 2*pi)``, with its constraints."""
    c, s = vars_.real(f"cos_half_{name}"), vars_.real(f"sin_half_{name}")
    return c, s, [unit(c, s), s > 0]


def _full_angle(c_half: Any, s_half: Any) -> tuple[Any, Any]:
    """``(cos a, sin a)`` from the cosine and sine of ``a/2``."""
    return c_half * c_half - s_half * s_half, 2 * s_half * c_half


def _sweep_from_half(c_half: Any, s_half: Any, full: Any) -> Sweep:
    """The :class:`Sweep` of ``phi`` given the half angle of ``phi`` (when ``phi < 2*pi``)."""
    cos_phi, sin_phi = _full_angle(c_half, s_half)
    return Sweep(cos_phi, sin_phi, c_half >= 0, full)


def _free_sweep(vars_: Vars, suffix: str = "") -> Sweep:
    """A :class:`Sweep` with nothing assumed about it."""
    return Sweep(vars_.real(f"cos_phi{suffix}"), vars_.real(f"sin_phi{suffix}"),
                 vars_.bool(f"within_half_turn{suffix}"), vars_.bool(f"full_turn{suffix}"))


ASSUMPTIONS_1 = """\
Robot frame, x forward, y left; constant twist (v, w) with v > 0, horizon T > 0, width W > 0,
eps > 0. The predicted centre path is p(t) = (R sin(w t), R (1 - cos(w t))), R = v/w
(p(t) = (v t, 0) for w = 0), for t in (0, T). Writing a = |w| t (the angle turned),
c = cos(w t) = cos a, s = sin(w t) = sgn(w) sin a, with c^2 + s^2 = 1.
(a) box, w = 0: nothing more.
(b) box, 0 < |w| < eps: v <= max_speed, the settings' check max_speed*eps*T^2/2 < W/2
    (StackSettings refuses settings without it), and |w| T <= pi, so that a in (0, pi);
    facts of analysis used: sin a < a and 1 - cos a <= a^2/2 for a > 0.
(c) arc, not box (w != 0 and not |w| < eps, the code's own test), |w| T < 2 pi:
    phi = |w| T in (0, 2 pi) and a in (0, phi), given by the cosines and sines of their
    halves (cos decreasing on [0, pi]: a < phi iff cos(a/2) > cos(phi/2)); the zone's
    'phi <= pi' flag is cos(phi/2) >= 0. Checked per turn direction (w > 0, R > 0 or
    w < 0, R < 0: exhaustive, itself a check) and per side of phi = pi.
(d) arc, not box, |w| T >= 2 pi: any angle a (the zone is the whole annulus).
Real arithmetic; floating-point rounding at the zone's border is not covered."""


def prove_zone_contains_path(contains: ZonePredicate = zone_contains, timeout_ms: int = TIMEOUT_MS) -> Result:
    """Property 1: the zone contains the predicted centre path for every t in (0, T), v > 0."""
    started = time.perf_counter()
    outcomes: list[Outcome] = []

    def setup() -> tuple[Vars, Z3Ops, list[Any], tuple[Any, ...]]:
        vs = Vars()
        v, w, T, W, eps, t = vs.reals("v omega T W eps t")
        base = [v > 0, T > 0, W > 0, eps > 0, t > 0, t < T]
        return vs, Z3Ops(), base, (v, w, T, W, eps, t)

    # (a) the rectangle, omega == 0: the path is the segment (v t, 0)
    vs, ops, base, (v, w, T, W, eps, t) = setup()
    claim = contains(v * t, z3.RealVal(0), v, w, T, W, eps, _free_sweep(vs), ops)
    outcomes.append(check("box_straight", claim, base + [w == 0], vs, ops, timeout_ms=timeout_ms))

    # (b) the rectangle, 0 < |omega| < eps: within the settings' drift bound
    vs, ops, base, (v, w, T, W, eps, t) = setup()
    vmax = vs.real("max_speed")
    cb, sb, half = _half_angle(vs, "a")
    c, sa = _full_angle(cb, sb)
    R = vs.real("R")
    abs_w = z3.If(w > 0, w, -w)
    a = abs_w * t
    s = z3.If(w > 0, sa, -sa)
    assume = base + half + [
        w != 0, abs_w < eps, R * w == v,
        v <= vmax, drift_check_holds(vmax, eps, T, W),  # StackSettings' drift check
        cb > 0,                                         # a < pi (|w| T <= pi)
        sa < a, 1 - c <= a * a / 2,                     # sin a < a, 1 - cos a <= a^2/2
    ]
    claim = contains(R * s, R * (1 - c), v, w, T, W, eps, _free_sweep(vs), ops)
    outcomes.append(check("box_drift", claim, assume, vs, ops, timeout_ms=timeout_ms))

    # (c) the annular sector, 0 < |omega| T < 2 pi; one problem per turn direction and
    # per side of phi = pi (each is far easier for the nonlinear solver than their union)
    for left in (True, False):
        for within_half in (True, False):
            vs, ops, base, (v, w, T, W, eps, t) = setup()
            cp, sp, phi_ok = _half_angle(vs, "phi")
            cb, sb, a_ok = _half_angle(vs, "a")
            c, sa = _full_angle(cb, sb)
            R = vs.real("R")
            turn = [w > 0, R > 0] if left else [w < 0, R < 0]
            x = R * sa if left else -R * sa       # R sin(w t), sin(w t) = sgn(w) sin a
            assume = base + phi_ok + a_ok + turn + [z3.Not(zone_is_box(w, eps, ops)), R * w == v, cb > cp,
                                                    cp >= 0 if within_half else cp < 0]
            claim = contains(x, R * (1 - c), v, w, T, W, eps, _sweep_from_half(cp, sp, False), ops)
            label = f"arc[{'left' if left else 'right'},{'phi<=pi' if within_half else 'phi>pi'}]"
            outcomes.append(check(label, claim, assume, vs, ops, timeout_ms=timeout_ms))
    outcomes.append(_turn_cases_cover(timeout_ms=timeout_ms))

    # (d) the annulus, |omega| T >= 2 pi: every angle
    vs, ops, base, (v, w, T, W, eps, t) = setup()
    c, s = vs.reals("cos_wt sin_wt")
    R = vs.real("R")
    sweep = Sweep(vs.real("cos_phi"), vs.real("sin_phi"), vs.bool("within_half_turn"), True)
    assume = base + [z3.Not(zone_is_box(w, eps, ops)), R * w == v, unit(c, s)]
    claim = contains(R * s, R * (1 - c), v, w, T, W, eps, sweep, ops)
    outcomes.append(check("arc_full_turn", claim, assume, vs, ops, timeout_ms=timeout_ms))
    return result("zone_contains_predicted_path", outcomes, ASSUMPTIONS_1, started)


def _turn_cases_cover(timeout_ms: int = TIMEOUT_MS) -> Outcome:
    """The arc checks' split is exhaustive: a turn (not the box) with R*w = v, v > 0 is left with
    R > 0 or right with R < 0; the split by phi (cos(phi/2) >= 0 or < 0) is trivially exhaustive."""
    vs, ops = Vars(), Z3Ops()
    v, w, eps, R = vs.reals("v omega eps R")
    claim = z3.Or(z3.And(w > 0, R > 0), z3.And(w < 0, R < 0))
    return check("arc[cases]", claim, [v > 0, z3.Not(zone_is_box(w, eps, ops)), R * w == v], vs, ops,
                 timeout_ms=timeout_ms)


ASSUMPTIONS_2 = f"""\
For every real point (x, y) and all reals v, w, T, W, eps (no range needed):
(a) mirror: zone(x, y, w) = zone(x, -y, -w), with the same sweep data (cos phi, sin phi,
    phi <= pi, phi >= 2 pi: phi = |w| T does not change), which are left arbitrary.
(b) monotone: T <= T', W <= W' (T, W > 0; v > 0): a point in zone(T, W) is in zone(T', W').
    phi = |w| T <= phi' = |w| T': phi >= 2 pi implies phi' >= 2 pi; when phi' < 2 pi both
    lie in (0, 2 pi) and are given by the cosines and sines of their halves, with
    cos(phi/2) >= cos(phi'/2).
Not covered here: the prefilter box (zone_bbox) that the mask applies before the exact test
(tested on samples in tests/guards). Settings ranges for reference:
{range_text(ReflexZoneSettings, 'horizon_s')}, {range_text(ReflexZoneSettings, 'width_m')},
{range_text(ReflexZoneSettings, 'omega_eps')}."""


def prove_zone_mirror_and_monotone(contains: ZonePredicate = zone_contains,
                                   timeout_ms: int = TIMEOUT_MS) -> Result:
    """Property 2: mirror symmetry (omega -> -omega mirrors y) and monotonicity in T and W."""
    started = time.perf_counter()
    outcomes: list[Outcome] = []

    vs, ops = Vars(), Z3Ops()
    x, y, v, w, T, W, eps = vs.reals("x y v omega T W eps")
    sweep = _free_sweep(vs)
    claim = contains(x, y, v, w, T, W, eps, sweep, ops) == contains(x, -y, v, -w, T, W, eps, sweep, ops)
    outcomes.append(check("mirror", claim, [], vs, ops, timeout_ms=timeout_ms))

    vs, ops = Vars(), Z3Ops()
    x, y, v, w, T, W, eps, T2, W2 = vs.reals("x y v omega T W eps T2 W2")
    cp, sp, cp2, sp2 = vs.reals("cos_half_phi sin_half_phi cos_half_phi2 sin_half_phi2")
    full, full2 = vs.bool("full_turn"), vs.bool("full_turn2")
    assume = [v > 0, T > 0, W > 0, T <= T2, W <= W2,
              z3.Implies(full, full2),
              z3.Implies(z3.Not(full), z3.And(unit(cp, sp), sp > 0)),
              z3.Implies(z3.Not(full2), z3.And(unit(cp2, sp2), sp2 > 0, cp >= cp2))]
    claim = z3.Implies(contains(x, y, v, w, T, W, eps, _sweep_from_half(cp, sp, full), ops),
                       contains(x, y, v, w, T2, W2, eps, _sweep_from_half(cp2, sp2, full2), ops))
    outcomes.append(check("monotone_horizon_width", claim, assume, vs, ops, timeout_ms=timeout_ms))
    return result("zone_mirror_symmetric_and_monotone", outcomes, ASSUMPTIONS_2, started)


ASSUMPTIONS_6 = """\
The documented zone (G2-Nav appendix eq. 1 with this project's deviations, docs/guards.md),
for every real point (x, y) and all reals v, w, T, W, eps:
(a) empty when v <= 0, T <= 0 or W <= 0;
(b) box (w = 0 or |w| < eps): {0 < x < v T, |y| < W/2};
(c) arc otherwise, R = v/w, r = |R|: {|sqrt(x^2 + (y - R)^2) - r| < W/2, 0 < theta < phi},
    theta = atan2(x, r - y sgn(w)) taken in [0, 2 pi), phi = |w| T; for phi >= 2 pi the whole annulus.
    The point is written in polar coordinates about the turn centre, x = d sin(theta),
    y = sgn(w) (r - d cos(theta)), d >= 0 (every point of the plane has such coordinates, unique
    for d > 0; then d = sqrt(x^2 + (y - R)^2) and theta is that atan2). theta is given by the
    cosine and sine of theta/2 in [0, pi) (theta = 0 at d = 0, as atan2(0, 0) = 0); 0 < theta < phi
    is cos(theta/2) < 1 and cos(theta/2) > cos(phi/2), with phi in (0, 2 pi) given by its half as in
    property 1. Cases: left/right turn (exhaustive, checked) and phi <= pi or > pi."""


def prove_zone_is_documented_set(contains: ZonePredicate = zone_contains, timeout_ms: int = TIMEOUT_MS) -> Result:
    """The zone formula is exactly the documented set (so it is neither larger nor smaller)."""
    started = time.perf_counter()
    outcomes: list[Outcome] = []

    vs, ops = Vars(), Z3Ops()
    x, y, v, w, T, W, eps = vs.reals("x y v omega T W eps")
    claim = z3.Not(contains(x, y, v, w, T, W, eps, _free_sweep(vs), ops))
    outcomes.append(check("empty", claim, [z3.Or(v <= 0, T <= 0, W <= 0)], vs, ops, timeout_ms=timeout_ms))

    vs, ops = Vars(), Z3Ops()
    x, y, v, w, T, W, eps = vs.reals("x y v omega T W eps")
    spec = z3.And(0 < x, x < v * T, -W / 2 < y, y < W / 2)
    claim = contains(x, y, v, w, T, W, eps, _free_sweep(vs), ops) == spec
    outcomes.append(check("box", claim, [v > 0, T > 0, W > 0, zone_is_box(w, eps, ops)], vs, ops, timeout_ms=timeout_ms))

    for left in (True, False):
        for sweep_case in ("phi<=pi", "phi>pi", "full"):
            vs, ops = Vars(), Z3Ops()
            v, w, T, W, eps, R, d = vs.reals("v omega T W eps R d")
            cb, sb = vs.reals("cos_half_theta sin_half_theta")
            cos_t, sin_t = _full_angle(cb, sb)
            r = R if left else -R
            x = d * sin_t
            y = r - d * cos_t if left else d * cos_t - r
            assume = [v > 0, T > 0, W > 0, z3.Not(zone_is_box(w, eps, ops)), R * w == v, d >= 0,
                      unit(cb, sb), sb >= 0, z3.Or(sb > 0, cb == 1), z3.Implies(d == 0, cb == 1)]
            assume += [w > 0, R > 0] if left else [w < 0, R < 0]
            band = z3.And(d - r < W / 2, r - d < W / 2)
            if sweep_case == "full":
                sweep = Sweep(vs.real("cos_phi"), vs.real("sin_phi"), vs.bool("within_half_turn"), True)
                spec = band
            else:
                cp, sp, phi_ok = _half_angle(vs, "phi")
                assume += phi_ok + [cp >= 0 if sweep_case == "phi<=pi" else cp < 0]
                sweep = _sweep_from_half(cp, sp, False)
                spec = z3.And(band, cb < 1, cb > cp)
            claim = contains(x, y, v, w, T, W, eps, sweep, ops) == spec
            outcomes.append(check(f"arc[{'left' if left else 'right'},{sweep_case}]", claim, assume, vs, ops, timeout_ms=timeout_ms))
    outcomes.append(_turn_cases_cover(timeout_ms=timeout_ms))
    return result("zone_is_the_documented_set", outcomes, ASSUMPTIONS_6, started)


def drift_check_holds(max_speed: Any, eps: Any, horizon_s: Any, width_m: Any) -> Any:
    """The settings' drift condition ``max_speed*eps*T^2/2 < W/2`` assumed in check (b) (z3 or floats).

    :class:`~g2nav_safe.config.StackSettings` refuses settings that break it; the tests
    check that it accepts exactly the settings that meet it.
    """
    return max_speed * eps * horizon_s * horizon_s / 2 < width_m / 2
