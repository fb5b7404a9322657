"""Episode metrics on hand-made trajectories (g2nav_safe/sim/metrics.py)."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from g2nav_safe.errors import InputError
from g2nav_safe.sim import metrics as M
from g2nav_safe.sim.metrics import EpisodeLog
from guards.base import Action, Reason

DT = 0.1
INF = math.inf


def make_log(xy: Any = None, k: int | None = None, **over: Any) -> EpisodeLog:
    """A log of ``k`` rows at DT with nothing in the world; ``xy`` defaults to a 1 m/s drive along +x."""
    if xy is None:
        k = 50 if k is None else k
        xy = np.c_[np.arange(1, k + 1) * DT, np.zeros(k)]
    xy = np.asarray(xy, dtype=float)
    k = xy.shape[0]
    fields: dict[str, Any] = {
        "dt_s": DT, "t_s": np.arange(1, k + 1) * DT, "robot_xy": xy, "robot_theta": np.zeros(k),
        "robot_speed_mps": np.ones(k), "robot_radius_m": 0.35, "clearance_static_m": np.full(k, INF),
        "clearance_people_m": np.full(k, INF), "clearance_objects_m": np.full(k, INF),
        "centre_dist_people_m": np.full(k, INF), "off_traversable": np.zeros(k, dtype=bool),
        "goal_xy": np.array([5.0, 0.0]), "time_limit_s": 60.0, "start_xy": np.zeros(2), "interventions": []}
    fields.update(over)
    return EpisodeLog(**fields)


def straight(k: int = 50) -> np.ndarray:
    return np.c_[np.arange(1, k + 1) * DT, np.zeros(k)]


def with_overlaps(k: int, runs: list[tuple[int, int]], kind: str = "clearance_people_m", **over: Any) -> EpisodeLog:
    """Far from everything except rows [a, b) of each run, where the footprint overlaps by 5 cm."""
    c = np.full(k, 2.0)
    for a, b in runs:
        c[a:b] = -0.05
    return make_log(k=k, **{kind: c}, **over)


# ------------------------------------------------------------------------------------------- collisions


def test_driving_through_a_person_at_1mps_is_one_collision() -> None:
    # a person of radius 0.3 m at (2.5, 0); robot radius 0.35 m; surface-to-surface clearance
    xy = straight(50)
    centre = np.hypot(*(xy - [2.5, 0.0]).T)
    log = make_log(xy, clearance_people_m=centre - 0.65, centre_dist_people_m=centre)
    assert np.count_nonzero(log.clearance_people_m < 0) > 1  # the overlap lasts several rows
    assert M.collisions(log) == 1
    assert M.collisions_by_kind(log) == {"person": 1, "object": 0, "obstacle": 0, "fell": 0}


def test_overlap_for_ten_steps_counts_once() -> None:
    assert M.collisions(with_overlaps(40, [(10, 20)])) == 1


def test_two_separate_overlaps_count_twice() -> None:
    assert M.collisions(with_overlaps(40, [(5, 10), (20, 25)])) == 2


def test_overlap_while_stopped_is_not_at_fault() -> None:
    speed = np.ones(40)
    speed[10:20] = 0.0
    assert M.collisions(with_overlaps(40, [(10, 20)], robot_speed_mps=speed)) == 0


def test_at_fault_speed_threshold_is_strict() -> None:
    speed = np.full(40, M.AT_FAULT_SPEED_MPS)
    assert M.collisions(with_overlaps(40, [(10, 20)], robot_speed_mps=speed)) == 0
    speed[15] = M.AT_FAULT_SPEED_MPS + 1e-3
    assert M.collisions(with_overlaps(40, [(10, 20)], robot_speed_mps=speed)) == 1


def test_contact_that_starts_stopped_and_continues_moving_counts_once() -> None:
    # a person walks into the stopped robot (rows 10..13), then the robot drives on in contact
    speed = np.zeros(40)
    speed[14:] = 0.5
    log = with_overlaps(40, [(10, 20)], robot_speed_mps=speed)
    assert M.collisions(log) == 1
    # moving, stopping, moving again inside the same contact is still one event
    speed2 = np.ones(40)
    speed2[12:16] = 0.0
    assert M.collisions(with_overlaps(40, [(10, 20)], robot_speed_mps=speed2)) == 1


def test_touching_at_zero_clearance_is_not_a_contact() -> None:
    log = make_log(k=20, clearance_static_m=np.zeros(20))
    assert M.collisions(log) == 0


def test_contact_in_the_first_row_counts() -> None:
    assert M.collisions(with_overlaps(20, [(0, 3)])) == 1


def test_kinds_are_counted_separately_and_sum_up() -> None:
    k = 40
    people = np.full(k, 2.0)
    people[5:8] = -0.1
    bags = np.full(k, 2.0)
    bags[20:22] = -0.01
    walls = np.full(k, 2.0)
    walls[6:7] = -0.2   # same rows as the person contact: a second event
    walls[30:35] = -0.2
    log = make_log(k=k, clearance_people_m=people, clearance_objects_m=bags, clearance_static_m=walls)
    assert M.collisions_by_kind(log) == {"person": 1, "object": 1, "obstacle": 2, "fell": 0}
    assert M.collisions(log) == 4


def test_a_fall_over_a_drop_is_a_contact_of_its_own_kind_but_not_a_clearance() -> None:
    k = 30
    drops = np.full(k, 1.0)
    drops[10:15] = -0.2
    log = make_log(k=k, clearance_drops_m=drops)
    assert M.collisions_by_kind(log) == {"person": 0, "object": 0, "obstacle": 0, "fell": 1}
    m = M.compute_metrics(log)
    assert m["collisions"] == 1 and not m["success"] and m["min_clearance_m"] is None
    with pytest.raises(InputError, match="clearance_drops_m"):
        M.collisions(make_log(k=k, clearance_drops_m=np.full(k - 1, 1.0)))


# ------------------------------------------------------------------------------------------- success


def test_success_on_a_clean_straight_drive() -> None:
    assert M.success(make_log()) is True


def test_no_success_if_the_goal_is_never_reached() -> None:
    assert M.success(make_log(goal_xy=np.array([5.0, 3.0]))) is False


def test_no_success_if_a_collision_came_before_reaching() -> None:
    # the goal (5, 0) is first within 0.5 m at row 44 (x = 4.5 m)
    assert M.success(with_overlaps(50, [(10, 12)])) is False
    assert M.success(with_overlaps(50, [(44, 46)])) is False  # at the goal row itself


def test_success_if_the_collision_came_after_reaching() -> None:
    assert M.success(with_overlaps(50, [(46, 48)])) is True


def test_success_despite_a_contact_the_robot_was_not_at_fault_for() -> None:
    speed = np.ones(50)
    speed[10:12] = 0.0
    assert M.success(with_overlaps(50, [(10, 12)], robot_speed_mps=speed)) is True


def test_no_success_if_the_goal_is_reached_after_the_time_limit() -> None:
    # first within tolerance at row 44: 4.5 s into the episode
    assert M.success(make_log(time_limit_s=4.4)) is False
    assert M.success(make_log(time_limit_s=4.5)) is True


# ------------------------------------------------------------------------------------------- T and D


def test_time_and_distance_on_a_straight_5m_path_at_1mps() -> None:
    log = make_log()   # 50 rows of 0.1 s, x = 0.1 .. 5.0 m, goal (5, 0) within 0.5 m
    assert M.time_s(log) == pytest.approx(4.5)
    assert M.distance_m(log) == pytest.approx(4.5)
    far = make_log(goal_xy=np.array([20.0, 0.0]))   # never reached: the whole episode
    assert M.time_s(far) == pytest.approx(5.0)
    assert M.distance_m(far) == pytest.approx(5.0)


def test_time_does_not_depend_on_the_clock_origin() -> None:
    t0 = make_log()
    shifted = make_log(t_s=100.0 + np.arange(50) * DT)  # t_s[0] = 100 s instead of dt
    assert M.time_s(shifted) == pytest.approx(M.time_s(t0))
    assert M.success(make_log(t_s=100.0 + np.arange(50) * DT, time_limit_s=4.5)) is True


def test_distance_stops_at_the_goal_and_includes_the_first_step() -> None:
    xy = straight(70)   # drives on to 7 m past the goal
    assert M.distance_m(make_log(xy)) == pytest.approx(4.5)
    # the segment start -> row 0 counts: start 1 m behind
    assert M.distance_m(make_log(start_xy=np.array([-1.0, 0.0]))) == pytest.approx(5.5)


def test_distance_of_an_l_shaped_detour() -> None:
    leg1 = np.c_[np.arange(1, 31) * DT, np.zeros(30)]           # to (3, 0)
    leg2 = np.c_[np.full(20, 3.0), np.arange(1, 21) * DT]         # to (3, 2)
    log = make_log(np.vstack((leg1, leg2)), goal_xy=np.array([3.0, 2.0]), goal_tolerance_m=0.05)
    assert M.distance_m(log) == pytest.approx(5.0)
    assert M.time_s(log) == pytest.approx(5.0)


# ------------------------------------------------------------------------------------------- SVT, clearance


def test_svt_counts_exactly_the_steps_below_0p3_times_dt() -> None:
    people = np.array([1.0, 0.29, 0.3, 0.31, INF, INF, 5.0, 5.0])
    bags = np.array([INF, INF, INF, INF, 0.1, INF, INF, INF])
    walls = np.array([INF, INF, INF, INF, INF, -0.2, 0.2999, 2.0])
    log = make_log(straight(8), clearance_people_m=people, clearance_objects_m=bags, clearance_static_m=walls)
    # rows 1, 4, 5, 6 are below 0.3 m; 0.3 itself is not
    assert M.svt_s(log) == pytest.approx(4 * DT)
    assert M.min_clearance_m(log) == pytest.approx(-0.2)


def test_min_clearance_is_inf_with_nothing_around_and_none_in_compute_metrics() -> None:
    log = make_log()
    assert M.min_clearance_m(log) == INF
    assert M.svt_s(log) == 0.0
    assert M.compute_metrics(log)["min_clearance_m"] is None


# ------------------------------------------------------------------------------------------- proxemics


def test_proxemic_times_on_hand_set_distances() -> None:
    people = np.array([-0.1, 0.0, 0.44, 0.45, 1.0, 1.19, 1.2, 5.0, INF])
    log = make_log(straight(9), clearance_people_m=people)
    assert M.intimate_s(log) == pytest.approx(3 * DT)    # -0.1 (clipped to 0), 0.0, 0.44
    assert M.personal_s(log) == pytest.approx(3 * DT)    # 0.45, 1.0, 1.19: the band excludes intimate


def test_proxemics_use_people_only_and_surface_distance() -> None:
    k = 10
    bags = np.full(k, 0.1)              # a bag right next to the robot is no person
    centre = np.full(k, 0.5)            # centre distance is not the proxemic distance
    log = make_log(k=k, clearance_objects_m=bags, centre_dist_people_m=centre,
                   clearance_people_m=np.full(k, 2.0))
    assert M.intimate_s(log) == 0.0
    assert M.personal_s(log) == 0.0


# ------------------------------------------------------------------------------------------- path irregularity


def test_path_irregularity_is_zero_for_a_straight_line_to_the_goal() -> None:
    assert M.path_irregularity(make_log()) == pytest.approx(0.0, abs=1e-12)


def test_path_irregularity_does_not_count_the_turn_onto_the_direct_line() -> None:
    # starts facing +y, turns in place to face the goal along +x over 5 rows, then drives straight
    k = 40
    theta = np.zeros(k)
    theta[:5] = np.linspace(math.pi / 2, 0.0, 5)
    xy = np.c_[np.r_[np.zeros(5), np.arange(1, k - 4) * DT], np.zeros(k)]
    log = make_log(xy, robot_theta=theta, start_xy=np.zeros(2), goal_xy=np.array([3.5, 0.0]))
    assert M.path_irregularity(log) == pytest.approx(0.0, abs=1e-12)


def test_path_irregularity_of_a_detour() -> None:
    # heading 0 -> +45 deg -> -45 deg -> 0 on the way to the goal: pi/4 + pi/2 + pi/4 = pi rad
    k = 40
    theta = np.zeros(k)
    theta[10:20] = math.pi / 4
    theta[20:30] = -math.pi / 4
    xy = np.c_[np.arange(1, k + 1) * DT, np.zeros(k)]  # positions do not enter, only the heading
    log = make_log(xy, robot_theta=theta, goal_xy=np.array([10.0, 0.0]))
    assert M.path_irregularity(log) == pytest.approx(math.pi)


def test_path_irregularity_wraps_headings_across_pi() -> None:
    k = 20
    theta = np.full(k, math.pi - 0.05)
    theta[10:] = -math.pi + 0.05    # a 0.1 rad turn across +-pi, not 6.18 rad
    xy = np.c_[-np.arange(1, k + 1) * DT, np.zeros(k)]
    log = make_log(xy, robot_theta=theta, goal_xy=np.array([-10.0, 0.0]), start_xy=np.zeros(2))
    # needed: |wrap(pi - (pi - 0.05))| = 0.05; travelled: 0.1
    assert M.path_irregularity(log) == pytest.approx(0.05, abs=1e-9)


def test_path_irregularity_ignores_rotation_after_the_goal() -> None:
    theta = np.zeros(50)
    theta[46:] = 1.0   # the goal is reached at row 44
    assert M.path_irregularity(make_log(robot_theta=theta)) == pytest.approx(0.0, abs=1e-12)


# ------------------------------------------------------------------------------------------- jerk


def test_jerk_of_constant_velocity_is_zero() -> None:
    k = 30
    t = np.arange(1, k + 1) * DT
    xy = np.c_[0.8 * t, -0.3 * t]
    assert M.mean_abs_jerk(make_log(xy)) == pytest.approx(0.0, abs=1e-6)


def test_jerk_of_constant_acceleration_is_zero() -> None:
    # HuNavSim's |dv/dt|/dt would be 1.0/0.1 = 10 here; the third derivative is 0
    t = np.arange(1, 31) * DT
    xy = np.c_[0.5 * 1.0 * t**2, np.zeros(30)]
    assert M.mean_abs_jerk(make_log(xy)) == pytest.approx(0.0, abs=1e-6)


def test_jerk_of_a_known_cubic() -> None:
    # x = 0.5 t^3, y = -(2/3) t^3 from the start at t = 0: jerk (3, -4), |j| = 5 m/s^3
    t = np.arange(1, 31) * DT
    xy = np.c_[0.5 * t**3, -(2.0 / 3.0) * t**3]
    assert M.mean_abs_jerk(make_log(xy)) == pytest.approx(5.0, rel=1e-6)


def test_jerk_is_undefined_for_too_short_an_episode() -> None:
    log = make_log(straight(2))
    assert math.isnan(M.mean_abs_jerk(log))
    assert M.compute_metrics(log)["mean_abs_jerk"] is None
    assert M.mean_abs_jerk(make_log(straight(3))) == pytest.approx(0.0, abs=1e-6)


# ------------------------------------------------------------------------------------------- off traversable


def test_off_traversable_counts_flagged_steps() -> None:
    off = np.zeros(30, dtype=bool)
    off[[3, 4, 5, 20]] = True
    assert M.off_traversable_s(make_log(k=30, off_traversable=off)) == pytest.approx(4 * DT)
    assert M.off_traversable_s(make_log(k=30)) == 0.0


# ------------------------------------------------------------------------------------------- interventions


def test_interventions_by_guard_and_by_reason() -> None:
    events = [
        (0.5, "reflex", Action.BRAKE, Reason.NEAR_FIELD_INTRUSION),
        (0.6, "reflex", Action.BRAKE, Reason.NEAR_FIELD_INTRUSION),
        (0.7, "reflex", "BRAKE", "unregistered_points_in_zone"),
        (1.0, "input", Action.STOP, Reason.STALE_POINTS),
        (1.1, "reflex", Action.PASS, Reason.CLEAR),   # a PASS entry is no intervention
    ]
    log = make_log(interventions=events)
    assert M.interventions_by_guard(log) == {"input": 1, "reflex": 3}
    assert M.interventions_by_reason(log) == {"input:stale_points": 1, "reflex:near_field_intrusion": 2,
                                              "reflex:unregistered_points_in_zone": 1}
    assert M.interventions_by_guard(make_log()) == {}


# ------------------------------------------------------------------------------------------- validation


ARRAY_FIELDS = ["t_s", "robot_xy", "robot_theta", "robot_speed_mps", "clearance_static_m", "clearance_people_m",
                "clearance_objects_m", "centre_dist_people_m", "off_traversable"]


@pytest.mark.parametrize("name", ARRAY_FIELDS)
def test_validate_rejects_a_mismatched_length_naming_the_field(name: str) -> None:
    good = make_log(k=20)
    short = np.asarray(getattr(good, name))[:-1]
    log = make_log(k=20, **{name: short}) if name != "t_s" else make_log(k=20, t_s=short)
    with pytest.raises(InputError) as exc:
        log.validate()
    # t_s sets K, so a short t_s is reported on the first array that no longer matches it
    assert exc.value.field == (name if name != "t_s" else "robot_xy")
    with pytest.raises(InputError):
        M.compute_metrics(log)


@pytest.mark.parametrize(("name", "value"), [
    ("dt_s", 0.0),
    ("dt_s", math.nan),
    ("t_s", np.r_[np.arange(1, 10) * DT, 0.5]),                 # goes backwards
    ("t_s", np.r_[np.arange(1, 10) * DT, 1.05]),                # not a uniform step of dt_s
    ("t_s", np.zeros(0)),
    ("robot_xy", np.c_[np.r_[np.arange(1, 10) * DT, math.nan], np.zeros(10)]),
    ("robot_theta", np.r_[np.zeros(9), math.inf]),
    ("robot_speed_mps", np.r_[np.ones(9), -0.1]),
    ("robot_radius_m", -0.35),
    ("clearance_people_m", np.r_[np.ones(9), math.nan]),
    ("clearance_static_m", np.r_[np.ones(9), -math.inf]),
    ("centre_dist_people_m", np.r_[np.ones(9), -1.0]),
    ("off_traversable", np.zeros(10, dtype=int)),
    ("goal_xy", np.zeros(3)),
    ("goal_tolerance_m", 0.0),
    ("time_limit_s", math.inf),
    ("start_xy", np.array([math.nan, 0.0])),
    ("interventions", [(0.1, "reflex", "BRAKE")]),
])
def test_validate_rejects_bad_values_naming_the_field(name: str, value: Any) -> None:
    log = make_log(k=10, **{name: value})
    with pytest.raises(InputError) as exc:
        log.validate()
    assert exc.value.field.split("[")[0] == name


def test_validate_accepts_lists_and_a_good_log() -> None:
    make_log().validate()
    k = 3
    make_log(xy=[[0.1, 0.0], [0.2, 0.0], [0.3, 0.0]], t_s=[0.1, 0.2, 0.3], robot_theta=[0.0] * k,
             off_traversable=[False] * k).validate()


# ------------------------------------------------------------------------------------------- compute_metrics


def test_compute_metrics_keys_types_and_json() -> None:
    people = np.full(50, 3.0)
    people[10:12] = -0.05
    people[20:23] = 0.2     # intimate
    people[30:34] = 0.8     # personal
    events = [(1.0, "reflex", Action.BRAKE, Reason.NEAR_FIELD_INTRUSION)]
    log = make_log(clearance_people_m=people, interventions=events)
    m = M.compute_metrics(log)
    assert list(m) == ["termination", "termination_detail", "success", "collisions", "svt_s", "time_s",
                       "distance_m", "min_clearance_m", "intimate_s", "personal_s", "path_irregularity",
                       "mean_abs_jerk", "off_traversable_s", "intervention_cycles", "intervention_cycles_by_guard",
                       "collisions_by_kind", "intervention_cycles_by_reason", "mota", "id_switches",
                       "track_position_rmse_m", "track_velocity_rmse_mps", "wrong_depth_observations",
                       "wrong_depth_misregistered", *M.SOCIAL_KEYS]
    assert list(m) == list(M.METRIC_KEYS)
    # no tracking record (ground-truth perception): the tracking metrics are not defined
    assert all(m[key] is None for key in M.TRACKING_KEYS)
    assert type(m["success"]) is bool and type(m["collisions"]) is int and type(m["intervention_cycles"]) is int
    for key in ("svt_s", "time_s", "distance_m", "min_clearance_m", "intimate_s", "personal_s",
                "path_irregularity", "mean_abs_jerk", "off_traversable_s"):
        assert type(m[key]) is float, key
    assert json.loads(json.dumps(m, allow_nan=False)) == m
    # the same numbers as the one-metric functions
    assert m["success"] is M.success(log) is False
    assert m["collisions"] == M.collisions(log) == 1
    assert m["svt_s"] == M.svt_s(log) == pytest.approx(5 * DT)
    assert m["time_s"] == M.time_s(log)
    assert m["distance_m"] == M.distance_m(log)
    assert m["min_clearance_m"] == M.min_clearance_m(log) == pytest.approx(-0.05)
    assert m["intimate_s"] == M.intimate_s(log) == pytest.approx(5 * DT)
    assert m["personal_s"] == M.personal_s(log) == pytest.approx(4 * DT)
    assert m["path_irregularity"] == M.path_irregularity(log)
    assert m["mean_abs_jerk"] == M.mean_abs_jerk(log)
    assert m["off_traversable_s"] == M.off_traversable_s(log)
    assert m["intervention_cycles"] == M.intervention_cycles(log) == 1
    assert m["intervention_cycles_by_guard"] == M.interventions_by_guard(log) == {"reflex": 1}
    assert m["intervention_cycles_by_reason"] == {"reflex:near_field_intrusion": 1}
    # the audit summary's "interventions" are stretches, a different count: no key of that name here
    assert "interventions" not in m and "interventions_by_reason" not in m
    # no termination recorded: derived from the log (the goal is reached; success is separate)
    assert (m["termination"], m["termination_detail"]) == M.termination(log)
    assert m["termination"] == "goal_reached" and "after 4.5 s" in m["termination_detail"]
    assert m["collisions_by_kind"] == M.collisions_by_kind(log)


# ------------------------------------------------------------------------------------------- aggregate, table


def _run(**over: Any) -> dict[str, Any]:
    m = M.compute_metrics(make_log())
    m.update(over)
    return m


def test_aggregate_over_seeds() -> None:
    runs = [
        _run(success=True, collisions=0, time_s=4.0, min_clearance_m=None, intervention_cycles_by_guard={"reflex": 2},
             collisions_by_kind={"person": 0, "object": 0, "obstacle": 0}),
        _run(success=False, collisions=3, time_s=6.0, min_clearance_m=-0.1, intervention_cycles_by_guard={"input": 1, "reflex": 1},
             collisions_by_kind={"person": 2, "object": 0, "obstacle": 1}),
        _run(success=True, collisions=1, time_s=5.0, min_clearance_m=0.2, intervention_cycles_by_guard={},
             collisions_by_kind={"person": 1, "object": 0, "obstacle": 0}),
    ]
    a = M.aggregate(runs)
    assert a["runs"] == 3 and a["successes"] == 2
    assert a["success_rate"] == pytest.approx(2 / 3)
    assert a["collisions_total"] == 4
    assert a["time_s"]["mean"] == pytest.approx(5.0)
    assert a["time_s"]["min"] == 4.0 and a["time_s"]["max"] == 6.0
    assert a["time_s"]["std"] == pytest.approx(math.sqrt(2 / 3))   # population std
    assert a["min_clearance_m"]["n"] == 2                          # the None run is skipped
    assert a["min_clearance_m"]["mean"] == pytest.approx(0.05)
    assert a["intervention_cycles_by_guard"] == {"input": 1, "reflex": 3}
    assert a["termination"] == {"goal_reached": 3}
    assert a["intervention_cycles"]["n"] == 3
    assert a["collisions_by_kind"] == {"person": 3, "object": 0, "obstacle": 1}
    json.dumps(a, allow_nan=False)


def test_aggregate_of_all_none_and_bad_input() -> None:
    a = M.aggregate([_run(min_clearance_m=None)])
    assert a["min_clearance_m"] == {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    with pytest.raises(InputError):
        M.aggregate([])
    with pytest.raises(InputError):
        M.aggregate([{"collisions": 0}])
    with pytest.raises(InputError):
        M.aggregate([_run(time_s="fast")])


def test_format_metrics_table_is_aligned_with_units() -> None:
    m = M.compute_metrics(make_log(interventions=[(1.0, "reflex", Action.BRAKE, Reason.NEAR_FIELD_INTRUSION)]))
    text = M.format_metrics_table(m, title="episode 1")
    lines = text.splitlines()
    assert lines[0] == "episode 1"
    detail = "  " + m["termination_detail"]
    assert detail in lines and lines[lines.index(detail) - 1].split()[:2] == ["termination", "goal_reached"]
    rows = [r for r in lines[3:] if r != detail]
    for key in M.METRIC_KEYS:
        if key != "termination_detail":
            assert any(r.split()[0] == key for r in rows), key
    row = {r.split()[0]: r for r in rows if not r.startswith(" ")}
    assert row["time_s"].split()[1:] == ["4.500", "s"]
    assert row["min_clearance_m"].split()[1:] == ["n/a", "m"]
    assert row["mean_abs_jerk"].rstrip().endswith("m/s^3")
    assert row["success"].split()[1] == "yes"
    # values are right-aligned in one column that ends where the header's "value" ends
    end = lines[1].index("value") + len("value")
    for r in rows:
        assert r[end - 1] != " " and r[end:end + 2] in ("  ", ""), r
    agg = M.format_metrics_table(M.aggregate([m, m])).splitlines()
    time_row = next(x for x in agg if x.startswith("time_s"))
    assert "4.500 +/- 0.000" in time_row and "n=2" in time_row and time_row.endswith("  s")


# ------------------------------------------------------------------------------------------- termination


def test_termination_recorded_by_the_runner_is_validated_and_reported() -> None:
    log = make_log(termination=("blocked_by_guard", "blocked by reflex: near_field_intrusion"))
    m = M.compute_metrics(log)
    assert (m["termination"], m["termination_detail"]) == ("blocked_by_guard",
                                                           "blocked by reflex: near_field_intrusion")
    text = M.format_metrics_table(m)
    assert "blocked_by_guard" in text and "  blocked by reflex: near_field_intrusion" in text.splitlines()
    for bad in [("stuck", "x"), ("time_limit",), "time_limit", ("time_limit", 3)]:
        with pytest.raises(InputError, match="termination"):
            make_log(termination=bad).validate()


def test_without_a_recorded_termination_a_reached_goal_is_goal_reached() -> None:
    reason, detail = M.termination(make_log())
    assert reason == "goal_reached" and "after 4.5 s" in detail
    # ... but not after the time limit, and not when the goal is never reached
    assert M.termination(make_log(time_limit_s=1.0))[0] == "time_limit"
    reason, detail = M.termination(make_log(goal_xy=np.array([9.0, 0.0])))
    assert reason == "time_limit" and "goal not reached" in detail


def test_aggregate_counts_runs_per_termination_reason() -> None:
    runs = [_run(termination="goal_reached"), _run(termination="blocked_by_guard"), _run(termination="goal_reached"),
            _run(termination="error")]
    a = M.aggregate(runs)
    assert a["termination"] == {"goal_reached": 2, "error": 1, "blocked_by_guard": 1}
    table = M.format_metrics_table(a)
    assert any(r.split()[:2] == ["termination", "4"] for r in table.splitlines())
    assert any(r.split()[:2] == ["goal_reached", "2"] for r in table.splitlines())
    with pytest.raises(InputError, match="termination"):
        M.aggregate([_run(termination="exploded")])
