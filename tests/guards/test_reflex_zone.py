"""Reflex zone and near-field masks, and the reflex guard's behaviour on named scenes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from g2nav_safe.errors import InputError
from g2nav_safe.types import ZERO_TWIST, Trajectory, Twist2D
from guards.base import Action, Reason
from guards.reflex_zone import ReflexZoneGuard, near_field_mask, reflex_zone_mask
from tests.guards.inputs import (
    COSTMAP,
    IC,
    NEAR_FIELD_M,
    ROBOT,
    RZ,
    T0,
    corridor,
    make_input,
    person_points,
    tracked,
    with_points,
)

T, W = 1.5, 0.8


def guard(**changes) -> ReflexZoneGuard:
    return ReflexZoneGuard(dataclasses.replace(RZ, **changes), ROBOT, COSTMAP)


def xy(*pts: tuple[float, float]) -> np.ndarray:
    return np.array(pts, dtype=float).reshape(-1, 2)


# --- the zone mask ------------------------------------------------------------------------------------

def test_point_ahead_within_half_width_is_inside_box():
    assert reflex_zone_mask(xy((1.0, 0.0), (1.0, 0.39), (0.01, -0.39)), 1.0, 0.0).all()


def test_point_behind_robot_is_outside_zone():
    assert not reflex_zone_mask(xy((-0.5, 0.0), (0.0, 0.0), (-0.0, 0.1)), 1.0, 0.0).any()


def test_points_beside_or_beyond_horizon_are_outside_box():
    m = reflex_zone_mask(xy((1.0, 0.41), (1.0, -0.4), (1.51, 0.0), (1.5, 0.0)), 1.0, 0.0)
    assert not m.any()


def test_zone_length_grows_with_speed():
    p = xy((2.5, 0.0))
    assert not reflex_zone_mask(p, 1.0, 0.0)[0]
    assert reflex_zone_mask(p, 2.0, 0.0)[0]


@pytest.mark.parametrize("v", [0.0, -0.5, -2.0])
def test_zone_is_empty_unless_moving_forward(v):
    pts = np.random.default_rng(0).uniform(-3, 3, (500, 2))
    assert not reflex_zone_mask(pts, v, 0.3).any()


def test_left_turn_zone_covers_left_arc_not_its_mirror():
    v, w = 1.0, 1.0  # r = 1 m, sweep 1.5 rad
    th = 1.0
    on_arc = (math.sin(th), 1.0 - math.cos(th))
    m = reflex_zone_mask(xy(on_arc, (on_arc[0], -on_arc[1])), v, w)
    assert m.tolist() == [True, False]


def test_right_turn_zone_is_the_mirror_of_the_left_turn_zone():
    pts = np.random.default_rng(1).uniform(-2, 2, (2000, 2))
    left = reflex_zone_mask(pts, 1.0, 0.8)
    right = reflex_zone_mask(pts * [1.0, -1.0], 1.0, -0.8)
    assert left.any() and np.array_equal(left, right)


def test_sweep_past_half_a_turn_keeps_the_path_beyond_pi():
    # |omega|*T = 3 * 1.5 = 4.5 rad > pi: with atan2 in (-pi, pi] this path point would be lost
    v, w = 1.0, 3.0
    r, th = v / w, 4.0
    p = xy((r * math.sin(th), r * (1.0 - math.cos(th))))
    assert p[0, 0] < 0.0
    assert reflex_zone_mask(p, v, w)[0]


def test_sweep_of_a_full_turn_or_more_is_the_whole_annulus():
    v, w = 0.5, 5.0  # 7.5 rad > 2*pi
    r = v / w
    a = np.linspace(0.0, 2 * math.pi, 73)
    ring = np.column_stack([r * np.sin(a), r - r * np.cos(a)])  # includes the start point direction
    assert reflex_zone_mask(ring, v, w)[1:].all()
    rho = r + W / 2 + 0.01  # just beyond the band (r < W/2 here: the band covers the turn centre)
    outside = np.column_stack([rho * np.sin(a), r - rho * np.cos(a)])
    assert not reflex_zone_mask(outside, v, w).any()
    assert reflex_zone_mask(xy((1e-3, r)), v, w)[0]  # beside the turn centre


def test_yaw_rate_below_eps_uses_the_rectangle():
    p = xy((1.4, -0.35))
    assert reflex_zone_mask(p, 1.0, 0.04, eps=0.05)[0]
    assert not reflex_zone_mask(p, 1.0, 0.6, eps=0.05)[0]  # the left turn has curved away from it


def test_mask_accepts_n_by_3_points_and_ignores_z():
    p3 = np.array([[1.0, 0.0, 99.0], [1.0, 0.0, -5.0], [-1.0, 0.0, 0.0]])
    assert reflex_zone_mask(p3, 1.0, 0.0).tolist() == [True, True, False]
    assert reflex_zone_mask(p3[:, :2].copy(), 1.0, 0.5).tolist() == reflex_zone_mask(p3, 1.0, 0.5).tolist()


def test_mask_accepts_non_contiguous_and_integer_points():
    base = np.array([[1, 0, 5], [0, 0, 1], [1, 0, 2]])
    assert reflex_zone_mask(base[::2], 1.0, 0.0).tolist() == [True, True]
    assert reflex_zone_mask(np.zeros((0, 2)), 1.0, 0.0).shape == (0,)


@pytest.mark.parametrize("bad", [np.zeros(4), np.zeros((3, 1)), np.zeros((2, 2, 2))])
def test_mask_rejects_wrong_shapes(bad):
    with pytest.raises(InputError):
        reflex_zone_mask(bad, 1.0, 0.0)


@pytest.mark.parametrize("kw", [{"v": math.nan}, {"omega": math.inf}, {"horizon_s": math.nan}])
def test_mask_rejects_non_finite_parameters(kw):
    args = {"v": 1.0, "omega": 0.0, **kw}
    with pytest.raises(InputError):
        reflex_zone_mask(xy((1.0, 0.0)), args.pop("v"), args.pop("omega"), **args)


def test_non_finite_points_are_never_inside():
    p = xy((math.nan, 0.0), (1.0, math.nan), (math.inf, 0.0), (1.0, 0.0))
    for w in (0.0, 0.7, 5.0):
        assert reflex_zone_mask(p, 1.0, w)[:3].tolist() == [False, False, False]


# --- the near field -----------------------------------------------------------------------------------

def test_near_field_covers_footprint_plus_margin_in_every_direction():
    a = np.linspace(-math.pi, math.pi, 36, endpoint=False)
    inner = np.column_stack([np.cos(a), np.sin(a)]) * (0.5 - 1e-6)
    outer = np.column_stack([np.cos(a), np.sin(a)]) * (0.5 + 1e-6)
    assert near_field_mask(inner, 0.35, 0.15).all()
    assert not near_field_mask(outer, 0.35, 0.15).any()


def test_self_filter_removes_the_robots_own_body():
    p = xy((0.05, 0.0), (0.2, 0.0), (0.45, 0.0))
    assert near_field_mask(p, 0.35, 0.15).tolist() == [True, True, True]
    assert near_field_mask(p, 0.35, 0.15, self_filter_radius_m=0.1).tolist() == [False, True, True]


# --- the guard: triggers ------------------------------------------------------------------------------

def test_clear_corridor_passes_with_the_command_unchanged():
    inp = make_input()
    res = guard().apply(inp)
    assert res.action == Action.PASS and res.reason == Reason.CLEAR
    assert res.command == inp.command and res.injection is None
    assert res.evidence["points_in_zone"] == 0


def test_person_stepping_into_the_path_brakes():
    g = guard()
    assert g.apply(make_input(time_s=T0)).action == Action.PASS
    res = g.apply(make_input(with_points(corridor(), person_points(1.0, 0.1)), time_s=T0 + 0.1, cycle=2))
    assert res.action == Action.BRAKE
    assert res.reason == Reason.UNREGISTERED_POINTS_IN_ZONE
    assert res.speed_limit_mps == 0.0 and res.command == ZERO_TWIST
    assert res.evidence["points_in_zone"] >= RZ.min_points
    assert 0.8 < res.evidence["min_distance_m"] < 1.2
    assert res.evidence["min_ttc_s"] == pytest.approx(0.85, abs=0.01)  # nearest ring point at x = 0.85
    assert res.injection is not None and len(res.injection.costs) > 0
    assert res.injection.radius_m == COSTMAP.reflex_radius_m


def test_a_new_point_cloud_alone_is_enough_to_brake():
    # no tracked objects, no registration mask, no plan: only the cloud and odometry
    res = guard().apply(make_input(person_points(1.0, 0.0), objects=(), registered_mask=None,
                                   trajectory=None))
    assert res.action == Action.BRAKE


def test_zone_alone_ignores_a_tracked_person_in_the_path():
    # the paper's rule: registered points do not trigger the zone (the predicted-contact
    # check, tested below, is what brakes for them)
    res = guard(predict_contacts=False).apply(make_input(with_points(corridor(), person_points(1.0, 0.0)),
                                   objects=(tracked(7, 1.0, 0.0, radius_m=0.2),)))
    assert res.action == Action.PASS
    assert res.evidence["points_registered_in_zone"] == 12 and res.evidence["points_in_zone"] == 0


def test_points_flagged_as_registered_do_not_brake():
    pts = with_points(corridor(), person_points(1.0, 0.0))
    mask = np.zeros(len(pts), dtype=bool)
    mask[-12:] = True
    # the flags are trusted near a tracked object (its disc of 0.05 m alone does not reach the ring of 0.15 m)
    g = guard(known_object_margin_m=0.0, predict_contacts=False)
    person = (tracked(1, 1.0, 0.0, radius_m=0.05),)
    assert g.apply(make_input(pts, registered_mask=mask, objects=person)).action == Action.PASS
    mask[-3:] = False  # three points perception did not explain: enough to brake
    assert g.apply(make_input(pts, registered_mask=mask, objects=person)).action == Action.BRAKE


def test_a_registered_mask_far_from_every_tracked_object_does_not_hide_a_wall():
    wall = np.column_stack([np.full(20, 1.0), np.linspace(-0.3, 0.3, 20), np.full(20, 0.5)])
    mask = np.ones(20, dtype=bool)  # perception flags the whole wall, but tracks nothing there
    assert guard().apply(make_input(wall, registered_mask=mask)).action == Action.BRAKE
    far = (tracked(1, 5.0, 3.0),)
    assert guard().apply(make_input(wall, registered_mask=mask, objects=far)).action == Action.BRAKE
    near = (tracked(1, 1.3, 0.0, radius_m=0.05),)  # within mask_trust_margin_m (0.5 m) of every wall point
    assert guard(predict_contacts=False).apply(make_input(wall, registered_mask=mask, objects=near)).action \
        == Action.PASS


def test_object_margin_extends_registration_beyond_the_radius():
    pts = person_points(1.0, 0.0, radius_m=0.25)
    near_miss = (tracked(1, 1.0, 0.0, radius_m=0.1),)  # 0.1 + 0.2 margin covers ring radius 0.25
    assert guard(predict_contacts=False).apply(make_input(pts, objects=near_miss)).action == Action.PASS
    res = guard(known_object_margin_m=0.0, predict_contacts=False).apply(make_input(pts, objects=near_miss))
    assert res.action == Action.BRAKE and res.reason == Reason.UNREGISTERED_POINTS_IN_ZONE


def test_point_behind_a_forward_moving_robot_does_not_brake():
    res = guard().apply(make_input(person_points(-1.0, 0.0)))
    assert res.action == Action.PASS


def test_fewer_than_min_points_do_not_brake():
    pts = person_points(1.0, 0.0)[: RZ.min_points - 1]
    assert guard().apply(make_input(pts)).action == Action.PASS
    assert guard(min_points=1).apply(make_input(pts)).action == Action.BRAKE


def test_reversing_robot_brakes_for_person_behind_not_ahead():
    back = Twist2D(-0.8, 0.0)
    assert guard().apply(make_input(person_points(-1.0, 0.0), command=back)).action == Action.BRAKE
    res = guard().apply(make_input(person_points(1.0, 0.0), command=back))
    assert res.action == Action.PASS and res.evidence["reverse"] == 1


def test_reverse_arc_zone_lies_on_the_reverse_path():
    # reversing with omega > 0: the robot's centre goes back and to the RIGHT
    v, w = -1.0, 1.0
    t = 1.0
    x, y = (v / w) * math.sin(w * t), (v / w) * (1.0 - math.cos(w * t))
    assert x < 0 and y < 0
    cmd = Twist2D(v, w)
    assert guard().apply(make_input(person_points(x, y, radius_m=0.05), command=cmd)).action == Action.BRAKE
    assert guard().apply(make_input(person_points(x, -y, radius_m=0.05), command=cmd)).action == Action.PASS


def test_larger_of_measured_and_commanded_speed_sets_the_zone_length():
    pts = person_points(1.2, 0.0, radius_m=0.05)
    slow_cmd_fast_robot = make_input(pts, command=Twist2D(0.2, 0.0), measured=Twist2D(1.0, 0.0))
    res = guard().apply(slow_cmd_fast_robot)
    assert res.action == Action.BRAKE and res.evidence["v_used"] == 1.0
    assert guard().apply(make_input(pts, command=Twist2D(0.2, 0.0))).action == Action.PASS


def test_zone_is_the_union_of_commanded_and_measured_turns():
    # on the left arc of a 1 rad/s turn, outside the straight rectangle
    th = 1.2
    p = person_points(math.sin(th), 1.0 - math.cos(th), radius_m=0.05)
    straight_cmd = Twist2D(1.0, 0.0)
    assert guard().apply(make_input(p, command=straight_cmd)).action == Action.PASS
    res = guard().apply(make_input(p, command=straight_cmd, measured=Twist2D(1.0, 1.0)))
    assert res.action == Action.BRAKE
    turning_cmd = Twist2D(1.0, 1.0)
    assert guard().apply(make_input(p, command=turning_cmd, measured=straight_cmd)).action == Action.BRAKE


def test_holonomic_sideways_motion_turns_the_zone_sideways():
    side = Twist2D(0.0, 0.0, 0.8)
    assert guard().apply(make_input(person_points(0.0, 1.0), command=side)).action == Action.BRAKE
    assert guard().apply(make_input(person_points(0.0, -1.0), command=side)).action == Action.PASS


# --- the guard: near field ----------------------------------------------------------------------------

def test_person_in_the_near_field_holds_a_stopped_robot():
    stopped = Twist2D(0.0, 0.0)
    res = guard().apply(make_input(person_points(NEAR_FIELD_M - 0.1, 0.0, radius_m=0.05), command=stopped))
    assert res.action == Action.BRAKE and res.reason == Reason.NEAR_FIELD_INTRUSION
    assert res.evidence["points_in_near_field"] >= RZ.min_points and res.evidence["min_ttc_s"] == 0.0


def test_rotating_in_place_with_a_person_beside_holds():
    spin = Twist2D(0.0, 1.2)
    pts = person_points(0.0, NEAR_FIELD_M - 0.08, radius_m=0.05)
    res = guard().apply(make_input(pts, command=spin))
    assert res.action == Action.BRAKE and res.reason == Reason.NEAR_FIELD_INTRUSION


def test_tracked_person_in_the_near_field_still_holds():
    pts = person_points(0.0, 0.42, radius_m=0.05)
    res = guard().apply(make_input(pts, command=ZERO_TWIST, objects=(tracked(3, 0.0, 0.42),)))
    assert res.action == Action.BRAKE and res.reason == Reason.NEAR_FIELD_INTRUSION


def test_person_just_outside_the_near_field_does_not_hold_a_stopped_robot():
    pts = person_points(0.0, NEAR_FIELD_M + 0.1, radius_m=0.05)
    assert guard().apply(make_input(pts, command=ZERO_TWIST)).action == Action.PASS


def test_self_filter_radius_ignores_returns_from_the_robot_body():
    body = person_points(0.0, 0.0, radius_m=0.1)
    assert guard().apply(make_input(body, command=ZERO_TWIST)).action == Action.BRAKE
    assert guard(self_filter_radius_m=0.12).apply(make_input(body, command=ZERO_TWIST)).action == Action.PASS


# --- the guard: hold ----------------------------------------------------------------------------------

def test_hold_persists_until_clear_for_the_release_delay():
    g = guard(release_delay_s=0.3)
    person = with_points(corridor(), person_points(1.0, 0.0))
    assert g.apply(make_input(person, time_s=10.0)).action == Action.BRAKE
    first_clear = g.apply(make_input(time_s=10.25))
    assert (first_clear.action, first_clear.reason) == (Action.BRAKE, Reason.HOLDING)
    assert first_clear.evidence["hold_remaining_s"] == pytest.approx(0.3)
    held = g.apply(make_input(time_s=10.5))  # clear for 0.25 s < 0.3 s
    assert (held.action, held.reason) == (Action.BRAKE, Reason.HOLDING) and held.command == ZERO_TWIST
    released = g.apply(make_input(time_s=10.75))  # clear for 0.5 s
    assert released.action == Action.PASS and not g.holding


def test_a_new_trigger_during_the_hold_restarts_the_release_period():
    g = guard(release_delay_s=0.3)
    person = with_points(corridor(), person_points(1.0, 0.0))
    g.apply(make_input(person, time_s=10.0))
    g.apply(make_input(time_s=10.25))
    assert g.apply(make_input(person, time_s=10.5)).reason == Reason.UNREGISTERED_POINTS_IN_ZONE
    assert g.apply(make_input(time_s=10.75)).reason == Reason.HOLDING  # clear since 10.75 only
    assert g.apply(make_input(time_s=11.0)).reason == Reason.HOLDING
    assert g.apply(make_input(time_s=11.25)).action == Action.PASS


def test_bad_input_during_the_hold_restarts_the_release_period():
    g = guard(release_delay_s=0.3)
    g.apply(make_input(person_points(1.0, 0.0), time_s=10.0))
    g.apply(make_input(time_s=10.25))
    assert g.apply(make_input(None, time_s=10.5)).action == Action.STOP
    assert g.apply(make_input(time_s=10.75)).reason == Reason.HOLDING
    assert g.apply(make_input(time_s=11.0)).reason == Reason.HOLDING
    assert g.apply(make_input(time_s=11.25)).action == Action.PASS


def test_zero_release_delay_releases_on_the_first_clear_frame():
    g = guard(release_delay_s=0.0)
    g.apply(make_input(person_points(1.0, 0.0), time_s=10.0))
    assert g.apply(make_input(time_s=10.1)).action == Action.PASS


def test_reset_forgets_the_hold():
    g = guard()
    g.apply(make_input(person_points(1.0, 0.0), time_s=10.0))
    assert g.holding
    g.reset()
    assert not g.holding and g.apply(make_input(time_s=1.0)).action == Action.PASS


def test_time_running_backwards_stops():
    g = guard()
    g.apply(make_input(time_s=10.0))
    res = g.apply(make_input(time_s=9.0))
    assert res.action == Action.STOP and res.reason == Reason.TIME_WENT_BACKWARDS


# --- the guard: release checks the planned motion ------------------------------------------------------

AHEAD = person_points(1.0, 0.0, radius_m=0.05)  # unregistered, 0.95 to 1.05 m straight ahead


def plan_at(speed_mps: float, n: int = 16, dt_s: float = 0.2) -> Trajectory:
    """A straight plan at ``speed_mps`` (the last pose has speed 0, as from_xy gives)."""
    return Trajectory.from_xy(np.column_stack([np.arange(n) * speed_mps * dt_s, np.zeros(n)]), dt_s)


def held_at_rest(g: ReflexZoneGuard, time_s: float = T0) -> None:
    """Trigger ``g`` while driving at 1 m/s into AHEAD; the robot then stands (zero command and odometry)."""
    res = g.apply(make_input(AHEAD, time_s=time_s))
    assert res.action == Action.BRAKE and res.reason == Reason.UNREGISTERED_POINTS_IN_ZONE and g.holding


def at_rest(time_s: float, trajectory, points=AHEAD, **kw):
    return make_input(points, time_s=time_s, command=ZERO_TWIST, measured=ZERO_TWIST, trajectory=trajectory, **kw)


def test_a_held_robot_at_rest_stays_braked_while_its_plan_would_drive_into_points_ahead():
    g = guard(release_delay_s=0.3)
    held_at_rest(g)
    for k in range(1, 31):  # 3 s at 10 Hz, ten times the release delay
        res = g.apply(at_rest(T0 + 0.1 * k, plan_at(1.0)))
        assert res.action == Action.BRAKE, k
        assert res.reason in (Reason.HOLDING, Reason.UNREGISTERED_POINTS_IN_ZONE)
        assert res.command == ZERO_TWIST and res.speed_limit_mps == 0.0
        assert res.evidence["v_release_check"] == pytest.approx(1.0)  # the zone reaches 1.5 m, past the points
        assert res.evidence["v_used"] == 0.0  # the robot's own speed
    assert g.holding


def test_a_held_robot_at_rest_releases_when_its_plan_is_too_slow_to_reach_the_points():
    g = guard(release_delay_s=0.3)
    held_at_rest(g)
    first_clear = g.apply(at_rest(T0 + 0.25, plan_at(0.2)))  # zone 0.2 m/s * 1.5 s = 0.3 m: clear
    assert (first_clear.action, first_clear.reason) == (Action.BRAKE, Reason.HOLDING)
    assert first_clear.evidence["v_release_check"] == pytest.approx(0.2)
    assert first_clear.evidence["v_used"] == 0.0
    assert first_clear.evidence["points_in_zone"] == 0
    assert g.apply(at_rest(T0 + 0.5, plan_at(0.2))).reason == Reason.HOLDING  # clear for 0.25 s < 0.3 s
    released = g.apply(at_rest(T0 + 0.75, plan_at(0.2)))  # clear for 0.5 s
    assert released.action == Action.PASS and not g.holding


def test_a_held_robot_at_rest_without_a_plan_releases_as_before():
    g = guard(release_delay_s=0.3)
    held_at_rest(g)
    first_clear = g.apply(at_rest(T0 + 0.25, None))
    assert (first_clear.action, first_clear.reason) == (Action.BRAKE, Reason.HOLDING)
    assert first_clear.evidence["v_release_check"] == 0.0 and first_clear.evidence["v_used"] == 0.0
    assert g.apply(at_rest(T0 + 0.5, None)).reason == Reason.HOLDING
    assert g.apply(at_rest(T0 + 0.75, None)).action == Action.PASS and not g.holding


def test_the_planned_speed_rule_does_not_brake_a_robot_that_is_not_holding():
    res = guard().apply(at_rest(T0, plan_at(1.0)))
    assert res.action == Action.PASS and res.reason == Reason.CLEAR
    assert res.evidence["v_release_check"] == 0.0 and res.evidence["v_used"] == 0.0


def test_the_planned_speed_rule_ends_with_the_hold():
    g = guard(release_delay_s=0.3)
    held_at_rest(g)
    for t in (0.25, 0.5, 0.75):
        g.apply(at_rest(T0 + t, plan_at(0.2)))
    assert not g.holding
    res = g.apply(at_rest(T0 + 1.0, plan_at(1.0)))  # released: a fast plan no longer widens the zone
    assert res.action == Action.PASS and res.evidence["v_release_check"] == 0.0


def test_the_release_check_uses_the_fastest_speed_within_the_horizon_capped_at_max_speed():
    times = np.arange(16) * 0.2
    n = times.size

    def plan(speeds):
        return Trajectory(np.column_stack([np.cumsum(speeds) * 0.2, np.zeros(n), np.zeros(n)]), times,
                          np.asarray(speeds, dtype=float))

    slow_then_fast = np.where(times <= RZ.horizon_s, 0.2, 1.0)  # fast only beyond the horizon
    too_fast = np.full(n, 3.0 * ROBOT.max_speed_mps)
    for speeds, expected in ((slow_then_fast, 0.2), (too_fast, ROBOT.max_speed_mps)):
        g = guard()
        held_at_rest(g)
        res = g.apply(at_rest(T0 + 0.1, plan(speeds), points=corridor()))
        assert res.evidence["v_release_check"] == pytest.approx(expected)


def test_a_held_robot_at_rest_does_not_check_predicted_contact_at_the_planned_speed():
    # a tracked person standing 1.2 m ahead, on the plan: registered, so the zone ignores their points, and
    # the predicted-contact check keeps the robot's own speed (0 here): they are the planner's to pass
    person = (tracked(5, 1.2, 0.0, radius_m=0.3),)
    pts = person_points(1.2, 0.0, radius_m=0.2)
    g = guard(release_delay_s=0.3)
    held_at_rest(g)
    for t in (0.25, 0.5):
        res = g.apply(at_rest(T0 + t, plan_at(1.0), points=pts, objects=person))
        assert res.reason == Reason.HOLDING and res.evidence["v_release_check"] == pytest.approx(1.0)
        assert res.evidence["points_registered_in_zone"] == 12 and "predicted_min_gap_m" not in res.evidence
    assert g.apply(at_rest(T0 + 0.75, plan_at(1.0), points=pts, objects=person)).action == Action.PASS
    # the same person while driving at 1 m/s: the predicted-contact check brakes
    res = guard().apply(make_input(pts, objects=person))
    assert res.action == Action.BRAKE and res.reason == Reason.PREDICTED_CONTACT


def test_evidence_always_reports_the_release_check_speed():
    assert guard().apply(make_input()).evidence["v_release_check"] == 0.0
    g = guard()
    res = g.apply(make_input(AHEAD))
    assert res.action == Action.BRAKE and res.evidence["v_release_check"] == 0.0  # not holding before it


# --- the guard: injection -----------------------------------------------------------------------------

def test_injection_cost_rises_as_time_to_collision_falls():
    pts = with_points(person_points(0.7, 0.0, radius_m=0.02), person_points(1.0, 0.0, radius_m=0.02),
                      person_points(1.3, 0.0, radius_m=0.02))
    res = guard().apply(make_input(pts, command=Twist2D(1.0, 0.0)))
    inj = res.injection
    assert inj is not None
    order = np.argsort(inj.points_xy[:, 0])
    costs = inj.costs[order]
    assert np.all(np.diff(costs) <= 0.0) and costs[0] > costs[-1]
    # cost = max * clip(1 - ttc/T, 0.25, 1), ttc = x / v
    ttc = inj.points_xy[order, 0] / 1.0
    assert costs == pytest.approx(COSTMAP.reflex_cost_max * np.clip(1.0 - ttc / RZ.horizon_s, 0.25, 1.0))


def test_time_to_collision_counts_the_angle_turned_past_half_a_turn():
    v, w, th = 1.0, 3.0, 4.0  # sweep 4.5 rad; the point lies 4 rad along the path, behind the robot
    r = v / w
    p = np.array([[r * math.sin(th), r * (1 - math.cos(th)), 0.5]] * 3)
    res = guard().apply(make_input(p, command=Twist2D(v, w)))
    assert res.action == Action.BRAKE
    assert res.evidence["min_ttc_s"] == pytest.approx(th / w)  # arc length r*theta at speed v


def test_injection_gives_near_field_points_the_maximum_cost():
    res = guard().apply(make_input(person_points(0.3, 0.0, radius_m=0.05), command=ZERO_TWIST))
    assert res.injection is not None
    assert np.all(res.injection.costs == COSTMAP.reflex_cost_max)


def test_injection_is_thinned_to_max_points_keeping_the_soonest():
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(0.6, 1.5, 3000), rng.uniform(-0.35, 0.35, 3000)])
    res = guard(max_inject_points=20).apply(make_input(pts))
    inj = res.injection
    assert inj is not None and len(inj.costs) == 20 and inj.points_xy.shape == (20, 2)
    assert inj.points_xy[:, 0].min() == pytest.approx(pts[:, 0].min())
    assert inj.costs.max() == pytest.approx(COSTMAP.reflex_cost_max * (1 - pts[:, 0].min() / RZ.horizon_s))


def test_injection_thinning_spreads_the_points_over_the_offenders():
    rng = np.random.default_rng(4)
    dense = np.column_stack([rng.normal(0.7, 0.02, 3000), rng.normal(0.0, 0.02, 3000)])
    other = np.column_stack([rng.normal(1.2, 0.02, 50), rng.normal(0.25, 0.02, 50)])
    res = guard(max_inject_points=20).apply(make_input(np.vstack([dense, other])))
    inj = res.injection
    assert inj is not None and len(inj.costs) <= 20
    # not all 20 discs on the nearest cluster: the farther intruder gets cost too
    assert np.any(np.hypot(inj.points_xy[:, 0] - 1.2, inj.points_xy[:, 1] - 0.25) < 0.1)


# --- the guard: bad input -----------------------------------------------------------------------------

def _nan_point():
    p = corridor()
    p[5, 1] = math.nan
    return p


BAD_INPUTS = {
    "no cloud": ({"points": None}, Reason.NO_POINTS),
    "stale cloud": ({"points_age_s": IC.max_points_age_s + 0.05}, Reason.STALE_POINTS),
    "stale odometry": ({"odom_age_s": IC.max_odom_age_s + 0.05}, Reason.STALE_ODOMETRY),
    "nan point": ({"points": _nan_point()}, Reason.NONFINITE_POINTS),
    "nan command": ({"command": Twist2D(math.nan, 0.0), "measured": Twist2D(1.0, 0.0)},
                    Reason.NONFINITE_COMMAND),
    "inf measured": ({"measured": Twist2D(1.0, math.inf)}, Reason.NONFINITE_ODOMETRY),
    "flat cloud": ({"points": np.zeros(12)}, Reason.MALFORMED_INPUT),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_stops_with_its_own_reason(case):
    kw, reason = BAD_INPUTS[case]
    res = guard().apply(make_input(**kw))
    assert res.action == Action.STOP and res.reason == reason
    assert res.speed_limit_mps == 0.0 and res.command == ZERO_TWIST


def test_bad_input_reasons_are_distinct():
    reasons = [r for _, r in BAD_INPUTS.values()]
    assert len(set(reasons)) == len(reasons)


def test_registered_mask_of_the_wrong_length_is_malformed():
    res = guard().apply(make_input(registered_mask=np.zeros(3, dtype=bool)))
    assert res.action == Action.STOP and res.reason == Reason.MALFORMED_INPUT


def test_dropping_non_finite_points_when_allowed_counts_them():
    pts = with_points(_nan_point(), person_points(1.0, 0.0))
    mask = np.zeros(len(pts), dtype=bool)
    res = ReflexZoneGuard(RZ, ROBOT, COSTMAP, dataclasses.replace(IC, drop_nonfinite_points=True)).apply(make_input(pts, registered_mask=mask))
    assert res.action == Action.BRAKE and res.evidence["n_dropped_nonfinite"] == 1
    mask[-12:] = True  # the mask still lines up with the points after the drop
    rz = dataclasses.replace(RZ, known_object_margin_m=0.0, predict_contacts=False)  # the mask explains the ring
    res = ReflexZoneGuard(rz, ROBOT, COSTMAP, dataclasses.replace(IC, drop_nonfinite_points=True)).apply(
        make_input(pts, registered_mask=mask, objects=(tracked(1, 1.0, 0.0, radius_m=0.05),)))
    assert res.action == Action.PASS


def test_an_unexpected_exception_stops_with_guard_error():
    g = guard()

    def boom(*a, **k):
        raise RuntimeError("bug")

    g._scan = boom  # type: ignore[method-assign]
    res = g.apply(make_input())
    assert res.action == Action.STOP and res.reason == Reason.GUARD_ERROR
    assert res.evidence["error"] == "RuntimeError"


def test_garbage_input_object_never_raises():
    res = guard().apply("not an input")  # type: ignore[arg-type]
    assert res.action == Action.STOP
