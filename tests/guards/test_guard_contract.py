"""The guard contract, checked with hypothesis on every registered guard.

Every name in :func:`guards.registry.available_guards` is built with
``make_guard(name, StackSettings())`` and must satisfy, on random scenes (a corridor
cloud, clutter, tracked people, random commands, measured twists and speed limits):

1. **No speed-up.** ``|v|`` and ``|vy|`` of the result's command are at most those of the
   input command, its speed is at most the input's speed limit, and so is the result's
   ``speed_limit_mps``. Precondition, as the chain guarantees: the input command is
   already within the input speed limit (the chain limits it before each stage).
2. **Idempotence.** Letting a guard's output command through the guard again gives the
   same command: ``guard(x').command == guard(x).command`` with ``x'`` equal to ``x`` but
   for ``command = guard(x).command``. Two forms:

   * a *fresh instance* for each application. This is the meaningful form for every guard,
     stateful or not: it asks whether the decision, as a function of the input, is a
     projection (a filter that changes what it already let through would not be one).
   * the *same instance* again at the same ``time_s``. For a stateful guard (the reflex
     guard's hold) the state may change on the first call (a trigger starts a hold), so
     the second call sees another state; at the same instant it must still give the same
     command (a hold cannot be released without time passing). The CBF filter's second
     call reuses the cycle's constraint set.
3. **Bad input stops.** A NaN or infinite command, measured twist, point or tracked
   object, a NaN time, a negative speed limit, stale points or stale odometry (past the
   allowed age, or from the future) give STOP with a zero command. (The trajectory is
   checked by the input stage; the other guards read no trajectory field that could
   move the robot.)

The CBF filter's barrier condition along closed-loop rollouts is in
``tests/guards/test_cbf_qp.py`` (closed loop).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from g2nav_safe.config import StackSettings
from g2nav_safe.types import ZERO_TWIST, TrackedObject, Twist2D
from guards.base import Action, GuardInput
from guards.chain import limit_command
from guards.registry import available_guards, make_guard
from tests.guards.inputs import T0, corridor, person_points, straight_plan

SETTINGS = StackSettings()
NAMES = available_guards()
TOL = 1e-9


def test_every_known_guard_is_in_the_suite():
    assert set(NAMES) >= {"input", "reflex", "cbf"}


coord = st.floats(-4.0, 4.0)


@st.composite
def scenes(draw: st.DrawFn) -> GuardInput:
    """A valid, fresh input: corridor walls, clutter, tracked people, a command within the limit."""
    clouds = [corridor()]
    for _ in range(draw(st.integers(0, 3))):  # clutter: small rings of returns
        x, y = draw(st.floats(0.3, 4.0)), draw(st.floats(-1.8, 1.8))
        clouds.append(person_points(x, y, n=draw(st.integers(3, 16)), radius_m=draw(st.floats(0.02, 0.3))))
    objects = []
    for i in range(draw(st.integers(0, 3))):
        x, y = draw(st.floats(-3.0, 5.0)), draw(st.floats(-2.0, 2.0))
        if math.hypot(x, y) < 0.3:
            x += 1.0
        vel = np.array([draw(st.floats(-1.5, 1.5)), draw(st.floats(-1.5, 1.5))])
        objects.append(TrackedObject(i, np.array([x, y]), vel, draw(st.floats(0.1, 0.4))))
        if draw(st.booleans()):
            clouds.append(person_points(x, y, n=12, radius_m=0.15))
    cmd = Twist2D(draw(st.floats(-0.5, 1.5)), draw(st.floats(-2.0, 2.0)),
                  draw(st.sampled_from([0.0, 0.0, 0.4, -0.4])))
    limit = draw(st.sampled_from([math.inf, 0.0, 0.3, 0.7, 1.0]))
    measured = Twist2D(draw(st.floats(0.0, 1.2)), draw(st.floats(-1.5, 1.5)), 0.0)
    return GuardInput(time_s=T0, cycle=draw(st.integers(1, 10_000)), points_xyz=np.vstack(clouds),
                      points_stamp_s=T0 - draw(st.floats(0.0, 0.2)), measured=measured,
                      odom_stamp_s=T0 - draw(st.floats(0.0, 0.2)), command=limit_command(cmd, limit),
                      trajectory=straight_plan(), objects=tuple(objects), speed_limit_mps=limit)


def _same_command(a: Twist2D, b: Twist2D, tol: float = 1e-6) -> bool:
    return abs(a.v - b.v) <= tol and abs(a.omega - b.omega) <= tol and abs(a.vy - b.vy) <= tol


@pytest.mark.parametrize("name", NAMES)
@given(inp=scenes())
def test_no_guard_speeds_the_robot_up(name, inp):
    res = make_guard(name, SETTINGS).apply(inp)
    out, cmd = res.command, inp.command
    assert out.is_finite()
    assert abs(out.v) <= abs(cmd.v) + TOL, (res.action, res.reason, out, cmd)
    assert abs(out.vy) <= abs(cmd.vy) + TOL, (res.action, res.reason, out, cmd)
    assert out.speed <= inp.speed_limit_mps + TOL
    assert res.speed_limit_mps <= inp.speed_limit_mps + TOL
    if res.action >= Action.BRAKE:
        assert out == ZERO_TWIST and res.speed_limit_mps == 0.0


@pytest.mark.parametrize("name", NAMES)
@given(inp=scenes())
def test_a_guard_lets_its_own_output_through_unchanged_fresh_instance(name, inp):
    once = make_guard(name, SETTINGS).apply(inp)
    twice = make_guard(name, SETTINGS).apply(dataclasses.replace(inp, command=once.command))
    assert _same_command(twice.command, once.command), (once.action, once.reason, twice.action, twice.reason,
                                                        once.command, twice.command)


@pytest.mark.parametrize("name", NAMES)
@given(inp=scenes())
def test_a_guard_lets_its_own_output_through_unchanged_same_instance(name, inp):
    guard = make_guard(name, SETTINGS)
    once = guard.apply(inp)
    twice = guard.apply(dataclasses.replace(inp, command=once.command))
    assert _same_command(twice.command, once.command), (once.action, once.reason, twice.action, twice.reason,
                                                        once.command, twice.command)


def _nan_points(inp: GuardInput) -> GuardInput:
    pts = np.array(inp.points_xyz, copy=True)
    pts[len(pts) // 2, 1] = math.nan
    return dataclasses.replace(inp, points_xyz=pts)


def _inf_points(inp: GuardInput) -> GuardInput:
    pts = np.array(inp.points_xyz, copy=True)
    pts[0, 0] = math.inf
    return dataclasses.replace(inp, points_xyz=pts)


def _bad_object(inp: GuardInput) -> GuardInput:
    bad = TrackedObject(99, np.array([1.0, math.nan]), np.zeros(2), 0.3)
    return dataclasses.replace(inp, objects=inp.objects + (bad,))


def _inf_velocity_object(inp: GuardInput) -> GuardInput:
    bad = TrackedObject(98, np.array([2.0, 0.0]), np.array([math.inf, 0.0]), 0.3)
    return dataclasses.replace(inp, objects=inp.objects + (bad,))


IC = SETTINGS.input_check
BREAKERS = {
    "nan command": lambda i: dataclasses.replace(i, command=Twist2D(math.nan, i.command.omega)),
    "inf command yaw rate": lambda i: dataclasses.replace(i, command=Twist2D(i.command.v, math.inf)),
    "nan measured": lambda i: dataclasses.replace(i, measured=Twist2D(0.5, math.nan)),
    "inf measured": lambda i: dataclasses.replace(i, measured=Twist2D(-math.inf, 0.0)),
    "nan point": _nan_points,
    "inf point": _inf_points,
    "nan object": _bad_object,
    "inf object velocity": _inf_velocity_object,
    "nan time": lambda i: dataclasses.replace(i, time_s=math.nan),
    "negative speed limit": lambda i: dataclasses.replace(i, speed_limit_mps=-0.1),
    "stale points": lambda i: dataclasses.replace(i, points_stamp_s=i.time_s - IC.max_points_age_s - 0.05),
    "points from the future": lambda i: dataclasses.replace(i, points_stamp_s=i.time_s + IC.max_points_age_s + 0.05),
    "stale odometry": lambda i: dataclasses.replace(i, odom_stamp_s=i.time_s - IC.max_odom_age_s - 0.05),
    "no odometry stamp": lambda i: dataclasses.replace(i, odom_stamp_s=None),
    "no points": lambda i: dataclasses.replace(i, points_xyz=None, points_stamp_s=None),
}


@pytest.mark.parametrize("breaker", sorted(BREAKERS))
@pytest.mark.parametrize("name", NAMES)
@given(inp=scenes())
def test_bad_or_stale_input_stops_every_guard(name, breaker, inp):
    res = make_guard(name, SETTINGS).apply(BREAKERS[breaker](inp))
    assert res.action == Action.STOP, (breaker, res.reason)
    assert res.command == ZERO_TWIST and res.speed_limit_mps == 0.0
