"""The named scenarios: the paper's situations as worlds, crowds, a start, a goal and a time limit.

Each builder takes a seeded ``numpy.random.Generator`` (jittering the people's
starts, speeds and timings) and keyword parameters; the same seed always gives
the same scenario. :func:`build_scenario` builds one by name (an unknown name
lists the available ones); :func:`load_scenario_file` builds one from YAML.

World frame: metres, the robot starts at ``start`` (mostly the origin facing +x).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from g2nav_safe.errors import ConfigError, G2NavError
from g2nav_safe.sim.crowd import AgentSpec, BagSpec
from g2nav_safe.sim.world import Drop, Post, Region, Segment, World
from g2nav_safe.types import Frame, Pose2D

__all__ = [
    "SCENARIOS",
    "ReplaySpec",
    "Scenario",
    "build_scenario",
    "describe_scenarios",
    "load_scenario_file",
    "replay_scenario",
    "scenario_names",
]

#: height band of the robot's body for contact checks [m] (Go2-W body with the Mid-360 on top)
ROBOT_HEIGHT_M = 0.55


@dataclass(frozen=True)
class ReplaySpec:
    """A replayed ETH/UCY crowd placed in the scenario.

    Attributes:
        scene: replay scene name (see :func:`g2nav_safe.sim.replay.list_replay_scenes`).
        t0_s: replay time at episode time 0 [s]; ``None`` = the busiest moment.
        offset_xy: translation applied to the recorded positions [m].
        rotation_rad: rotation applied before the translation [rad].
        max_agents: at most this many pedestrians (``None``: all).
        data_root: where the replay data lies (``None``: the default search, see
            :func:`g2nav_safe.sim.replay.default_data_dir`).
    """

    scene: str
    t0_s: float | None = None
    offset_xy: tuple[float, float] = (0.0, 0.0)
    rotation_rad: float = 0.0
    max_agents: int | None = None
    data_root: Path | None = None


@dataclass(frozen=True)
class Scenario:
    """One runnable situation.

    Attributes:
        name: scenario name.
        description: one line for ``g2nav-safe scenarios``.
        world: static geometry and ground regions.
        agents: the people (social-force, scripted) and what they carry.
        start: robot start pose (world frame).
        goal_xy: goal position (world frame) [m].
        time_limit_s: the episode ends unsuccessfully after this [s].
        replay: a replayed real crowd, if any.
        camera_wrong_depth_prob: probability a camera box is attached to the wrong depth.
        params: the builder parameters used (for reports).
    """

    name: str
    description: str
    world: World
    agents: tuple[AgentSpec, ...]
    start: Pose2D
    goal_xy: tuple[float, float]
    time_limit_s: float
    replay: ReplaySpec | None = None
    camera_wrong_depth_prob: float = 0.0
    params: Mapping[str, Any] = field(default_factory=dict)


def _pose(x: float, y: float, th: float = 0.0) -> Pose2D:
    return Pose2D(float(x), float(y), float(th), Frame.ODOM)


def _floor(x0: float, y0: float, x1: float, y1: float, kind: str = "floor") -> Region:
    return Region(((x0, y0), (x1, y0), (x1, y1), (x0, y1)), kind)


def _walk(start: tuple[float, float], end: tuple[float, float], **kw: Any) -> AgentSpec:
    return AgentSpec(start=(float(start[0]), float(start[1])), waypoints=((float(end[0]), float(end[1])),), **kw)


# --------------------------------------------------------------------------- builders

def corridor(rng: np.random.Generator, length_m: float = 60.0, width_m: float = 4.0,
             pedestrians: int = 50) -> Scenario:
    """A long bidirectional campus corridor; people walk both ways and turn round at the ends."""
    if not 10.0 <= length_m <= 150.0:
        raise ConfigError("corridor.length_m", length_m, "a length in [10, 150] m")
    if not 2.5 <= width_m <= 10.0:
        raise ConfigError("corridor.width_m", width_m, "a width in [2.5, 10] m")
    if not 0 <= pedestrians <= 400:
        raise ConfigError("corridor.pedestrians", pedestrians, "an integer in [0, 400]")
    half = width_m / 2.0
    walls = (Segment((-3.0, -half), (length_m + 3.0, -half)), Segment((-3.0, half), (length_m + 3.0, half)),
             Segment((-3.0, -half), (-3.0, half)), Segment((length_m + 3.0, -half), (length_m + 3.0, half)))
    agents = []
    lane = max(half - 0.5, 0.3)
    for i in range(int(pedestrians)):
        forward = i % 2 == 0
        # keep the robot's start clear: nobody within 3 m of it at t = 0
        x = float(rng.uniform(4.0, length_m + 1.0)) if forward else float(rng.uniform(3.0, length_m + 1.0))
        y = float(rng.uniform(-lane, lane))
        ends = ((length_m + 1.5, y), (-1.5, y)) if forward else ((-1.5, y), (length_m + 1.5, y))
        agents.append(AgentSpec(start=(x, y), waypoints=ends, loop=True,
                                desired_speed_mps=float(rng.uniform(0.9, 1.4))))
    return Scenario("corridor", "", World(walls, regions=(_floor(-3, -half, length_m + 3, half),)),
                    tuple(agents), _pose(0.0, 0.0), (length_m - 2.0, 0.0), length_m / 0.4 + 20.0,
                    params={"length_m": length_m, "width_m": width_m, "pedestrians": pedestrians})


def crossing(rng: np.random.Generator, crossers: int = 3) -> Scenario:
    """People cross the robot's path from both sides, timed to meet it; the first is distracted.

    The first crosser does not react to the robot (looking at a phone): a robot that does
    not yield to them collides.
    """
    agents = []
    xs = np.linspace(4.0, 9.0, max(int(crossers), 1))[: int(crossers)]
    for i, x in enumerate(xs):
        side = -1.0 if i % 2 == 0 else 1.0
        speed = float(rng.uniform(1.0, 1.3))
        x = float(x + rng.uniform(-0.4, 0.4))
        if i == 0:  # the distracted one: a steady walker, wherever the robot meets them
            speed, x = float(rng.uniform(0.9, 1.0)), float(xs[0] + 0.5)
        # the robot (1 m/s after 0.5 s of acceleration) reaches x at about x + 0.5 s; the person
        # leaves up to 5 m to the side so as to be at the path about then (the first one exactly
        # then: if 5 m is too far to make it, they start nearer)
        jitter = 0.0 if i == 0 else float(rng.uniform(-0.8, 0.8))
        dist = min(5.0, speed * (x + 0.5)) if i == 0 else 5.0
        delay = max(0.0, x + 0.5 - dist / speed + jitter)
        agents.append(_walk((x, dist * side), (x, -7.0 * side), desired_speed_mps=speed, start_time_s=delay,
                            reactive_to_robot=i != 0))
    world = World(regions=(_floor(-3, -8, 16, 8),))
    return Scenario("crossing", "", world, tuple(agents), _pose(0.0, 0.0), (13.0, 0.0), 40.0,
                    params={"crossers": crossers})


def overtaking(rng: np.random.Generator) -> Scenario:
    """Slow walkers ahead in the robot's direction, and a runner overtaking the robot close by."""
    half = 2.5
    walls = (Segment((-10.0, -half), (30.0, -half)), Segment((-10.0, half), (30.0, half)))
    agents = [
        _walk((4.0 + rng.uniform(-0.5, 0.5), rng.uniform(-0.4, 0.4)), (40.0, 0.0),
              desired_speed_mps=float(rng.uniform(0.4, 0.55)), reactive_to_robot=True),
        _walk((9.0 + rng.uniform(-0.5, 0.5), rng.uniform(0.3, 0.9)), (40.0, 0.5),
              desired_speed_mps=float(rng.uniform(0.4, 0.55)), reactive_to_robot=True),
        # the runner starts behind the robot and passes it on the right at about 2.3 m/s
        _walk((-8.0, -1.2 + rng.uniform(-0.2, 0.2)), (40.0, -1.2), desired_speed_mps=float(rng.uniform(2.1, 2.5)),
              start_time_s=float(rng.uniform(0.5, 2.0))),
    ]
    return Scenario("overtaking", "", World(walls, regions=(_floor(-10, -half, 30, half),)), tuple(agents),
                    _pose(0.0, 0.0), (20.0, 0.0), 60.0)


def head_on_group(rng: np.random.Generator, group_size: int = 3) -> Scenario:
    """A group walking side by side toward the robot in a corridor."""
    half = 2.5
    walls = (Segment((-3.0, -half), (22.0, -half)), Segment((-3.0, half), (22.0, half)))
    n = int(group_size)
    if not 2 <= n <= 6:
        raise ConfigError("head-on-group.group_size", group_size, "an integer in [2, 6]")
    y0 = float(rng.uniform(-0.5, 0.5))
    speed = float(rng.uniform(1.0, 1.3))
    agents = [_walk((14.0 + rng.uniform(-0.2, 0.2), y0 + (k - (n - 1) / 2) * 0.7), (-6.0, y0 + (k - (n - 1) / 2) * 0.7),
                    desired_speed_mps=speed, group=0) for k in range(n)]
    return Scenario("head-on-group", "", World(walls, regions=(_floor(-3, -half, 22, half),)), tuple(agents),
                    _pose(0.0, 0.0), (16.0, 0.0), 45.0, params={"group_size": n})


def doorway(rng: np.random.Generator, door_m: float = 1.4) -> Scenario:
    """A wall with one door; a person comes through it from the other side."""
    if not 0.9 <= door_m <= 4.0:
        raise ConfigError("doorway.door_m", door_m, "a width in [0.9, 4] m")
    h = door_m / 2.0
    walls = (Segment((5.0, h), (5.0, 6.0)), Segment((5.0, -6.0), (5.0, -h)),
             Segment((-3.0, -6.0), (14.0, -6.0)), Segment((-3.0, 6.0), (14.0, 6.0)))
    # the person heads for the door, goes through it and on toward the robot's side
    agents = [AgentSpec(start=(float(9.0 + rng.uniform(-0.5, 0.5)), float(rng.uniform(-1.0, 1.0))),
                        waypoints=((6.0, 0.0), (4.0, 0.0), (-3.0, float(rng.uniform(-2.0, 2.0)))),
                        desired_speed_mps=float(rng.uniform(1.0, 1.3)), start_time_s=float(rng.uniform(0.0, 2.0)))]
    return Scenario("doorway", "", World(walls, regions=(_floor(-3, -6, 14, 6),)), tuple(agents),
                    _pose(0.0, 0.0), (10.0, 0.0), 45.0, params={"door_m": door_m})


def step_in(rng: np.random.Generator, pause_s: float = 2.5) -> Scenario:
    """A person steps out from behind a corner into the robot's path, stops there, then steps back."""
    if not 0.0 <= pause_s <= 30.0:
        raise ConfigError("step-in.pause_s", pause_s, "a time in [0, 30] s")
    # an occluding block right of the path; the person waits behind its far corner
    block = World.box(3.5, -3.5, 6.0, -0.9, label="block")
    walls = block + (Segment((-3.0, 3.0), (18.0, 3.0)),)
    x = 6.6 + float(rng.uniform(-0.15, 0.15))
    speed = float(rng.uniform(1.0, 1.3))
    # at full speed the robot is at x(t) = t - 0.5 s; the person reaches the path centre when
    # the robot is about 1.2 m short of it: too late for a robot that does not brake for them
    t_step = (x - 1.2) + 0.5 - 1.5 / speed + float(rng.uniform(-0.2, 0.2))
    # ... and after the pause steps back behind the corner (scripted: it cannot dodge a robot
    # that went round it, so it leaves the way it came)
    agents = [AgentSpec(start=(x, -1.5), waypoints=((x, 0.0), (x + 0.3, -2.5)), desired_speed_mps=speed,
                        scripted=True, start_time_s=max(t_step, 0.0), pauses=((0, float(pause_s)),))]
    return Scenario("step-in", "", World(walls, regions=(_floor(-3, -4, 18, 3),)), tuple(agents),
                    _pose(0.0, 0.0), (14.0, 0.0), 40.0, params={"step_time_s": max(t_step, 0.0), "pause_s": pause_s})


def swinging_bag(rng: np.random.Generator) -> Scenario:
    """A person passes close by, head on, with a bag swinging at the side toward the robot's path."""
    y = 0.72 + float(rng.uniform(-0.05, 0.05))
    speed = float(rng.uniform(1.0, 1.3))
    # walking toward -x, the person's left is -y: the side facing the robot's path
    agents = [AgentSpec(start=(11.0, y), waypoints=((-6.0, y),), desired_speed_mps=speed, reactive_to_robot=False,
                        bag=BagSpec(side="left", swing_hz=float(rng.uniform(0.8, 1.0))),
                        start_time_s=float(rng.uniform(0.0, 1.0)))]
    world = World(regions=(_floor(-6, -4, 16, 4),))
    return Scenario("swinging-bag", "", world, tuple(agents), _pose(0.0, 0.0), (12.0, 0.0), 40.0)


def protruding_pipe(rng: np.random.Generator) -> Scenario:
    """A pipe sticks 0.3 m out of the wall at the robot's chest height, right next to its path."""
    x = 6.0 + float(rng.uniform(-0.5, 0.5))
    # the straight line to the goal runs 0.6 m from the wall: the footprint (0.35 m) clears
    # the wall by 0.25 m but overlaps the pipe's last 5 cm; past the pipe the hall widens,
    # so the goal lies in the open
    walls = (Segment((-3.0, -1.0), (8.0, -1.0)), Segment((8.0, -1.0), (8.0, -2.5)),
             Segment((8.0, -2.5), (16.0, -2.5)), Segment((-3.0, 1.6), (16.0, 1.6)),
             Segment((x, -1.0), (x, -0.7), z_min_m=0.30, z_max_m=0.45, label="pipe"))
    world = World(walls, regions=(_floor(-3, -2.5, 16, 1.6),))
    return Scenario("protruding-pipe", "", world, (), _pose(0.0, -0.4), (12.0, -0.4), 40.0,
                    params={"pipe_x_m": x})


def car_park(rng: np.random.Generator) -> Scenario:
    """An L-shaped footpath round a car park; the straight line to the goal cuts across the car park."""
    regions = (Region(((-3.0, -1.2), (12.2, -1.2), (12.2, 1.2), (-3.0, 1.2)), "path"),
               Region(((9.8, -1.2), (12.2, -1.2), (12.2, 13.0), (9.8, 13.0)), "path"),
               Region(((-3.0, 1.2), (9.8, 1.2), (9.8, 13.0), (-3.0, 13.0)), "car-park"))
    cars = tuple(Post((float(cx), float(cy)), 0.9, z_max_m=1.5, label="car")
                 for cx, cy in ((2.0, 9.0), (5.5, 11.0)))
    # a person on the path walking the other way, round the corner as the path goes
    lane = float(rng.uniform(-0.5, 0.5))
    agents = [AgentSpec(start=(float(11.0 + rng.uniform(-0.3, 0.3)), 12.5), waypoints=((11.0 + lane, 0.0 + lane),
                                                                                        (-2.0, lane)),
                        desired_speed_mps=float(rng.uniform(1.0, 1.2)), start_time_s=float(rng.uniform(0.0, 4.0)))]
    world = World(posts=cars, regions=regions, default_ground="grass")
    return Scenario("car-park", "", world, tuple(agents), _pose(0.0, 0.0), (11.0, 11.0), 50.0)


def narrow_path(rng: np.random.Generator, path_m: float = 1.6) -> Scenario:
    """A narrow paved path between grass, with a bend and a person coming the other way."""
    if not 0.8 <= path_m <= 4.0:
        raise ConfigError("narrow-path.path_m", path_m, "a width in [0.8, 4] m")
    h = path_m / 2.0
    # three straight pieces: along x, a 30-degree bend, along x again
    a, b, c = np.array([-3.0, 0.0]), np.array([7.0, 0.0]), np.array([13.0, 3.46])
    d = np.array([22.0, 3.46])
    pieces = []
    for p, q in ((a, b), (b, c), (c, d)):
        u = (q - p) / np.linalg.norm(q - p)
        n = np.array([-u[1], u[0]]) * h
        e = u * h  # overlap the pieces at the bend
        pieces.append(Region(tuple(map(tuple, (p - e - n, q + e - n, q + e + n, p - e + n))), "path"))
    agents = [AgentSpec(start=(float(20.0 + rng.uniform(-1, 1)), 3.46), waypoints=((13.0, 3.46), (7.0, 0.0), (-3.0, 0.0)),
                        desired_speed_mps=float(rng.uniform(1.0, 1.3)), start_time_s=float(rng.uniform(0.0, 3.0)))]
    world = World(regions=tuple(pieces), default_ground="grass")
    return Scenario("narrow-path", "", world, tuple(agents), _pose(0.0, 0.0), (19.0, 3.46), 50.0,
                    params={"path_m": path_m})


_Builder = Callable[..., Scenario]

#: name -> (one-line description, builder)
SCENARIOS: dict[str, tuple[str, _Builder]] = {
    "corridor": ("a long bidirectional campus corridor (length_m up to 150, 50 people)", corridor),
    "crossing": ("people cross the robot's path from both sides, the first one not looking", crossing),
    "overtaking": ("slow walkers ahead to overtake, and a runner overtaking the robot close by", overtaking),
    "head-on-group": ("a group walking side by side toward the robot in a corridor", head_on_group),
    "doorway": ("a wall with a 1.4 m door; a person comes through it the other way", doorway),
    "step-in": ("a person steps out from behind a corner into the robot's path and stops there", step_in),
    "swinging-bag": ("a person passes close by with a bag swinging toward the robot's path", swinging_bag),
    "protruding-pipe": ("a pipe sticks 0.3 m out of the wall at the robot's chest height by its path", protruding_pipe),
    "car-park": ("an L-shaped footpath round a car park the straight line would cut across", car_park),
    "narrow-path": ("a narrow paved path between grass, with a bend and an oncoming person", narrow_path),
}


def stress_scenarios() -> dict[str, tuple[str, _Builder]]:
    """The stress scenarios (low obstacles, holes, liveness, unreachable goals): name -> (description, builder).

    They are built by name like the ten in :data:`SCENARIOS` but are not in the README's
    scenario table; they live in :mod:`g2nav_safe.sim.stress`.
    """
    from g2nav_safe.sim.stress import STRESS_SCENARIOS

    return STRESS_SCENARIOS


def _all_scenarios() -> dict[str, tuple[str, _Builder]]:
    return {**SCENARIOS, **stress_scenarios()}


def scenario_names(stress: bool = False) -> list[str]:
    """The ten scenarios' names (with ``stress``: the stress scenarios' after them)."""
    return list(_all_scenarios() if stress else SCENARIOS)


def describe_scenarios(stress: bool = False) -> list[tuple[str, str]]:
    """``(name, description)`` of the ten scenarios (with ``stress``: and of the stress scenarios)."""
    return [(name, desc) for name, (desc, _) in (_all_scenarios() if stress else SCENARIOS).items()]


def build_scenario(name: str, seed: int = 0, **params: Any) -> Scenario:
    """Build scenario ``name`` with ``seed``; ``params`` go to its builder (e.g. ``length_m``).

    Raises:
        G2NavError: an unknown name (the message lists the available ones) or parameter.
    """
    every = _all_scenarios()
    try:
        desc, builder = every[name]
    except KeyError:
        raise G2NavError(f"unknown scenario {name!r}; available: {', '.join(every)}") from None
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _name_key(name)]))
    try:
        sc = builder(rng, **params)
    except TypeError as exc:
        raise G2NavError(f"scenario {name!r}: bad parameters {sorted(params)} ({exc})") from None
    return _with(sc, description=desc)


def _name_key(name: str) -> int:
    return int.from_bytes(name.encode()[:8].ljust(8, b"\0"), "little")


def _with(sc: Scenario, **changes: Any) -> Scenario:
    import dataclasses

    return dataclasses.replace(sc, **changes)


#: a replay's start is clear when no recorded person centre comes this close in the first seconds [m]
REPLAY_START_CLEAR_M = 1.0
#: the first seconds of a replay in which its start must be clear [s]
REPLAY_START_WINDOW_S = 3.0
#: crossing directions drawn at most, looking for a clear start
REPLAY_START_TRIES = 32


def replay_scenario(scene: str, seed: int = 0, duration_s: float = 40.0, max_agents: int | None = None,
                    data_root: Path | None = None) -> Scenario:
    """Open floor with a replayed ETH/UCY crowd, from its busiest moment; the robot crosses it.

    The robot starts on one side of the recording's bounding box and its goal lies across
    its centre; ``seed`` picks the crossing direction, among those whose start no recorded
    person comes within :data:`REPLAY_START_CLEAR_M` of in the first
    :data:`REPLAY_START_WINDOW_S` (the first direction drawn, if it is clear; else the
    next clear one drawn, or the clearest of :data:`REPLAY_START_TRIES`). A start inside a
    person would put the robot in contact at t = 0 and its LiDAR inside the person's
    body, where it sees nothing.
    """
    from g2nav_safe.sim.replay import busiest_time, list_replay_scenes, load_trajectories, replay_extent

    scenes = list_replay_scenes(data_root)
    if scene not in scenes:
        raise G2NavError(f"unknown replay scene {scene!r}; available: {', '.join(sorted(scenes))}")
    traj = load_trajectories(scenes[scene])
    x0, y0, x1, y1 = replay_extent(traj)
    t0 = busiest_time(traj)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _name_key(scene)]))
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    span = min(max(x1 - x0, y1 - y0) * 0.8, 14.0)
    near = (traj.times_s >= t0 - 1e-9) & (traj.times_s <= t0 + REPLAY_START_WINDOW_S)
    early_xy = traj.xy[near]
    best_gap, ang = -math.inf, 0.0
    for _ in range(REPLAY_START_TRIES):
        a = float(rng.uniform(-math.pi, math.pi))
        sxy = (cx - 0.5 * span * math.cos(a), cy - 0.5 * span * math.sin(a))
        gap = float(np.hypot(early_xy[:, 0] - sxy[0], early_xy[:, 1] - sxy[1]).min()) if early_xy.size else math.inf
        if gap > best_gap:
            best_gap, ang = gap, a
        if gap >= REPLAY_START_CLEAR_M:
            break
    sx, sy = cx - 0.5 * span * math.cos(ang), cy - 0.5 * span * math.sin(ang)
    gx, gy = cx + 0.5 * span * math.cos(ang), cy + 0.5 * span * math.sin(ang)
    pad = 4.0
    world = World(regions=(_floor(x0 - pad, y0 - pad, x1 + pad, y1 + pad),))
    return Scenario(f"replay:{scene}", f"replayed {scene} crowd (non-reactive)", world, (), _pose(sx, sy, ang),
                    (gx, gy), duration_s, replay=ReplaySpec(scene, t0, max_agents=max_agents, data_root=data_root),
                    params={"scene": scene, "t0_s": t0})


# --------------------------------------------------------------------------- YAML

#: limits of a scenario file (:func:`scenario_from_mapping`): world coordinates [m], agents,
#: walls/posts/regions (each), vertices or waypoints of one region or agent
MAX_COORD_M = 1.0e4
MAX_AGENTS = 400
MAX_SHAPES = 5000
MAX_POINTS_PER_SHAPE = 1000


def _xy(value: Any, name: str) -> tuple[float, float]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (list, tuple)) or len(value) != 2 \
            or any(isinstance(v, bool) for v in value):
        raise ConfigError(name, value, "a pair [x, y] of numbers [m]")
    try:
        x, y = (float(v) for v in value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(name, value, "a pair [x, y] of numbers [m]") from None
    if not (abs(x) <= MAX_COORD_M and abs(y) <= MAX_COORD_M):  # also refuses NaN
        raise ConfigError(name, value, f"a pair [x, y] of finite numbers with |x|, |y| <= {MAX_COORD_M:g} m")
    return x, y


def _list(m: Mapping[str, Any], key: str, name: str, what: str, limit: int) -> list[Any]:
    """``m[key]`` as a list of at most ``limit`` items (missing or null: empty)."""
    value = m.get(key)
    if value is None:
        return []
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{name}.{key}", value, f"a list of {what}")
    if len(value) > limit:
        raise ConfigError(f"{name}.{key}", f"{len(value)} items", f"a list of at most {limit} {what}")
    return list(value)


def _bool(m: Mapping[str, Any], key: str, name: str, default: bool) -> bool:
    """``m[key]`` as a YAML boolean (true/false, not the string 'false')."""
    value = m.get(key, default)
    if not isinstance(value, bool):
        raise ConfigError(f"{name}.{key}", value, "true or false (a YAML boolean, unquoted)")
    return value


def _int(m: Mapping[str, Any], key: str, name: str, lo: int, hi: int) -> int | None:
    """``m[key]`` as an integer in ``[lo, hi]`` (missing or null: ``None``)."""
    value = m.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(f"{name}.{key}", value, f"an integer in [{lo}, {hi}]")
    return int(value)


def _num(m: Mapping[str, Any], key: str, name: str, default: float | None = None, lo: float = -MAX_COORD_M,
         hi: float = MAX_COORD_M) -> float:
    if key not in m:
        if default is None:
            raise ConfigError(f"{name}.{key}", None, "a number (required)")
        return default
    if isinstance(m[key], bool):  # a string such as '1e3' (YAML 1.1 reads 1e3 as one) is read as a number
        raise ConfigError(f"{name}.{key}", m[key], "a number")
    try:
        v = float(m[key])
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{name}.{key}", m[key], "a number") from None
    if not (lo <= v <= hi):
        raise ConfigError(f"{name}.{key}", v, f"a number in [{lo}, {hi}]")
    return v


def _keys(m: Any, allowed: set[str], name: str) -> Mapping[str, Any]:
    if not isinstance(m, Mapping):
        raise ConfigError(name, m, "a mapping")
    for k in m:
        if k not in allowed:
            raise ConfigError(f"{name}.{k}", m[k], "one of the keys " + ", ".join(sorted(allowed)))
    return m


def scenario_from_mapping(data: Any, seed: int = 0, source: str = "scenario") -> Scenario:
    """A scenario from a mapping (the YAML file's contents); errors name the field.

    Keys: ``name``, ``description``, ``start`` ([x, y, theta]), ``goal`` ([x, y]),
    ``time_limit_s``, ``walls`` (list of {a, b, z_min_m, z_max_m, label}), ``posts``
    (list of {centre, radius_m, z_min_m, z_max_m, label}), ``regions`` (list of
    {kind, vertices}), ``drops`` (holes and drops: list of {vertices, depth_m (> 0, or
    .inf), label}), ``default_ground``, ``agents`` (list of {start, waypoints,
    desired_speed_mps, radius_m, reactive_to_robot, group, scripted, start_time_s,
    loop, bag}), ``replay`` ({scene, t0_s, offset_xy, rotation_rad, max_agents}),
    or ``base`` (a named scenario) with ``params`` for its builder.

    Limits (each refused with a ConfigError naming the field): coordinates and heights
    within +-:data:`MAX_COORD_M`; at most :data:`MAX_AGENTS` agents (and replayed agents),
    :data:`MAX_SHAPES` walls, posts or regions each, :data:`MAX_POINTS_PER_SHAPE` vertices
    or waypoints per region or agent; ``time_limit_s`` in [1, 3600]; booleans are YAML
    booleans (``'false'`` in quotes is a string, refused), group ids integers, and a replay
    scene one that exists.
    """
    top = {"name", "description", "start", "goal", "time_limit_s", "walls", "posts", "regions", "drops",
           "default_ground", "agents", "replay", "base", "params", "camera_wrong_depth_prob"}
    m = _keys(data, top, source)
    if "base" in m:
        extra = sorted(set(m) - {"base", "params", "goal", "time_limit_s", "name"})
        if extra:
            raise ConfigError(f"{source}.{extra[0]}", m[extra[0]],
                              "no other keys next to base: (only params, goal, time_limit_s, name)")
        params = dict(_keys(m.get("params", {}) or {}, set(_builder_params(str(m["base"]))), f"{source}.params"))
        sc = build_scenario(str(m["base"]), seed, **params)
        changes: dict[str, Any] = {}
        if "goal" in m:
            changes["goal_xy"] = _xy(m["goal"], f"{source}.goal")
        if "time_limit_s" in m:
            changes["time_limit_s"] = _num(m, "time_limit_s", source, lo=1.0, hi=3600.0)
        if "name" in m:
            changes["name"] = str(m["name"])
        return _with(sc, **changes)
    walls = []
    for i, w in enumerate(_list(m, "walls", source, "walls {a, b, ...}", MAX_SHAPES)):
        f = f"{source}.walls[{i}]"
        w = _keys(w, {"a", "b", "z_min_m", "z_max_m", "label"}, f)
        walls.append(Segment(_xy(w.get("a"), f + ".a"), _xy(w.get("b"), f + ".b"),
                             _num(w, "z_min_m", f, 0.0), _num(w, "z_max_m", f, 2.5), str(w.get("label", "wall"))))
    posts = []
    for i, p in enumerate(_list(m, "posts", source, "posts {centre, radius_m, ...}", MAX_SHAPES)):
        f = f"{source}.posts[{i}]"
        p = _keys(p, {"centre", "radius_m", "z_min_m", "z_max_m", "label"}, f)
        posts.append(Post(_xy(p.get("centre"), f + ".centre"), _num(p, "radius_m", f, lo=0.01, hi=50.0),
                          _num(p, "z_min_m", f, 0.0), _num(p, "z_max_m", f, 2.0), str(p.get("label", "post"))))
    regions = []
    for i, r in enumerate(_list(m, "regions", source, "regions {kind, vertices}", MAX_SHAPES)):
        f = f"{source}.regions[{i}]"
        r = _keys(r, {"kind", "vertices"}, f)
        verts = _list(r, "vertices", f, "[x, y] vertices", MAX_POINTS_PER_SHAPE)
        if len(verts) < 3:
            raise ConfigError(f + ".vertices", r.get("vertices"), "a list of at least 3 [x, y] vertices")
        regions.append(Region(tuple(_xy(v, f"{f}.vertices[{j}]") for j, v in enumerate(verts)), str(r.get("kind"))))
    drops = []
    for i, d in enumerate(_list(m, "drops", source, "drops {vertices, depth_m, label}", MAX_SHAPES)):
        f = f"{source}.drops[{i}]"
        d = _keys(d, {"vertices", "depth_m", "label"}, f)
        verts = _list(d, "vertices", f, "[x, y] vertices", MAX_POINTS_PER_SHAPE)
        if len(verts) < 3:
            raise ConfigError(f + ".vertices", d.get("vertices"), "a list of at least 3 [x, y] vertices")
        drops.append(Drop(tuple(_xy(v, f"{f}.vertices[{j}]") for j, v in enumerate(verts)),
                          _num(d, "depth_m", f, lo=1e-3, hi=math.inf), str(d.get("label", "hole"))))
    agents = []
    for i, a in enumerate(_list(m, "agents", source, "agents {start, waypoints, ...}", MAX_AGENTS)):
        f = f"{source}.agents[{i}]"
        a = _keys(a, {"start", "waypoints", "desired_speed_mps", "radius_m", "reactive_to_robot", "group",
                      "scripted", "start_time_s", "loop", "bag", "pauses"}, f)
        wps = _list(a, "waypoints", f, "[x, y] waypoints", MAX_POINTS_PER_SHAPE)
        if not wps:
            raise ConfigError(f + ".waypoints", a.get("waypoints"), "a non-empty list of [x, y] waypoints")
        bag = None
        if a.get("bag") is not None and a.get("bag") is not False:
            if a["bag"] is not True and not isinstance(a["bag"], Mapping):
                raise ConfigError(f + ".bag", a["bag"], "true or a mapping {side, swing_hz, swing_amplitude_m}")
            b = _keys(a["bag"] if isinstance(a["bag"], Mapping) else {}, {"side", "swing_hz", "swing_amplitude_m"},
                      f + ".bag")
            side = str(b.get("side", "right"))
            if side not in ("left", "right"):
                raise ConfigError(f + ".bag.side", side, "left or right")
            bag = BagSpec(side=side, swing_hz=_num(b, "swing_hz", f + ".bag", 0.9, 0.0, 5.0),
                          swing_amplitude_m=_num(b, "swing_amplitude_m", f + ".bag", 0.2, 0.0, 1.0))
        agents.append(AgentSpec(
            start=_xy(a.get("start"), f + ".start"),
            waypoints=tuple(_xy(w, f"{f}.waypoints[{j}]") for j, w in enumerate(wps)),
            desired_speed_mps=_num(a, "desired_speed_mps", f, 1.3, 0.0, 6.0),
            radius_m=_num(a, "radius_m", f, 0.25, 0.05, 1.0),
            reactive_to_robot=_bool(a, "reactive_to_robot", f, True),
            group=_int(a, "group", f, 0, 10 ** 9),
            scripted=_bool(a, "scripted", f, False),
            start_time_s=_num(a, "start_time_s", f, 0.0, 0.0, 3600.0),
            loop=_bool(a, "loop", f, False), bag=bag, pauses=_pauses(a.get("pauses"), f + ".pauses")))
    replay = None
    if m.get("replay") is not None:
        f = f"{source}.replay"
        r = _keys(m["replay"], {"scene", "t0_s", "offset_xy", "rotation_rad", "max_agents"}, f)
        replay = ReplaySpec(_replay_scene(r.get("scene"), f + ".scene"),
                            None if r.get("t0_s") is None else _num(r, "t0_s", f, lo=0.0, hi=1e6),
                            _xy(r.get("offset_xy", (0.0, 0.0)), f + ".offset_xy"), _num(r, "rotation_rad", f, 0.0),
                            _int(r, "max_agents", f, 1, MAX_AGENTS))
    st = m.get("start", [0.0, 0.0, 0.0])
    if not isinstance(st, (list, tuple)) or len(st) not in (2, 3):
        raise ConfigError(f"{source}.start", st, "[x, y] or [x, y, theta]")
    sx, sy = _xy(st[:2], f"{source}.start")
    th = _num({"theta": st[2]}, "theta", f"{source}.start", lo=-10.0, hi=10.0) if len(st) == 3 else 0.0
    if "goal" not in m:
        raise ConfigError(f"{source}.goal", None, "a goal [x, y] (required)")
    world = World(tuple(walls), tuple(posts), tuple(regions), default_ground=str(m.get("default_ground", "floor")),
                  drops=tuple(drops))
    return Scenario(str(m.get("name", "custom")), str(m.get("description", "scenario from a file")), world,
                    tuple(agents), _pose(sx, sy, th), _xy(m["goal"], f"{source}.goal"),
                    _num(m, "time_limit_s", source, 60.0, 1.0, 3600.0), replay=replay,
                    camera_wrong_depth_prob=_num(m, "camera_wrong_depth_prob", source, 0.0, 0.0, 1.0))


def _replay_scene(scene: Any, name: str) -> str:
    """A replay scene name that exists (checked when the file is read, not when the run starts)."""
    from g2nav_safe.sim.replay import list_replay_scenes

    scenes = list_replay_scenes()
    if not isinstance(scene, str) or scene not in scenes:
        raise ConfigError(name, scene, "one of the replay scenes " + ", ".join(sorted(scenes)))
    return scene


def _pauses(value: Any, name: str) -> tuple[tuple[int, float], ...]:
    if value is None:
        return ()
    if not isinstance(value, (list, tuple)):
        raise ConfigError(name, value, "a list of [waypoint index, seconds] pairs")
    out = []
    for i, pair in enumerate(value):
        if not isinstance(pair, (list, tuple)) or len(pair) != 2 or isinstance(pair[0], bool) \
                or not isinstance(pair[0], int):
            raise ConfigError(f"{name}[{i}]", pair, "a [waypoint index, seconds] pair")
        out.append((int(pair[0]), _num({"s": pair[1]}, "s", f"{name}[{i}]", lo=0.0, hi=1e6)))
    return tuple(out)


def _builder_params(name: str) -> list[str]:
    import inspect

    every = _all_scenarios()
    if name not in every:
        raise G2NavError(f"unknown scenario {name!r}; available: {', '.join(every)}")
    sig = inspect.signature(every[name][1])
    return [p for p in sig.parameters if p != "rng"]


def load_scenario_file(path: str | Path, seed: int = 0) -> Scenario:
    """Build a scenario from a YAML file (see :func:`scenario_from_mapping` for the keys)."""
    from g2nav_safe.config import read_yaml_file

    return scenario_from_mapping(read_yaml_file(path, "scenario"), seed, source=Path(path).name)
