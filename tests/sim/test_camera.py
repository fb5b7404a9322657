"""Pinhole camera: projection, boxes, occlusion, range and size limits, wrong depths, seeding."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from g2nav_safe.errors import InputError
from g2nav_safe.sim.camera import Camera, CameraSpec
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.world import Post, Segment, World
from g2nav_safe.types import Frame, Pose2D

EXACT = CameraSpec(pixel_noise_px=0.0)
ORIGIN = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)
OPEN = World()


def people(xy, radius=0.25, z=(0.0, 1.7), labels=None) -> DynamicShapes:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    m = xy.shape[0]
    labels = tuple(labels) if labels is not None else ("person",) * m
    return DynamicShapes(xy, np.full(m, float(radius)), np.tile(np.asarray(z, dtype=float), (m, 1)),
                         np.zeros((m, 2)), ("person",) * m, labels, np.arange(m, dtype=np.int64))


def observe(shapes, world=OPEN, pose=ORIGIN, spec=EXACT, seed=0):
    return Camera(spec, np.random.default_rng(seed)).observe(world, pose, shapes)


# ---------------------------------------------------------------- projection


def test_intrinsics_and_projection_of_points_by_hand():
    spec = EXACT
    np.testing.assert_array_equal(spec.K, [[640, 0, 640], [0, 640, 360], [0, 0, 1]])
    cam = Camera(spec, np.random.default_rng(0))
    pts = np.array([[5.2, 0.0, 0.4],      # on the optical axis, 5 m ahead of the camera
                    [5.2, 1.0, 0.4],      # 1 m to the left
                    [5.2, 0.0, 1.4],      # 1 m up
                    [-1.0, 0.0, 0.4]])    # behind
    uv, depth = cam.project(pts)
    np.testing.assert_allclose(depth, [5.0, 5.0, 5.0, -1.2])
    np.testing.assert_allclose(uv[0], [640.0, 360.0])
    np.testing.assert_allclose(uv[1], [640.0 - 640.0 / 5.0, 360.0])
    np.testing.assert_allclose(uv[2], [640.0, 360.0 - 640.0 / 5.0])
    assert np.isnan(uv[3]).all()


def test_pitch_down_puts_a_point_on_the_ground_at_the_image_centre():
    pitch = math.radians(20.0)
    cam = Camera(dataclasses.replace(EXACT, pitch_rad=pitch), np.random.default_rng(0))
    ground = [0.2 + 0.4 / math.tan(pitch), 0.0, 0.0]
    uv, depth = cam.project(np.array([ground]))
    np.testing.assert_allclose(uv[0], [640.0, 360.0], atol=1e-9)
    assert depth[0] == pytest.approx(0.4 / math.sin(pitch))
    # the back-projected ray through the centre points along the pitched axis
    ray = cam.pixel_rays([[640.0, 360.0]])[0]
    np.testing.assert_allclose(ray, [math.cos(pitch), 0.0, -math.sin(pitch)], atol=1e-12)


# ---------------------------------------------------------------- boxes


def test_a_person_straight_ahead_gives_a_box_centred_near_cx():
    boxes = observe(people([[5.2, 0.0]]), spec=CameraSpec(), seed=3)  # default noise 2 px
    assert len(boxes) == 1
    b = boxes[0]
    x0, y0, x1, y1 = b.box_xyxy
    assert abs((x0 + x1) / 2.0 - 640.0) < 8.0
    # width ~ 2 r f / d and height from the feet to the head, by hand
    assert (x1 - x0) == pytest.approx(2 * 0.25 * 640.0 / 5.0, abs=10.0)
    assert y0 == pytest.approx(360.0 - 640.0 * 1.3 / 4.75, abs=6.0)
    assert y1 == pytest.approx(360.0 + 640.0 * 0.4 / 4.75, abs=6.0)
    assert b.label == "person" and b.shape_index == 0 and not b.wrong_depth
    assert b.depth_m == pytest.approx(5.0)


def test_a_person_to_the_left_appears_left_of_centre():
    b = observe(people([[5.2, 1.0]]))[0]
    assert (b.box_xyxy[0] + b.box_xyxy[2]) / 2.0 == pytest.approx(640.0 - 640.0 / 5.0, abs=1.0)


def test_a_person_behind_a_wall_is_not_seen_but_one_beside_it_is():
    wall = World([Segment((3.0, -1.0), (3.0, 1.0))])
    boxes = observe(people([[6.0, 0.0], [6.0, 3.0]]), world=wall)
    assert [b.shape_index for b in boxes] == [1]


def test_a_post_hides_a_person_and_a_low_pipe_does_not():
    post = World(posts=[Post((3.0, 0.0), 0.3)])
    assert observe(people([[6.0, 0.0]]), world=post) == ()
    # the line of sight rises from 0.4 m to the person's mid-height 0.85 m and crosses the pipe at ~0.7 m
    pipe = World([Segment((4.0, -2.0), (4.0, 2.0), z_min_m=0.35, z_max_m=0.55, label="pipe")])
    assert len(observe(people([[6.0, 0.0]]), world=pipe)) == 1
    tall = World([Segment((4.0, -2.0), (4.0, 2.0), z_min_m=0.35, z_max_m=0.9)])
    assert observe(people([[6.0, 0.0]]), world=tall) == ()


def test_a_nearer_person_hides_the_one_behind():
    boxes = observe(people([[3.0, 0.0], [7.0, 0.0], [7.0, 2.0]]))
    assert [b.shape_index for b in boxes] == [0, 2]


def test_a_person_behind_the_robot_is_not_seen():
    assert observe(people([[-3.0, 0.0]])) == ()
    # the same person is seen once the robot turns around
    turned = observe(people([[-3.0, 0.0]]), pose=Pose2D(0.0, 0.0, math.pi, Frame.ODOM))
    assert len(turned) == 1 and turned[0].depth_m == pytest.approx(2.8)


def test_a_box_is_clipped_to_the_image():
    # a person 0.7 m ahead of the camera and 0.4 m to the left fills the left of the image
    boxes = observe(people([[0.9, 0.4]]), spec=CameraSpec(pixel_noise_px=5.0))
    assert len(boxes) == 1
    x0, y0, x1, y1 = boxes[0].box_xyxy
    assert 0.0 <= x0 <= x1 <= 1280.0 and 0.0 <= y0 <= y1 <= 720.0
    assert y0 == 0.0 and y1 == 720.0   # head and feet are out of the picture
    assert x0 < 640.0


def test_range_size_and_field_of_view_limits():
    assert observe(people([[25.0, 0.0]])) == ()                                 # beyond max_range_m = 20
    assert len(observe(people([[15.0, 0.0]]))) == 1
    assert observe(people([[15.0, 0.0]]), spec=dataclasses.replace(EXACT, min_box_px=30.0)) == ()  # too narrow
    assert observe(people([[2.0, 5.0]])) == ()                                  # outside the field of view
    assert observe(people([[0.3, 0.0]], radius=0.3)) == ()                      # the camera inside it


def test_labels_and_indices_follow_the_shapes():
    boxes = observe(people([[4.0, -1.0], [-4.0, 0.0], [6.0, 1.5]], labels=["person", "person", "bag"]))
    assert [(b.shape_index, b.label) for b in boxes] == [(0, "person"), (2, "bag")]


def test_pose_is_respected():
    pose = Pose2D(10.0, -4.0, math.pi / 2, Frame.ODOM)
    b = observe(people([[10.0, 1.2]]), pose=pose)   # 5.2 m ahead of the robot
    assert len(b) == 1 and b[0].depth_m == pytest.approx(5.0)
    assert (b[0].box_xyxy[0] + b[0].box_xyxy[2]) / 2 == pytest.approx(640.0, abs=1.0)


# ---------------------------------------------------------------- depth errors


def test_wrong_depth_attaches_the_box_to_the_wall_behind():
    wall = World([Segment((10.2, -10.0), (10.2, 10.0))])
    spec = dataclasses.replace(EXACT, wrong_depth_prob=1.0)
    boxes = observe(people([[5.2, 0.0], [6.2, 1.0]]), world=wall, spec=spec)
    assert len(boxes) == 2
    for b in boxes:
        assert b.wrong_depth
        assert b.depth_m == pytest.approx(10.0, abs=1e-6)   # the wall plane is 10 m deep everywhere


def test_wrong_depth_without_background_adds_two_to_five_metres():
    spec = dataclasses.replace(CameraSpec(), wrong_depth_prob=1.0)
    depths = [observe(people([[5.2, 0.0]]), spec=spec, seed=s)[0].depth_m for s in range(40)]
    assert min(depths) >= 5.0 + 2.0 and max(depths) <= 5.0 + 5.0
    assert max(depths) - min(depths) > 1.5   # really drawn, not a constant


def test_a_wall_in_front_of_the_object_is_not_its_background():
    # a low wall between camera and person: the box-centre ray passes above it; the only background is beyond
    world = World([Segment((3.0, -5.0), (3.0, 5.0), z_max_m=0.3), Segment((9.2, -10.0), (9.2, 10.0))])
    b = observe(people([[6.2, 0.0]]), world=world, spec=dataclasses.replace(EXACT, wrong_depth_prob=1.0))
    assert len(b) == 1 and b[0].depth_m == pytest.approx(9.0, abs=1e-6)


def test_wrong_depth_probability_is_respected():
    spec = dataclasses.replace(EXACT, wrong_depth_prob=0.3)
    cam = Camera(spec, np.random.default_rng(5))
    flags = [cam.observe(OPEN, ORIGIN, people([[5.2, 0.0]]))[0].wrong_depth for _ in range(400)]
    assert 0.22 < np.mean(flags) < 0.38
    assert not any(b.wrong_depth for b in observe(people([[5.2, 0.0], [8.0, 2.0]])))


# ---------------------------------------------------------------- noise and seeding


def test_pixel_noise_has_the_given_sigma_and_seeding_is_reproducible():
    spec = CameraSpec(pixel_noise_px=3.0)
    cam = Camera(spec, np.random.default_rng(1))
    exact = np.array(observe(people([[6.0, 0.5]]))[0].box_xyxy)
    boxes = np.array([cam.observe(OPEN, ORIGIN, people([[6.0, 0.5]]))[0].box_xyxy for _ in range(300)])
    err = boxes - exact
    assert np.all(np.abs(err.mean(axis=0)) < 0.6)
    assert np.all((err.std(axis=0) > 2.6) & (err.std(axis=0) < 3.4))
    a = observe(people([[6.0, 0.5], [9.0, -1.0]]), spec=spec, seed=9)
    b = observe(people([[6.0, 0.5], [9.0, -1.0]]), spec=spec, seed=9)
    c = observe(people([[6.0, 0.5], [9.0, -1.0]]), spec=spec, seed=10)
    assert a == b and a != c


def test_no_shapes_no_boxes():
    assert observe(DynamicShapes.empty()) == ()


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize("change, field", [
    ({"width_px": 0}, "camera.width_px"),
    ({"fx": 0.0}, "camera.fx"),
    ({"fy": math.nan}, "camera.fy"),
    ({"pitch_rad": math.pi / 2}, "camera.pitch_rad"),
    ({"max_range_m": -1.0}, "camera.max_range_m"),
    ({"pixel_noise_px": -1.0}, "camera.pixel_noise_px"),
    ({"wrong_depth_prob": 1.1}, "camera.wrong_depth_prob"),
    ({"mount_height_m": 0.0}, "camera.mount_height_m"),
])
def test_bad_spec_raises_input_error_naming_the_field(change, field):
    with pytest.raises(InputError) as err:
        CameraSpec(**change)
    assert err.value.field == field


def test_bad_inputs_raise_input_error():
    cam = Camera(EXACT, np.random.default_rng(0))
    with pytest.raises(InputError, match="points_robot_xyz"):
        cam.project(np.zeros((2, 2)))
    with pytest.raises(InputError, match="pose"):
        cam.observe(OPEN, Pose2D(0.0, math.nan, 0.0), people([[5.0, 0.0]]))
    with pytest.raises(InputError, match="world"):
        cam.observe(None, ORIGIN, people([[5.0, 0.0]]))
    with pytest.raises(InputError, match="spec"):
        Camera(object(), np.random.default_rng(0))
