"""Social-force crowd: walking, avoidance of people, walls and the robot, groups, scripts, bags."""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.bench import bench_crowd
from g2nav_safe.config import ConfigError
from g2nav_safe.errors import InputError
from g2nav_safe.sim.crowd import AgentSpec, BagSpec, Crowd, SocialForceParams
from g2nav_safe.sim.shapes import DynamicShapes

DT_S = 0.1


class StraightWall:
    """Stand-in for sim.world.World: one infinite wall along y = wall_y."""

    def __init__(self, wall_y: float) -> None:
        self.wall_y = wall_y
        self.calls = 0
        self.points = 0

    def nearest_point(self, xy, z_band=(0.0, 2.0)):
        self.calls += 1
        self.points += len(xy)
        xy = np.asarray(xy, dtype=float)
        pts = np.column_stack([xy[:, 0], np.full(len(xy), self.wall_y)])
        return pts, np.abs(xy[:, 1] - self.wall_y)


class NoGeometry:
    """Stand-in world whose query finds nothing (distances inf, points NaN)."""

    def nearest_point(self, xy, z_band=(0.0, 2.0)):
        n = len(xy)
        return np.full((n, 2), np.nan), np.full(n, np.inf)


def run(crowd: Crowd, duration_s: float, robot_xy=None, robot_v=(0.0, 0.0), robot_radius_m: float = 0.35,
        dt_s: float = DT_S):
    """Step the crowd; returns positions (K, N, 2), velocities (K, N, 2) and active (K, N) after each step."""
    pos, vel, act = [], [], []
    for k in range(round(duration_s / dt_s)):
        crowd.step(dt_s, k * dt_s, robot_xy, robot_v, robot_radius_m)
        pos.append(crowd.positions)
        vel.append(crowd.velocities)
        act.append(crowd.active)
    return np.array(pos), np.array(vel), np.array(act)


def pair_distance(pos, i, j):
    return np.hypot(*(pos[:, i] - pos[:, j]).T)


# ------------------------------------------------------------------ walking
def test_lone_agent_walks_to_its_goal_at_its_desired_speed():
    crowd = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((10.0, 0.0),), desired_speed_mps=1.3)])
    pos, vel, act = run(crowd, 12.0)
    arrival_s = act[:, 0].sum() * DT_S
    # (10 m - 0.4 m tolerance) / 1.3 m/s = 7.4 s, plus about tau = 0.5 s to get up to speed
    assert 7.4 < arrival_s < 8.4
    cruise = np.hypot(*vel[20:60, 0].T)
    assert np.allclose(cruise, 1.3, rtol=0.02)
    assert np.abs(pos[:, 0, 1]).max() == 0.0  # nothing pushes it off the straight line
    assert not crowd.active[0]


def test_agent_visits_waypoints_in_order_and_disappears_at_the_last():
    wps = ((4.0, 0.0), (4.0, 4.0), (0.0, 4.0))
    crowd = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=wps)])
    pos, _, act = run(crowd, 20.0)
    alive = act[:, 0]
    reached = [np.flatnonzero(np.hypot(*(pos[:, 0] - np.array(w)).T) < 0.45) for w in wps]
    assert all(r.size for r in reached)
    assert reached[0][0] < reached[1][0] < reached[2][0]
    assert not alive[-1] and alive[:10].all()
    shapes = crowd.shapes(crowd.time_s)
    assert len(shapes) == 0  # an agent at its destination is removed from the scene


def test_looping_agent_walks_back_and_forth_and_stays():
    crowd = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((6.0, 0.0), (0.0, 0.0)), loop=True)])
    pos, _, act = run(crowd, 40.0)
    assert act.all()
    x = pos[:, 0, 0]
    turns_far = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]))
    assert len(turns_far) >= 3  # at least three trips out to the far end in 40 s
    assert x.max() > 5.5 and x[100:].min() < 0.5


def test_waiting_agent_stands_still_and_is_visible_until_its_start_time():
    crowd = Crowd([AgentSpec(start=(1.0, 2.0), waypoints=((8.0, 2.0),), start_time_s=3.0)])
    pos, vel, act = run(crowd, 5.0)
    before = slice(0, 29)  # states at t = 0.1 ... 2.9 s
    assert np.array_equal(pos[before, 0], np.tile([1.0, 2.0], (29, 1)))
    assert np.all(vel[before] == 0.0) and act[before].all()
    assert pos[-1, 0, 0] > 2.0  # walking after 3 s
    waiting = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((1.0, 0.0),), start_time_s=5.0)])
    assert len(waiting.shapes(0.0)) == 1


def test_speeds_never_exceed_the_cap_in_a_dense_crossing():
    specs = []
    for i in range(30):
        lane = -2.0 + 4.0 * (i % 10) / 9
        back = -8.0 - 1.5 * (i // 10)
        if i % 2:
            specs.append(AgentSpec(start=(back, lane), waypoints=((8.0, -lane),),
                                   desired_speed_mps=1.0 + 0.02 * i))
        else:
            specs.append(AgentSpec(start=(lane, back), waypoints=((-lane, 8.0),),
                                   desired_speed_mps=1.6 - 0.02 * i))
    crowd = Crowd(specs, world=StraightWall(-4.0))
    cap = crowd.params.max_speed_factor * np.array([s.desired_speed_mps for s in specs])
    _, vel, _ = run(crowd, 25.0)
    speed = np.hypot(vel[..., 0], vel[..., 1])
    assert speed.max() > 1.0  # they do walk
    assert np.all(speed <= cap + 1e-9)


# ------------------------------------------------------------------ avoidance
def test_two_agents_head_on_pass_without_overlapping():
    crowd = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((10.0, 0.0),)),
                   AgentSpec(start=(10.0, 0.0), waypoints=((0.0, 0.0),))])
    pos, _, act = run(crowd, 15.0)
    both = act.all(axis=1)
    assert pair_distance(pos, 0, 1)[both].min() >= 0.5  # radii 0.25 + 0.25
    assert not act[-1].any()  # both got through, no deadlock
    # they keep right: each one's lateral excursion is to the right of its walking direction
    assert pos[:, 0, 1].min() < -0.1 and pos[:, 1, 1].max() > 0.1


def test_head_on_agents_without_interaction_would_collide():
    """Control for the test above: with every interaction off the same two walk through each other."""
    off = SocialForceParams(agent_strength_mps2=0.0, evasion_strength=0.0, contact_stiffness_per_s2=0.0)
    crowd = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((10.0, 0.0),)),
                   AgentSpec(start=(10.0, 0.0), waypoints=((0.0, 0.0),))], params=off)
    pos, _, act = run(crowd, 15.0)
    assert pair_distance(pos, 0, 1)[act.all(axis=1)].min() < 0.25  # sampled every 0.26 m of closing


def test_agent_walking_along_a_wall_keeps_off_it():
    wall = StraightWall(0.0)
    crowd = Crowd([AgentSpec(start=(0.0, 0.3), waypoints=((10.0, 0.3),))], world=wall)
    pos, _, act = run(crowd, 10.0)
    assert wall.calls == act[:, 0].sum() + 1  # one query per step while near the wall, not per sub-step
    assert pos[:, 0, 1].min() > 0.25  # never touches: radius 0.25
    assert pos[-1, 0, 1] > 0.4  # and is pushed a little away from it
    assert not act[-1, 0]


def test_agent_whose_goal_is_behind_a_wall_is_held_off_the_wall():
    crowd = Crowd([AgentSpec(start=(0.0, 1.0), waypoints=((8.0, -3.0),))], world=StraightWall(0.0))
    pos, _, act = run(crowd, 15.0)
    assert pos[:, 0, 1].min() >= 0.25 - 1e-9
    assert act[-1, 0]  # cannot get there


def test_agents_far_from_walls_are_not_queried_until_they_could_be_near_one():
    wall = StraightWall(0.0)
    far = AgentSpec(start=(0.0, 5.0), waypoints=((0.0, 20.0),))  # walks away from the wall
    near = AgentSpec(start=(0.0, 0.4), waypoints=((30.0, 0.4),))
    crowd = Crowd([far, near], world=wall)
    run(crowd, 5.0)
    assert wall.calls == 50
    assert wall.points < 50 + 5  # the far one was asked about once or a few times, the near one always


def test_agent_coming_from_far_away_is_still_stopped_by_the_wall():
    crowd = Crowd([AgentSpec(start=(0.0, 6.0), waypoints=((3.0, -6.0),), desired_speed_mps=1.8)],
                  world=StraightWall(0.0))
    pos, _, _ = run(crowd, 10.0)
    assert pos[:, 0, 1].min() >= 0.25 - 1e-9


def test_world_query_without_a_hit_means_no_wall():
    crowd = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((5.0, 0.0),))], world=NoGeometry())
    pos, _, _ = run(crowd, 3.0)
    assert np.isfinite(pos).all() and np.abs(pos[:, 0, 1]).max() == 0.0


def test_reactive_agent_deviates_around_a_standing_robot_and_non_reactive_walks_into_it():
    robot = (5.0, 0.0)
    reactive = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((10.0, 0.0),))])
    pos_r, _, _ = run(reactive, 10.0, robot_xy=robot)
    oblivious = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((10.0, 0.0),), reactive_to_robot=False)])
    pos_o, _, _ = run(oblivious, 10.0, robot_xy=robot)
    gap_r = np.hypot(pos_r[:, 0, 0] - robot[0], pos_r[:, 0, 1] - robot[1]).min()
    gap_o = np.hypot(pos_o[:, 0, 0] - robot[0], pos_o[:, 0, 1] - robot[1]).min()
    # straight on until it touches the robot's body, and no further: bodies do not overlap
    assert np.abs(pos_o[:, 0, 1]).max() == 0.0 and 0.6 - 1e-9 <= gap_o < 0.61
    assert np.abs(pos_r[:, 0, 1]).max() > 0.5 and gap_r > 0.6  # 0.25 + 0.35 = touching


def run_with_moving_robot(crowd, duration_s, start_xy, velocity_xy):
    pos, gap = [], []
    for k in range(round(duration_s / DT_S)):
        robot = np.asarray(start_xy) + np.asarray(velocity_xy) * k * DT_S
        crowd.step(DT_S, k * DT_S, robot, velocity_xy, 0.35)
        pos.append(crowd.positions)
        gap.append(np.hypot(*(crowd.positions[0] - (robot + np.asarray(velocity_xy) * DT_S))))
    return np.array(pos), np.array(gap)


@pytest.mark.parametrize("robot_speed_mps", [0.6, 1.0, 1.5])
def test_reactive_agent_keeps_clear_of_a_robot_driving_across_its_path(robot_speed_mps):
    walker = AgentSpec(start=(0.0, -5.0), waypoints=((0.0, 5.0),))
    _, gap = run_with_moving_robot(Crowd([walker]), 10.0, (-4.0, 0.0), (robot_speed_mps, 0.0))
    assert gap.min() > 0.6  # 0.25 + 0.35 = touching
    oblivious = AgentSpec(start=(0.0, -5.0), waypoints=((0.0, 5.0),), reactive_to_robot=False)
    _pos_o, gap_o = run_with_moving_robot(Crowd([oblivious]), 10.0, (-4.0, 0.0), (robot_speed_mps, 0.0))
    assert gap_o.min() < gap.min()


def test_a_far_away_robot_does_not_disturb_an_agent():
    pos, _ = run_with_moving_robot(Crowd([AgentSpec(start=(0.0, -5.0), waypoints=((0.0, 5.0),))]), 10.0,
                                   (-40.0, 0.0), (1.0, 0.0))
    assert np.abs(pos[:, 0, 0]).max() < 1e-6


# ------------------------------------------------------------------ groups
def group_specs(group):
    speeds = (1.0, 1.3, 1.6)
    return [AgentSpec(start=(0.0, y), waypoints=((40.0, 0.0),), desired_speed_mps=v, group=group)
            for y, v in zip((0.0, 0.8, -0.8), speeds)]


def max_spread_from_centroid(pos, act):
    both = act.all(axis=1)
    centroid = pos.mean(axis=1, keepdims=True)
    return np.hypot(*(pos - centroid).transpose(2, 0, 1))[both].max()


def test_group_of_three_with_different_speeds_stays_together():
    pos, _, act = run(Crowd(group_specs(group=7)), 30.0)
    assert act.all(axis=1).sum() > 200  # they walk together for most of the 40 m
    assert max_spread_from_centroid(pos, act) < 2.0


def test_the_same_three_without_a_group_drift_apart():
    specs = [AgentSpec(start=s.start, waypoints=s.waypoints, desired_speed_mps=s.desired_speed_mps)
             for s in group_specs(group=None)]
    pos, _, act = run(Crowd(specs), 30.0)
    assert max_spread_from_centroid(pos, act) > 4.0


# ------------------------------------------------------------------ scripted agents
def test_scripted_agent_is_exactly_on_its_polyline_at_the_expected_time():
    spec = AgentSpec(start=(0.0, 0.0), waypoints=((4.0, 0.0), (4.0, 3.0)), desired_speed_mps=1.5,
                     scripted=True, start_time_s=2.0)
    # a robot and another agent right on its path: a scripted agent feels neither
    other = AgentSpec(start=(4.0, 1.0), waypoints=((4.0, 1.1),))
    crowd = Crowd([spec, other])
    pos, vel, act = run(crowd, 8.0, robot_xy=(2.0, 0.0))
    times = (np.arange(len(pos)) + 1) * DT_S
    arc = 1.5 * np.maximum(times - 2.0, 0.0)
    expected = np.where((arc <= 4.0)[:, None], np.column_stack([arc, np.zeros_like(arc)]),
                        np.column_stack([np.full_like(arc, 4.0), arc - 4.0]))
    live = act[:, 0]
    assert np.allclose(pos[live, 0], expected[live], atol=1e-9)
    assert np.array_equal(pos[times < 2.0, 0], np.zeros(((times < 2.0).sum(), 2)))
    assert np.all(vel[times < 2.0, 0] == 0.0)
    assert np.allclose(np.hypot(*vel[(times > 2.05) & live, 0].T), 1.5)
    # 7 m of path at 1.5 m/s: gone after t = 2 + 4.67 s
    assert live[times < 6.6].all() and not live[times > 6.7].any()


def test_scripted_looping_agent_repeats_its_cycle():
    spec = AgentSpec(start=(0.0, 0.0), waypoints=((2.0, 0.0), (0.0, 0.0)), desired_speed_mps=1.0,
                     scripted=True, loop=True)
    pos, _, act = run(Crowd([spec]), 9.0)
    assert act.all()
    # at t = 5 s: 5 m along 0 -> 2 -> 0 -> 2: x = 1 on the way out again
    assert np.allclose(pos[49, 0], [1.0, 0.0], atol=1e-9)
    assert np.allclose(pos[79, 0], [0.0, 0.0], atol=1e-9)  # t = 8 s: back at the start


def test_others_avoid_a_scripted_agent_crossing_their_path():
    def closest_approach(params):
        runner = AgentSpec(start=(5.0, -5.0), waypoints=((5.0, 5.0),), scripted=True, desired_speed_mps=1.1)
        walker = AgentSpec(start=(0.0, 0.0), waypoints=((10.0, 0.0),))
        pos, _, act = run(Crowd([runner, walker], params=params), 10.0)
        both = act.all(axis=1)
        assert np.all(pos[both, 0, 0] == 5.0)  # the runner is not pushed
        return pair_distance(pos, 0, 1)[both].min(), np.abs(pos[:, 1, 1]).max()

    off = SocialForceParams(agent_strength_mps2=0.0, evasion_strength=0.0, contact_stiffness_per_s2=0.0)
    blind_gap, blind_dev = closest_approach(off)
    gap, dev = closest_approach(None)
    assert blind_gap < 0.25 and blind_dev == 0.0  # on a collision course
    assert gap > 0.4 and dev > 0.3  # the walker gives way


def scripted_walk(pauses=(), waypoints=((4.0, 0.0), (4.0, 3.0)), duration_s=14.0):
    """A scripted agent from the origin at 1 m/s: times, positions, velocities and active flags after each step."""
    spec = AgentSpec(start=(0.0, 0.0), waypoints=waypoints, desired_speed_mps=1.0, scripted=True, pauses=pauses)
    pos, vel, act = run(Crowd([spec]), duration_s)
    return (np.arange(len(pos)) + 1) * DT_S, pos[:, 0], vel[:, 0], act[:, 0]


def arrival_time(times, active):
    """Time of the first state at which the agent is gone."""
    assert not active.all()
    return times[np.argmin(active)]


def test_scripted_pause_stands_at_its_waypoint_then_walks_on_and_arrives_later():
    times, pos, vel, act = scripted_walk(pauses=((0, 2.0),))
    t_ref, pos_ref, _, act_ref = scripted_walk()
    # 4 m to waypoint 0 at 1 m/s: standing, active, with zero velocity from t = 4 s to t = 6 s
    standing = act & np.all(vel == 0.0, axis=1)
    assert standing.sum() == 20  # 2 s at 10 Hz
    assert times[standing].min() == pytest.approx(4.0) and times[standing].max() == pytest.approx(5.9)
    assert np.allclose(pos[standing], [4.0, 0.0], atol=1e-9)
    # the same as without the pause before it, and 2 s behind it afterwards
    before = times < 4.0 - 1e-9
    assert np.allclose(pos[before], pos_ref[before], atol=1e-9)
    after = np.flatnonzero((times > 6.0 + 1e-9) & act)
    assert after.size > 20
    assert np.allclose(pos[after], pos_ref[after - 20], atol=1e-9)
    assert np.allclose(np.hypot(*vel[after].T), 1.0)
    assert arrival_time(times, act) - arrival_time(t_ref, act_ref) == pytest.approx(2.0)


@pytest.mark.parametrize("pauses, stands", [
    (((0, 1.0), (1, 1.5)), [(4.0, 5.0), (8.0, 9.5)]),      # at waypoint 0 (4 m) and waypoint 1 (7 m + 1 s)
    (((1, 1.5), (0, 1.0)), [(4.0, 5.0), (8.0, 9.5)]),      # given in any order
    (((0, 1.0), (0, 1.5)), [(4.0, 6.5)]),                  # two pauses at one waypoint: one long stop
])
def test_two_pauses_add_up(pauses, stands):
    waypoints = ((4.0, 0.0), (4.0, 3.0), (1.0, 3.0))
    times, _, vel, act = scripted_walk(pauses=pauses, waypoints=waypoints)
    t_ref, _, _, act_ref = scripted_walk(waypoints=waypoints)
    assert arrival_time(times, act) - arrival_time(t_ref, act_ref) == pytest.approx(2.5)
    standing = act & np.all(vel == 0.0, axis=1)
    expected = np.zeros_like(standing)
    for t_from, t_to in stands:
        expected |= (times > t_from - 1e-6) & (times < t_to - 1e-6)
    assert np.array_equal(standing, expected)


@pytest.mark.parametrize("kwargs, field", [
    ({"pauses": ((2, 1.0),)}, "agent.pauses[0]"),                        # only waypoints 0 and 1
    ({"pauses": ((-1, 1.0),)}, "agent.pauses[0]"),
    ({"pauses": ((0, 1.0), (5, 1.0))}, "agent.pauses[1]"),
    ({"pauses": ((0.5, 1.0),)}, "agent.pauses[0]"),                      # not an index
    ({"pauses": ((True, 1.0),)}, "agent.pauses[0]"),
    ({"pauses": ((0, -1.0),)}, "agent.pauses[0]"),                       # negative duration
    ({"pauses": ((0, math.nan),)}, "agent.pauses[0]"),
    ({"pauses": ((0,),)}, "agent.pauses[0]"),                            # not a pair
    ({"pauses": ((0, 1.0),), "scripted": False}, "agent.pauses"),        # a force-driven agent
    ({"pauses": ((0, 1.0),), "loop": True}, "agent.pauses"),             # a looping scripted agent
])
def test_invalid_pauses_are_rejected_naming_agent_pauses(kwargs, field):
    args = {"start": (0.0, 0.0), "waypoints": ((1.0, 0.0), (2.0, 0.0)), "scripted": True}
    args.update(kwargs)
    with pytest.raises(InputError) as info:
        AgentSpec(**args)
    assert info.value.field == field


# ------------------------------------------------------------------ shapes and bags
def test_shapes_list_active_persons_then_their_bags():
    specs = [AgentSpec(start=(0.0, 0.0), waypoints=((20.0, 0.0),), bag=BagSpec(side="right")),
             AgentSpec(start=(0.0, 3.0), waypoints=((20.0, 3.0),), label="child", height_m=1.2),
             AgentSpec(start=(0.0, 6.0), waypoints=((0.5, 6.0),))]  # arrives at once
    crowd = Crowd(specs)
    run(crowd, 2.0)
    s = crowd.shapes(crowd.time_s)
    assert isinstance(s, DynamicShapes)
    assert s.kind == ("person", "person", "bag")
    assert s.label == ("person", "child", "bag")
    assert s.owner.tolist() == [0, 1, 0]
    assert np.allclose(s.z_m, [[0.0, 1.75], [0.0, 1.2], [0.25, 0.75]])
    assert np.allclose(s.radius_m, [0.25, 0.25, 0.15])
    assert s.xy[2, 1] < s.xy[0, 1] - 0.3  # walking +x, the right side is -y


def test_bag_swings_relative_to_its_carrier():
    bag = BagSpec(side="left", offset_m=0.4, swing_amplitude_m=0.2, swing_hz=1.0)
    crowd = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((50.0, 0.0),), bag=bag, scripted=True)])
    forward, lateral = [], []
    for k in range(30):
        crowd.step(DT_S, k * DT_S, None, None, 0.0)
        s = crowd.shapes(crowd.time_s)
        carrier, carried = s.xy[0], s.xy[s.of_kind("bag")][0]
        forward.append(carried[0] - carrier[0])
        lateral.append(carried[1] - carrier[1])
    forward, lateral = np.array(forward), np.array(lateral)
    assert forward.max() - forward.min() > 0.3  # swings fore and aft by about +-0.2 m
    assert np.abs(forward).max() <= 0.2 + 1e-9
    assert lateral.min() >= 0.4 - 1e-9 and lateral.max() > 0.45  # on the left, swinging out
    assert lateral.max() <= 0.4 + 0.1 + 1e-9


def test_bag_velocity_is_carrier_velocity_plus_swing_velocity():
    crowd = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((50.0, 0.0),), scripted=True, bag=BagSpec())])
    crowd.step(1.0, 0.0, None, None, 0.0)
    eps = 1e-6
    s0 = crowd.shapes(2.0)
    crowd.step(eps, 1.0, None, None, 0.0)
    s1 = crowd.shapes(2.0 + eps)
    bag0, bag1 = s0.of_kind("bag"), s1.of_kind("bag")
    numeric = (s1.xy[bag1][0] - s0.xy[bag0][0]) / eps
    assert np.allclose(s0.velocity_xy[bag0][0], numeric, atol=1e-4)
    assert not np.allclose(s0.velocity_xy[bag0][0], s0.velocity_xy[0])  # the swing adds to it


# ------------------------------------------------------------------ determinism and inputs
def crossing_specs():
    return [AgentSpec(start=(-6.0, -1.0 + 0.7 * i), waypoints=((6.0, 1.0 - 0.5 * i),)) for i in range(4)] + \
           [AgentSpec(start=(0.5 * i - 1.0, -6.0), waypoints=((0.0, 6.0),), group=3) for i in range(3)]


def test_same_seed_gives_bit_identical_positions_and_another_seed_does_not():
    runs = []
    for seed in (11, 11, 12):
        crowd = Crowd(crossing_specs(), world=StraightWall(-3.0), rng=np.random.default_rng(seed))
        pos, _, _ = run(crowd, 8.0, robot_xy=(0.0, 0.0), robot_v=(0.3, 0.1))
        runs.append(pos)
    assert np.array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_long_step_is_sub_stepped():
    one = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((10.0, 0.0),))])
    one.step(0.5, 0.0, None, None, 0.0)
    many = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((10.0, 0.0),))])
    for k in range(10):
        many.step(0.05, 0.05 * k, None, None, 0.0)
    assert np.allclose(one.positions, many.positions, atol=1e-12)
    assert one.time_s == pytest.approx(0.5)


@pytest.mark.parametrize("kwargs, field", [
    ({"waypoints": ()}, "agent.waypoints"),
    ({"desired_speed_mps": 0.0}, "agent.desired_speed_mps"),
    ({"radius_m": -0.1}, "agent.radius_m"),
    ({"start": (0.0, math.nan)}, "agent.start"),
    ({"waypoints": ((1.0, 0.0),), "loop": True}, "agent.waypoints"),
    ({"start_time_s": -1.0}, "agent.start_time_s"),
])
def test_bad_agent_specs_are_rejected(kwargs, field):
    args = {"start": (0.0, 0.0), "waypoints": ((1.0, 0.0),)}
    args.update(kwargs)
    with pytest.raises(InputError) as info:
        AgentSpec(**args)
    assert info.value.field == field


def test_bad_bag_and_params_are_rejected():
    with pytest.raises(InputError):
        BagSpec(side="middle")
    with pytest.raises(InputError):
        BagSpec(z_m=(0.8, 0.2))
    with pytest.raises(ConfigError) as info:
        SocialForceParams(relaxation_time_s=0.0)
    assert info.value.field == "social_force.relaxation_time_s"
    with pytest.raises(ConfigError):
        SocialForceParams(contact_stiffness_per_s2=300.0, max_substep_s=0.2)  # unstable explicit contact


def test_bad_step_inputs_and_worlds_are_rejected():
    crowd = Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((1.0, 0.0),))])
    with pytest.raises(InputError):
        crowd.step(0.0, 0.0, None, None, 0.0)
    with pytest.raises(InputError):
        crowd.step(0.1, 0.0, (math.inf, 0.0), (0.0, 0.0), 0.35)
    with pytest.raises(InputError):
        crowd.step(0.1, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0), 0.35)
    with pytest.raises(InputError):
        Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((1.0, 0.0),))], world=object())

    class WrongShape:
        def nearest_point(self, xy, z_band=(0.0, 2.0)):
            return np.zeros((1, 2)), np.zeros(3)

    with pytest.raises(InputError):
        Crowd([AgentSpec(start=(0.0, 0.0), waypoints=((1.0, 0.0),))], world=WrongShape()).step(
            0.1, 0.0, None, None, 0.0)


def test_empty_crowd_steps_and_has_no_shapes():
    crowd = Crowd([])
    crowd.step(0.1, 0.0, (0.0, 0.0), (0.0, 0.0), 0.35)
    assert crowd.positions.shape == (0, 2) and len(crowd.shapes(0.1)) == 0


def test_bench_reports_the_median_step_time():
    result = bench_crowd(runs=5, n_agents=12, n_wall_segments=20)
    assert result["runs"] == 5 and result["n_agents"] == 12 and result["substeps"] == 2
    assert 0.0 < result["median_ms"] <= result["max_ms"]
    assert result["ok"] == (result["median_ms"] <= result["target_ms"])


def test_a_walker_never_walks_into_a_standing_robot_but_a_moving_robot_can_hit_a_standing_walker():
    # the walker's own motion is stopped at the robot's body ...
    walker = AgentSpec(start=(0.0, 0.0), waypoints=((10.0, 0.3),), reactive_to_robot=False)
    pos, _, _ = run(Crowd([walker]), 8.0, robot_xy=(4.0, 0.0))
    gaps = np.hypot(pos[:, 0, 0] - 4.0, pos[:, 0, 1])
    assert gaps.min() >= 0.6 - 1e-9
    # ... but a robot driving onto a person who stands still overlaps them (the robot's fault)
    still = Crowd([AgentSpec(start=(2.0, 0.0), waypoints=((2.0, 0.0),), start_time_s=100.0)])
    robot = np.array([0.0, 0.0])
    gaps = []
    for k in range(30):
        robot = robot + np.array([0.1, 0.0])
        still.step(0.1, k * 0.1, robot, (1.0, 0.0), 0.35)
        gaps.append(np.hypot(*(still.positions[0] - robot)))
    assert min(gaps) < 0.1
