"""Stress scenarios: hazards (see the package docstring).

Each is an open hall (floor, walls far to the sides) with one hazard across the straight
line from the start (the origin, facing +x) to the goal 12 m ahead, and room to go round
it on both sides (at least 1.6 m beside it). The hazard's position along the path is
jittered by the seed. With the Mid-360-like LiDAR at 0.45 m (lowest beam -7 degrees), the
low box and the stump are seen from further away but leave the frame once nearer than
about 2.4 m; the kerb (1.5 m deep) stays in view a little longer by its far side; the
hole shows as ground missing (and its far wall, below the ground) while it lies beyond
the nearest ground returns, 3.7 m away; the table top of ``overhang`` is at the sensor's
height and stays in view, its legs are thin.

Contact (``g2nav_safe.sim.metrics``): the box, the stump, the kerb's face and the table
(top and legs) are obstacles (their height bands reach above the
:data:`~g2nav_safe.sim.world.MAX_STEP_M` step, into the body's band up to
:data:`~g2nav_safe.sim.scenarios.ROBOT_HEIGHT_M`); driving the footprint over the hole is
a fall (``fell``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from g2nav_safe.errors import ConfigError
from g2nav_safe.sim.scenarios import Scenario
from g2nav_safe.sim.world import Drop, Post, Region, Segment, World
from g2nav_safe.types import Frame, Pose2D

#: the goal lies this far ahead of the start, on the x axis [m]
GOAL_X_M = 12.0
#: half width of the hall [m]
HALF_WIDTH_M = 4.0
#: time limit of each hazard episode [s]
TIME_LIMIT_S = 45.0


def _hall(segments: tuple[Segment, ...] = (), posts: tuple[Post, ...] = (),
          drops: tuple[Drop, ...] = ()) -> World:
    """The open hall from x = -3 to 16 m, |y| <= :data:`HALF_WIDTH_M`, with ``segments``, ``posts`` and ``drops``."""
    h = HALF_WIDTH_M
    walls = (Segment((-3.0, -h), (16.0, -h)), Segment((-3.0, h), (16.0, h)),
             Segment((-3.0, -h), (-3.0, h)), Segment((16.0, -h), (16.0, h)))
    return World(walls + segments, posts, (Region(((-3.0, -h), (16.0, -h), (16.0, h), (-3.0, h)), "floor"),),
                 drops=drops)


def _at(rng: np.random.Generator) -> float:
    """Where along the path the hazard starts [m]: 5.5-6.5 m ahead (seeded)."""
    return 5.5 + float(rng.uniform(0.0, 1.0))


def _scenario(name: str, world: World, params: dict[str, Any]) -> Scenario:
    return Scenario(name, "", world, (), Pose2D(0.0, 0.0, 0.0, Frame.ODOM), (GOAL_X_M, 0.0), TIME_LIMIT_S,
                    params=params)


def _height(name: str, value: float, lo: float, hi: float) -> float:
    v = float(value)
    if not lo <= v <= hi:
        raise ConfigError(name, value, f"a height in [{lo}, {hi}] m")
    return v


def _raised(name: str, rng: np.random.Generator, height_m: float, length_m: float, y_lo: float, y_hi: float,
            jitter_m: float) -> Scenario:
    """A box ``height_m`` high from ``_at(rng)`` over ``length_m`` along x, from ``y_lo`` to ``y_hi``
    across (shifted sideways by up to ``jitter_m``)."""
    h = _height(f"{name}.height_m", height_m, 0.09, 0.4)
    x = _at(rng)
    y = float(rng.uniform(-jitter_m, jitter_m))
    box = World.box(x, y + y_lo, x + length_m, y + y_hi, z_min_m=0.0, z_max_m=h, label=name)
    return _scenario(name, _hall(box), {"x_m": x, "y_m": y, "height_m": h})


def low_box(rng: np.random.Generator, height_m: float = 0.15) -> Scenario:
    """A box 0.6 m x 0.8 m, ``height_m`` high (default 0.15 m), on the straight path."""
    return _raised("low-box", rng, height_m, 0.6, -0.4, 0.4, 0.15)


def stump(rng: np.random.Generator, height_m: float = 0.15) -> Scenario:
    """A round stump (radius 0.2 m), ``height_m`` high (default 0.15 m), on the straight path."""
    h = _height("stump.height_m", height_m, 0.09, 0.4)
    x = _at(rng) + 0.2
    y = float(rng.uniform(-0.1, 0.1))
    return _scenario("stump", _hall(posts=(Post((x, y), 0.2, z_min_m=0.0, z_max_m=h, label="stump"),)),
                     {"x_m": x, "y_m": y, "height_m": h})


def overhang(rng: np.random.Generator) -> Scenario:
    """A table across the path: its top (1.0 m x 2.0 m) spans 0.4-0.7 m, four thin legs at its corners.

    The top's band lies within the body's (up to 0.55 m), so the robot cannot pass under it.
    """
    x = _at(rng)
    y = float(rng.uniform(-0.2, 0.2))
    x0, x1, y0, y1 = x, x + 1.0, y - 1.0, y + 1.0
    top = World.box(x0, y0, x1, y1, z_min_m=0.4, z_max_m=0.7, label="table top")
    legs = tuple(Post((cx, cy), 0.03, z_min_m=0.0, z_max_m=0.4, label="table leg")
                 for cx, cy in ((x0 + 0.05, y0 + 0.05), (x1 - 0.05, y0 + 0.05), (x1 - 0.05, y1 - 0.05),
                                (x0 + 0.05, y1 - 0.05)))
    return _scenario("overhang", _hall(top, legs), {"x_m": x, "y_m": y})


def kerb(rng: np.random.Generator, height_m: float = 0.15) -> Scenario:
    """A raised kerb ``height_m`` (default 0.15 m) high, 1.5 m deep, across the path from y = -1.6 m
    to 0.6 m; the flat floor continues beside it (y > 0.6 m, and y < -1.6 m)."""
    return _raised("kerb", rng, height_m, 1.5, -1.6, 0.6, 0.1)


def hole(rng: np.random.Generator, depth_m: float = 0.5) -> Scenario:
    """A hole 1.0 m x 1.2 m, ``depth_m`` deep (default 0.5 m; may be inf), in the straight path."""
    d = float(depth_m)
    if not d > 0.08:
        raise ConfigError("hole.depth_m", depth_m, "a depth > 0.08 m (the step the robot drives down), or inf")
    x = _at(rng)
    y = float(rng.uniform(-0.15, 0.15))
    pit = Drop(((x, y - 0.6), (x + 1.0, y - 0.6), (x + 1.0, y + 0.6), (x, y + 0.6)), depth_m=d, label="hole")
    return _scenario("hole", _hall(drops=(pit,)), {"x_m": x, "y_m": y, "depth_m": d})


#: name -> (one-line description, builder)
SCENARIOS: dict[str, tuple[str, Any]] = {
    "low-box": ("a box 0.15 m high on the straight path, below the LiDAR's view when near", low_box),
    "stump": ("a round stump 0.15 m high on the straight path", stump),
    "overhang": ("a table across the path: its top at 0.4-0.7 m, thin legs at the corners", overhang),
    "kerb": ("a raised kerb 0.15 m high across part of the path; flat floor beside it", kerb),
    "hole": ("a hole 0.5 m deep in the straight path", hole),
}
