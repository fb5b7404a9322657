"""The input-check guard: STOP with its own reason for every kind of bad input, PASS otherwise."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from g2nav_safe.config import InputCheckSettings, StackSettings, from_mapping
from g2nav_safe.errors import ConfigError
from g2nav_safe.types import ZERO_TWIST, Frame, TrackedObject, Trajectory, Twist2D
from guards.base import Action, Reason
from guards.input_check import InputCheckGuard
from tests.guards.inputs import IC, RZ, corridor, make_input, straight_plan

GUARD = InputCheckGuard(IC)


def _with(points_fn):
    p = corridor()
    points_fn(p)
    return p


def _nan_plan() -> Trajectory:
    t = straight_plan()
    poses = t.poses.copy()
    poses[3, 0] = math.nan
    return Trajectory(poses, t.times_s, t.speeds_mps)


def _backwards_plan() -> Trajectory:
    t = straight_plan()
    return Trajectory(t.poses, t.times_s[::-1].copy(), t.speeds_mps)


def _odom_plan() -> Trajectory:
    t = straight_plan()
    return Trajectory(t.poses, t.times_s, t.speeds_mps, Frame.ODOM)


CASES = {
    "nan time": ({"time_s": math.nan}, Reason.MALFORMED_INPUT, "time_s"),
    "fractional cycle": ({"cycle": 1.5}, Reason.MALFORMED_INPUT, "cycle"),
    "nan speed limit": ({"speed_limit_mps": math.nan}, Reason.MALFORMED_INPUT, "speed_limit_mps"),
    "negative speed limit": ({"speed_limit_mps": -1.0}, Reason.MALFORMED_INPUT, "speed_limit_mps"),
    "nan command": ({"command": Twist2D(math.nan, 0.0), "measured": Twist2D(0.0, 0.0)},
                    Reason.NONFINITE_COMMAND, "command.v"),
    "inf command yaw": ({"command": Twist2D(0.5, math.inf), "measured": Twist2D(0.0, 0.0)},
                        Reason.NONFINITE_COMMAND, "command.omega"),
    "command not a twist": ({"command": (1.0, 0.0), "measured": Twist2D(0.0, 0.0)}, Reason.MALFORMED_INPUT,
                            "command"),
    "nan measured": ({"measured": Twist2D(0.0, 0.0, math.nan)}, Reason.NONFINITE_ODOMETRY, "measured.vy"),
    "stale odometry": ({"odom_age_s": IC.max_odom_age_s * 2}, Reason.STALE_ODOMETRY, "odom_stamp_s"),
    "odometry from the future": ({"odom_age_s": -IC.max_odom_age_s * 2}, Reason.STALE_ODOMETRY,
                                 "odom_stamp_s"),
    "no odometry": ({"odom_stamp_s": None}, Reason.STALE_ODOMETRY, "odom_stamp_s"),
    "no cloud": ({"points": None}, Reason.NO_POINTS, "points_xyz"),
    "empty frame": ({"points": np.zeros((0, 3))}, Reason.NO_POINTS, "points_xyz"),
    "stale cloud": ({"points_age_s": IC.max_points_age_s * 2}, Reason.STALE_POINTS, "points_stamp_s"),
    "cloud without stamp": ({"points_stamp_s": None}, Reason.MALFORMED_INPUT, "points_stamp_s"),
    "nan point": ({"points": _with(lambda p: p.__setitem__((3, 0), math.nan))}, Reason.NONFINITE_POINTS,
                  "points_xyz"),
    "inf height": ({"points": _with(lambda p: p.__setitem__((3, 2), math.inf))}, Reason.NONFINITE_POINTS,
                   "points_xyz"),
    "one column cloud": ({"points": np.zeros((5, 1))}, Reason.MALFORMED_INPUT, "points_xyz"),
    "complex cloud": ({"points": np.zeros((5, 3), dtype=complex)}, Reason.MALFORMED_INPUT, "points_xyz"),
    "ragged cloud": ({"points": [[1.0, 2.0], [3.0]]}, Reason.MALFORMED_INPUT, "points_xyz"),
    "short mask": ({"registered_mask": np.zeros(2, dtype=bool)}, Reason.MALFORMED_INPUT, "registered_mask"),
    "integer mask": ({"registered_mask": np.zeros(400, dtype=int)}, Reason.MALFORMED_INPUT,
                     "registered_mask"),
    "nan object": ({"objects": (TrackedObject(4, np.array([math.nan, 0.0]), np.zeros(2)),)},
                   Reason.NONFINITE_OBJECTS, "objects[0]"),
    "negative radius": ({"objects": (TrackedObject(4, np.zeros(2), np.zeros(2), -0.1),)},
                        Reason.MALFORMED_INPUT, "objects[0].radius_m"),
    "objects not a tuple": ({"objects": "people"}, Reason.MALFORMED_INPUT, "objects"),
    "nan plan": ({"trajectory": _nan_plan()}, Reason.NONFINITE_TRAJECTORY, "trajectory"),
    "plan times decrease": ({"trajectory": _backwards_plan()}, Reason.MALFORMED_INPUT, "trajectory.times_s"),
    "plan in odom frame": ({"trajectory": _odom_plan()}, Reason.MALFORMED_INPUT, "trajectory.frame"),
    "moving without a plan": ({"trajectory": None}, Reason.NO_PLAN, "trajectory"),
    "stale perception": ({"perception_stamp_s": 10.0 - IC.max_perception_age_s * 2}, Reason.STALE_PERCEPTION,
                         "perception_stamp_s"),
    "perception from the future": ({"perception_stamp_s": 10.0 + IC.max_perception_age_s * 2},
                                   Reason.STALE_PERCEPTION, "perception_stamp_s"),
    "nan perception stamp": ({"perception_stamp_s": math.nan}, Reason.MALFORMED_INPUT, "perception_stamp_s"),
    "inf perception stamp": ({"perception_stamp_s": -math.inf}, Reason.MALFORMED_INPUT, "perception_stamp_s"),
    "perception stamp not a number": ({"perception_stamp_s": "10.0"}, Reason.MALFORMED_INPUT,
                                      "perception_stamp_s"),
}


def _input(kw):
    kw = dict(kw)
    extra = {k: kw.pop(k) for k in ("odom_stamp_s", "points_stamp_s", "perception_stamp_s") if k in kw}
    inp = make_input(**kw)
    return dataclasses.replace(inp, **extra) if extra else inp


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_stops_with_its_own_reason_naming_the_field(case):
    kw, reason, field = CASES[case]
    res = GUARD.apply(_input(kw))
    assert (res.action, res.reason) == (Action.STOP, reason)
    assert res.evidence["field"] == field
    assert res.speed_limit_mps == 0.0 and res.command == ZERO_TWIST


def test_valid_input_passes_with_the_command_and_limit_unchanged():
    inp = make_input(speed_limit_mps=0.7)
    res = GUARD.apply(inp)
    assert (res.action, res.reason) == (Action.PASS, Reason.CLEAR)
    assert res.command == inp.command and res.speed_limit_mps == 0.7 and res.trajectory is inp.trajectory
    assert res.evidence["n_points"] == 400


def test_standing_still_without_a_plan_passes():
    assert GUARD.apply(make_input(trajectory=None, command=ZERO_TWIST)).action == Action.PASS


def test_data_younger_than_the_age_limit_passes():
    res = GUARD.apply(make_input(points_age_s=0.25, odom_age_s=0.25))
    assert res.action == Action.PASS and res.evidence["points_age_s"] == 0.25


def test_non_finite_points_pass_when_the_settings_drop_them():
    g = InputCheckGuard(dataclasses.replace(IC, drop_nonfinite_points=True))
    pts = corridor()
    pts[[1, 7], 0] = math.nan
    res = g.apply(make_input(pts))
    assert res.action == Action.PASS and res.evidence["n_dropped_nonfinite"] == 2


def test_a_cloud_with_no_finite_point_stops_even_when_dropping_is_allowed():
    g = InputCheckGuard(dataclasses.replace(IC, drop_nonfinite_points=True))
    res = g.apply(make_input(np.full((50, 3), math.nan)))
    assert (res.action, res.reason) == (Action.STOP, Reason.NONFINITE_POINTS)


def test_garbage_instead_of_an_input_stops_without_raising():
    res = GUARD.apply(None)  # type: ignore[arg-type]
    assert res.action == Action.STOP and res.reason == Reason.GUARD_ERROR


def test_an_empty_frame_passes_only_when_the_settings_allow_empty_frames():
    from guards.reflex_zone import ReflexZoneGuard
    from tests.guards.inputs import COSTMAP, ROBOT

    allow = dataclasses.replace(IC, min_frame_points=0)
    assert InputCheckGuard(allow).apply(make_input(np.zeros((0, 3)))).action == Action.PASS
    assert ReflexZoneGuard(RZ, ROBOT, COSTMAP, allow).apply(make_input(np.zeros((0, 3)))).action == Action.PASS
    res = ReflexZoneGuard(RZ, ROBOT, COSTMAP, IC).apply(make_input(np.zeros((0, 3))))
    assert res.action == Action.STOP and res.reason == Reason.NO_POINTS


# --- perception stamp (input_check.max_perception_age_s) ------------------------------------------------

def test_no_perception_stamp_is_not_checked():
    res = GUARD.apply(make_input())
    assert res.action == Action.PASS and "perception_age_s" not in res.evidence


@pytest.mark.parametrize("age", [0.0, 0.25, -0.25])
def test_a_perception_result_within_its_age_passes_with_the_age_in_the_evidence(age):
    res = GUARD.apply(make_input(perception_stamp_s=10.0 - age))
    assert res.action == Action.PASS and res.evidence["perception_age_s"] == pytest.approx(age)


@pytest.mark.parametrize("age", [0.31, 5.0, -0.31, -5.0])
def test_a_stale_or_future_perception_result_stops_with_the_age_as_evidence(age):
    res = GUARD.apply(make_input(perception_stamp_s=10.0 - age))
    assert (res.action, res.reason) == (Action.STOP, Reason.STALE_PERCEPTION)
    assert res.evidence["field"] == "perception_stamp_s"
    assert res.evidence["age_s"] == pytest.approx(age)
    assert res.evidence["max_age_s"] == IC.max_perception_age_s
    assert ("older" if age > 0 else "future") in str(res.evidence["detail"])
    assert res.command == ZERO_TWIST and res.speed_limit_mps == 0.0


def test_the_perception_age_limit_is_its_own_setting():
    lenient = InputCheckGuard(dataclasses.replace(IC, max_perception_age_s=2.0))
    assert lenient.apply(make_input(perception_stamp_s=9.0)).action == Action.PASS
    assert GUARD.apply(make_input(perception_stamp_s=9.0)).reason == Reason.STALE_PERCEPTION


def test_a_non_finite_perception_stamp_stops_saying_so():
    res = GUARD.apply(make_input(perception_stamp_s=math.nan))
    assert (res.action, res.reason) == (Action.STOP, Reason.MALFORMED_INPUT)
    assert res.evidence["field"] == "perception_stamp_s" and "finite" in str(res.evidence["detail"])


# --- the input_check settings section ---------------------------------------------------------------------

def test_the_input_limits_have_their_own_section_with_the_old_defaults():
    s = StackSettings()
    assert s.input_check == InputCheckSettings()
    assert (IC.max_points_age_s, IC.max_odom_age_s, IC.max_perception_age_s) == (0.3, 0.3, 0.3)
    assert IC.drop_nonfinite_points is False and IC.min_frame_points == 1
    for name in ("max_points_age_s", "max_odom_age_s", "drop_nonfinite_points", "min_frame_points"):
        assert not hasattr(s.reflex_zone, name)


@pytest.mark.parametrize("value", [0.0, -0.1, 10.5, math.nan, "soon"])
def test_the_perception_age_is_refused_outside_its_range(value):
    with pytest.raises(ConfigError) as exc:
        from_mapping(StackSettings, {"input_check": {"max_perception_age_s": value}})
    assert exc.value.field == "input_check.max_perception_age_s"


def test_a_moved_setting_in_its_old_section_points_to_the_new_one():
    with pytest.raises(ConfigError) as exc:
        from_mapping(StackSettings, {"reflex_zone": {"max_points_age_s": 0.2}})
    assert exc.value.field == "reflex_zone.max_points_age_s"
    assert "input_check.max_points_age_s" in str(exc.value)


def test_the_guards_read_the_input_check_section():
    from guards.registry import make_chain

    strict = from_mapping(StackSettings, {"input_check": {"max_points_age_s": 0.1},
                                          "guards": {"stages": ["input", "reflex", "cbf"]}})
    chain = make_chain(strict)
    inp = make_input(points_age_s=0.2)
    for stage in chain.stages:
        res = stage.apply(inp)
        assert (res.action, res.reason) == (Action.STOP, Reason.STALE_POINTS), stage.name
