"""Predicted contact with tracked objects: a check beyond the paper's reflex zone.

The paper's reflex zone ignores points that belong to tracked objects: the
social costmap is meant to route around them. A planner that replans on a
per-cycle snapshot cannot reason about where a crossing person will be, so a
person walking into the robot's path is invisible to the zone until it
reaches the near field, too late to brake from full speed. This check
closes that gap with constant-velocity prediction:

    robot  r(t) = (v/w) (sin wt, 1 - cos wt)      (straight line for |w| < eps)
    object o_j(t) = p_j + v_j t
    contact  <=>  min_{t in [0, T]} |r(t) - o_j(t)| < R + r_j + margin

sampled at ``steps`` instants in [0, T] (T = the reflex horizon), where R is the
robot's footprint radius and r_j the object's radius. A predicted contact
brakes the robot; the hold then lasts while the contact is still predicted
(the commanded speed keeps the prediction alive while braking).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


def robot_path(v: float, omega: float, vy: float, horizon_s: float, steps: int,
               eps: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sample times ``(K,)`` [s] and robot centre positions ``(K, 2)`` [m] under a constant twist."""
    t = np.linspace(0.0, horizon_s, steps)
    if abs(omega) < eps:
        xy = np.column_stack([v * t, vy * t])
    else:
        # rotate the body velocity with the heading: exact for a constant twist
        s, c = np.sin(omega * t), np.cos(omega * t)
        x = (v * s - vy * (1.0 - c)) / omega
        y = (v * (1.0 - c) + vy * s) / omega
        xy = np.column_stack([x, y])
    return t, xy


def predicted_contact(objects: NDArray[np.float64], v: float, omega: float, vy: float,
                      robot_radius_m: float, margin_m: float, horizon_s: float, steps: int = 16,
                      eps: float = 0.05) -> tuple[int, float, float]:
    """First predicted contact with any tracked object.

    Args:
        objects: ``(M, >=5)`` rows ``x, y, vx, vy, radius_m`` in the robot frame [m, m/s].
        v, omega, vy: the robot's twist [m/s, rad/s, m/s].
        robot_radius_m: footprint radius R [m].
        margin_m: extra clearance counted as contact [m].
        horizon_s: prediction horizon T [s].
        steps: sample count over [0, T].
        eps: below this |omega| [rad/s] the path is a straight line.

    Returns:
        ``(index, time_s, gap_m)``: the object with the earliest contact (-1 if none),
        its contact time (``inf`` if none) and the smallest predicted gap over all
        objects (negative: overlap).
    """
    if objects.shape[0] == 0:
        return -1, math.inf, math.inf
    t, r = robot_path(v, omega, vy, horizon_s, steps, eps)
    ox = objects[:, 0:1] + objects[:, 2:3] * t[None, :]          # (M, K)
    oy = objects[:, 1:2] + objects[:, 3:4] * t[None, :]
    gap = np.hypot(ox - r[None, :, 0], oy - r[None, :, 1]) - (robot_radius_m + objects[:, 4:5])
    hit = gap < margin_m
    min_gap = float(gap.min())
    if not hit.any():
        return -1, math.inf, min_gap
    first_k = np.where(hit.any(axis=1), hit.argmax(axis=1), steps)
    j = int(first_k.argmin())
    return j, float(t[first_k[j]]), min_gap
