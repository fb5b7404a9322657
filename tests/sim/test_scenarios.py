"""Named scenarios and scenario files: building, seeding, validation, and the geometry each one tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError, G2NavError
from g2nav_safe.sim.crowd import Crowd
from g2nav_safe.sim.lidar import Lidar, LidarSpec
from g2nav_safe.sim.runner import RunOptions, Simulation
from g2nav_safe.sim.scenarios import (
    SCENARIOS,
    Scenario,
    build_scenario,
    describe_scenarios,
    load_scenario_file,
    scenario_names,
)
from g2nav_safe.types import Frame, Pose2D

NAMES = list(SCENARIOS)


def fingerprint(sc: Scenario) -> tuple:
    """What a seed may change: the people, the builder parameters and the static geometry."""
    return sc.agents, dict(sc.params), sc.world.segments, sc.world.posts, sc.start, sc.goal_xy


# ------------------------------------------------------------------ the named scenarios


def test_there_are_the_ten_scenarios_of_the_issue():
    assert scenario_names() == NAMES
    assert set(NAMES) == {"corridor", "crossing", "overtaking", "head-on-group", "doorway", "step-in",
                          "swinging-bag", "protruding-pipe", "car-park", "narrow-path"}
    assert [n for n, _ in describe_scenarios()] == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_every_scenario_builds_with_a_goal_a_time_limit_and_a_description(name):
    sc = build_scenario(name, seed=0)
    assert isinstance(sc, Scenario)
    assert sc.name == name
    assert sc.description == SCENARIOS[name][0] and len(sc.description) > 10
    gx, gy = sc.goal_xy
    assert math.isfinite(gx) and math.isfinite(gy)
    assert math.hypot(gx - sc.start.x, gy - sc.start.y) > 5.0, "the goal must be somewhere to go"
    assert sc.time_limit_s > 0.0
    assert sc.start.is_finite()
    # the start and the goal are on traversable ground, clear of walls
    assert bool(sc.world.traversable_at(sc.start.xy)) and bool(sc.world.traversable_at(np.array(sc.goal_xy)))
    assert float(sc.world.clearance(sc.start.xy, 0.35, (0.0, 0.55))) > 0.0
    assert float(sc.world.clearance(np.array(sc.goal_xy), 0.35, (0.0, 0.55))) > 0.0


@pytest.mark.parametrize("name", NAMES)
def test_the_same_seed_gives_the_same_scenario_and_another_seed_another(name):
    a, b = build_scenario(name, seed=7), build_scenario(name, seed=7)
    assert a.agents == b.agents
    assert fingerprint(a) == fingerprint(b)
    c = build_scenario(name, seed=8)
    assert fingerprint(a) != fingerprint(c)
    if a.agents:
        assert a.agents != c.agents


def test_an_unknown_scenario_lists_the_available_ones():
    with pytest.raises(G2NavError) as err:
        build_scenario("roundabout")
    msg = str(err.value)
    assert "roundabout" in msg
    for name in NAMES:
        assert name in msg


def test_a_bad_builder_parameter_is_refused_naming_the_scenario():
    with pytest.raises(G2NavError) as err:
        build_scenario("crossing", colour="red")
    assert "crossing" in str(err.value) and "colour" in str(err.value)


@pytest.mark.parametrize("length", [150.5, 151.0, 500.0, 9.0])
def test_a_corridor_outside_10_to_150_m_is_refused(length):
    with pytest.raises(ConfigError) as err:
        build_scenario("corridor", length_m=length)
    assert err.value.field == "corridor.length_m"
    assert "corridor.length_m" in str(err.value)


def test_a_150_m_corridor_is_accepted_and_its_goal_is_near_its_end():
    sc = build_scenario("corridor", length_m=150.0, pedestrians=10)
    assert sc.goal_xy[0] == pytest.approx(148.0)
    assert len(sc.agents) == 10
    assert sc.time_limit_s > 148.0 / 1.0  # reachable at the robot's top speed


def test_the_default_corridor_has_50_people_none_near_the_start():
    sc = build_scenario("corridor", seed=0)
    assert sc.params["length_m"] == 60.0
    assert len(sc.agents) == 50
    starts = np.array([a.start for a in sc.agents])
    assert np.hypot(starts[:, 0], starts[:, 1]).min() >= 3.0


# ------------------------------------------------------------------ scenario files

GOOD_YAML = """\
name: my-hall
description: a hall with a pillar
start: [0.0, 0.0, 0.5]
goal: [8.0, 1.0]
time_limit_s: 30
walls:
  - {a: [-2, -3], b: [12, -3]}
  - {a: [-2, 3], b: [12, 3], z_min_m: 0.3, z_max_m: 0.5, label: pipe}
posts:
  - {centre: [4.0, 1.5], radius_m: 0.3}
regions:
  - kind: floor
    vertices: [[-2, -3], [12, -3], [12, 3], [-2, 3]]
  - kind: grass
    vertices: [[5, -3], [7, -3], [7, -2], [5, -2]]
default_ground: grass
agents:
  - start: [9.0, 0.0]
    waypoints: [[0.0, 0.5], [-1.0, 0.5]]
    desired_speed_mps: 1.1
    bag: {side: left, swing_hz: 0.7}
  - start: [5.0, 2.0]
    waypoints: [[5.0, -2.0]]
    scripted: true
    start_time_s: 2.5
"""


def test_a_scenario_file_with_walls_regions_and_agents_loads(tmp_path):
    path = tmp_path / "hall.yaml"
    path.write_text(GOOD_YAML)
    sc = load_scenario_file(path, seed=3)
    assert sc.name == "my-hall" and sc.description == "a hall with a pillar"
    assert sc.start == Pose2D(0.0, 0.0, 0.5, Frame.ODOM)
    assert sc.goal_xy == (8.0, 1.0) and sc.time_limit_s == 30.0
    w = sc.world
    assert len(w.segments) == 2 and w.segments[1].label == "pipe"
    assert (w.segments[1].z_min_m, w.segments[1].z_max_m) == (0.3, 0.5)
    assert len(w.posts) == 1 and w.posts[0].radius_m == 0.3
    assert [r.kind for r in w.regions] == ["floor", "grass"] and w.default_ground == "grass"
    assert w.region_at(np.array([6.0, -2.5])) == "grass"
    assert w.region_at(np.array([1.0, 0.0])) == "floor"
    assert w.region_at(np.array([20.0, 0.0])) == "grass"
    a0, a1 = sc.agents
    assert a0.start == (9.0, 0.0) and a0.waypoints == ((0.0, 0.5), (-1.0, 0.5))
    assert a0.desired_speed_mps == 1.1 and a0.bag is not None and a0.bag.side == "left"
    assert a0.bag.swing_hz == 0.7
    assert a1.scripted and a1.start_time_s == 2.5 and a1.bag is None
    # and it is a runnable crowd
    crowd = Crowd(sc.agents, sc.world, rng=np.random.default_rng(0))
    assert len(crowd.shapes(0.0)) == 3  # two people, one bag


@pytest.mark.parametrize("patch, field", [
    ({"goal": [8.0]}, "hall.yaml.goal"),
    ({"goal": "north"}, "hall.yaml.goal"),
    ({"goal": [8.0, float("nan")]}, "hall.yaml.goal"),
    ({"goal": None}, "hall.yaml.goal"),
    ({"colour": "red"}, "hall.yaml.colour"),
    ({"walls": [{"a": [0, 0], "b": [1, 0], "colour": "red"}]}, "hall.yaml.walls[0].colour"),
    ({"walls": [{"a": [0, 0], "b": "x"}]}, "hall.yaml.walls[0].b"),
    ({"regions": [{"kind": "floor", "vertices": [[0, 0], [1, 0]]}]}, "hall.yaml.regions[0].vertices"),
    ({"agents": [{"start": [1, 0]}]}, "hall.yaml.agents[0].waypoints"),
    ({"agents": [{"start": [1, 0], "waypoints": []}]}, "hall.yaml.agents[0].waypoints"),
    ({"agents": [{"start": [1, 0], "waypoints": [[2, 0]]}, {"start": [1, 0], "waypoints": [[2, "y"]]}]},
     "hall.yaml.agents[1].waypoints[0]"),
    ({"agents": [{"start": [1, 0], "waypoints": [[2, 0]], "desired_speed_mps": 60}]},
     "hall.yaml.agents[0].desired_speed_mps"),
    ({"agents": [{"start": [1, 0], "waypoints": [[2, 0]], "bag": {"side": "top"}}]}, "hall.yaml.agents[0].bag.side"),
    ({"time_limit_s": -5}, "hall.yaml.time_limit_s"),
])
def test_a_malformed_scenario_file_is_refused_naming_the_field(tmp_path, patch, field):
    import yaml

    data = yaml.safe_load(GOOD_YAML)
    data.update(patch)
    if patch.get("goal", 0) is None:
        del data["goal"]
    path = tmp_path / "hall.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        load_scenario_file(path)
    assert err.value.field == field
    assert field in str(err.value)


def test_an_unreadable_or_invalid_yaml_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_scenario_file(tmp_path / "missing.yaml")
    assert err.value.field == "scenario"
    bad = tmp_path / "bad.yaml"
    bad.write_text("goal: [1, 2\n")
    with pytest.raises(ConfigError) as err:
        load_scenario_file(bad)
    assert err.value.field == "scenario"
    top = tmp_path / "list.yaml"
    top.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError) as err:
        load_scenario_file(top)
    assert err.value.field == "list.yaml"


def test_a_file_can_build_on_a_named_scenario_with_params(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text("base: corridor\nparams: {length_m: 20, pedestrians: 4}\ngoal: [15, 0.5]\n"
                    "time_limit_s: 90\nname: short-corridor\n")
    sc = load_scenario_file(path, seed=2)
    ref = build_scenario("corridor", seed=2, length_m=20, pedestrians=4)
    assert sc.name == "short-corridor"
    assert sc.params["length_m"] == 20 and len(sc.agents) == 4
    assert sc.agents == ref.agents and sc.world.segments == ref.world.segments
    assert sc.goal_xy == (15.0, 0.5) and sc.time_limit_s == 90.0
    assert sc.description == ref.description


def test_a_base_scenario_with_an_unknown_param_or_name_is_refused(tmp_path):
    path = tmp_path / "b.yaml"
    path.write_text("base: corridor\nparams: {length: 20}\n")
    with pytest.raises(ConfigError) as err:
        load_scenario_file(path)
    assert err.value.field == "b.yaml.params.length"
    assert "length_m" in str(err.value)  # the allowed keys are listed
    path.write_text("base: corridor\nparams: {length_m: 200}\n")
    with pytest.raises(ConfigError) as err:
        load_scenario_file(path)
    assert err.value.field == "corridor.length_m"
    path.write_text("base: roundabout\n")
    with pytest.raises(G2NavError) as err2:
        load_scenario_file(path)
    assert "roundabout" in str(err2.value) and "corridor" in str(err2.value)


# ------------------------------------------------------------------ what each scenario tests


def test_car_park_the_straight_line_cuts_across_the_car_park_and_start_and_goal_are_on_the_path():
    sc = build_scenario("car-park", seed=0)
    w = sc.world
    assert w.region_at(sc.start.xy) == "path"
    assert w.region_at(np.array(sc.goal_xy)) == "path"
    line = sc.start.xy + np.linspace(0.0, 1.0, 201)[:, None] * (np.array(sc.goal_xy) - sc.start.xy)
    kinds = w.region_at(line)
    assert kinds.count("car-park") > 100, "most of the straight line lies in the car park"
    trav = w.traversable_at(line)
    assert not trav.all()
    assert not bool(w.traversable_at(np.array([5.0, 6.0])))  # the car park is not walkable for the robot
    # the L-shaped path connects start and goal: along x to the corner, then along y
    leg1 = np.column_stack([np.linspace(0.0, 11.0, 50), np.zeros(50)])
    leg2 = np.column_stack([np.full(50, 11.0), np.linspace(0.0, 11.0, 50)])
    assert w.traversable_at(leg1).all() and w.traversable_at(leg2).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_step_in_the_person_is_hidden_behind_the_block_from_the_start(seed):
    sc = build_scenario("step-in", seed=seed)
    sim = Simulation(sc, StackSettings(), RunOptions(seed=seed))
    shapes = sim.shapes
    assert len(shapes) == 1 and shapes.kind == ("person",)
    frame = sim.sense()
    assert len(frame.points_xyz) > 1000
    assert not (frame.truth.hit >= 0).any(), "no LiDAR return on the person from the start pose"
    # not a vacuous check: from beyond the block the same person is plainly seen
    lidar = Lidar(LidarSpec(), np.random.default_rng(seed))
    beyond = lidar.scan(sc.world, Pose2D(9.0, 0.0, math.pi, Frame.ODOM), shapes)
    assert int((beyond.hit == 0).sum()) >= 20
    # and the person steps from behind the block onto the robot's straight line to the goal
    agent = sc.agents[0]
    assert agent.scripted and agent.start[1] < -1.0
    assert any(abs(wy - sc.start.y) < 0.35 for _, wy in agent.waypoints)
    assert sc.start.x < agent.start[0] < sc.goal_xy[0]


def test_protruding_pipe_is_at_the_robots_chest_height_next_to_its_path():
    sc = build_scenario("protruding-pipe", seed=0)
    pipe = [s for s in sc.world.segments if s.label == "pipe"]
    assert len(pipe) == 1
    p = pipe[0]
    assert 0.0 < p.z_min_m < 0.55 and p.z_max_m <= 0.55
    # the straight line start -> goal passes within the robot's footprint of the pipe's tip
    line = np.column_stack([np.linspace(sc.start.x, sc.goal_xy[0], 200), np.full(200, sc.start.y)])
    assert float(sc.world.clearance(line, 0.35, (0.0, 0.55)).min()) < 0.0
    # but the pipe does not block a robot that keeps to the far side
    assert float(sc.world.clearance(line + [0.0, 0.9], 0.35, (0.0, 0.55)).min()) > 0.0


# ------------------------------------------------------------------ g2nav-safe scenarios: the replayable scenes

SCENE_LINE = "0\t1\t1.0\t2.0\n10\t1\t1.5\t2.0\n"


def _fake_data(root):
    for scene in ("biwi_hotel", "ucy_zara01"):
        (root / "pedestrians" / scene).mkdir(parents=True)
        (root / "pedestrians" / scene / f"{scene}.txt").write_text(SCENE_LINE)
    return root


def _replay_line(capsys) -> str:
    from g2nav_safe.cli import main

    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines[:10]] == NAMES  # the scenarios first, as before
    (line,) = [x for x in lines if x.startswith("replayed real crowds")]
    return line


def test_scenarios_lists_the_replayable_scenes_of_the_data_root(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("G2NAV_DATA", str(_fake_data(tmp_path)))
    line = _replay_line(capsys)
    assert line.endswith(": biwi_hotel, ucy_zara01") and str(tmp_path) in line


@pytest.mark.parametrize("where", ["missing", "empty"])
def test_scenarios_says_in_one_line_when_there_is_no_data_and_how_to_point_at_it(tmp_path, monkeypatch, capsys,
                                                                                 where):
    target = tmp_path / "missing" if where == "missing" else tmp_path
    monkeypatch.setenv("G2NAV_DATA", str(target))
    line = _replay_line(capsys)
    assert "none:" in line and "set G2NAV_DATA to the data root" in line and "pedestrians/" in line
    assert str(target) in line


def test_scenarios_without_g2nav_data_and_without_shared_data_says_so(monkeypatch, capsys):
    from g2nav_safe.sim import replay

    def nothing():
        raise G2NavError("no data directory")
    monkeypatch.delenv("G2NAV_DATA", raising=False)
    monkeypatch.setattr(replay, "default_data_dir", nothing)
    line = _replay_line(capsys)
    assert "none: no ETH/UCY data found: set G2NAV_DATA" in line
