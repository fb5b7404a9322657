"""The near-field motion rule: unregistered near-field points hold only the motions that sweep them.

A circular footprint turning in place covers no new ground, so structure beside the robot
(outside footprint + ``swept_clearance_m``) no longer forbids the turn; a motion that drives
at the structure still brakes, and tracked people in the near field still hold every motion.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.types import ZERO_TWIST, Twist2D
from guards.base import Action, Reason
from guards.chain import GuardChain
from guards.reflex_zone import NUMPY_OPS, ReflexZoneGuard, swept_contains, zone_sweep
from tests.guards.inputs import COSTMAP, NEAR_FIELD_M, ROBOT, RZ, T0, make_input, tracked, wall_points

TURN = Twist2D(0.0, 0.75)
SWEPT_M = ROBOT.footprint_radius_m + RZ.swept_clearance_m


def _guard(**robot: float) -> ReflexZoneGuard:
    return ReflexZoneGuard(RZ, dataclasses.replace(ROBOT, **robot) if robot else ROBOT, COSTMAP)


def _wall_right(gap_m: float) -> np.ndarray:
    """A wall along x on the robot's right, ``gap_m`` from the centre."""
    return wall_points(-gap_m, -3.0, 3.0, 400)


def _wall_ahead(gap_m: float) -> np.ndarray:
    ys = np.linspace(-3.0, 3.0, 400)
    return np.column_stack([np.full(ys.size, gap_m), ys, np.full(ys.size, 0.5)])


def test_the_settings_leave_a_band_between_the_swept_disc_and_the_near_field():
    assert ROBOT.footprint_radius_m < SWEPT_M < NEAR_FIELD_M


@pytest.mark.parametrize("gap_m", [0.42, 0.45, 0.49])
def test_a_turn_in_place_beside_a_wall_in_the_near_field_passes(gap_m):
    pts = _wall_right(gap_m)
    res = _guard().apply(make_input(pts, command=TURN, measured=ZERO_TWIST))
    assert res.action == Action.PASS, res.evidence
    assert res.evidence["points_in_near_field_unswept"] > 0
    assert res.evidence["points_in_near_field"] == 0


def test_a_turn_in_place_with_structure_inside_the_swept_disc_brakes():
    pts = _wall_right(SWEPT_M - 0.02)
    res = _guard().apply(make_input(pts, command=TURN, measured=ZERO_TWIST))
    assert res.action == Action.BRAKE and res.reason == Reason.NEAR_FIELD_INTRUSION


def test_a_tracked_person_in_the_near_field_still_holds_a_turn_in_place():
    x, y = 0.0, 0.46  # in the near field, outside the swept disc
    pts = np.column_stack([np.full(4, x), np.full(4, y), np.full(4, 0.8)])
    res = _guard().apply(make_input(pts, command=TURN, measured=ZERO_TWIST,
                                    objects=(tracked(3, x, y, 0.1),), registered_mask=np.ones(4, dtype=bool)))
    assert res.action == Action.BRAKE and res.reason == Reason.NEAR_FIELD_INTRUSION


def test_driving_along_a_wall_in_the_near_field_passes_and_driving_into_it_brakes():
    along = _guard().apply(make_input(_wall_right(0.45), command=Twist2D(0.5, 0.0), measured=Twist2D(0.5, 0.0)))
    assert along.action == Action.PASS, along.evidence
    into = _guard().apply(make_input(_wall_ahead(0.45), command=Twist2D(0.3, 0.0), measured=Twist2D(0.3, 0.0)))
    assert into.action == Action.BRAKE


def test_turning_towards_a_wall_beside_the_robot_brakes():
    # a right arc at 0.5 m/s sweeps the footprint into the wall on the right
    res = _guard().apply(make_input(_wall_right(0.45), command=Twist2D(0.5, -1.0), measured=Twist2D(0.5, -1.0)))
    assert res.action == Action.BRAKE


def test_backing_away_from_a_wall_ahead_passes_and_backing_into_one_brakes():
    g = _guard(max_reverse_mps=0.5)
    away = g.apply(make_input(_wall_ahead(0.45), command=Twist2D(-0.3, 0.0), measured=ZERO_TWIST))
    assert away.action == Action.PASS, away.evidence
    into = _guard(max_reverse_mps=0.5).apply(make_input(_wall_ahead(-0.45), command=Twist2D(-0.3, 0.0),
                                                        measured=ZERO_TWIST))
    assert into.action == Action.BRAKE


def test_a_held_guard_lets_a_turn_in_place_through_at_speed_zero_and_not_a_drive():
    g = _guard()
    wall = _wall_ahead(0.45)
    first = g.apply(make_input(wall, command=Twist2D(0.3, 0.0), measured=Twist2D(0.3, 0.0)))
    assert first.action == Action.BRAKE and g.holding
    # held: the release check uses the plan's speed, which runs into the wall, so a drive stays held
    drive = g.apply(make_input(wall, time_s=T0 + 0.1, command=Twist2D(0.1, 0.0), measured=ZERO_TWIST))
    assert drive.action == Action.BRAKE
    turn = g.apply(make_input(wall, time_s=T0 + 0.2, command=TURN, measured=ZERO_TWIST))
    assert turn.action == Action.LIMIT and turn.reason == Reason.ROTATE_ONLY
    assert turn.speed_limit_mps == 0.0 and turn.command == TURN
    assert g.holding  # turning does not release the hold
    # the chain lets the turn through unchanged
    chain = GuardChain([_guard()], brake_decel_mps2=ROBOT.max_decel_mps2)
    chain.stages[0]._holding = True
    out = chain.apply(make_input(wall, command=TURN, measured=ZERO_TWIST))
    assert out.action == Action.LIMIT and out.command == TURN


def test_a_held_guard_still_brakes_a_turn_with_structure_inside_the_swept_disc():
    g = _guard()
    wall = _wall_ahead(SWEPT_M - 0.03)
    assert g.apply(make_input(wall, command=Twist2D(0.3, 0.0))).action == Action.BRAKE
    res = g.apply(make_input(wall, time_s=T0 + 0.1, command=TURN, measured=ZERO_TWIST))
    assert res.action == Action.BRAKE


def test_a_clearance_at_the_near_field_margin_restores_the_old_rule():
    rz = dataclasses.replace(RZ, swept_clearance_m=RZ.near_field_margin_m)
    res = ReflexZoneGuard(rz, ROBOT, COSTMAP).apply(make_input(_wall_right(0.45), command=TURN, measured=ZERO_TWIST))
    assert res.action == Action.BRAKE and res.reason == Reason.NEAR_FIELD_INTRUSION


@pytest.mark.parametrize("ang", np.linspace(-math.pi, math.pi, 13))
def test_swept_contains_is_the_disc_alone_for_a_turn_in_place(ang):
    f, c = ROBOT.footprint_radius_m, RZ.swept_clearance_m
    sweep = zone_sweep(0.75, RZ.horizon_s)
    for rho, inside in ((f + c - 1e-6, True), (f + c + 1e-6, False)):
        x, y = rho * math.cos(ang), rho * math.sin(ang)
        assert bool(swept_contains(x, y, 0.0, 0.75, RZ.horizon_s, f, c, RZ.omega_eps, sweep, NUMPY_OPS)) is inside


def test_swept_contains_covers_the_footprint_along_a_straight_path():
    f, c = ROBOT.footprint_radius_m, RZ.swept_clearance_m
    sweep = zone_sweep(0.0, RZ.horizon_s)
    # 0.5 m/s over 1.5 s: the band reaches 0.75 m ahead, f + c either side
    assert swept_contains(0.6, f + c - 0.01, 0.5, 0.0, RZ.horizon_s, f, c, RZ.omega_eps, sweep)
    assert not swept_contains(0.6, f + c + 0.01, 0.5, 0.0, RZ.horizon_s, f, c, RZ.omega_eps, sweep)
    assert not swept_contains(-0.2, f + c - 0.01, 0.5, 0.0, RZ.horizon_s, f, c, RZ.omega_eps, sweep)


def test_the_default_settings_carry_the_clearance():
    assert StackSettings().reflex_zone.swept_clearance_m == pytest.approx(0.05)
