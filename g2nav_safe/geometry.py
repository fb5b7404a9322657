"""Planar frame transforms between ``odom`` and the robot frame.

A robot pose ``(x, y, theta)`` in ``odom`` defines the robot frame: x forward,
y left. Points carry a translation; velocities (free vectors) only rotate.
"""

from __future__ import annotations

import math

import numpy as np

from g2nav_safe.types import FloatArray, Pose2D


def rotate_to_robot(pose: Pose2D, vec: FloatArray) -> FloatArray:
    """Free vectors ``(..., 2)`` (velocities) from ``odom`` into the robot frame."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    v = np.asarray(vec, dtype=float)
    return np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]], axis=-1)


def to_robot_frame(pose: Pose2D, xy: FloatArray) -> FloatArray:
    """Points ``(..., 2)`` [m] from ``odom`` into the robot frame of ``pose``."""
    return rotate_to_robot(pose, np.asarray(xy, dtype=float) - np.array([pose.x, pose.y]))


def to_odom_frame(pose: Pose2D, xy: FloatArray) -> FloatArray:
    """Points ``(..., 2)`` [m] from the robot frame of ``pose`` into ``odom``."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    p = np.asarray(xy, dtype=float)
    return np.stack([pose.x + c * p[..., 0] - s * p[..., 1], pose.y + s * p[..., 0] + c * p[..., 1]], axis=-1)
