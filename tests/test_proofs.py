"""The z3 proofs (``proofs/``): every property proved, broken formulas caught, and the
z3-checked formulas agreeing with what the guards and the costmap actually run.

This is how CI runs the proofs (through the README's test command).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import z3

from g2nav_safe.config import CostmapSettings, ReflexZoneSettings, RobotSettings, StackSettings
from g2nav_safe.costmap.bounds import LETHAL_COST, combine
from g2nav_safe.costmap.builder import reflex_cost_clip, reflex_layer, reflex_paint
from g2nav_safe.costmap.goal import geodesic_cost, goal_cost
from g2nav_safe.costmap.obstacles import obstacle_cost
from g2nav_safe.costmap.social import clip_score, truncated_gaussian
from g2nav_safe.costmap.traversable import trav_cost
from g2nav_safe.errors import ConfigError
from g2nav_safe.memory.blind_zone import BlindZone, blind_radius, observable, top_edge_tan
from g2nav_safe.types import CostInjection, Twist2D
from guards.reflex_zone import (
    ReflexZoneGuard,
    arc_contains,
    box_contains,
    near_field_contains,
    near_field_mask,
    reflex_zone_mask,
    swept_contains,
    zone_contains,
    zone_is_box,
    zone_sweep,
)
from proofs import PROPERTIES, Result, run_all
from proofs.blind_zone import prove_blind_zone_geometry
from proofs.cbf import prove_cbf_forward_invariance
from proofs.core import Vars, Z3Ops, check, evaluate
from proofs.costmap import prove_costmap_term_bounds
from proofs.near_field import prove_near_field_covers_footprint
from proofs.zone import (
    drift_check_holds,
    prove_zone_contains_path,
    prove_zone_is_documented_set,
    prove_zone_mirror_and_monotone,
)
from tests.guards.inputs import make_input

ROOT = Path(__file__).resolve().parents[1]
R = z3.RealVal


@pytest.fixture(scope="module")
def results() -> list[Result]:
    return run_all()


# --- every property is proved ------------------------------------------------------------------

def test_every_property_is_proved(results):
    assert len(results) == len(PROPERTIES) == 7
    failed = [r.line() for r in results if not r.proved]
    assert not failed, "\n".join(failed)
    assert len({r.name for r in results}) == len(results)
    for r in results:
        assert r.counterexample is None and r.detail == "" and r.assumptions.strip() and r.checks


def test_the_proofs_take_well_under_a_minute(results):
    assert sum(r.seconds for r in results) < 60.0


def test_python_m_proofs_prints_one_line_per_property_and_the_tally():
    proc = subprocess.run([sys.executable, "-m", "proofs"], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          check=False)
    lines = proc.stdout.strip().splitlines()
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert len(lines) == len(PROPERTIES) + 1
    assert all(line.startswith("PROVED ") for line in lines[:-1])
    assert lines[-1] == f"{len(PROPERTIES)} proved, 0 failed"


# --- broken formulas are caught --------------------------------------------------------------------

def zone_half_width(x, y, v, w, T, W, eps, sweep, ops):
    """The zone built with half its width: the near-straight box no longer holds the drift."""
    return zone_contains(x, y, v, w, T, W / 2, eps, sweep, ops)


def zone_without_width_bound(x, y, v, w, T, W, eps, sweep, ops):
    """The rectangle without its lateral bound ``|y| < W/2``."""
    def moving():
        return ops.branch(zone_is_box(w, eps, ops), lambda: ops.and_(x > 0.0, x < v * T),
                          lambda: arc_contains(x, y, abs(v / w), w > 0.0, W / 2, sweep, ops))
    return ops.branch(ops.or_(v <= 0.0, T <= 0.0, W <= 0.0), lambda: False, moving)


def zone_ignoring_turn_direction(x, y, v, w, T, W, eps, sweep, ops):
    """Every turn drawn as a left turn."""
    return zone_contains(x, y, v, abs(w), T, W, eps, sweep, ops)


def zone_inner_bound_always(x, y, v, w, T, W, eps, sweep, ops):
    """The annulus' inner bound ``d^2 > (r - W/2)^2`` applied even when ``r < W/2``."""
    def arc():
        r, hw = abs(v / w), W / 2
        den = ops.branch(w > 0.0, lambda: r - y, lambda: r + y)
        d2 = x * x + den * den
        ahead = sweep.sin_phi * den - sweep.cos_phi * x
        within = ops.branch(sweep.within_half_turn, lambda: ops.and_(x > 0.0, ahead > 0.0),
                            lambda: ops.not_(ops.and_(x <= 0.0, ahead <= 0.0)))
        return ops.and_(d2 < (r + hw) * (r + hw), d2 > (r - hw) * (r - hw),
                        ops.branch(sweep.full_turn, lambda: True, lambda: within))
    return ops.branch(ops.or_(v <= 0.0, T <= 0.0, W <= 0.0), lambda: False,
                      lambda: ops.branch(zone_is_box(w, eps, ops), lambda: box_contains(x, y, v * T, W / 2, ops), arc))


def near_field_open_disc(x, y, outer_m, self_filter_radius_m, ops):
    """``|p| < outer`` instead of ``<=``: the boundary circle is lost."""
    d2 = x * x + y * y
    return ops.and_(d2 < outer_m * outer_m,
                    ops.branch(self_filter_radius_m > 0.0, lambda: d2 > self_filter_radius_m ** 2, lambda: True))


def swept_without_end_disc(x, y, v, w, T, f, c, eps, sweep, ops):
    """The swept footprint without the disc where the path ends: the footprint's front is lost."""
    r = f + c
    return ops.or_(x * x + y * y <= r * r, zone_contains(x, y, v, w, T, 2.0 * r, eps, sweep, ops))


def swept_disc_only(x, y, v, w, T, f, c, eps, sweep, ops):
    """Only the disc where the robot is: a straight drive would not see what it runs into."""
    return x * x + y * y <= (f + c) * (f + c)


def combine_without_lethal_max(goal, obs, obj, trav, reflex, lethal, settings, maximum=None):
    """The total with the negative social term kept on lethal cells (a leader cancels a wall)."""
    return settings.w_goal * goal + settings.w_obs * obs + settings.w_obj * obj + trav + reflex


def obstacle_cost_growing(d_cells, r_cells, reach_cells, resolution_m, cost_scaling_per_m, ops):
    """The decay with the wrong sign: grows beyond 1 outside the footprint."""
    return obstacle_cost(d_cells, r_cells, reach_cells, resolution_m, -cost_scaling_per_m, ops)


def cbf_row_without_delta(dx, dy, dist, h, wx, wy, delta, gamma, dt):
    """The CBF row without the robust term for the agent's velocity error."""
    from guards.cbf import barrier_row
    return barrier_row(dx, dy, dist, h, wx, wy, 0.0 * delta, gamma, dt)


def top_edge_unclipped(r, z_lo, z_hi, H, tl, th, ops):
    """The beam aimed at a low band's top edge even where that is below the lowest beam."""
    return (z_hi - H) / r


BROKEN = {
    "zone with half its width": (lambda: prove_zone_contains_path(zone_half_width), "box_drift"),
    "zone without its width bound": (lambda: prove_zone_is_documented_set(zone_without_width_bound), "box"),
    "zone ignoring the turn direction (path)": (lambda: prove_zone_contains_path(zone_ignoring_turn_direction),
                                                 "arc[right"),
    "zone ignoring the turn direction (mirror)": (lambda: prove_zone_mirror_and_monotone(zone_ignoring_turn_direction),
                                                   "mirror"),
    "zone with its inner bound always": (lambda: prove_zone_contains_path(zone_inner_bound_always), "arc["),
    "near field as an open disc": (lambda: prove_near_field_covers_footprint(near_field_open_disc), "covers"),
    "near field without its margin": (lambda: prove_near_field_covers_footprint(outer_of=lambda f, m: f), "covers"),
    "swept footprint without its end disc": (
        lambda: prove_near_field_covers_footprint(swept_of=swept_without_end_disc),
        "straight_motion_keeps_uncounted_points_clear"),
    "swept footprint as the disc alone": (
        lambda: prove_near_field_covers_footprint(swept_of=swept_disc_only),
        "straight_motion_keeps_uncounted_points_clear"),
    "combine without the lethal max": (lambda: prove_costmap_term_bounds(combine_fn=combine_without_lethal_max),
                                       "lethal_floor"),
    "obstacle cost growing with distance": (lambda: prove_costmap_term_bounds(obstacle_fn=obstacle_cost_growing),
                                            "obs"),
    "CBF row without delta": (lambda: prove_cbf_forward_invariance(barrier_row=cbf_row_without_delta), "dcbf_decay"),
    "blind radius of the ground, whatever the height": (
        lambda: prove_blind_zone_geometry(radius=lambda h, H, tl, ops: H / (0.0 - tl)), "boundary"),
    "observable by the lowest beam alone": (
        lambda: prove_blind_zone_geometry(seen=lambda r, lo, hi, H, tl, th, ops: H + r * tl <= hi),
        "observable_exact[witness]"),
    "top-edge beam not clipped to the field of view": (
        lambda: prove_blind_zone_geometry(aim=top_edge_unclipped), "seen_beyond"),
    "a ray clears beyond its return": (
        lambda: prove_blind_zone_geometry(clears=lambda r, g, t, lo, hi, H, ops: ops.and_(
            r >= 0.0, H + r * t >= lo, H + r * t <= hi)), "clearing_needs_a_ray_through"),
}


@pytest.mark.parametrize("name", list(BROKEN))
def test_a_broken_formula_fails_its_property_with_a_counterexample(name):
    prove, failing_check = BROKEN[name]
    r = prove()
    assert not r.proved
    assert r.counterexample is not None, r.line()
    assert str(r.counterexample["check"]).startswith(failing_check), r.counterexample
    assert r.line().startswith(f"FAILED {r.name}: counterexample {{")


def test_the_lethal_floor_counterexample_is_a_leader_on_a_wall():
    cex = prove_costmap_term_bounds(combine_fn=combine_without_lethal_max).counterexample
    assert cex is not None and cex["check"] == "lethal_floor"
    assert cex["obj"] < 0.0 <= cex["w_obj"]  # a negative (leader) score on the lethal cell
    s = CostmapSettings(w_goal=cex["w_goal"], w_obs=cex["w_obs"], w_obj=cex["w_obj"],
                        trav_penalty=cex["trav_penalty"], reflex_cost_max=cex["reflex_cost_max"])
    terms = (cex["goal"], LETHAL_COST, cex["obj"], cex["trav"], cex["reflex"])
    assert combine_without_lethal_max(*terms, 1, s) < s.w_obs * LETHAL_COST
    assert combine(*terms, 1, s, maximum=max) >= s.w_obs * LETHAL_COST  # the code keeps the floor


def test_the_cbf_counterexample_really_breaks_the_barrier():
    from guards.cbf import barrier_row, barrier_value, next_barrier
    cex = prove_cbf_forward_invariance(barrier_row=cbf_row_without_delta).counterexample
    assert cex is not None
    c = {k: float(v) for k, v in cex.items() if k != "check"}
    h = barrier_value(c["dx"], c["dy"], c["r"])
    ax, ay, b = cbf_row_without_delta(c["dx"], c["dy"], c["dist"], h, c["wpx"], c["wpy"], c["delta"], c["gamma"],
                                      c["dt"])
    assert ax * c["ux"] + ay * c["uy"] >= b - 1e-9          # the broken row is satisfied
    assert (c["wx"] - c["wpx"]) ** 2 + (c["wy"] - c["wpy"]) ** 2 <= c["delta"] ** 2 + 1e-9
    h_next = next_barrier(c["dx"], c["dy"], c["ux"], c["uy"], c["wx"], c["wy"], c["dt"], c["r"])
    assert h_next < (1 - c["gamma"]) * h                      # and the barrier condition fails
    ax, ay, b = barrier_row(c["dx"], c["dy"], c["dist"], h, c["wpx"], c["wpy"], c["delta"], c["gamma"], c["dt"])
    assert ax * c["ux"] + ay * c["uy"] < b                     # the real row refuses that command


def test_a_timeout_is_a_failure_reported_as_unknown():
    cbf_qp = pytest.importorskip("guards.cbf")
    vs = Vars()
    dx, dy, dist, r, ux, uy, wx, wy, wpx, wpy, gamma, dt, delta = vs.reals(
        "dx dy dist r ux uy wx wy wpx wpy gamma dt delta")
    h = cbf_qp.barrier_value(dx, dy, r)
    ax, ay, b = cbf_qp.barrier_row(dx, dy, dist, h, wpx, wpy, delta, gamma, dt)
    ex, ey = wx - wpx, wy - wpy
    assume = [dist >= 0, dist * dist == dx * dx + dy * dy, h >= 0, gamma > 0, gamma <= 1, dt > 0, delta >= 0,
              ex * ex + ey * ey <= delta * delta, ax * ux + ay * uy >= b]
    # true (property 5), but far too hard for 50 ms without the proof's lemma
    outcome = check("hard", cbf_qp.next_barrier(dx, dy, ux, uy, wx, wy, dt, r) >= 0, assume, vs, timeout_ms=50)
    assert outcome.status == "unknown" and outcome.reason == "unknown (timeout)"
    assert outcome.counterexample is None
    r = Result("p", False, None, "", f"{outcome.reason} in check hard")
    assert r.line() == "FAILED p: unknown (timeout) in check hard"


def test_without_the_cbf_module_property_5_fails_without_crashing(monkeypatch):
    monkeypatch.setitem(sys.modules, "guards.cbf.barrier", None)  # import raises ImportError
    r = prove_cbf_forward_invariance()
    assert not r.proved and r.counterexample is None
    assert r.detail == "guards.cbf.barrier not available"
    assert r.line() == f"FAILED {r.name}: guards.cbf.barrier not available"
    assert next(x for x in run_all() if x.name == r.name).detail == "guards.cbf.barrier not available"


# --- the proofs' assumption about the settings is what StackSettings enforces ------------------------

@pytest.mark.parametrize("seed", range(3))
def test_the_assumed_drift_check_is_what_the_settings_accept(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        vmax, eps, T, W = rng.uniform(0.05, 3.0), rng.uniform(0.01, 1.0), rng.uniform(0.2, 10.0), rng.uniform(0.1, 5.0)
        try:
            StackSettings(robot=RobotSettings(max_speed_mps=vmax),
                          reflex_zone=ReflexZoneSettings(omega_eps=eps, horizon_s=T, width_m=W))
            accepted = True
        except ConfigError:
            accepted = False
        # the settings also enforce eps*T <= pi, which discharges case (b)'s assumption a < pi
        assert accepted == (drift_check_holds(vmax, eps, T, W) and eps * T <= math.pi), (vmax, eps, T, W)


# --- the z3-checked formulas agree with what the stack runs ----------------------------------------

def z3_zone(x: float, y: float, v: float, w: float, T: float, W: float, eps: float) -> bool:
    """The zone formula evaluated in exact arithmetic through the proofs' z3 backend."""
    return bool(evaluate(zone_contains(R(x), R(y), R(v), R(w), R(T), R(W), R(eps), zone_sweep(w, T), Z3Ops())))


ZONE_CASES = [  # (v, omega, T, W, eps): box, drift box, gentle and tight arcs, > half a turn, > a full turn
    (1.0, 0.0, 1.5, 0.8, 0.05), (0.8, 0.03, 1.5, 0.8, 0.05), (1.0, 0.7, 1.5, 0.8, 0.05),
    (0.6, -1.3, 1.5, 0.8, 0.05), (0.2, 2.5, 1.5, 0.8, 0.05), (0.5, -3.0, 1.5, 1.2, 0.05),
    (1.0, 5.0, 1.5, 0.8, 0.05), (0.3, 1.0, 8.0, 0.8, 0.05), (0.0, 1.0, 1.5, 0.8, 0.05),
]


@pytest.mark.parametrize("case", ZONE_CASES)
def test_the_zone_mask_agrees_with_the_z3_formula_on_random_points(case):
    v, w, T, W, eps = case
    rng = np.random.default_rng(abs(hash(case)) % 2**32)
    reach = max(v * T, 0.5) + W
    pts = rng.uniform(-reach, reach, size=(150, 2))
    mask = reflex_zone_mask(pts, v, w, T, W, eps)
    expected = [z3_zone(float(x), float(y), v, w, T, W, eps) for x, y in pts]
    assert mask.tolist() == expected
    assert any(expected) or v <= 0.0


@pytest.mark.parametrize("sf", [0.0, 0.2])
def test_the_near_field_mask_agrees_with_the_z3_formula(sf):
    rng = np.random.default_rng(7)
    pts = rng.uniform(-0.8, 0.8, size=(300, 2))
    mask = near_field_mask(pts, 0.35, 0.15, sf)
    expected = [bool(evaluate(near_field_contains(R(float(x)), R(float(y)), R(0.35) + R(0.15), R(sf), Z3Ops())))
                for x, y in pts]
    assert mask.tolist() == expected and any(expected) and not all(expected)


def test_the_reflex_guard_counts_what_the_z3_formulas_count():
    """The guard's own scan (travel frame, zone union, near field) against the formulas, on random clouds."""
    s = StackSettings()
    rz = ReflexZoneSettings(min_points=1, predict_contacts=False)
    rng = np.random.default_rng(3)
    outer = s.robot.footprint_radius_m + rz.near_field_margin_m
    for k in range(12):
        v, w = float(rng.uniform(0.1, 1.0)), float(rng.choice([0.0, rng.uniform(-1.5, 1.5)]))
        pts = np.column_stack([rng.uniform(-2, 2, 60), rng.uniform(-2, 2, 60), np.full(60, 0.5)])
        guard = ReflexZoneGuard(rz, s.robot, s.costmap)
        res = guard.apply(make_input(pts, command=Twist2D(v, w), measured=Twist2D(v, w)))
        in_zone = [z3_zone(x, y, v, w, rz.horizon_s, rz.width_m, rz.omega_eps) for x, y, _ in pts]
        near = [bool(evaluate(near_field_contains(R(x), R(y), R(outer), R(rz.self_filter_radius_m), Z3Ops())))
                for x, y, _ in pts]
        # nothing is registered: a near-field point holds the motion where the footprint sweeps it
        swept = [bool(evaluate(swept_contains(R(x), R(y), R(v), R(w), R(rz.horizon_s), R(s.robot.footprint_radius_m),
                                              R(rz.swept_clearance_m), R(rz.omega_eps), zone_sweep(w, rz.horizon_s),
                                              Z3Ops())))
                 for x, y, _ in pts]
        assert res.evidence["points_in_zone"] == sum(in_zone), k
        assert res.evidence["points_in_near_field"] == sum(a and b for a, b in zip(near, swept, strict=True)), k
        assert res.evidence["points_in_near_field_unswept"] == sum(a and not b for a, b in zip(near, swept,
                                                                                              strict=True)), k


def _close(a: Any, b: Any) -> bool:
    return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-12)


def test_the_costmap_term_formulas_agree_with_their_z3_evaluation():
    rng = np.random.default_rng(11)
    s = CostmapSettings()
    ops = Z3Ops()
    d = rng.uniform(0.0, 14.0, 200)
    obs = obstacle_cost(d, 3.5, 11.5, 0.1, 6.0)
    goal = goal_cost(d, 11.3)
    geo = geodesic_cost(d - 5.0, 0.7, 22.6)
    trav = trav_cost(d / 10.0, 3.0, 0.5)
    gauss = truncated_gaussian(d)
    score = clip_score(d - 7.0, s)
    for k in range(d.size):
        dk = R(float(d[k]))
        assert _close(obs[k], evaluate(obstacle_cost(dk, 3.5, 11.5, 0.1, 6.0, ops)))
        assert _close(goal[k], evaluate(goal_cost(dk, 11.3, ops)))
        assert _close(geo[k], evaluate(geodesic_cost(dk - 5.0, 0.7, 22.6, ops)))
        assert _close(trav[k], evaluate(trav_cost(R(float(d[k] / 10.0)), 3.0, 0.5, ops)))
        assert _close(gauss[k], evaluate(truncated_gaussian(dk, ops)))
        assert _close(score[k], evaluate(clip_score(dk - 7.0, s, ops)))
    assert (obs == LETHAL_COST).any() and (obs == 0.0).any()


def test_the_combination_and_the_reflex_layer_agree_with_their_z3_evaluation():
    rng = np.random.default_rng(5)
    s = CostmapSettings()
    n = 200
    terms = [rng.uniform(0, 1, n), rng.uniform(0, 1, n), rng.uniform(-1, 5, n), rng.uniform(0, 3, n),
             rng.uniform(0, 8, n)]
    lethal = rng.uniform(size=n) < 0.3
    total = combine(*terms, lethal, s)
    ops = Z3Ops()
    for k in range(n):
        args = [R(float(t[k])) for t in terms]
        z = evaluate(combine(*args, R(int(lethal[k])), s, maximum=ops.maximum))
        assert _close(total[k], z)
    # painting: the layer the builder paints equals painting cell by cell with the formulas
    inj = CostInjection(np.array([[0.3, 0.0], [0.35, 0.05], [-1.0, 1.0]]), np.array([3.0, 12.0, -2.0]), 0.2)
    layer = reflex_layer(inj, (-2.0, -2.0), 0.1, (40, 40), s.reflex_cost_max)
    assert layer.max() == s.reflex_cost_max and layer.min() == 0.0
    cell = R(0.0)
    for raw in (3.0, 12.0, -2.0):
        cell = reflex_paint(cell, reflex_cost_clip(R(raw), s.reflex_cost_max, ops), True, ops)
    assert evaluate(cell) == s.reflex_cost_max


def test_the_cbf_rows_the_guard_builds_agree_with_the_z3_formulas():
    cbf_qp = pytest.importorskip("guards.cbf")
    s = StackSettings()
    settings = getattr(s, "cbf", None)
    if settings is None:
        pytest.skip("no cbf settings")
    guard = cbf_qp.CbfQpGuard(settings, s.robot, s.costmap, s.reflex_zone, 1.0 / s.control_rate_hz)
    rng = np.random.default_rng(2)
    k = 20
    obstacles = cbf_qp.Obstacles(rng.uniform(-3, 3, (k, 2)), rng.uniform(0.0, 0.4, k), rng.uniform(-1.5, 1.5, (k, 2)),
                                 rng.uniform(0.0, 0.3, k), tuple(f"o{i}" for i in range(k)))
    h, ax, ay, b = guard.barrier_rows(obstacles)
    px = 0.0 if guard.holonomic else settings.lookahead_m
    radius = obstacles.radius_m + s.robot.footprint_radius_m + settings.safety_margin_m + px
    for i in range(k):
        dx, dy = px - obstacles.xy[i, 0], -obstacles.xy[i, 1]
        hz = cbf_qp.barrier_value(R(dx), R(dy), R(float(radius[i])))
        row = cbf_qp.barrier_row(R(dx), R(dy), R(math.hypot(dx, dy)), hz, R(float(obstacles.velocity[i, 0])),
                                 R(float(obstacles.velocity[i, 1])), R(float(obstacles.delta[i])),
                                 R(settings.gamma), R(guard.dt_s))
        assert _close(h[i], evaluate(hz))
        assert _close(ax[i], evaluate(row[0])) and _close(ay[i], evaluate(row[1]))
        assert math.isclose(b[i], evaluate(row[2]), rel_tol=1e-9, abs_tol=1e-12)


def test_the_settings_refuse_a_box_turn_beyond_half_a_circle_which_would_leave_the_path_outside():
    """Property 1(b) assumes |omega| T <= pi; the settings enforce omega_eps * horizon_s <= pi."""
    robot = RobotSettings(max_speed_mps=0.005)
    rz = ReflexZoneSettings(omega_eps=1.0, horizon_s=10.0, width_m=0.8)
    with pytest.raises(ConfigError, match="reflex_zone.omega_eps"):
        StackSettings(robot=robot, reflex_zone=rz)  # drift 0.25 m < 0.4 m, but eps*T = 10 > pi
    # why: with such settings a near-straight turn's path leaves the rectangle
    v, w, t = 0.005, 0.5, 8.0                   # |w| < eps, w t = 4 rad > pi
    p = np.array([[v / w * math.sin(w * t), v / w * (1.0 - math.cos(w * t))]])
    assert p[0, 0] < 0.0 and not reflex_zone_mask(p, v, w, rz.horizon_s, rz.width_m, rz.omega_eps)[0]


def test_the_blind_zone_the_guard_uses_agrees_with_the_z3_formulas():
    """BlindZone (numpy, what the guard and the figure run) against the proved formulas in exact arithmetic."""
    bz = BlindZone.from_settings(StackSettings().sensor)
    ops = Z3Ops()
    H, tl, th = R(bz.mount_height_m), R(bz.tan_lowest), R(bz.tan_highest)
    rng = np.random.default_rng(9)
    for h in rng.uniform(0.0, 0.44, 20):
        assert _close(bz.radius_m(float(h)), evaluate(blind_radius(R(float(h)), H, tl, ops)))
    pts = np.column_stack([rng.uniform(0.05, 6.0, 120), np.zeros(120)])
    for z_lo, z_hi in ((0.0, 0.05), (0.0, 0.2), (0.6, 0.9)):
        got = bz.observable(pts, z_lo, z_hi)
        for (r, _), g in zip(pts, got, strict=True):
            exact = bool(evaluate(observable(R(float(r)), R(z_lo), R(z_hi), H, tl, th, ops)))
            assert g == exact, (r, z_lo, z_hi)
            if exact:
                t = evaluate(top_edge_tan(R(float(r)), R(z_lo), R(z_hi), H, tl, th, ops))
                assert z_lo - 1e-12 <= bz.mount_height_m + r * t <= z_hi + 1e-12
        assert got.any() and not got.all()