"""The closed-loop runner: the episode log and metrics, determinism.

(The ground-truth perception's own tests are in tests/perception/.)
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.sim.metrics import METRIC_KEYS, compute_metrics
from g2nav_safe.sim.runner import RunOptions, Simulation, run_episode
from g2nav_safe.sim.scenarios import Scenario, build_scenario
from g2nav_safe.sim.world import Region, World
from g2nav_safe.types import Frame, Pose2D

# ------------------------------------------------------------------ episodes


def open_floor(goal_x: float = 4.0) -> Scenario:
    world = World(regions=(Region(((-3.0, -3.0), (10.0, -3.0), (10.0, 3.0), (-3.0, 3.0)), "floor"),))
    return Scenario("open", "open floor", world, (), Pose2D(0.0, 0.0, 0.0, Frame.ODOM), (goal_x, 0.0), 20.0)


def straight() -> StackSettings:
    s = StackSettings()
    return dataclasses.replace(s, planner=dataclasses.replace(s.planner, name="straight"))


@pytest.fixture(scope="module")
def crossing_3s():
    return run_episode(build_scenario("crossing", seed=0), options=RunOptions(seed=0, max_time_s=3.0))


def test_a_short_episode_gives_a_consistent_log_and_every_metric(crossing_3s):
    res = crossing_3s
    lg = res.log
    n = len(lg.t_s)
    assert n == 30  # 3 s at 10 Hz, the goal 13 m away is out of reach
    np.testing.assert_allclose(lg.t_s, 0.1 * np.arange(1, n + 1), atol=1e-9)
    for arr in (lg.robot_theta, lg.robot_speed_mps, lg.clearance_static_m, lg.clearance_people_m,
                lg.clearance_objects_m, lg.centre_dist_people_m, lg.off_traversable):
        assert arr.shape == (n,)
    assert lg.robot_xy.shape == (n, 2) and res.cycle_ms.shape == (n,)
    lg.validate()
    assert list(res.metrics) == list(METRIC_KEYS)
    assert res.metrics == compute_metrics(lg)
    json.dumps(res.metrics)  # serialisable
    assert res.metrics["success"] is False
    assert res.metrics["time_s"] == pytest.approx(3.0)
    assert res.metrics["termination"] == "time_limit"
    assert "max_time_s = 3.0 s" in res.metrics["termination_detail"]
    assert 0.5 < res.metrics["distance_m"] < 3.0
    assert lg.robot_speed_mps.max() <= StackSettings().robot.max_speed_mps + 1e-9
    # the people of the scenario, each with a track over the whole log (NaN where absent)
    assert res.people_xy and all(xy.shape == (n, 2) for xy in res.people_xy.values())
    assert res.planner == "casadi" and res.guards == ("input", "reflex", "blind_zone")
    assert res.frames == []  # not recorded by default
    assert res.intervention_xy.shape == (len(lg.interventions), 2)
    np.testing.assert_array_equal(lg.start_xy, [0.0, 0.0])
    np.testing.assert_array_equal(lg.goal_xy, [13.0, 0.0])


def test_an_episode_stops_at_the_goal():
    res = run_episode(open_floor(4.0), straight(), RunOptions(seed=0))
    lg = res.log
    assert res.metrics["success"] is True and res.metrics["collisions"] == 0
    assert res.metrics["termination"] == "goal_reached"
    assert float(np.hypot(*(lg.robot_xy[-1] - [4.0, 0.0]))) <= 0.5 + 1e-9
    # it stopped at the first step within the tolerance, not at the time limit
    assert len(lg.t_s) < 100
    assert (np.hypot(lg.robot_xy[:-1, 0] - 4.0, lg.robot_xy[:-1, 1]) > 0.5).all()
    assert res.metrics["min_clearance_m"] is None  # nothing in the world to be near
    assert res.snapshot is not None


def test_record_frames_keeps_one_frame_per_step():
    res = run_episode(open_floor(4.0), straight(), RunOptions(seed=0, record_frames=True, max_time_s=1.0))
    assert len(res.frames) == len(res.log.t_s) == 10
    f = res.frames[0]
    assert f.time_s == 0.0 and f.action == "PASS" and f.points_xy.shape[1] == 2


def test_a_traversable_mask_is_given_only_where_some_ground_is_not_traversable():
    s = StackSettings()
    assert Simulation(open_floor(), s, RunOptions()).traversable_mask(16.0, 0.1) is None
    mask = Simulation(build_scenario("car-park"), s, RunOptions()).traversable_mask(16.0, 0.1)
    assert mask is not None and mask.frame is Frame.ROBOT
    assert mask.mask.shape == (160, 160) and mask.mask.any() and not mask.mask.all()


# ------------------------------------------------------------------ determinism


def _run(seed: int, scenario_seed: int | None = None):
    sc = build_scenario("crossing", seed=seed if scenario_seed is None else scenario_seed)
    return run_episode(sc, options=RunOptions(seed=seed, max_time_s=5.0))


@pytest.mark.parametrize("seed", [0, 3])
def test_the_same_seed_gives_the_same_episode_bit_for_bit(seed):
    a, b = _run(seed), _run(seed)
    assert json.dumps(a.metrics) == json.dumps(b.metrics)
    assert a.log.robot_xy.tobytes() == b.log.robot_xy.tobytes()
    np.testing.assert_array_equal(a.log.robot_speed_mps, b.log.robot_speed_mps)
    assert a.log.interventions == b.log.interventions
    assert sorted(a.people_xy) == sorted(b.people_xy)
    for k in a.people_xy:
        np.testing.assert_array_equal(a.people_xy[k], b.people_xy[k])


def test_different_seeds_give_different_episodes():
    a, b = _run(0), _run(1)
    assert a.log.robot_xy.shape != b.log.robot_xy.shape or not np.array_equal(a.log.robot_xy, b.log.robot_xy)
    assert json.dumps(a.metrics) != json.dumps(b.metrics)
    # the run seed alone (sensors, odometry) changes the episode even in the same scenario
    c = _run(1, scenario_seed=0)
    assert not np.array_equal(a.log.robot_xy, c.log.robot_xy)


# ------------------------------------------------------------------ how an episode ends


def test_the_scenario_time_limit_ends_an_episode_as_time_limit():
    sc = dataclasses.replace(open_floor(8.0), time_limit_s=1.5)
    m = run_episode(sc, straight(), RunOptions(seed=0)).metrics
    assert m["termination"] == "time_limit" and m["success"] is False
    assert m["termination_detail"].startswith("goal not reached within 1.5 s")


def test_a_robot_held_in_front_of_the_pipe_by_the_reflex_is_blocked_by_guard():
    # the straight planner aims past the pipe; the reflex stops the robot in front of it for good
    s = dataclasses.replace(straight(), guards=dataclasses.replace(StackSettings().guards,
                                                                      stages=("input", "reflex")))
    res = run_episode(build_scenario("protruding-pipe", seed=0), s, RunOptions(seed=0, max_time_s=10.0))
    m = res.metrics
    assert m["termination"] == "blocked_by_guard", m["termination_detail"]
    assert m["termination_detail"].startswith("blocked by reflex: ")
    assert m["collisions"] == 0 and m["intervention_cycles_by_guard"]["reflex"] > 0


def test_a_simulator_exception_ends_the_episode_as_an_error_not_a_traceback(monkeypatch):
    real = Simulation.advance

    def advance(self, command, dt_s, timings=None):
        if self.time_s >= 0.45:
            raise FloatingPointError("crowd exploded")
        real(self, command, dt_s, timings)
    monkeypatch.setattr(Simulation, "advance", advance)
    res = run_episode(open_floor(8.0), straight(), RunOptions(seed=0))
    m = res.metrics
    assert m["termination"] == "error"
    assert "FloatingPointError: crowd exploded" in m["termination_detail"]
    assert len(res.log.t_s) == 5 and m["time_s"] == pytest.approx(0.5)  # the steps before it
    res.log.validate()


def test_a_simulator_that_fails_at_once_still_gives_a_result(monkeypatch):
    def sense(self, timings=None):
        raise RuntimeError("lidar unplugged")
    monkeypatch.setattr(Simulation, "sense", sense)
    res = run_episode(open_floor(), straight(), RunOptions(seed=0))
    assert res.metrics["termination"] == "error" and "lidar unplugged" in res.metrics["termination_detail"]
    assert len(res.log.t_s) == 1


def test_a_failing_control_stack_stays_fail_closed_and_ends_as_error(monkeypatch):
    from g2nav_safe.stack.follow import FollowStage

    def broken(self, *args, **kwargs):
        raise ZeroDivisionError("bad cycle")
    monkeypatch.setattr(FollowStage, "step", broken)
    res = run_episode(open_floor(), straight(), RunOptions(seed=0, max_time_s=1.0))
    m = res.metrics
    assert m["termination"] == "error" and "ZeroDivisionError: bad cycle" in m["termination_detail"]
    assert "fail-closed" in m["termination_detail"]
    assert res.log.robot_speed_mps.max() == 0.0  # it never moved


def test_no_plan_for_the_last_seconds_is_goal_unreachable(monkeypatch):
    from planners.base import PlanResult
    from planners.straight import StraightPlanner

    def no_path(self, costmap, start, goal, warm_start=None):
        return PlanResult(False, None, math.inf, 0, 0.0, self.name, "no path")
    monkeypatch.setattr(StraightPlanner, "plan", no_path)
    s = straight()
    s = dataclasses.replace(s, planner=dataclasses.replace(s.planner, fallback=()))
    m = run_episode(open_floor(), s, RunOptions(seed=0, max_time_s=6.0)).metrics
    assert m["termination"] == "goal_unreachable", m["termination_detail"]
    assert "no planner found a path" in m["termination_detail"]


def test_decide_termination_precedence():
    from g2nav_safe.sim.runner import CycleStatus, decide_termination

    still = [CycleStatus(0.1 * i, np.zeros(2), "reflex", "near_field_intrusion", True) for i in range(60)]
    kw = {"end_xy": np.zeros(2), "goal_xy": np.array([5.0, 0.0]), "elapsed_s": 6.0, "limit_s": 6.0,
          "stopped_early": False}
    assert decide_termination(still, goal_reached=True, sim_error=None, **kw)[0] == "goal_reached"
    assert decide_termination(still, goal_reached=False, sim_error="X: y", **kw) == (
        "error", "simulator error at 6.0 s: X: y")
    reason, detail = decide_termination(still, goal_reached=False, sim_error=None, **kw)
    assert reason == "blocked_by_guard" and detail.startswith("blocked by reflex: near_field_intrusion (50 of 50")
    # held only a third of the window: not blocked
    mixed = [dataclasses.replace(st, guard=None, reason="") if i % 3 else st for i, st in enumerate(still)]
    assert decide_termination(mixed, goal_reached=False, sim_error=None, **kw)[0] == "time_limit"
    # held but moving (a LIMIT while driving): not blocked
    moving = [dataclasses.replace(st, xy=np.array([0.1 * i, 0.0])) for i, st in enumerate(still)]
    assert decide_termination(moving, goal_reached=False, sim_error=None,
                              **{**kw, "end_xy": np.array([6.0, 0.0])})[0] == "time_limit"
    unplanned = [dataclasses.replace(st, planned=False) for st in still]
    assert decide_termination(unplanned, goal_reached=False, sim_error=None, **kw)[0] == "goal_unreachable"
    failing = still[:-1] + [dataclasses.replace(still[-1], stack_error="ValueError: v")]
    assert decide_termination(failing, goal_reached=False, sim_error=None, **kw)[0] == "error"


# ------------------------------------------------------------------ the run's count = the audit's count


def test_the_runs_intervention_cycles_equal_the_audit_summarys(tmp_path):
    from guards.audit import AuditLog, summarise_log

    s = dataclasses.replace(straight(), guards=dataclasses.replace(StackSettings().guards,
                                                                      stages=("input", "reflex", "cbf")))
    path = tmp_path / "audit.jsonl"
    with AuditLog(path) as audit:
        res = run_episode(build_scenario("step-in", seed=0), s, RunOptions(seed=0, max_time_s=8.0), audit=audit)
    m = res.metrics
    summary = summarise_log(path)
    assert m["intervention_cycles"] > 0
    assert m["intervention_cycles"] == summary.intervention_cycles
    assert m["intervention_cycles"] == sum(m["intervention_cycles_by_guard"].values())
    # the records are more: returns to PASS, planner records, and one record per guard that did not PASS
    assert summary.records > summary.intervention_cycles


@pytest.mark.parametrize("rate, latency, field", [(0.0, 0.0, "plan_rate_hz"), (-2.0, 0.0, "plan_rate_hz"),
                                                  (math.nan, 0.0, "plan_rate_hz"), (2000.0, 0.0, "plan_rate_hz"),
                                                  (2.0, -0.1, "plan_latency_s"), (2.0, math.inf, "plan_latency_s"),
                                                  (2.0, 61.0, "plan_latency_s")])
def test_run_options_refuse_a_planning_rate_or_latency_out_of_range(rate, latency, field):
    from g2nav_safe.errors import ConfigError

    with pytest.raises(ConfigError) as exc:
        RunOptions(plan_rate_hz=rate, plan_latency_s=latency)
    assert exc.value.field == field


class _Recorder:
    """Stands in for the stack: records when the schedule plans and follows."""

    def __init__(self):
        self.calls = []

    def plan(self, inp, latency_s=0.0):
        self.calls.append(("plan", round(inp.time_s, 6), latency_s))

    def follow(self, inp):
        self.calls.append(("follow", round(inp.time_s, 6)))

    def step(self, inp):
        self.calls.append(("step", round(inp.time_s, 6)))


def test_the_plan_schedule_plans_at_its_rate_with_its_latency_and_follows_every_cycle():
    from types import SimpleNamespace

    from g2nav_safe.sim.runner import PlanSchedule

    stack = _Recorder()
    sched = PlanSchedule(2.0, 0.5)
    for k in range(12):
        sched.step(stack, SimpleNamespace(time_s=0.1 * k))
    plans = [c for c in stack.calls if c[0] == "plan"]
    assert plans == [("plan", 0.0, 0.5), ("plan", 0.5, 0.5), ("plan", 1.0, 0.5)]
    assert [c[1] for c in stack.calls if c[0] == "follow"] == [round(0.1 * k, 6) for k in range(12)]
    sync = _Recorder()
    PlanSchedule(None, 0.0).step(sync, SimpleNamespace(time_s=0.3))
    assert sync.calls == [("step", 0.3)]


def test_planning_late_the_follow_stage_waits_for_the_first_plan_then_follows_it():
    s = dataclasses.replace(straight(), planner=dataclasses.replace(straight().planner, max_plan_age_s=1.2))
    res = run_episode(open_floor(), s, RunOptions(seed=0, max_time_s=3.0, plan_rate_hz=2.0, plan_latency_s=0.5))
    v = res.log.robot_speed_mps
    assert v[:4].max() == 0.0  # no plan has arrived before t = 0.5 s
    assert v.max() > 0.5       # then it drives on the late plans
