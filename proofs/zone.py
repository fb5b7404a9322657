"""Properties 1 and 2: the reflex zone holds the predicted path; it is mirror-symmetric and monotone.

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
from proofs.core import Outcome, Result, Vars, Z3Ops, check, range_text, result, unit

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
    'phi <= pi' flag is cos(phi/2) >= 0.
(d) arc, not box, |w| T >= 2 pi: any angle a (the zone is the whole annulus).
Real arithmetic; floating-point rounding at the zone's border is not covered."""


def prove_zone_contains_path(contains: ZonePredicate = zone_contains, timeout_ms: int | None = None) -> Result:
    """Property 1: the zone contains the predicted centre path for every t in (0, T), v > 0."""
    started = time.perf_counter()
    kw = {} if timeout_ms is None else {"timeout_ms": timeout_ms}
    outcomes: list[Outcome] = []

    def setup() -> tuple[Vars, Z3Ops, list[Any], tuple[Any, ...]]:
        vs = Vars()
        v, w, T, W, eps, t = vs.reals("v omega T W eps t")
        base = [v > 0, T > 0, W > 0, eps > 0, t > 0, t < T]
        return vs, Z3Ops(), base, (v, w, T, W, eps, t)

    # (a) the rectangle, omega == 0: the path is the segment (v t, 0)
    vs, ops, base, (v, w, T, W, eps, t) = setup()
    claim = contains(v * t, z3.RealVal(0), v, w, T, W, eps, _free_sweep(vs), ops)
    outcomes.append(check("box_straight", claim, base + [w == 0], vs, ops, **kw))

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
    outcomes.append(check("box_drift", claim, assume, vs, ops, **kw))

    # (c) the annular sector, 0 < |omega| T < 2 pi
    vs, ops, base, (v, w, T, W, eps, t) = setup()
    cp, sp, phi_ok = _half_angle(vs, "phi")
    cb, sb, a_ok = _half_angle(vs, "a")
    c, sa = _full_angle(cb, sb)
    R = vs.real("R")
    s = z3.If(w > 0, sa, -sa)
    assume = base + phi_ok + a_ok + [z3.Not(zone_is_box(w, eps, ops)), R * w == v, cb > cp]
    claim = contains(R * s, R * (1 - c), v, w, T, W, eps, _sweep_from_half(cp, sp, False), ops)
    outcomes.append(check("arc", claim, assume, vs, ops, **kw))

    # (d) the annulus, |omega| T >= 2 pi: every angle
    vs, ops, base, (v, w, T, W, eps, t) = setup()
    c, s = vs.reals("cos_wt sin_wt")
    R = vs.real("R")
    sweep = Sweep(vs.real("cos_phi"), vs.real("sin_phi"), vs.bool("within_half_turn"), True)
    assume = base + [z3.Not(zone_is_box(w, eps, ops)), R * w == v, unit(c, s)]
    claim = contains(R * s, R * (1 - c), v, w, T, W, eps, sweep, ops)
    outcomes.append(check("arc_full_turn", claim, assume, vs, ops, **kw))
    return result("zone_contains_predicted_path", outcomes, ASSUMPTIONS_1, started)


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
                                   timeout_ms: int | None = None) -> Result:
    """Property 2: mirror symmetry (omega -> -omega mirrors y) and monotonicity in T and W."""
    started = time.perf_counter()
    kw = {} if timeout_ms is None else {"timeout_ms": timeout_ms}
    outcomes: list[Outcome] = []

    vs, ops = Vars(), Z3Ops()
    x, y, v, w, T, W, eps = vs.reals("x y v omega T W eps")
    sweep = _free_sweep(vs)
    claim = contains(x, y, v, w, T, W, eps, sweep, ops) == contains(x, -y, v, -w, T, W, eps, sweep, ops)
    outcomes.append(check("mirror", claim, [], vs, ops, **kw))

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
    outcomes.append(check("monotone_horizon_width", claim, assume, vs, ops, **kw))
    return result("zone_mirror_symmetric_and_monotone", outcomes, ASSUMPTIONS_2, started)


def drift_check_holds(max_speed: Any, eps: Any, horizon_s: Any, width_m: Any) -> Any:
    """The settings' drift condition ``max_speed*eps*T^2/2 < W/2`` assumed in check (b) (z3 or floats).

    :class:`~g2nav_safe.config.StackSettings` refuses settings that break it; the tests
    check that it accepts exactly the settings that meet it.
    """
    return max_speed * eps * horizon_s * horizon_s / 2 < width_m / 2
