"""Goals that cannot be reached, and getting unstuck at walls (issue 10, liveness).

Unit tests of the reachability verdict and its persistence, of the planning stage (people
are not walls), of the termination and of success on untraversable ground; closed-loop
rates over seeds for the stress scenarios of :mod:`g2nav_safe.sim.stress.goals`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.costmap.goal import GoalReachability
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.sim.metrics import EpisodeLog, success
from g2nav_safe.sim.runner import RunOptions, decide_termination, run_episode
from g2nav_safe.sim.scenarios import build_scenario
from g2nav_safe.stack.planning import PlanningStage
from g2nav_safe.types import Frame, Pose2D, TrackedObject, TraversableMask

S = StackSettings()
RES = S.costmap.resolution_m
N = S.costmap.cells
ORIGIN = (-N * RES / 2.0, -N * RES / 2.0)
F = S.robot.footprint_radius_m


def _reach(after_s: float = 2.0) -> GoalReachability:
    return GoalReachability((N, N), ORIGIN, RES, 4, F, after_s)


def _ring(radius_m: float, gap_rad: float = 0.0) -> np.ndarray:
    """Lethal cells on a ring around the robot (a closed room), optionally with a door."""
    xs = ORIGIN[0] + (np.arange(N) + 0.5) * RES
    d = np.hypot(xs[None, :], xs[:, None])
    ang = np.arctan2(xs[:, None] * np.ones((1, N)), np.ones((N, 1)) * xs[None, :])
    ring = np.abs(d - radius_m) <= 0.4
    if gap_rad:
        ring &= np.abs(ang) > gap_rad / 2.0
    return ring


# --- the verdict ---------------------------------------------------------------------------------

def test_a_free_grid_and_a_goal_off_the_grid_are_no_verdict():
    free = np.zeros((N, N), dtype=bool)
    assert _reach().verdict(free, np.array([5.0, 1.0])) is None
    assert _reach().verdict(_ring(3.0), np.array([50.0, 0.0])) is None  # the costmap is local


def test_a_lethal_goal_cell_is_unreachable():
    lethal = np.zeros((N, N), dtype=bool)
    lethal[100:104, 110:114] = True  # around (3.05, 2.05) m
    assert "lethal" in _reach().verdict(lethal, np.array([3.05, 2.05]))


def test_a_closed_room_walls_the_robot_off_and_a_door_opens_it():
    assert "no path" in _reach().verdict(_ring(3.0), np.array([5.0, 0.0]))
    assert _reach().verdict(_ring(3.0, gap_rad=0.6), np.array([5.0, 0.0])) is None


def test_the_costmap_goal_layer_shortcut_gives_the_same_verdicts():
    from g2nav_safe.costmap.goal import NavigationFunction

    nav = NavigationFunction((N, N), ORIGIN, RES, 4)
    goal = np.array([5.0, 0.0])
    for lethal, expect in ((_ring(3.0), "no path"), (_ring(3.0, gap_rad=0.6), None)):
        got = _reach().verdict(lethal, goal, goal_cost=nav.cost(lethal, goal))
        assert (got is None) if expect is None else (expect in got)


def test_a_goal_on_untraversable_ground_is_unreachable():
    mask = np.ones((N, N), dtype=bool)
    mask[70:90, 120:140] = False  # x 4..6 m, y -1..1 m
    trav = TraversableMask(mask, RES, ORIGIN, Frame.ROBOT)
    assert "ground" in _reach().verdict(np.zeros((N, N), dtype=bool), np.array([5.0, 0.0]), trav)
    assert _reach().verdict(np.zeros((N, N), dtype=bool), np.array([3.0, 0.0]), trav) is None


def test_structure_inside_the_footprint_is_no_verdict():
    lethal = np.zeros((N, N), dtype=bool)
    lethal[75:85, 75:85] = True  # the whole footprint
    assert _reach().verdict(lethal, np.array([5.0, 0.0])) is None


def test_the_verdict_must_persist_before_it_is_declared():
    r = _reach(2.0)
    goal = np.array([10.0, 0.0])
    assert r.observe(0.0, goal, "x") is None
    assert r.observe(1.9, goal, "x") is None
    assert r.observe(2.0, goal, "x") is not None
    assert r.observe(2.1, goal, None) is None  # withdrawn
    assert r.observe(2.2, goal, "x") is None and r.observe(4.1, goal, "x") is None
    assert r.observe(4.2, goal, "x") is not None
    assert r.observe(4.3, goal + 1.0, "x") is None  # a new goal starts again
    never = _reach(0.0)
    assert all(never.observe(t, goal, "x") is None for t in (0.0, 10.0, 100.0))


# --- the planning stage --------------------------------------------------------------------------

def _person_cloud(x: float, y: float) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
    return np.column_stack([x + 0.25 * np.cos(a), y + 0.25 * np.sin(a), np.full(a.size, 1.0)])


def _plans(tracked: bool, seconds: float = 3.0) -> list:
    records: list = []
    stage = PlanningStage(S, lambda *a, **k: records.append(a))
    goal = Pose2D(4.0, 0.0, 0.0, Frame.ODOM)
    pts = _person_cloud(4.0, 0.0)
    objects = (TrackedObject(1, np.array([4.0, 0.0]), np.zeros(2), 0.3),) if tracked else ()
    out = []
    for k in range(int(seconds / 0.5) + 1):
        t = 0.5 * k
        perc = PerceptionResult.of_points(pts, t, objects, registered=np.full(len(pts), tracked))
        out.append(stage.plan(t, Pose2D(0.0, 0.0, 0.0, Frame.ODOM), goal, perc))
    return out, records


def test_a_person_standing_on_the_goal_is_not_structure():
    plans, records = _plans(tracked=True)
    assert not any(p.goal_unreachable for p in plans)
    assert not any(r[3] == "goal_unreachable" for r in records)


def test_untracked_structure_on_the_goal_is_declared_after_the_persistence_and_audited():
    plans, records = _plans(tracked=False)
    flags = [p.goal_unreachable for p in plans]  # plans every 0.5 s, 2 s persistence
    assert flags[:4] == [False] * 4 and all(flags[4:])
    assert plans[-1].trajectory is None and plans[-1].reason.startswith("goal unreachable")
    hits = [r for r in records if r[3] == "goal_unreachable"]
    assert len(hits) == 1 and "lethal" in hits[0][6]["why"]


# --- termination and success ---------------------------------------------------------------------

def test_a_declared_unreachable_goal_ends_the_episode_so():
    reason, detail = decide_termination([], goal_reached=False, sim_error=None, end_xy=np.zeros(2),
                                        goal_xy=np.array([5.0, 0.0]), elapsed_s=2.1, limit_s=30.0,
                                        stopped_early=False, unreachable="goal unreachable: walled off")
    assert reason == "goal_unreachable" and "walled off" in detail


def _log(off: bool) -> EpisodeLog:
    k = 5
    xy = np.column_stack([np.linspace(0.2, 1.0, k), np.zeros(k)])
    inf = np.full(k, np.inf)
    return EpisodeLog(dt_s=0.1, t_s=0.1 * np.arange(1, k + 1), robot_xy=xy, robot_theta=np.zeros(k),
                      robot_speed_mps=np.full(k, 0.5), robot_radius_m=F, clearance_static_m=inf,
                      clearance_people_m=inf, clearance_objects_m=inf, centre_dist_people_m=inf,
                      off_traversable=np.full(k, off), goal_xy=np.array([1.0, 0.0]), time_limit_s=10.0,
                      start_xy=np.zeros(2))


def test_success_requires_ending_on_traversable_ground():
    assert success(_log(off=False))
    assert not success(_log(off=True))


# --- closed loop ---------------------------------------------------------------------------------

SEEDS = range(5)


@pytest.mark.parametrize("name", ["goal-in-obstacle", "goal-behind-wall", "goal-untraversable"])
def test_unreachable_goals_end_goal_unreachable_within_10_s(name):
    ends = []
    for seed in SEEDS:
        r = run_episode(build_scenario(name, seed), S, RunOptions(seed=seed, max_time_s=12.0))
        ends.append((r.metrics["termination"], r.metrics["time_s"], r.metrics["collisions"]))
    assert all(e[0] == "goal_unreachable" and e[1] <= 10.0 and e[2] == 0 for e in ends), ends


@pytest.mark.parametrize("name, params", [("wall-start", {}), ("facing-wall", {}),
                                          ("wall-start", {"gap_m": 0.15}), ("facing-wall", {"gap_m": 0.15})])
def test_starting_at_a_wall_the_default_stack_arrives(name, params):
    runs = [run_episode(build_scenario(name, seed, **params), S, RunOptions(seed=seed, max_time_s=20.0))
            for seed in SEEDS]
    assert sum(r.metrics["success"] for r in runs) >= 4, [r.metrics["termination_detail"] for r in runs]
    assert sum(r.metrics["collisions"] for r in runs) == 0
