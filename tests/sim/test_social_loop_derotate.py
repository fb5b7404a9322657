"""The social loop's box history turned into the newest image's camera orientation (derotate_box)."""

from __future__ import annotations

import math

import numpy as np

from g2nav_safe.config import StackSettings
from g2nav_safe.perception.camera_model import CameraModel
from g2nav_safe.sim.social_loop import derotate_box

CAMERA = CameraModel.from_settings(StackSettings().perception.camera)


def _box_of(point_robot, half=20.0):
    uv, _ = CAMERA.project(np.asarray(point_robot, float)[None, :])
    u, v = float(uv[0, 0]), float(uv[0, 1])
    return (u - half, v - 2 * half, u + half, v + 2 * half)


def _turn(xyz, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    x, y, z = xyz
    return (c * x + s * y, -s * x + c * y, z)  # the point seen from a robot frame turned by +yaw


def test_a_standing_point_seen_before_a_turn_lands_where_the_camera_sees_it_now():
    point_now = (5.0, 0.8, 0.85)
    for dyaw in (0.05, -0.1, 0.2):
        # then the robot's heading was dyaw more than now: in that frame the point sits turned by -dyaw
        then = _turn(point_now, dyaw)
        moved = derotate_box(CAMERA, _box_of(then), dyaw)
        want = _box_of(point_now)
        # the camera sits 0.2 m off the turning axis (neglected): fx 0.2 |dyaw| / 5 m of parallax
        assert np.allclose(moved, want, atol=1.0 + CAMERA.fx * 0.2 * abs(dyaw) / 5.0), (dyaw, moved, want)
        assert abs(moved[0] - _box_of(then)[0]) > 10.0  # the turn alone moved it that much


def test_no_turn_no_camera_or_a_non_finite_box_leave_the_box_as_it_is():
    box = _box_of((4.0, 0.0, 0.85))
    assert derotate_box(CAMERA, box, 0.0) == box
    assert derotate_box(None, box, 0.3) == box
    nan_box = (math.nan, 1.0, 2.0, 3.0)
    assert derotate_box(CAMERA, nan_box, 0.3) is nan_box


def test_an_edge_on_the_image_border_stays_on_it():
    box = (0.0, 100.0, 80.0, 300.0)
    moved = derotate_box(CAMERA, box, -0.1)
    assert moved[0] == 0.0 and moved[2] != 80.0
