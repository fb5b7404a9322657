"""The progress ratchet: plans may not regress far behind the best progress reached."""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.errors import ConfigError
from g2nav_safe.types import Trajectory
from planners.progress import ProgressRatchet

DT = 0.2


def _line(direction: tuple[float, float], n: int = 20, speed: float = 1.0) -> Trajectory:
    d = np.asarray(direction, dtype=float) / np.hypot(*direction)
    xy = np.arange(n + 1)[:, None] * (speed * DT) * d
    return Trajectory.from_xy(xy, DT, start_theta=0.0)


def _progress(traj: Trajectory, goal_x: float = 50.0) -> np.ndarray:
    # a goal straight ahead along +x: progress distance = goal_x - x
    return goal_x - traj.xy[:, 0]


def test_a_plan_towards_the_goal_is_never_cut():
    r = ProgressRatchet(1.0)
    r.observe(50.0, np.zeros(2))
    t = _line((1.0, 0.2))
    out, cut = r.limit(t, _progress(t), 50.0)
    assert not cut.cut and out is t


def test_a_plan_back_towards_the_start_is_cut_at_the_allowed_regress():
    r = ProgressRatchet(1.0)
    r.observe(50.0, np.zeros(2))
    t = _line((-1.0, 0.0))  # 4 m straight back (the robot has turned round: heading 180 deg)
    out, cut = r.limit(t, _progress(t), 50.0, heading_rad=math.pi)
    assert cut.cut and not cut.hold
    assert cut.allowed_m == pytest.approx(51.0)
    assert np.all(_progress(out) <= 51.0 + 1e-9)
    assert out.xy[-1, 0] == pytest.approx(-1.0)          # stops at the allowance, at rest
    assert out.speeds_mps[-1] == 0.0 and len(out) == len(t)


def test_a_short_cut_prefix_behind_a_unicycle_becomes_a_hold():
    r = ProgressRatchet(1.0)
    r.observe(50.0, np.zeros(2))
    t = _line((-1.0, 0.0))  # behind the robot (heading 0): it would turn round for one metre
    out, cut = r.limit(t, _progress(t), 50.0, heading_rad=0.0)
    assert cut.cut and cut.hold
    assert np.allclose(out.xy, 0.0) and np.all(out.speeds_mps == 0.0)


def test_a_holonomic_base_backs_off_instead_of_holding():
    r = ProgressRatchet(1.0, unicycle=False)
    r.observe(50.0, np.zeros(2))
    t = _line((-1.0, 0.0))
    out, cut = r.limit(t, _progress(t), 50.0)
    assert cut.cut and not cut.hold and out.xy[-1, 0] == pytest.approx(-1.0)


def test_creeping_back_cycle_by_cycle_stops_at_the_allowance():
    # the robot follows each cut plan; every next plan again wants to go back 4 m
    r = ProgressRatchet(1.0, unicycle=False)
    x = 0.0
    for _ in range(50):
        d = 50.0 - x
        r.observe(d, np.array([x, 0.0]))
        t = _line((-1.0, 0.0))
        t = Trajectory.from_xy(t.xy + [x, 0.0], DT)
        out, _ = r.limit(t, _progress(t), d)
        x = float(out.xy[1, 0])  # one step along the plan
    assert x >= -1.0 - 1e-9


def test_the_robot_already_beyond_the_allowance_may_not_go_further_but_may_come_back():
    r = ProgressRatchet(1.0, unicycle=False)
    r.observe(50.0, np.zeros(2))
    r.observe(52.0, np.array([-2.0, 0.0]))  # pushed back 2 m (it moved 2 m: not a map change)
    assert r.best_m == 50.0
    back = Trajectory.from_xy(_line((-1.0, 0.0)).xy + [-2.0, 0.0], DT)
    _, cut = r.limit(back, _progress(back), 52.0)
    assert cut.cut and cut.hold
    fwd = Trajectory.from_xy(_line((1.0, 0.0)).xy + [-2.0, 0.0], DT)
    _, cut = r.limit(fwd, _progress(fwd), 52.0)
    assert not cut.cut


def test_a_route_that_got_longer_without_the_robot_moving_rebases_the_best_progress():
    # a door closed: the geodesic distance at a standing robot jumps from 50 to 58 m
    r = ProgressRatchet(1.0)
    r.observe(50.0, np.zeros(2))
    r.observe(58.0, np.zeros(2))
    assert r.best_m == 58.0
    t = _line((1.0, 0.0))
    _, cut = r.limit(t, 58.0 - t.xy[:, 0], 58.0)
    assert not cut.cut


def test_unknown_distances_are_not_judged_as_regress():
    # lethal or unreachable waypoints (inf) are verification's and the guards' business: the
    # straight test planner must still drive into an obstacle when the guards are off
    r = ProgressRatchet(1.0)
    r.observe(50.0, np.zeros(2))
    t = _line((1.0, 0.0))
    d = _progress(t)
    d[8:] = np.inf
    out, cut = r.limit(t, d, 50.0)
    assert not cut.cut and out is t
    back = _line((-1.0, 0.0))
    d = _progress(back)
    d[2] = np.inf
    _, cut = r.limit(back, d, 50.0, heading_rad=math.pi)
    assert cut.cut and cut.index == 6  # the first finite waypoint beyond 51 m


def test_nothing_observed_means_nothing_cut():
    r = ProgressRatchet(1.0)
    t = _line((-1.0, 0.0))
    out, cut = r.limit(t, _progress(t), math.inf)
    assert not cut.cut and out is t


def test_settings_validate_the_regress_limit():
    s = from_mapping(StackSettings, {"planner": {"max_regress_m": 2.5}})
    assert s.planner.max_regress_m == 2.5 and s.planner.limit_regress
    with pytest.raises(ConfigError, match="planner.max_regress_m"):
        from_mapping(StackSettings, {"planner": {"max_regress_m": -1.0}})
    with pytest.raises(ConfigError, match="planner.limit_regress"):
        from_mapping(StackSettings, {"planner": {"limit_regress": "yes"}})
    assert StackSettings().planner.max_regress_m == 1.0


def test_a_unicycle_waits_instead_of_turning_round_to_retreat_within_the_allowance():
    r = ProgressRatchet(1.0)
    r.observe(50.0, np.zeros(2))
    t = _line((-1.0, 0.0), n=3)  # 0.6 m straight back: within the 1 m allowance, but behind
    out, cut = r.limit(t, _progress(t), 50.0)
    assert cut.cut and cut.hold and cut.index == -1
    assert np.allclose(out.xy, 0.0)
    # the same step back for a robot already facing that way is driven
    _, cut = r.limit(t, _progress(t), 50.0, heading_rad=math.pi)
    assert not cut.cut
    # and a sideways step (making room at the wall) is driven too
    side = _line((0.1, -1.0), n=3)
    _, cut = r.limit(side, _progress(side), 50.0)
    assert not cut.cut
    # a holonomic base may back off
    h = ProgressRatchet(1.0, unicycle=False)
    h.observe(50.0, np.zeros(2))
    _, cut = h.limit(t, _progress(t), 50.0)
    assert not cut.cut
