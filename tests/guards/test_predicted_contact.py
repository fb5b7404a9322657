"""Predicted contact with tracked objects, and the reflex guard's height band."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from g2nav_safe.types import TrackedObject, Twist2D
from guards.base import Action, Reason
from guards.predicted_contact import predicted_contact, robot_path
from guards.reflex_zone import ReflexZoneGuard
from tests.guards.inputs import COSTMAP, ROBOT, RZ, make_input, person_points

R = ROBOT.footprint_radius_m


def row(x, y, vx=0.0, vy=0.0, r=0.25):
    return np.array([[x, y, vx, vy, r]])


def test_standing_person_on_the_straight_path_is_a_contact():
    j, t, gap = predicted_contact(row(1.2, 0.0), 1.0, 0.0, 0.0, R, 0.05, 1.5)
    assert j == 0 and 0.5 < t < 0.7 and gap < 0


def test_person_crossing_into_the_path_is_a_contact_before_it_gets_there():
    # at 1 m/s each, the person from the right reaches y=0 at x=1.5 when the robot does
    j, t, _ = predicted_contact(row(1.5, -1.5, 0.0, 1.0), 1.0, 0.0, 0.0, R, 0.05, 1.5)
    assert j == 0 and t <= 1.5


def test_person_walking_alongside_with_a_gap_is_not_a_contact():
    j, t, gap = predicted_contact(row(0.5, 1.0, 1.0, 0.0), 1.0, 0.0, 0.0, R, 0.05, 1.5)
    assert j == -1 and math.isinf(t) and gap > 0.3


def test_person_that_has_crossed_already_is_not_a_contact():
    j, _, _ = predicted_contact(row(1.5, 1.0, 0.0, 1.0), 1.0, 0.0, 0.0, R, 0.05, 1.5)
    assert j == -1


def test_earliest_of_several_contacts_is_reported():
    objs = np.vstack([row(1.4, 0.0), row(0.8, 0.0)])
    j, _t, _ = predicted_contact(objs, 1.0, 0.0, 0.0, R, 0.05, 1.5)
    assert j == 1


@given(st.floats(0.1, 1.5), st.floats(-2.0, 2.0).filter(lambda w: abs(w) > 0.06), st.floats(0.1, 1.5))
def test_robot_path_matches_the_unicycle_arc(v, w, t):
    ts, xy = robot_path(v, w, 0.0, t, 9, 0.05)
    np.testing.assert_allclose(xy[:, 0], v / w * np.sin(w * ts), atol=1e-12)
    np.testing.assert_allclose(xy[:, 1], v / w * (1 - np.cos(w * ts)), atol=1e-12)


def test_guard_brakes_for_tracked_person_on_collision_course_and_releases_after():
    g = ReflexZoneGuard(RZ, ROBOT, COSTMAP)
    person = TrackedObject(3, np.array([1.5, -1.5]), np.array([0.0, 1.0]), 0.25)
    pts = person_points(1.5, -1.5)
    res = g.apply(make_input(pts, objects=(person,), registered_mask=np.ones(len(pts), bool)))
    assert res.action == Action.BRAKE and res.reason == Reason.PREDICTED_CONTACT
    assert res.evidence["contact_object_id"] == 3
    gone = TrackedObject(3, np.array([1.5, 3.0]), np.array([0.0, 1.0]), 0.25)
    pts2 = person_points(1.5, 3.0)
    later = [g.apply(make_input(pts2, time_s=10.0 + k * 0.1, objects=(gone,),
                                registered_mask=np.ones(len(pts2), bool))) for k in range(1, 6)]
    assert later[0].reason == Reason.HOLDING and later[-1].action == Action.PASS


def test_prediction_can_be_switched_off():
    g = ReflexZoneGuard(dataclasses.replace(RZ, predict_contacts=False), ROBOT, COSTMAP)
    person = TrackedObject(3, np.array([1.5, -1.5]), np.array([0.0, 1.0]), 0.25)
    pts = person_points(1.5, -1.5)
    res = g.apply(make_input(pts, objects=(person,), registered_mask=np.ones(len(pts), bool)))
    assert res.action == Action.PASS


def test_floor_and_overhead_returns_do_not_brake():
    floor = np.column_stack([np.linspace(0.2, 1.4, 50), np.zeros(50), np.full(50, 0.01)])
    ceiling = floor.copy()
    ceiling[:, 2] = COSTMAP.max_height_m + 0.5
    g = ReflexZoneGuard(RZ, ROBOT, COSTMAP)
    res = g.apply(make_input(np.vstack([floor, ceiling]), command=Twist2D(1.0, 0.0)))
    assert res.action == Action.PASS and res.evidence["n_outside_height_band"] == 100
    body = floor.copy()
    body[:, 2] = 0.8
    assert ReflexZoneGuard(RZ, ROBOT, COSTMAP).apply(make_input(body)).action == Action.BRAKE
