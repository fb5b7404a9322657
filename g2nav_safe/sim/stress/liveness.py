"""Stress scenarios: liveness (see the package docstring).

Situations where a guarded stack that never collides may still never arrive:

* ``follow-slow``: a slow person (0.4 m/s) walks ahead of the robot through a 1.6 m
  corridor; the robot cannot pass and must follow at their pace;
* ``counterflow``: a stream of 40 people walks against the robot in a 4 m corridor; the
  robot must keep to one side, slow down or wait, and get through;
* ``dense-crowd``: an open plaza with people at about 1 per 2 m^2 walking in every
  direction; the robot crosses it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from g2nav_safe.errors import ConfigError
from g2nav_safe.sim.crowd import AgentSpec
from g2nav_safe.sim.scenarios import Scenario
from g2nav_safe.sim.world import Region, Segment, World
from g2nav_safe.types import Frame, Pose2D


def _pose(x: float, y: float, th: float = 0.0) -> Pose2D:
    return Pose2D(float(x), float(y), float(th), Frame.ODOM)


def _floor(x0: float, y0: float, x1: float, y1: float) -> Region:
    return Region(((x0, y0), (x1, y0), (x1, y1), (x0, y1)), "floor")


def _corridor_walls(x0: float, x1: float, half: float) -> tuple[Segment, ...]:
    return (Segment((x0, -half), (x1, -half)), Segment((x0, half), (x1, half)),
            Segment((x0, -half), (x0, half)), Segment((x1, -half), (x1, half)))


def follow_slow(rng: np.random.Generator, width_m: float = 1.6, speed_mps: float = 0.4,
                length_m: float = 16.0, gap_m: float = 2.5, reactive: bool = False) -> Scenario:
    """A slow person walks ahead of the robot through a corridor too narrow to pass them.

    The person starts ``gap_m`` ahead, on the centre line (jittered by a few cm), at about
    ``speed_mps``, and walks out of the corridor's far end past the goal; the robot can only
    follow at their pace. The time limit allows the person's walk plus half again.
    """
    if not 1.0 <= width_m <= 4.0:
        raise ConfigError("follow-slow.width_m", width_m, "a width in [1, 4] m")
    if not 0.1 <= speed_mps <= 1.5:
        raise ConfigError("follow-slow.speed_mps", speed_mps, "a speed in [0.1, 1.5] m/s")
    if not 6.0 <= length_m <= 60.0:
        raise ConfigError("follow-slow.length_m", length_m, "a length in [6, 60] m")
    half = width_m / 2.0
    speed = float(speed_mps * rng.uniform(0.95, 1.05))
    y = float(rng.uniform(-0.05, 0.05))
    # the corridor opens into a hall past the goal, where the person walks on
    walls = (Segment((-3.0, -half), (length_m, -half)), Segment((-3.0, half), (length_m, half)),
             Segment((-3.0, -half), (-3.0, half)))
    regions = (_floor(-3.0, -half, length_m, half), _floor(length_m, -6.0, length_m + 12.0, 6.0))
    if not 1.0 <= gap_m <= length_m - 3.0:
        raise ConfigError("follow-slow.gap_m", gap_m, f"a distance in [1, {length_m - 3.0}] m")
    agents = (AgentSpec(start=(float(gap_m), y), waypoints=((length_m + 10.0, y),), desired_speed_mps=speed,
                        reactive_to_robot=bool(reactive), start_time_s=float(rng.uniform(0.0, 0.5))),)
    goal_x = length_m - 2.0
    time_limit = 1.5 * (goal_x + 1.0 - gap_m) / speed + 10.0
    return Scenario("follow-slow", "", World(walls, regions=regions), agents, _pose(0.0, 0.0), (goal_x, 0.0),
                    time_limit, params={"width_m": width_m, "speed_mps": speed, "length_m": length_m})


def counterflow(rng: np.random.Generator, people: int = 40, width_m: float = 4.0,
                length_m: float = 20.0, ahead_fraction: float = 0.75, stream_s: float = 20.0) -> Scenario:
    """A stream of people walks against the robot in a corridor, at uneven gaps.

    ``ahead_fraction`` of the ``people`` start spread along the corridor ahead of the robot
    (from 3 m on) at t = 0, the rest come in at the far end over the first ``stream_s``
    seconds; all walk toward -x at 0.9-1.3 m/s, each on their own line across the width, and
    react to the robot as to anyone. The goal is at the far end: the robot must keep to a side,
    slow down or wait for a gap.
    """
    if not 0 <= people <= 200:
        raise ConfigError("counterflow.people", people, "an integer in [0, 200]")
    if not 2.5 <= width_m <= 10.0:
        raise ConfigError("counterflow.width_m", width_m, "a width in [2.5, 10] m")
    if not 10.0 <= length_m <= 100.0:
        raise ConfigError("counterflow.length_m", length_m, "a length in [10, 100] m")
    half = width_m / 2.0
    lane = half - 0.4
    x_end = length_m + 8.0
    agents = []
    n = int(people)
    if not 0.0 <= ahead_fraction <= 1.0:
        raise ConfigError("counterflow.ahead_fraction", ahead_fraction, "a fraction in [0, 1]")
    if not 0.0 <= stream_s <= 600.0:
        raise ConfigError("counterflow.stream_s", stream_s, "a time in [0, 600] s")
    ahead = round(ahead_fraction * n)
    for i in range(n):
        y = float(rng.uniform(-lane, lane))
        speed = float(rng.uniform(0.9, 1.3))
        # the first ``ahead`` fill the corridor ahead at t = 0; the rest enter from the far end later
        if i < ahead:
            x, t0 = float(rng.uniform(3.0, x_end - 1.0)), 0.0
        else:
            x, t0 = float(x_end - rng.uniform(0.0, 1.0)), float(rng.uniform(0.0, stream_s))
        agents.append(AgentSpec(start=(x, y), waypoints=((-6.0, y),), desired_speed_mps=speed, start_time_s=t0))
    walls = (Segment((-8.0, -half), (x_end + 1.0, -half)), Segment((-8.0, half), (x_end + 1.0, half)))
    regions = (_floor(-8.0, -half, x_end + 1.0, half),)
    return Scenario("counterflow", "", World(walls, regions=regions), tuple(agents), _pose(0.0, 0.0),
                    (length_m, 0.0), length_m / 0.3 + 20.0,
                    params={"people": n, "width_m": width_m, "length_m": length_m})


def dense_crowd(rng: np.random.Generator, density_per_m2: float = 0.5, size_m: float = 14.0) -> Scenario:
    """An open square plaza with people at ``density_per_m2`` walking to random points across it.

    People start spread over the plaza (none within 1.5 m of the robot's start or goal) at
    0.5-1.0 m/s (a dense crowd walks slowly) and walk to a random point on the far side,
    then back (looping); the robot crosses the plaza diagonally-free, along x.
    """
    if not 0.0 < density_per_m2 <= 1.0:
        raise ConfigError("dense-crowd.density_per_m2", density_per_m2, "a density in (0, 1] people per m^2")
    if not 6.0 <= size_m <= 40.0:
        raise ConfigError("dense-crowd.size_m", size_m, "a size in [6, 40] m")
    h = size_m / 2.0
    start, goal = (-h + 1.0, 0.0), (h - 1.0, 0.0)
    n = round(density_per_m2 * size_m * size_m)
    agents: list[AgentSpec] = []
    placed: list[tuple[float, float]] = []
    tries = 0
    while len(agents) < n and tries < 50 * n + 100:
        tries += 1
        x, y = (float(v) for v in rng.uniform(-h + 0.3, h - 0.3, size=2))
        if min(math.dist((x, y), start), math.dist((x, y), goal)) < 1.5:
            continue
        if any(math.dist((x, y), p) < 0.6 for p in placed):
            continue
        placed.append((x, y))
        far = (float(rng.uniform(-h + 0.5, h - 0.5)), float(rng.uniform(-h + 0.5, h - 0.5)))
        agents.append(AgentSpec(start=(x, y), waypoints=(far, (x, y)), loop=True,
                                desired_speed_mps=float(rng.uniform(0.5, 1.0))))
    pad = 3.0
    walls = _corridor_walls(-h - pad, h + pad, h + pad)
    world = World(walls, regions=(_floor(-h - pad, -h - pad, h + pad, h + pad),))
    return Scenario("dense-crowd", "", world, tuple(agents), _pose(*start), goal, 90.0,
                    params={"density_per_m2": density_per_m2, "size_m": size_m, "people": len(agents)})


#: name -> (one-line description, builder)
SCENARIOS: dict[str, tuple[str, Any]] = {
    "follow-slow": ("a slow person (0.4 m/s) ahead in a 1.6 m corridor: follow them to the goal", follow_slow),
    "counterflow": ("a stream of 40 people against the robot in a 4 m corridor: keep to a side, wait for gaps",
                    counterflow),
    "dense-crowd": ("a 14 m plaza with 1 person per 2 m^2 walking every way: cross it", dense_crowd),
}
