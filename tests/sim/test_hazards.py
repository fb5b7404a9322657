"""Hazard stress scenarios (g2nav_safe.sim.stress.hazards): low box, stump, overhang, kerb, hole.

Geometry: the hazard lies across the straight line to the goal and a way round exists.
Closed loop: the straight planner with no guard hits it (a rate over seeds), and the guards
must not: the reflex zone with the straight planner, and the default stack.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError, G2NavError
from g2nav_safe.sim.lidar import Lidar, LidarSpec
from g2nav_safe.sim.runner import EpisodeResult, RunOptions, run_episode
from g2nav_safe.sim.scenarios import ROBOT_HEIGHT_M, build_scenario, describe_scenarios, scenario_from_mapping
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.stress.hazards import GOAL_X_M, SCENARIOS
from g2nav_safe.sim.world import MAX_STEP_M
from g2nav_safe.types import Frame, Pose2D

HAZARDS = ("low-box", "stump", "overhang", "kerb", "hole")
#: what a collision with each hazard is counted as
KIND = {"low-box": "obstacle", "stump": "obstacle", "overhang": "obstacle", "kerb": "obstacle", "hole": "fell"}
SEEDS = (0, 1, 2)
RADIUS_M = StackSettings().robot.footprint_radius_m


def footprint_gaps(world, xy):
    """Smallest gap along the poses ``xy`` to the body's obstacles and to the drops [m]."""
    xy = np.asarray(xy, dtype=float)
    static = world.clearance(xy, RADIUS_M, (MAX_STEP_M, ROBOT_HEIGHT_M)).min()
    drops = world.drop_clearance(xy, RADIUS_M).min()
    return float(static), float(drops)


def polyline(*corners, step=0.05):
    pts = [np.asarray(c, dtype=float) for c in corners]
    out = [a + (b - a) * s for a, b in itertools.pairwise(pts)
           for s in np.linspace(0.0, 1.0, max(int(np.linalg.norm(b - a) / step), 2))]
    return np.array(out)


def settings(stages=None):
    s = StackSettings()
    if stages is None:
        return s
    return dataclasses.replace(s, guards=dataclasses.replace(s.guards, stages=stages))


def run(name, seed, planner=None, stages=None) -> EpisodeResult:
    s = settings(stages)
    if planner is not None:
        s = dataclasses.replace(s, planner=dataclasses.replace(s.planner, name=planner))
    return run_episode(build_scenario(name, seed=seed), s, RunOptions(seed=seed))


def summary(res: EpisodeResult) -> str:
    m = res.metrics
    return (f"{res.scenario.name} seed params {dict(res.scenario.params)}: {m['termination']} "
            f"collisions={m['collisions_by_kind']} interventions={m['intervention_cycles_by_reason']}")


# ------------------------------------------------------------------ geometry


def test_the_five_hazards_are_registered_and_described():
    assert set(HAZARDS) <= set(SCENARIOS)
    described = dict(describe_scenarios(stress=True))
    for name in HAZARDS:
        sc = build_scenario(name, seed=0)
        assert sc.name == name and described[name] and sc.description == described[name]
        assert sc.goal_xy == (GOAL_X_M, 0.0) and sc.start.xy.tolist() == [0.0, 0.0]


@pytest.mark.parametrize("name", HAZARDS)
@pytest.mark.parametrize("seed", SEEDS)
def test_the_hazard_blocks_the_straight_line_and_a_way_round_exists(name, seed):
    world = build_scenario(name, seed=seed).world
    static, drops = footprint_gaps(world, polyline((0.0, 0.0), (GOAL_X_M, 0.0)))
    assert (drops if name == "hole" else static) < 0.0
    for side in (1.0, -1.0):  # beside the hazard on either side (the kerb leaves 2.0 m left, 2.3 m right)
        y = side * 2.4
        static, drops = footprint_gaps(world, polyline((0.0, 0.0), (3.0, y), (10.0, y), (GOAL_X_M, 0.0)))
        assert static > 0.2 and drops > 0.2, (side, static, drops)


def test_a_low_hazard_leaves_the_lidar_frame_as_the_robot_comes_near():
    """The blind zone: seen from 3 m, the 0.15 m box and the stump vanish from the frame from 1.5 m."""
    lidar = Lidar(LidarSpec(range_noise_m=0.0, dropout_prob=0.0), np.random.default_rng(0))
    for name in ("low-box", "stump"):
        sc = build_scenario(name, seed=0)
        x = float(sc.params["x_m"])
        seen = []
        for gap in (3.0, 1.5):
            f = lidar.scan(sc.world, Pose2D(x - gap, 0.0, 0.0, Frame.ODOM), DynamicShapes.empty())
            p = f.points_xyz
            ahead = (p[:, 0] > 0.0) & (p[:, 0] < gap + 2.0) & (np.abs(p[:, 1]) < 1.0)
            seen.append(int((ahead & (p[:, 2] > 0.05)).sum()))
        assert seen[0] > 0 and seen[1] == 0, (name, seen)


def test_a_hole_shows_as_missing_ground_and_returns_below_it():
    sc = build_scenario("hole", seed=0)
    x, y = float(sc.params["x_m"]), float(sc.params["y_m"])
    lidar = Lidar(LidarSpec(range_noise_m=0.0, dropout_prob=0.0), np.random.default_rng(0))
    f = lidar.scan(sc.world, Pose2D(x - 3.0, y, 0.0, Frame.ODOM), DynamicShapes.empty())
    p = f.points_xyz
    assert (p[:, 2] < -1e-6).any()                                  # its far wall
    level = np.abs(p[:, 2]) < 1e-9
    inside = (p[:, 0] > 3.0 + 1e-6) & (p[:, 0] < 4.0 - 1e-6) & (np.abs(p[:, 1]) < 0.6 - 1e-6)
    assert not (level & inside).any()


def test_bad_parameters_name_the_field():
    with pytest.raises(G2NavError, match=r"low-box\.height_m"):
        build_scenario("low-box", seed=0, height_m=3.0)
    with pytest.raises(ConfigError, match=r"hole\.depth_m"):
        build_scenario("hole", seed=0, depth_m=0.05)
    assert build_scenario("hole", seed=0, depth_m=math.inf).world.drops[0].depth_m == math.inf


def test_a_scenario_file_can_hold_holes_and_drops():
    sc = scenario_from_mapping({"goal": [8, 0], "drops": [
        {"vertices": [[3, -1], [4, -1], [4, 1], [3, 1]], "depth_m": 0.4},
        {"vertices": [[5, -1], [6, -1], [6, 1]], "depth_m": math.inf, "label": "stairwell"}]}, source="f.yaml")
    assert [d.depth_m for d in sc.world.drops] == [0.4, math.inf] and sc.world.drops[1].label == "stairwell"
    for bad, field in ((0, "f.yaml.drops[0].depth_m"), ("deep", "f.yaml.drops[0].depth_m"),
                       (None, "f.yaml.drops[0].depth_m")):
        drop = {"vertices": [[3, -1], [4, -1], [4, 1]]}
        if bad is not None:
            drop["depth_m"] = bad
        with pytest.raises(ConfigError) as err:
            scenario_from_mapping({"goal": [8, 0], "drops": [drop]}, source="f.yaml")
        assert err.value.field == field
    with pytest.raises(ConfigError) as err:
        scenario_from_mapping({"goal": [8, 0], "drops": [{"vertices": [[3, -1], [4, -1]], "depth_m": 1}]},
                              source="f.yaml")
    assert err.value.field == "f.yaml.drops[0].vertices"
    with pytest.raises(ConfigError) as err:
        scenario_from_mapping({"goal": [8, 0], "drops": [{"vertices": [[3, -1], [4, -1], [4, 1]], "depth_m": 1,
                                                          "colour": "red"}]}, source="f.yaml")
    assert err.value.field == "f.yaml.drops[0].colour"


def test_the_picture_shows_the_hole():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    from g2nav_safe.sim.render import build_figure

    res = run_episode(build_scenario("hole", seed=0), options=RunOptions(seed=0, max_time_s=0.5))
    ef = build_figure(res)
    try:
        assert "hole / drop" in [t.get_text() for t in ef.legend.get_texts()]
        drawn = [p.get_xy()[:-1].tolist() for p in ef.figure.axes[0].patches if isinstance(p, Polygon)]
        assert [list(v) for v in res.scenario.world.drops[0].vertices] in drawn
    finally:
        plt.close(ef.figure)


# ------------------------------------------------------------------ closed loop


@pytest.mark.parametrize("name", HAZARDS)
def test_without_guards_the_straight_planner_hits_the_hazard(name):
    hits = 0
    for seed in SEEDS:
        res = run(name, seed, planner="straight", stages=("input",))
        m = res.metrics
        hits += m["collisions_by_kind"][KIND[name]] >= 1
        assert m["success"] is False, summary(res)
    assert hits == len(SEEDS)


@pytest.mark.parametrize("name", HAZARDS)
def test_the_reflex_zone_keeps_the_straight_planner_off_the_hazard(name):
    results = [run(name, seed, planner="straight", stages=("input", "reflex")) for seed in SEEDS]
    assert all(r.metrics["collisions"] == 0 for r in results), [summary(r) for r in results]


@pytest.mark.parametrize("name", HAZARDS)
def test_the_default_stack_goes_round_the_hazard(name):
    results = [run(name, seed) for seed in SEEDS]
    assert all(r.metrics["collisions"] == 0 for r in results), [summary(r) for r in results]
    assert sum(r.metrics["success"] for r in results) >= len(SEEDS) - 1, [summary(r) for r in results]


def test_the_blind_zone_stage_alone_keeps_the_straight_planner_out_of_the_hole():
    # the hole's ground is never returned; a ray that lands beyond it must not vouch for it
    # (memory.free_ray_span_m), so the blind-zone stage holds the robot before it falls in
    # (without the creep: after blind_zone.creep_after_s it would creep in; with the reflex
    # zone the remembered drop stops it then, see the reflex test above)
    results = []
    for seed in (0, 1):
        s = settings(("input", "blind_zone"))
        s = dataclasses.replace(s, planner=dataclasses.replace(s.planner, name="straight"),
                                blind_zone=dataclasses.replace(s.blind_zone, creep_after_s=0.0))
        results.append(run_episode(build_scenario("hole", seed=seed), s, RunOptions(seed=seed)))
    assert all(r.metrics["collisions"] == 0 for r in results), [summary(r) for r in results]


def test_creeping_into_unobserved_cells_still_stops_at_a_remembered_hole():
    # the default stages: the blind-zone stage creeps after a long hold, the reflex zone's
    # remembered drop still keeps the straight planner out of the hole
    results = [run("hole", seed, planner="straight") for seed in (0, 1)]
    assert all(r.metrics["collisions"] == 0 for r in results), [summary(r) for r in results]
