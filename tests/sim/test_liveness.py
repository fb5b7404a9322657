"""Liveness in crowds and corridors (issue 10): the stress scenarios of :mod:`g2nav_safe.sim.stress.liveness`
and the fixes that make the guarded stack arrive in them.

Unit tests first (each fails on the code before the fix it names), then closed-loop rates
over seeds (never one episode).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.costmap import CostmapBuilder
from g2nav_safe.errors import ConfigError, G2NavError
from g2nav_safe.sim.runner import RunOptions, run_episode
from g2nav_safe.sim.scenarios import build_scenario
from g2nav_safe.sim.stress.liveness import SCENARIOS
from g2nav_safe.types import CostmapGrid, Frame, Pose2D, TrackedObject, Trajectory, Twist2D
from guards.base import Action
from guards.reflex_zone import ReflexZoneGuard
from planners import make_planner
from tests.guards.inputs import COSTMAP, IC, ROBOT, RZ, make_input
from tests.sim.test_closed_loop import settings

SETTINGS = StackSettings()


# ------------------------------------------------------------------ the scenarios

@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_liveness_scenarios_are_built_by_name_and_the_same_seed_gives_the_same_scenario(name):
    a, b, c = build_scenario(name, seed=3), build_scenario(name, seed=3), build_scenario(name, seed=4)
    assert a.name == name and a.description == SCENARIOS[name][0]
    assert a.agents == b.agents and a.agents != c.agents
    assert a.agents and a.time_limit_s > 0.0


def test_dense_crowd_has_one_person_per_two_square_metres():
    sc = build_scenario("dense-crowd", seed=0)
    side = sc.params["size_m"]
    assert len(sc.agents) == pytest.approx(0.5 * side * side, rel=0.02)
    starts = np.array([a.start for a in sc.agents])
    assert (np.abs(starts) <= side / 2.0).all()
    # nobody on the robot's start or its goal
    assert np.hypot(*(starts - sc.start.xy).T).min() >= 1.5
    assert np.hypot(*(starts - np.array(sc.goal_xy)).T).min() >= 1.5


def test_counterflow_people_all_walk_against_the_robot_in_a_4_m_corridor():
    sc = build_scenario("counterflow", seed=0)
    assert len(sc.agents) == 40 and sc.params["width_m"] == 4.0
    assert all(a.waypoints[-1][0] < a.start[0] for a in sc.agents)
    assert all(abs(a.start[1]) < 2.0 for a in sc.agents)


def test_follow_slow_person_walks_ahead_at_0_4_m_s_in_a_1_6_m_corridor():
    sc = build_scenario("follow-slow", seed=0)
    (p,) = sc.agents
    assert p.desired_speed_mps == pytest.approx(0.4, rel=0.06) and p.start[0] > sc.start.x
    assert sc.params["width_m"] == 1.6


@pytest.mark.parametrize(("name", "params", "field"), [
    ("follow-slow", {"width_m": 0.5}, "follow-slow.width_m"),
    ("follow-slow", {"speed_mps": 0.0}, "follow-slow.speed_mps"),
    ("follow-slow", {"gap_m": 50.0}, "follow-slow.gap_m"),
    ("counterflow", {"people": -1}, "counterflow.people"),
    ("counterflow", {"ahead_fraction": 2.0}, "counterflow.ahead_fraction"),
    ("dense-crowd", {"density_per_m2": 3.0}, "dense-crowd.density_per_m2"),
    ("dense-crowd", {"size_m": 1.0}, "dense-crowd.size_m"),
])
def test_liveness_scenario_parameters_out_of_range_name_the_field(name, params, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        build_scenario(name, seed=0, **params)


def test_an_unknown_liveness_parameter_is_refused_with_the_scenario_name():
    with pytest.raises(G2NavError, match="follow-slow"):
        build_scenario("follow-slow", seed=0, nope=1)


# ------------------------------------------------------------------ the navigation function and people

def _cloud(*parts: np.ndarray) -> np.ndarray:
    xy = np.vstack(parts)
    return np.column_stack([xy, np.full(len(xy), 0.5)])


def _wall(y: float, x0: float = -4.0, x1: float = 8.0) -> np.ndarray:
    xs = np.arange(x0, x1, 0.05)
    return np.column_stack([xs, np.full_like(xs, y)])


def _disc(cx: float, cy: float, r: float = 0.25) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def _person(x: float, y: float) -> TrackedObject:
    return TrackedObject(7, np.array([x, y]), np.array([0.4, 0.0]), 0.25)


def test_a_person_filling_a_corridor_leaves_the_goal_term_pointing_down_the_corridor():
    # 1.6 m corridor, a person 2 m ahead on its centre line: the lethal cells (walls, footprint
    # 0.35 m, and the person) close it. The guidance must still lead to the goal through the
    # person (to follow them), not be flat at 1 (unreachable) around the robot.
    builder = CostmapBuilder(SETTINGS.costmap, SETTINGS.robot)
    cm = builder.build(np.array([6.0, 0.0]), _cloud(_wall(0.8), _wall(-0.8), _disc(2.0, 0.0)),
                       (_person(2.0, 0.0),))
    goal = cm.layer("goal")
    along = goal.value(np.column_stack([np.linspace(0.0, 1.2, 7), np.zeros(7)]))
    assert along[0] < 1.0 - 1e-6, "the goal term is saturated (unreachable) at the robot"
    assert np.all(np.diff(along) < 0.0), along
    # the person is still lethal in the costmap itself
    assert cm.is_lethal(np.array([[2.0, 0.0]]))[0]


def test_a_post_no_tracked_object_explains_is_still_routed_round():
    # the same cloud without the track: structure, not a person; the guidance leads back out of
    # the corridor and round (the grid's ends are open), away from the post
    builder = CostmapBuilder(SETTINGS.costmap, SETTINGS.robot)
    cm = builder.build(np.array([6.0, 0.0]), _cloud(_wall(0.8), _wall(-0.8), _disc(2.0, 0.0)), ())
    along = cm.layer("goal").value(np.column_stack([np.linspace(0.0, 1.2, 7), np.zeros(7)]))
    assert np.all(np.diff(along) > 0.0), along


def test_people_that_leave_a_way_round_do_not_change_the_goal_term():
    # a person beside the path in a wide corridor: the route exists, the guidance is the usual one
    builder = CostmapBuilder(SETTINGS.costmap, SETTINGS.robot)
    cloud = _cloud(_wall(2.0), _wall(-2.0), _disc(2.0, 1.0))
    with_track = builder.build(np.array([6.0, 0.0]), cloud, (_person(2.0, 1.0),)).layer("goal")
    builder2 = CostmapBuilder(SETTINGS.costmap, SETTINGS.robot)
    without = builder2.build(np.array([6.0, 0.0]), cloud, ()).layer("goal")
    assert np.array_equal(with_track.cost, without.cost)


# ------------------------------------------------------------------ the reflex release check at rest

def _corridor_at_heading(heading_rad: float, half_width_m: float = 0.8) -> np.ndarray:
    """A corridor's walls in the frame of a robot on its centre line turned by ``heading_rad``."""
    xs = np.arange(-3.0, 6.0, 0.05)
    world = np.vstack([np.column_stack([xs, np.full_like(xs, half_width_m)]),
                       np.column_stack([xs, np.full_like(xs, -half_width_m)])])
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    robot = np.column_stack([c * world[:, 0] + s * world[:, 1], -s * world[:, 0] + c * world[:, 1]])
    return np.column_stack([robot, np.full(len(robot), 0.5)])


def _plan_back_to_the_axis(heading_rad: float) -> Trajectory:
    """A 1 m/s plan that turns from ``heading_rad`` back onto the corridor axis (robot frame)."""
    t = np.arange(16) * 0.2
    th = heading_rad * np.exp(-t / 0.6)
    xw = np.concatenate([[0.0], np.cumsum(0.2 * np.cos(th[:-1]))])
    yw = np.concatenate([[0.0], np.cumsum(0.2 * np.sin(th[:-1]))])
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return Trajectory.from_xy(np.column_stack([c * xw + s * yw, -s * xw + c * yw]), 0.2)


#: a small box 0.8 m ahead, robot frame
_BLOCKER = np.array([[0.8, -0.05, 0.5], [0.8, 0.0, 0.5], [0.8, 0.05, 0.5], [0.85, 0.0, 0.5], [0.85, 0.05, 0.5]])


def test_a_robot_held_at_rest_at_an_angle_in_a_narrow_corridor_is_released_onto_its_arc():
    # the robot stopped on the centre line of a 1.6 m corridor, turned 20 degrees to the left;
    # the plan (1 m/s) turns it back onto the axis and the candidate turns right. Its release
    # check at the planned speed straight ahead (the measured yaw rate of a standing robot, 0)
    # meets the wall 1.2 m ahead for ever; on the command's arc it does not.
    heading = math.radians(20.0)
    g = ReflexZoneGuard(RZ, ROBOT, COSTMAP, IC)
    cloud = _corridor_at_heading(heading)
    # held: something was in the zone at speed
    blocker = np.vstack([cloud, _BLOCKER])
    first = g.apply(make_input(blocker, time_s=10.0, command=Twist2D(1.0, 0.0), measured=Twist2D(1.0, 0.0)))
    assert first.action is Action.BRAKE and g.holding
    plan = _plan_back_to_the_axis(heading)
    cmd = Twist2D(0.1, -0.4)
    results = [g.apply(make_input(cloud, time_s=10.1 + 0.1 * k, cycle=2 + k, command=cmd, measured=Twist2D(0.0, 0.0),
                                  trajectory=plan)) for k in range(8)]
    assert results[-1].action is Action.PASS, [(r.action.value, r.reason.value) for r in results]


def test_the_release_check_of_a_robot_at_rest_still_sees_what_its_arc_meets():
    # the same, but a box on the command's arc: the hold is kept
    heading = math.radians(20.0)
    g = ReflexZoneGuard(RZ, ROBOT, COSTMAP, IC)
    cloud = _corridor_at_heading(heading)
    g.apply(make_input(np.vstack([cloud, _BLOCKER]), time_s=10.0,
                       command=Twist2D(1.0, 0.0), measured=Twist2D(1.0, 0.0)))
    box = np.array([[0.9, -0.25, 0.5], [0.95, -0.3, 0.5], [0.9, -0.3, 0.5], [1.0, -0.3, 0.5]])
    results = [g.apply(make_input(np.vstack([cloud, box]), time_s=10.1 + 0.1 * k, cycle=2 + k,
                                  command=Twist2D(0.1, -0.4), measured=Twist2D(0.0, 0.0),
                                  trajectory=_plan_back_to_the_axis(heading))) for k in range(8)]
    assert all(r.action is Action.BRAKE for r in results)


# ------------------------------------------------------------------ the gradient planner descends

def _grid(cost: np.ndarray, res: float = 0.1) -> CostmapGrid:
    n = cost.shape[0]
    return CostmapGrid(cost=cost, resolution_m=res, origin_xy=(-n * res / 2.0, -n * res / 2.0), frame=Frame.ROBOT,
                       lethal=np.zeros_like(cost, dtype=bool), layers={})


def test_every_gradient_step_lowers_the_cost_and_descent_ends_before_a_hill():
    # a slope down towards +x and a hill (a person's social cost) 1.8 m ahead: the old descent
    # kept full-length steps with its momentum and climbed the hill's flank before turning back
    n, res = 100, 0.1
    xs = -5.0 + (np.arange(n) + 0.5) * res
    X, Y = np.meshgrid(xs, xs)
    cost = 10.0 - 0.4 * X + 6.0 * np.exp(-((X - 1.8) ** 2 + Y ** 2) / (2 * 0.4 ** 2)) + 2.0 * Y ** 2
    cm = _grid(cost)
    planner = make_planner("gradient", SETTINGS)
    res_ = planner.plan(cm, Pose2D(0.0, 0.0, 0.0), Pose2D(4.5, 0.0, 0.0))
    assert res_.found, res_.reason
    c = cm.value(res_.trajectory.xy)
    assert np.all(np.diff(c) < 0.0), np.round(c, 3).tolist()
    assert res_.trajectory.xy[-1, 0] < 1.8 - 0.4


# ------------------------------------------------------------------ closed loop: rates over seeds

FIVE_SEEDS = range(5)


def _rate(name: str, planner: str | None = None, stages: tuple[str, ...] | None = None,
          seeds=FIVE_SEEDS) -> tuple[int, int, list[str]]:
    ok, collisions, lines = 0, 0, []
    for seed in seeds:
        res = run_episode(build_scenario(name, seed=seed), settings(planner, stages), RunOptions(seed=seed))
        m = res.metrics
        ok += bool(m["success"])
        collisions += int(m["collisions"])
        lines.append(f"seed {seed}: {m['termination']} T={m['time_s']:.1f} s collisions={m['collisions_by_kind']}")
    return ok, collisions, lines


def test_follow_slow_the_default_stack_follows_the_person_and_arrives_in_4_of_5_seeds():
    ok, collisions, lines = _rate("follow-slow")
    assert ok >= 4 and collisions == 0, lines


def test_counterflow_the_default_stack_gets_through_in_4_of_5_seeds():
    ok, collisions, lines = _rate("counterflow")
    assert ok >= 4 and collisions == 0, lines


def test_counterflow_with_the_cbf_stage_gets_through_in_4_of_5_seeds():
    ok, collisions, lines = _rate("counterflow", stages=("input", "reflex", "cbf"))
    assert ok >= 4 and collisions == 0, lines


def test_dense_crowd_the_default_stack_crosses_in_4_of_5_seeds():
    ok, collisions, lines = _rate("dense-crowd")
    assert ok >= 4 and collisions == 0, lines
