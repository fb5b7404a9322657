"""Shared guard inputs for the guard tests, named by what they contain."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from g2nav_safe.config import StackSettings
from g2nav_safe.types import TrackedObject, Trajectory, Twist2D
from guards.base import GuardInput

SETTINGS = StackSettings()
RZ = SETTINGS.reflex_zone
IC = SETTINGS.input_check
ROBOT = SETTINGS.robot
COSTMAP = SETTINGS.costmap
NEAR_FIELD_M = ROBOT.footprint_radius_m + RZ.near_field_margin_m

T0 = 10.0  # a cycle time well after start-up [s]
FORWARD = Twist2D(1.0, 0.0)


def person_points(x: float, y: float, n: int = 12, radius_m: float = 0.15) -> np.ndarray:
    """A small ring of LiDAR returns around ``(x, y)`` (a leg pair / torso slice), ``(n, 3)``."""
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.column_stack([x + radius_m * np.cos(a), y + radius_m * np.sin(a), np.full(n, 0.8)])


def wall_points(y: float, x0: float = -5.0, x1: float = 5.0, n: int = 200) -> np.ndarray:
    """A straight wall along x at lateral offset ``y``, ``(n, 3)``."""
    return np.column_stack([np.linspace(x0, x1, n), np.full(n, y), np.full(n, 0.5)])


def corridor() -> np.ndarray:
    """Two walls 2 m either side: nothing in the zone or the near field."""
    return np.vstack([wall_points(2.0), wall_points(-2.0)])


def straight_plan(length_m: float = 3.0, n: int = 16) -> Trajectory:
    return Trajectory.from_xy(np.column_stack([np.linspace(0.0, length_m, n), np.zeros(n)]), 0.2)


def make_input(points: Any = "corridor", *, time_s: float = T0, cycle: int = 1,
               command: Twist2D = FORWARD, measured: Twist2D | None = None,
               objects: tuple[TrackedObject, ...] = (), registered_mask: np.ndarray | None = None,
               points_age_s: float = 0.0, odom_age_s: float = 0.0,
               trajectory: Any = "default", **kw: Any) -> GuardInput:
    """A valid guard input (corridor cloud, moving straight at 1 m/s) with the given changes.

    ``points=None`` means "no cloud yet" (no points and no stamp).
    """
    pts = corridor() if isinstance(points, str) and points == "corridor" else points
    stamp = None if pts is None else time_s - points_age_s
    return GuardInput(time_s=time_s, cycle=cycle, points_xyz=pts, points_stamp_s=stamp,
                      measured=command if measured is None else measured, odom_stamp_s=time_s - odom_age_s,
                      command=command,
                      trajectory=straight_plan() if isinstance(trajectory, str) else trajectory,
                      objects=objects, registered_mask=registered_mask, **kw)


def with_points(*clouds: np.ndarray) -> np.ndarray:
    return np.vstack(clouds)


def tracked(object_id: int, x: float, y: float, radius_m: float = 0.3) -> TrackedObject:
    return TrackedObject(object_id, np.array([x, y]), np.zeros(2), radius_m)
