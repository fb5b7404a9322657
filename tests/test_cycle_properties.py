"""Closed-loop properties of the one-way cycle, over random scenes and command sequences.

Every cycle, what leaves the stack is what the guard chain let through, and:

- the speed sent is at most the speed the reflex zone was sized for in that cycle
  (``v_used`` in the reflex stage's evidence), whatever the plan, the measured
  twist, the clutter and the guard holds did;
- with a CBF-QP stage (always last) every command sent satisfies the barrier rows
  the stage built for that cycle (unless the chain STOPs, which sends zero).

The scenes are driven through the follow stage with random stamped plans (the
planning stage's output), so the sequences of targets are arbitrary: far more
varied than a planner would produce.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.pipeline import ControlStack, CycleInput
from g2nav_safe.stack.planning import Plan
from g2nav_safe.stack.stamped import Stamped
from g2nav_safe.types import ZERO_TWIST, Frame, Pose2D, TrackedObject, Trajectory, Twist2D
from guards.base import Action

DT = 0.1
GOAL = Pose2D(30.0, 0.0, 0.0, Frame.ODOM)


def _settings(stages: list[str]) -> StackSettings:
    return from_mapping(StackSettings, {"planner": {"name": "straight", "fallback": []},
                                        "guards": {"stages": stages}})


@st.composite
def scenes(draw: st.DrawFn) -> dict:
    """A random cycle sequence: plans (headings, speeds), measured-twist noise, clutter, people."""
    n = draw(st.integers(8, 25))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    return {
        "n": n,
        "headings": rng.uniform(-1.2, 1.2, n),
        "speeds": rng.uniform(0.0, 1.2, n),
        "replan": rng.random(n) < draw(st.floats(0.2, 1.0)),
        "meas_noise": rng.normal(0.0, draw(st.floats(0.0, 0.4)), (n, 2)),
        "meas_gain": rng.uniform(0.0, 1.2, n),  # wheel slip, a lagging base, bad odometry
        "clutter": rng.uniform([-1.0, -3.0, 0.1], [6.0, 3.0, 1.5], (draw(st.integers(0, 60)), 3)),
        "people": [(float(x), float(y), float(vx)) for x, y, vx in
                   rng.uniform([0.5, -2.0, -1.2], [5.0, 2.0, 0.5], (draw(st.integers(0, 3)), 3))],
        "drift": rng.normal(0.0, 0.1, (n, 2)),
    }


def _plan(t: float, pose: Pose2D, heading: float, speed: float) -> Plan:
    """A straight 4 s plan from the robot along ``heading`` at ``speed`` (robot frame of ``pose``)."""
    k = np.arange(41)[:, None] * DT
    xy = np.hstack([np.cos(heading) * speed * k, np.sin(heading) * speed * k])
    traj = Trajectory.from_xy(xy, DT) if speed > 0 else Trajectory(np.zeros((1, 3)), np.zeros(1), np.zeros(1))
    return Plan(t, pose, traj, np.zeros(len(traj)), None, "test", None, False, "ok")


def _run(stack: ControlStack, sc: dict):
    """Drive the follow stage through the scene; yield (output, reflex result, cbf stage) per cycle."""
    pose = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
    plan = None
    measured = ZERO_TWIST
    for i in range(sc["n"]):
        t = 1.0 + i * DT
        if sc["replan"][i] or plan is None:
            plan = _plan(t, pose, float(sc["headings"][i]), float(sc["speeds"][i]))
            stack.plans.offer(Stamped(plan, t, t))
        pts = [sc["clutter"]] if len(sc["clutter"]) else []
        objects = []
        for j, (x, y, vx) in enumerate(sc["people"]):
            px = x + vx * (t - 1.0)
            a = np.linspace(0.0, 2 * math.pi, 10, endpoint=False)
            pts.append(np.column_stack([px + 0.2 * np.cos(a), y + 0.2 * np.sin(a), np.full(10, 1.0)]))
            objects.append(TrackedObject(j, (px, y), (vx, 0.0), 0.25, None, "person", t))
        cloud = np.vstack(pts) if pts else np.zeros((0, 3))
        # a 3D LiDAR sees the ground: keep the frame non-empty so the scene, not the empty rule, decides
        cloud = np.vstack([cloud, [[3.0, 0.0, 0.0]]])
        perceived = PerceptionResult.of_points(cloud, t, tuple(objects))
        out = stack.follow(CycleInput(t, pose, measured, t, GOAL, perceived))
        yield out
        # the base follows the command badly and its odometry is noisy: the measured twist
        # may be anything from rest to faster than what was sent
        gain = float(sc["meas_gain"][i])
        measured = Twist2D(gain * out.command.v + float(sc["meas_noise"][i, 0]),
                           gain * out.command.omega + float(sc["meas_noise"][i, 1]))
        th = pose.theta + out.command.omega * DT
        pose = Pose2D(pose.x + out.command.v * DT * math.cos(th) + float(sc["drift"][i, 0]) * DT,
                      pose.y + out.command.v * DT * math.sin(th) + float(sc["drift"][i, 1]) * DT, th, Frame.ODOM)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sc=scenes())
def test_the_speed_sent_never_exceeds_the_speed_the_reflex_zone_was_sized_for(sc):
    stack = ControlStack(_settings(["input", "reflex"]))
    for out in _run(stack, sc):
        reflex = next(r for r in out.guard.results if r.guard == "reflex")
        if out.guard.action == Action.STOP:
            assert out.command == ZERO_TWIST
            continue
        assert "v_used" in reflex.evidence, reflex
        assert out.command.speed <= float(reflex.evidence["v_used"]) + 1e-9, (out.command, reflex.evidence)
        # and what was sent is what the chain let through
        assert out.command == out.guard.command


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sc=scenes())
def test_with_a_cbf_stage_every_sent_command_satisfies_that_cycles_barrier_rows(sc):
    stack = ControlStack(_settings(["input", "reflex", "cbf"]))
    cbf = stack.guards.stages[-1]
    assert cbf.name == "cbf"  # always the last stage: what it lets through is sent
    for out in _run(stack, sc):
        reflex = next(r for r in out.guard.results if r.guard == "reflex")
        if out.guard.action == Action.STOP:
            assert out.command == ZERO_TWIST
            continue
        assert out.command.speed <= float(reflex.evidence["v_used"]) + 1e-9
        problem = cbf.last_problem
        assert problem is not None
        assert problem.satisfied(out.command), (out.command, problem.violation(out.command))
