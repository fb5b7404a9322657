"""The blind-zone guard (guards/blind_zone.py) against a stand-in obstacle memory."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError
from g2nav_safe.memory.blind_zone import FREE, OBSTACLE, UNKNOWN, CellMemory
from g2nav_safe.types import Pose2D, Twist2D
from guards.base import Action, Reason
from guards.blind_zone import BlindZoneGuard, start_free_disc, stopping_travel_m
from guards.registry import make_chain, make_guard
from tests.guards.inputs import make_input

S = StackSettings()


class GridMemory:
    """Cells of ``resolution_m`` in an "odom" grid rotated by ``theta`` and shifted by ``offset`` from the
    robot frame; ``state(ij)`` gives a cell's code. Records every cell asked about."""

    def __init__(self, state=lambda ij: FREE, resolution_m: float = 0.1, theta: float = 0.0,
                 offset=(0.0, 0.0)) -> None:
        self.resolution_m = resolution_m
        self.state, self.theta, self.offset = state, theta, np.asarray(offset, dtype=float)
        self.asked: set[tuple[int, int]] = set()

    def cells(self, xy_robot):
        c, s = math.cos(self.theta), math.sin(self.theta)
        x, y = xy_robot[:, 0], xy_robot[:, 1]
        ox, oy = c * x - s * y + self.offset[0], s * x + c * y + self.offset[1]
        return np.column_stack([np.floor(ox / self.resolution_m), np.floor(oy / self.resolution_m)]).astype(int)

    def cell_state(self, xy_robot):
        ij = self.cells(np.asarray(xy_robot, dtype=float))
        self.asked.update(map(tuple, ij.tolist()))
        return np.array([self.state(tuple(c)) for c in ij.tolist()], dtype=np.int8)

    def mark_free_disc(self, center_xy_odom, radius_m):  # pragma: no cover - the guard never writes
        raise AssertionError("the guard must not write to the memory")


def unknown_near(x: float, y: float, radius_m: float = 0.06, resolution_m: float = 0.1):
    """A memory whose cells within ``radius_m`` of the robot-frame point ``(x, y)`` are unknown."""
    def state(ij):
        cx, cy = (ij[0] + 0.5) * resolution_m, (ij[1] + 0.5) * resolution_m
        return UNKNOWN if math.hypot(cx - x, cy - y) <= radius_m + resolution_m else FREE
    return GridMemory(state, resolution_m)


def guard(**changes) -> BlindZoneGuard:
    s = dataclasses.replace(S, **changes) if changes else S
    return BlindZoneGuard(s.blind_zone, s.robot, s.reflex_zone, s.costmap, s.sensor, s.input_check,
                          1.0 / s.control_rate_hz)


FORWARD = Twist2D(1.0, 0.0)


def run(memory, command=FORWARD, **kw):
    return guard().apply(make_input(command=command, memory=memory, **kw))


def test_the_fake_memory_is_what_the_guard_expects():
    assert isinstance(GridMemory(), CellMemory)


def test_seen_free_path_passes_with_the_checked_region_in_the_evidence():
    res = run(GridMemory())
    assert res.action == Action.PASS and res.reason == Reason.CLEAR
    assert res.evidence["cells_checked"] > 50 and res.evidence["cells_unobserved"] == 0
    assert res.evidence["check_length_m"] == pytest.approx(stopping_travel_m(1.0, 0.1, 2.5) + 0.2)
    assert res.evidence["blind_radius_m"] == pytest.approx(3.258, abs=1e-3)


def test_an_unobserved_cell_half_a_metre_ahead_brakes_with_count_distance_and_cost():
    res = run(unknown_near(0.6, 0.0))
    assert res.action == Action.BRAKE and res.reason == Reason.UNOBSERVED_IN_PATH
    assert res.command == Twist2D(0.0, 0.0) and res.speed_limit_mps == 0.0
    assert res.evidence["cells_unobserved"] >= 1
    assert 0.4 < res.evidence["nearest_unobserved_m"] < 0.65
    assert res.evidence["unobserved_in_blind_disc"] == res.evidence["cells_unobserved"]
    assert res.injection is not None and len(res.injection.points_xy) >= 1
    assert np.all(res.injection.costs == S.costmap.reflex_cost_max)


def test_a_remembered_obstacle_is_left_to_the_reflex_zone_but_counted():
    res = run(GridMemory(lambda ij: OBSTACLE if ij == (6, 0) else FREE))
    assert res.action == Action.PASS and res.evidence["cells_remembered"] >= 1


@pytest.mark.parametrize(("speed", "x", "brakes"), [(1.0, 0.9, True), (0.3, 0.9, False), (1.0, 1.3, False),
                                                     (0.3, 0.6, True)])
def test_how_far_ahead_it_looks_grows_with_the_stopping_distance(speed, x, brakes):
    res = run(unknown_near(x, 0.0, radius_m=0.0), command=Twist2D(speed, 0.0))
    assert (res.action == Action.BRAKE) == brakes, res.evidence


@pytest.mark.parametrize("where", [(0.0, 1.0), (0.5, -0.9), (-0.8, 0.0)])
def test_unobserved_cells_beside_or_behind_the_path_do_not_brake(where):
    assert run(unknown_near(*where)).action == Action.PASS


def test_a_turn_looks_along_its_own_arc():
    # unobserved from 0.6 m to the left on: the left arc's end (0.48, 0.12) comes within 0.52 m of it,
    # the right arc never gets further left than its band about the start (0.52 m)
    def left_side():
        return GridMemory(lambda ij: UNKNOWN if ij[1] >= 6 else FREE)
    assert run(left_side(), command=Twist2D(1.0, 1.0)).action == Action.BRAKE
    assert run(left_side(), command=Twist2D(1.0, -1.0)).action == Action.PASS


def test_reverse_looks_behind():
    s = dataclasses.replace(S, robot=dataclasses.replace(S.robot, max_reverse_mps=0.5))
    g = BlindZoneGuard(s.blind_zone, s.robot, s.reflex_zone, s.costmap, s.sensor, s.input_check, 0.1)
    back = make_input(command=Twist2D(-0.5, 0.0), memory=unknown_near(-0.55, 0.0))
    assert g.apply(back).action == Action.BRAKE
    assert g.apply(make_input(command=Twist2D(-0.5, 0.0), memory=unknown_near(0.95, 0.0))).action == Action.PASS


def test_standing_or_turning_in_place_sweeps_only_the_footprint_and_passes():
    everything_unknown = GridMemory(lambda ij: UNKNOWN)
    for cmd in (Twist2D(0.0, 0.0), Twist2D(0.0, 1.0)):
        res = run(everything_unknown, command=cmd, measured=Twist2D(0.0, 0.0), last_sent=Twist2D(0.0, 0.0))
        assert res.action == Action.PASS and res.evidence["cells_checked"] == 0


def test_cells_under_the_footprint_are_the_robots_own():
    res = run(unknown_near(0.0, 0.0, radius_m=0.1))
    assert res.action == Action.PASS


@pytest.mark.parametrize("seed", range(8))
def test_every_memory_cell_the_stopping_footprint_meets_is_asked_about(seed):
    """Dense samples of the discs of radius footprint + width margin about the stopping path (no growing),
    mapped to cells of a grid at a random angle and offset: each of those cells must be among the cells
    the guard asked about."""
    rng = np.random.default_rng(seed)
    res_m = float(rng.choice([0.05, 0.1, 0.2]))
    mem = GridMemory(resolution_m=res_m, theta=float(rng.uniform(0, 2 * math.pi)),
                     offset=rng.uniform(-1.0, 1.0, 2))
    v, w = float(rng.uniform(0.2, 1.0)), float(rng.choice([0.0, rng.uniform(-1.5, 1.5)]))
    run(mem, command=Twist2D(v, w))
    length = stopping_travel_m(v, 0.1, S.robot.max_decel_mps2) + S.blind_zone.margin_m
    rho = S.robot.footprint_radius_m + S.blind_zone.width_margin_m
    s = np.linspace(0.0, length, 200)
    if abs(w) < S.reflex_zone.omega_eps:
        cx, cy = s, np.zeros_like(s)
    else:
        r = v / w
        cx, cy = r * np.sin(s / r), r * (1.0 - np.cos(s / r))
    a = rng.uniform(0, 2 * math.pi, (200, 40))
    d = rho * np.sqrt(rng.uniform(0, 1, (200, 40)))
    pts = np.column_stack([(cx[:, None] + d * np.cos(a)).ravel(), (cy[:, None] + d * np.sin(a)).ravel()])
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) > rho]  # the disc about the start is where the robot is now
    needed = set(map(tuple, mem.cells(pts).tolist()))
    assert needed and needed <= mem.asked, len(needed - mem.asked)


def test_no_memory_stops_fail_closed():
    res = run(None)
    assert res.action == Action.STOP and res.reason == Reason.NO_MEMORY
    assert res.evidence["field"] == "memory"


class Broken(GridMemory):
    def cell_state(self, xy_robot):
        raise RuntimeError("grid lost")


@pytest.mark.parametrize(("memory", "reason", "field"), [
    (object(), Reason.MALFORMED_INPUT, "memory"),
    (GridMemory(resolution_m=float("nan")), Reason.MALFORMED_INPUT, "memory.resolution_m"),
    (GridMemory(lambda ij: 7), Reason.MALFORMED_INPUT, "memory.cell_state"),
    (Broken(), Reason.GUARD_ERROR, "guard"),
])
def test_a_broken_memory_stops_with_its_reason(memory, reason, field):
    res = run(memory)
    assert res.action == Action.STOP and res.reason == reason and res.evidence["field"] == field


def test_bad_motion_input_stops_before_the_memory_is_read():
    res = run(GridMemory(), command=Twist2D(float("nan"), 0.0))
    assert res.action == Action.STOP and res.reason == Reason.NONFINITE_COMMAND


def test_the_stage_is_registered_and_refused_without_the_memory():
    assert make_guard("blind_zone", S).name == "blind_zone"
    no_memory = dataclasses.replace(S, memory=dataclasses.replace(S.memory, enabled=False),
                                    guards=dataclasses.replace(S.guards, stages=("input", "reflex", "blind_zone")))
    with pytest.raises(ConfigError, match=r"^memory\.enabled: .*blind_zone"):
        make_chain(no_memory)


def test_the_start_assumption_disc_is_the_blind_disc_about_the_sensor():
    sensor = dataclasses.replace(S.sensor, mount_x_m=0.2)
    centre, radius = start_free_disc(Pose2D(1.0, 2.0, math.pi / 2), sensor, 0.05, 0.1)
    assert centre == pytest.approx([1.0, 2.2])
    assert radius == pytest.approx(0.40 / math.tan(math.radians(7.0)) + 0.1)


# --- in the stack: the real obstacle memory, the start assumption, ground returns -----------------------

def _stack_step(ground_xy: np.ndarray, poses: list[Pose2D]):
    """A stack with the blind-zone stage driven through ``poses`` (one cycle each, moving at 1 m/s); each
    cloud holds ground returns at ``ground_xy`` (odom) seen from that pose. The blind-zone results."""
    from g2nav_safe.geometry import to_robot_frame
    from g2nav_safe.perception.types import PerceptionResult
    from g2nav_safe.pipeline import ControlStack, CycleInput

    s = dataclasses.replace(S, guards=dataclasses.replace(S.guards, stages=("input", "reflex", "blind_zone")),
                            planner=dataclasses.replace(S.planner, name="straight"))
    stack = ControlStack(s)
    found = []
    for k, pose in enumerate(poses):
        t = 0.1 * k
        xy = to_robot_frame(pose, ground_xy)
        cloud = np.column_stack([xy, np.zeros(len(xy))])
        perceived = dataclasses.replace(PerceptionResult.of_points(cloud, t, (), None, None), stamp_s=t)
        out = stack.step(CycleInput(time_s=t, pose=pose, measured=FORWARD if k else Twist2D(0.0, 0.0),
                                    odom_stamp_s=t, goal=Pose2D(20.0, 0.0, 0.0), perception=perceived))
        found.append(next(r for r in out.guard.results if r.guard == "blind_zone"))
    return found


def test_in_the_stack_the_start_disc_is_free_and_ground_seen_from_further_away_lets_the_robot_on():
    start_r = start_free_disc(Pose2D(0.0, 0.0, 0.0), S.sensor, S.costmap.min_height_m,
                              S.blind_zone.start_free_margin_m)[1]
    beyond = Pose2D(start_r - 0.3, 0.0, 0.0)  # the stopping region now reaches past the start disc
    far = np.array([[x, y] for x in np.arange(-15.0, 15.0, 1.0) for y in (-15.0, 15.0)])
    # only far ground returns: what lies just beyond the start disc was never seen free
    first, there = _stack_step(far, [Pose2D(0.0, 0.0, 0.0), beyond])
    assert first.action == Action.PASS
    assert there.action == Action.BRAKE and there.reason == Reason.UNOBSERVED_IN_PATH
    # the same, but the first frame also saw the ground ahead of the start disc (a strip on the path)
    strip = np.array([[x, y] for x in np.arange(start_r - 0.5, start_r + 1.5, 0.03)
                      for y in np.arange(-0.7, 0.71, 0.03)])
    first, there = _stack_step(np.vstack([far, strip]), [Pose2D(0.0, 0.0, 0.0), beyond])
    assert there.action == Action.PASS, there.evidence
    assert there.evidence["cells_free"] == there.evidence["cells_checked"]



@pytest.mark.parametrize("theta", [0.0, 0.4, 2.0])
def test_a_single_unknown_cell_amid_seen_free_ones_is_a_gap_but_two_are_not(theta):
    """With the memory's pose (as MemoryView has) the 8 odom-grid neighbours are found exactly."""
    probe = GridMemory(theta=theta, offset=(0.3, -0.2))
    first = probe.cells(np.array([[0.65, 0.0]])).tolist()[0]
    # the next cell along the heading: a neighbour of the first
    beyond = next(x for x in np.arange(0.66, 0.9, 0.005) if probe.cells(np.array([[x, 0.0]])).tolist()[0] != first)
    for ahead, brakes in (((0.65,), False), ((0.65, beyond), True)):
        cells = {tuple(c) for c in probe.cells(np.array([[x, 0.0] for x in ahead])).tolist()}
        assert len(cells) == len(ahead)
        mem = GridMemory(lambda ij, cells=cells: UNKNOWN if ij in cells else FREE, theta=theta, offset=(0.3, -0.2))
        mem.pose = Pose2D(0.3, -0.2, theta)
        res = run(mem)
        assert (res.action == Action.BRAKE) == brakes, res.evidence
        assert (res.evidence["cells_isolated_unobserved"] == 0) == brakes
        del mem.pose  # without the pose, no cell counts as isolated
        assert run(mem).action == Action.BRAKE


def test_filling_isolated_cells_can_be_turned_off():
    mem = GridMemory(lambda ij: UNKNOWN if ij == (6, 0) else FREE)
    mem.pose = Pose2D(0.0, 0.0, 0.0)
    assert run(mem).action == Action.PASS
    strict = guard(blind_zone=dataclasses.replace(S.blind_zone, fill_isolated_cells=False))
    assert strict.apply(make_input(memory=mem)).action == Action.BRAKE
    with pytest.raises(ConfigError, match="blind_zone.fill_isolated_cells"):
        dataclasses.replace(S.blind_zone, fill_isolated_cells="yes")


def test_settings_with_the_stage_but_no_memory_are_refused_when_loaded(tmp_path):
    from g2nav_safe.config import load_settings

    cfg = tmp_path / "c.yaml"
    cfg.write_text("memory:\n  enabled: false\n")
    with pytest.raises(ConfigError, match=r"^memory\.enabled: .*remove it from guards\.stages"):
        load_settings(cfg)
    cfg.write_text("memory:\n  enabled: false\nguards:\n  stages: [input, reflex]\n")
    assert load_settings(cfg).guards.stages == ("input", "reflex")


# --- the people assumption: the ground under a tracked person is free ------------------------------------

def _stack_with_objects(objects, stages=("input", "reflex", "blind_zone"), **blind):
    """One cycle of a stack at the origin with far ground returns and ``objects`` tracked in that frame."""
    from g2nav_safe.perception.types import PerceptionResult
    from g2nav_safe.pipeline import ControlStack, CycleInput

    s = dataclasses.replace(S, guards=dataclasses.replace(S.guards, stages=stages),
                            planner=dataclasses.replace(S.planner, name="straight"),
                            blind_zone=dataclasses.replace(S.blind_zone, **blind))
    stack = ControlStack(s)
    far = np.array([[x, y, 0.0] for x in np.arange(-15.0, 15.0, 1.0) for y in (-15.0, 15.0)])
    pose = Pose2D(0.0, 0.0, math.pi / 2)
    perceived = dataclasses.replace(PerceptionResult.of_points(far, 0.0, tuple(objects), None, None), stamp_s=0.0)
    stack.step(CycleInput(time_s=0.0, pose=pose, measured=Twist2D(0.0, 0.0), odom_stamp_s=0.0,
                          goal=Pose2D(0.0, 20.0, 0.0), perception=perceived))
    return stack


def _person(x, y, radius=0.25, label="person", stamp=0.0):
    from g2nav_safe.types import TrackedObject

    return TrackedObject(7, np.array([x, y]), np.zeros(2), radius, None, label, stamp_s=stamp)


def test_the_ground_a_tracked_person_stands_on_is_seen_free_and_beside_them_is_not():
    # robot at the origin facing +y (odom); the person 5 m ahead in the robot frame: odom (0, 5),
    # outside the start disc (4.26 m), where no ground return landed
    stack = _stack_with_objects([_person(5.0, 0.0)])
    r = 0.25 + S.blind_zone.people_vouch_clearance_m - S.blind_zone.people_vouch_shrink_m
    state = stack.memory.cell_state_odom(np.array([[0.0, 5.0], [r - 0.1, 5.0], [0.0, 5.0 - r + 0.1],
                                                  [r + 0.15, 5.0], [0.0, 5.0 + r + 0.15], [0.0, 6.0]]))
    assert state.tolist() == [FREE, FREE, FREE, UNKNOWN, UNKNOWN, UNKNOWN]


@pytest.mark.parametrize("obj", [
    _person(5.0, 0.0, label="bag"),               # a registered bag or any other object vouches for nothing
    _person(5.0, 0.0, label="unknown"),
    _person(5.0, 0.0, stamp=-0.5),                 # a coasting track, not updated by this frame
    _person(5.0, 0.0, stamp=None),
    _person(5.0, 0.0, radius=float("nan")),
    _person(float("inf"), 0.0),
])
def test_objects_that_are_not_people_seen_in_this_frame_do_not_vouch(obj):
    stack = _stack_with_objects([obj])
    assert stack.memory.cell_state_odom(np.array([[0.0, 5.0]])).tolist() == [UNKNOWN]


def test_the_people_assumption_can_be_turned_off_and_its_disc_is_capped():
    off = _stack_with_objects([_person(5.0, 0.0)], people_vouch=False)
    assert off.memory.cell_state_odom(np.array([[0.0, 5.0]])).tolist() == [UNKNOWN]
    big = _stack_with_objects([_person(5.0, 0.0, radius=1.5)], people_vouch_max_radius_m=0.3)
    assert big.memory.cell_state_odom(np.array([[0.0, 5.0], [0.45, 5.0]])).tolist() == [FREE, UNKNOWN]


def test_the_people_settings_are_validated_with_the_field_named():
    with pytest.raises(ConfigError, match="blind_zone.people_vouch"):
        dataclasses.replace(S.blind_zone, people_vouch="yes")
    with pytest.raises(ConfigError, match="people_vouch_clearance_m"):
        dataclasses.replace(S.blind_zone, people_vouch_clearance_m=-0.1)


def test_after_a_long_hold_it_creeps_into_unobserved_cells_and_a_clear_path_ends_the_run():
    g = guard()
    after = S.blind_zone.creep_after_s
    mem = unknown_near(0.6, 0.0)
    t = 0.0
    while t < after - 1e-9:  # held: BRAKE for creep_after_s
        res = g.apply(make_input(command=FORWARD, memory=mem, time_s=t))
        assert res.action == Action.BRAKE, t
        t += 0.1
    res = g.apply(make_input(command=FORWARD, memory=mem, time_s=t))
    assert res.action == Action.LIMIT and res.reason == Reason.UNOBSERVED_CREEP
    assert res.command.v == pytest.approx(S.blind_zone.creep_speed_mps) and res.evidence["held_s"] >= after
    # a second without unobserved cells ends the run of holds: the next one brakes again
    clear_t = t + 1.5
    assert g.apply(make_input(command=FORWARD, memory=GridMemory(), time_s=clear_t)).action == Action.PASS
    t = clear_t + 1.1
    res = g.apply(make_input(command=FORWARD, memory=mem, time_s=t))
    assert res.action == Action.BRAKE


def test_without_creep_it_brakes_for_ever():
    g = guard(blind_zone=dataclasses.replace(S.blind_zone, creep_after_s=0.0))
    mem = unknown_near(0.6, 0.0)
    for k in range(100):
        t = 0.1 * k
        res = g.apply(make_input(command=FORWARD, memory=mem, time_s=t))
        assert res.action == Action.BRAKE


def test_perceptions_own_footprints_vouch_in_place_of_the_objects_with_their_uncertainty():
    """A result with ``footprints`` (the stack perception's people, incl. one hidden for a moment)
    vouches with those, not with its objects; a footprint's sigma shrinks its disc."""
    from g2nav_safe.perception.types import PerceptionResult, PersonFootprint
    from g2nav_safe.pipeline import ControlStack, CycleInput

    s = dataclasses.replace(S, planner=dataclasses.replace(S.planner, name="straight"))
    stack = ControlStack(s)
    far = np.array([[x, y, 0.0] for x in np.arange(-15.0, 15.0, 1.0) for y in (-15.0, 15.0)])
    pose = Pose2D(0.0, 0.0, math.pi / 2)
    perceived = dataclasses.replace(
        PerceptionResult.of_points(far, 0.0, (_person(5.0, 0.0),), None, None), stamp_s=0.0,
        footprints=(PersonFootprint((6.0, 0.0), 0.25, 0.0), PersonFootprint((8.0, 0.0), 0.25, 0.1)))
    stack.step(CycleInput(time_s=0.0, pose=pose, measured=Twist2D(0.0, 0.0), odom_stamp_s=0.0,
                          goal=Pose2D(0.0, 20.0, 0.0), perception=perceived))
    state = stack.memory.cell_state_odom(np.array([[0.0, 5.0], [0.0, 6.0], [0.32, 6.0], [0.0, 8.0], [0.38, 8.0]]))
    # the object at 5 m is not a footprint: unknown; 6 m: disc 0.45; 8 m (sigma 0.1): disc 0.3
    assert state.tolist() == [UNKNOWN, FREE, FREE, FREE, UNKNOWN]
