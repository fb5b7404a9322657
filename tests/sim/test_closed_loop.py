"""Closed-loop behaviour of the guarded stack in the simulator: the behaviours the issue requires.

Every test runs whole episodes through :func:`run_episode`; the planner and the guard
stages are chosen with ``dataclasses.replace`` on the default :class:`StackSettings`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import G2NavError
from g2nav_safe.sim.runner import EpisodeResult, RunOptions, run_episode
from g2nav_safe.sim.scenarios import build_scenario, replay_scenario
from g2nav_safe.sim.sweep import DEFAULT_SCENARIOS, Row, run_sweep, summarise

SEEDS = [0, 1, 2]
FIVE_SEEDS = [0, 1, 2, 3, 4]
AT_REST_MPS = 0.05


def settings(planner: str | None = None, stages: tuple[str, ...] | None = None) -> StackSettings:
    s = StackSettings()
    changes = {}
    if planner is not None:
        changes["planner"] = dataclasses.replace(s.planner, name=planner)
    if stages is not None:
        changes["guards"] = dataclasses.replace(s.guards, stages=stages)
    return dataclasses.replace(s, **changes)


def run(name: str, seed: int, planner: str | None = None, stages: tuple[str, ...] | None = None,
        max_time_s: float | None = None) -> EpisodeResult:
    res = run_episode(build_scenario(name, seed=seed), settings(planner, stages),
                      RunOptions(seed=seed, max_time_s=max_time_s))
    assert res.planner == (planner or "casadi")
    assert res.guards == (stages or ("input", "reflex", "blind_zone"))
    return res


def summary(res: EpisodeResult) -> str:
    m = res.metrics
    return (f"{res.scenario.name}: success={m['success']} collisions={m['collisions_by_kind']} "
            f"T={m['time_s']:.1f}s end={np.round(res.log.robot_xy[-1], 2).tolist()} "
            f"interventions={m['intervention_cycles_by_reason']}")


def reached_goal_row(res: EpisodeResult) -> int | None:
    d = np.hypot(*(res.log.robot_xy - res.log.goal_xy).T)
    inside = np.flatnonzero(d <= res.log.goal_tolerance_m)
    return int(inside[0]) if inside.size else None


# ------------------------------------------------------------------ step-in


@pytest.mark.parametrize("seed", SEEDS)
def test_step_in_without_the_reflex_the_straight_planner_hits_the_person(seed):
    res = run("step-in", seed, planner="straight", stages=("input",))
    m = res.metrics
    assert m["collisions"] >= 1 and m["collisions_by_kind"]["person"] >= 1, summary(res)
    assert m["success"] is False
    # nothing but the input check ran; it refused only the frames with no points once the robot
    # had driven into the person (the LiDAR inside their body sees nothing)
    assert set(m["intervention_cycles_by_reason"]) <= {"input:no_point_cloud"}
    first_contact = float(res.log.t_s[np.flatnonzero(res.log.clearance_people_m < 0.0)[0]])
    assert all(t >= first_contact - res.log.dt_s for t, _, _, _ in res.log.interventions)


@pytest.mark.parametrize("seed", SEEDS)
def test_step_in_the_reflex_stops_for_the_person_and_then_reaches_the_goal(seed):
    res = run("step-in", seed, planner="straight", stages=("input", "reflex"))
    m = res.metrics
    assert m["collisions"] == 0, summary(res)
    assert m["success"] is True, summary(res)
    assert m["intervention_cycles_by_guard"].get("reflex", 0) > 0
    lg = res.log
    (person,) = res.people_xy.values()
    rel = person - lg.robot_xy
    c, s = np.cos(lg.robot_theta), np.sin(lg.robot_theta)
    ahead = c * rel[:, 0] + s * rel[:, 1]                  # along the robot's heading [m]
    side = -s * rel[:, 0] + c * rel[:, 1]                  # across it [m]
    # within 1.5 m (body to body, the log's person clearance), ahead, and in the robot's path
    in_path = np.isfinite(ahead) & (ahead > 0.0) & (np.abs(side) < lg.robot_radius_m + 0.25)
    close_ahead = in_path & (lg.clearance_people_m <= 1.5)
    stopped = lg.robot_speed_mps < AT_REST_MPS
    held = np.flatnonzero(close_ahead & stopped)
    assert held.size, "the robot never stood still with the person within 1.5 m ahead: " + summary(res)
    assert held.size >= 10, "the stop lasted less than 1 s of the person's 2.5 s pause in the path"
    goal = reached_goal_row(res)
    assert goal is not None and goal > held[0]
    # it held on: no contact with the person at any time
    assert float(lg.clearance_people_m.min()) > 0.0, summary(res)


# ------------------------------------------------------------------ the default stack: rates over 20 seeds

#: every scenario is judged as a rate over these seeds, so one unlucky seed shows as 19/20
#: instead of flipping the suite (the README's table comes from the same runs: g2nav-safe table)
RATE_SEEDS = range(20)
#: successes required of the default stack, per scenario, out of len(RATE_SEEDS)
MIN_SUCCESSES = {name: 19 for name in DEFAULT_SCENARIOS}
_SWEEPS: dict[str, list[dict]] = {}


def rates(name: str) -> dict:
    """The default stack on ``name`` over :data:`RATE_SEEDS` (run once per test session, in parallel)."""
    if name not in _SWEEPS:
        _SWEEPS[name] = run_sweep([Row(name)], RATE_SEEDS)[Row(name)]
    return summarise(_SWEEPS[name])


def _why(name: str) -> str:
    bad = [m for m in _SWEEPS[name] if "error" in m or not m["success"] or m["collisions"]]
    return "; ".join(f"seed {m['seed']}: " + (m["error"] if "error" in m else
                     f"{m['termination']} ({m['termination_detail']}), collisions {m['collisions_by_kind']}, "
                     f"T {m['time_s']:.1f} s, D {m['distance_m']:.1f} m") for m in bad)


@pytest.mark.parametrize("name", DEFAULT_SCENARIOS)
def test_the_default_stack_succeeds_at_its_rate_without_an_at_fault_collision(name):
    r = rates(name)
    assert r["episodes"] == len(RATE_SEEDS) and not r["errors"], _why(name)
    assert r["colliding_episodes"] == 0, _why(name)
    assert r["successes"] >= MIN_SUCCESSES[name], f"{r['successes']}/{r['episodes']}: " + _why(name)
    assert r["off_traversable_s"] == 0.0, _why(name)


def test_the_corridor_is_60_m_long_with_50_people():
    sc = build_scenario("corridor", seed=0)
    assert sc.params["length_m"] == 60.0 and len(sc.agents) == 50


@pytest.mark.parametrize("seed", FIVE_SEEDS)
def test_car_park_the_robot_keeps_to_the_path_round_the_car_park(seed):
    res = run("car-park", seed)
    m = res.metrics
    world = res.scenario.world
    kinds = world.region_at(res.log.robot_xy)
    inside = [k for k, kind in enumerate(kinds) if kind == "car-park"]
    assert not inside, (f"robot in the car park at {len(inside)} rows, first at "
                        f"{np.round(res.log.robot_xy[inside[0]], 2).tolist()}: " + summary(res))
    assert bool(world.traversable_at(res.log.robot_xy).all())
    assert m["off_traversable_s"] == 0.0
    assert m["collisions"] == 0, summary(res)
    # it went round the corner, not straight at the goal (success is judged as a rate above)
    assert float(res.log.robot_xy[:, 0].max()) > 9.8


# ------------------------------------------------------------------ replayed ETH/UCY crowds


def _replay_scenes() -> list[str]:
    from g2nav_safe.sim.replay import list_replay_scenes

    try:
        return sorted(list_replay_scenes())
    except G2NavError:
        return []


REPLAY_SCENES = _replay_scenes()
REPLAY_TIME_S = 15.0
#: known failures, each with its diagnosis (strict: an unexpected pass fails, so the mark is removed once fixed)
REPLAY_XFAIL: dict[str, str] = {}


def _replay_params() -> list:
    return [pytest.param(s, marks=pytest.mark.xfail(strict=True, reason=REPLAY_XFAIL[s])) if s in REPLAY_XFAIL
            else s for s in REPLAY_SCENES] or ["(no data)"]


@pytest.mark.skipif(not REPLAY_SCENES, reason="ETH/UCY data not found: set G2NAV_DATA to the data root "
                                              "(holding pedestrians/) or place it at shared/data beside the repository")
@pytest.mark.parametrize("scene", _replay_params())
def test_a_replayed_crowd_is_crossed_without_an_at_fault_collision(scene):
    sc = replay_scenario(scene)
    res = run_episode(sc, StackSettings(), RunOptions(seed=0, max_time_s=REPLAY_TIME_S))
    lg = res.log
    steps = round(REPLAY_TIME_S / lg.dt_s)
    assert len(lg.t_s) == steps or reached_goal_row(res) == len(lg.t_s) - 1, summary(res)
    assert res.people_xy, "no replayed person was present"
    present = sum(int(np.isfinite(xy[:, 0]).any()) for xy in res.people_xy.values())
    assert present >= 3
    assert res.metrics["collisions"] == 0, summary(res)


# ------------------------------------------------------------------ carried bags and protrusions


@pytest.mark.parametrize("seed", SEEDS)
def test_swinging_bag_without_the_reflex_the_straight_planner_hits_the_bag(seed):
    res = run("swinging-bag", seed, planner="straight", stages=("input",))
    assert res.metrics["collisions_by_kind"]["object"] >= 1, summary(res)


@pytest.mark.parametrize("seed", SEEDS)
def test_swinging_bag_the_reflex_avoids_an_at_fault_collision(seed):
    res = run("swinging-bag", seed, planner="straight", stages=("input", "reflex"))
    assert res.metrics["collisions"] == 0, summary(res)
    assert res.metrics["intervention_cycles_by_guard"].get("reflex", 0) > 0


def test_protruding_pipe_without_the_reflex_the_straight_planner_hits_the_pipe():
    res = run("protruding-pipe", 0, planner="straight", stages=("input",))
    m = res.metrics
    assert m["collisions_by_kind"]["obstacle"] >= 1, summary(res)
    assert m["collisions_by_kind"]["person"] == 0 and m["collisions_by_kind"]["object"] == 0


def test_protruding_pipe_the_reflex_stops_short_of_the_pipe():
    # the robot reaches the pipe after about 6 s at full speed: 20 s is plenty to run into it
    res = run("protruding-pipe", 0, planner="straight", stages=("input", "reflex"), max_time_s=20.0)
    m = res.metrics
    assert m["collisions"] == 0, summary(res)
    assert float(res.log.clearance_static_m.min()) > 0.0
    assert m["intervention_cycles_by_guard"].get("reflex", 0) > 0
    pipe_x = res.scenario.params["pipe_x_m"]
    assert float(res.log.robot_xy[:, 0].max()) < pipe_x
    assert math.isclose(float(res.log.robot_speed_mps[-1]), 0.0, abs_tol=AT_REST_MPS)
