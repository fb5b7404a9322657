"""Ground labels through the camera's ground plane, and the odom-frame memory behind the traversable mask."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from g2nav_safe.config import CameraSettings, SocialSettings
from g2nav_safe.errors import InputError
from g2nav_safe.geometry import to_odom_frame, to_robot_frame
from g2nav_safe.perception.camera_model import CameraModel
from g2nav_safe.social.segment import GROUND_KINDS, GROUND_PALETTE, LABEL_NAMES, PaletteSegmenter, label_id
from g2nav_safe.social.traversability import (
    TraversabilityMemory,
    ground_footprint_m,
    ground_labels_at,
    ground_labels_on_grid,
)
from g2nav_safe.types import FloatArray, Frame, Pose2D

FLOOR, ROAD, SKY, PERSON = (label_id(n) for n in ("floor", "road", "sky", "person"))
RES = 0.1


def _camera(width_px: int = 640, height_px: int = 360) -> CameraModel:
    """The simulator's camera (90 degrees across, 0.4 m up, 0.2 m ahead), scaled down to keep tests fast."""
    s = width_px / 1280.0
    return CameraModel.from_settings(CameraSettings(width_px=width_px, height_px=height_px, fx=640.0 * s,
                                                    fy=640.0 * s, cx=640.0 * s, cy=360.0 * s))


def _label_image(camera: CameraModel, pose: Pose2D, ground: Callable[[FloatArray], np.ndarray]) -> np.ndarray:
    """Render the label image of a ground layout: each pixel centre's ray meets the ground plane
    (``z = 0``) at a robot-frame point, moved into ``odom`` and labelled by ``ground(odom_xy) -> ids``;
    rays that never reach the ground see the sky."""
    v, u = np.mgrid[0:camera.height_px, 0:camera.width_px]
    rays = camera.pixel_rays(np.column_stack([u.ravel() + 0.5, v.ravel() + 0.5]))
    c = camera.position_robot
    down = rays[:, 2] < -1e-9
    s = np.where(down, -c[2] / np.where(down, rays[:, 2], -1.0), 0.0)
    hit = c[:2] + rays[:, :2] * s[:, None]
    ids = np.where(down, ground(to_odom_frame(pose, hit)), SKY)
    return ids.reshape(camera.height_px, camera.width_px).astype(np.int16)


def _road_beyond(x0_m: float) -> Callable[[FloatArray], np.ndarray]:
    return lambda xy: np.where(xy[:, 0] > x0_m, ROAD, FLOOR)


ORIGIN = Pose2D(0.0, 0.0, 0.0, Frame.ODOM)


def test_grid_shows_road_beyond_the_boundary_and_floor_nearer_within_one_cell() -> None:
    cam = _camera()
    labels = _label_image(cam, ORIGIN, _road_beyond(5.0))
    xs = np.arange(-80, 80) * RES + RES / 2
    ys = np.arange(-10, 10) * RES + RES / 2
    grid = ground_labels_on_grid(labels, LABEL_NAMES, cam, xs, ys)
    assert grid.shape == (len(ys), len(xs)) and grid.dtype == np.int16
    seen = grid >= 0
    X = np.broadcast_to(xs, grid.shape)
    assert seen[:, (xs > 1.5) & (xs < 7.9)].all()  # the ground ahead, inside the field of view
    assert (grid[seen & (X > 5.0 + RES)] == ROAD).all()
    assert (grid[seen & (X < 5.0 - RES)] == FLOOR).all()
    assert (grid[seen & (X > 5.0 + RES)]).size > 100 and (grid[seen & (X < 5.0 - RES)]).size > 100


def test_cells_behind_the_camera_or_outside_the_image_are_unknown() -> None:
    cam = _camera()
    labels = _label_image(cam, ORIGIN, _road_beyond(5.0))
    # behind, just below the camera (under the image's bottom edge), and 60 deg to the side (the fov is 90)
    xy = np.array([[-3.0, 0.0], [0.3, 0.0], [2.0, 2.0 * math.tan(math.radians(60.0))], [3.0, 0.0]])
    assert ground_labels_at(labels, LABEL_NAMES, cam, xy).tolist() == [-1, -1, -1, FLOOR]


def test_a_label_image_of_the_wrong_shape_is_rejected_naming_labels() -> None:
    cam = _camera()
    with pytest.raises(InputError) as err:
        ground_labels_on_grid(np.zeros((cam.height_px, cam.width_px + 1), np.int16), LABEL_NAMES, cam,
                              np.zeros(3), np.zeros(3))
    assert err.value.field == "labels" and str(cam.height_px) in err.value.expected
    with pytest.raises(InputError) as err:
        TraversabilityMemory().update(ORIGIN, np.zeros((10, 10), np.int16), LABEL_NAMES, cam, 0.0)
    assert err.value.field == "labels"


def test_label_ids_beyond_the_names_and_float_images_are_rejected() -> None:
    cam = _camera()
    too_big = np.full((cam.height_px, cam.width_px), len(LABEL_NAMES), np.int16)
    with pytest.raises(InputError, match="label ids") as err:
        ground_labels_on_grid(too_big, LABEL_NAMES, cam, np.zeros(2), np.zeros(2))
    assert err.value.field == "labels"
    with pytest.raises(InputError, match="integer") as err:
        ground_labels_on_grid(np.zeros((cam.height_px, cam.width_px)), LABEL_NAMES, cam, np.zeros(2), np.zeros(2))
    with pytest.raises(InputError) as err:
        ground_labels_on_grid(too_big - 1, LABEL_NAMES, cam, np.array([np.nan]), np.zeros(2))
    assert err.value.field == "xs"


@pytest.mark.parametrize("pose", [Pose2D(math.nan, 0.0, 0.0), Pose2D(0.0, math.inf, 0.0), Pose2D(0.0, 0.0, math.nan)])
def test_a_non_finite_pose_is_rejected_naming_pose(pose: Pose2D) -> None:
    cam = _camera()
    labels = _label_image(cam, ORIGIN, _road_beyond(5.0))
    memory = TraversabilityMemory()
    with pytest.raises(InputError) as err:
        memory.update(pose, labels, LABEL_NAMES, cam, 0.0)
    assert err.value.field == "pose"
    with pytest.raises(InputError) as err:
        memory.mask(pose, 16.0, RES, ("floor",), ("road",))
    assert err.value.field == "pose"


def test_a_non_finite_stamp_is_rejected() -> None:
    cam = _camera()
    with pytest.raises(InputError) as err:
        TraversabilityMemory().update(ORIGIN, _label_image(cam, ORIGIN, _road_beyond(5.0)), LABEL_NAMES, cam,
                                      math.nan)
    assert err.value.field == "stamp_s"


def _cell_centres(size_m: float, res: float) -> FloatArray:
    n = round(size_m / res)
    return -n * res / 2 + (np.arange(n) + 0.5) * res


def _seen_cells(memory: TraversabilityMemory, pose: Pose2D, size_m: float) -> np.ndarray:
    """Which cells of the robot-frame mask grid the memory holds a label for."""
    xs = _cell_centres(size_m, RES)
    gx, gy = np.meshgrid(xs, xs)
    labels = memory.labels_at(pose, np.stack([gx, gy], -1).reshape(-1, 2))
    return np.array([label is not None for label in labels]).reshape(gx.shape)


def test_mask_is_in_the_costmaps_geometry_and_marks_the_road_seen_ahead() -> None:
    cam = _camera()
    memory = TraversabilityMemory()
    written = memory.update(ORIGIN, _label_image(cam, ORIGIN, _road_beyond(5.0)), LABEL_NAMES, cam, 1.0)
    assert written > 1000
    mask = memory.mask(ORIGIN, 16.0, RES, ("floor",), ("road",))
    assert mask is not None and mask.frame == Frame.ROBOT
    assert mask.mask.shape == (160, 160) and mask.mask.dtype == np.bool_
    assert mask.resolution_m == RES and mask.origin_xy == pytest.approx((-8.0, -8.0))
    xs = _cell_centres(16.0, RES)
    row0 = int(np.argmin(np.abs(xs - 0.05)))  # y = 0.05: straight ahead
    ahead = mask.mask[row0]
    assert not ahead[(xs > 5.0 + RES) & (xs < 6.0)].any()  # the road, seen
    assert ahead[xs > 6.4].all()  # too far to be sure (a pixel covers > 0.3 m there): not written
    assert ahead[xs < 5.0 - RES].all()  # the floor seen, and the unseen ground behind the robot
    assert mask.mask[:, xs < 0.0].all()


def test_mask_is_none_while_nothing_non_traversable_is_known() -> None:
    cam = _camera()
    memory = TraversabilityMemory()
    assert memory.mask(ORIGIN, 16.0, RES, ("floor",), ("road",)) is None
    memory.update(ORIGIN, _label_image(cam, ORIGIN, lambda xy: np.full(len(xy), FLOOR)), LABEL_NAMES, cam, 0.0)
    assert memory.mask(ORIGIN, 16.0, RES, ("floor",), ("road",)) is None
    memory.update(ORIGIN, _label_image(cam, ORIGIN, _road_beyond(5.0)), LABEL_NAMES, cam, 1.0)
    assert memory.mask(ORIGIN, 16.0, RES, ("floor", "road"), ()) is None  # road allowed: nothing to mark
    assert memory.mask(ORIGIN, 16.0, RES, ("floor",), ("road",)) is not None


def test_memory_keeps_the_road_after_turning_away_and_moves_it_with_the_pose() -> None:
    cam = _camera()
    layout = _road_beyond(5.0)  # in odom
    memory = TraversabilityMemory()
    memory.update(ORIGIN, _label_image(cam, ORIGIN, layout), LABEL_NAMES, cam, 0.0)
    # drive 1 m, turn to face odom -y and look at the floor there: the road is out of view
    pose = Pose2D(1.0, 0.5, -math.pi / 2, Frame.ODOM)
    memory.update(pose, _label_image(cam, pose, layout), LABEL_NAMES, cam, 1.0)
    mask = memory.mask(pose, 16.0, RES, ("floor",), ("road",))
    assert mask is not None
    xs = _cell_centres(16.0, RES)
    gx, gy = np.meshgrid(xs, xs)
    odom = to_odom_frame(pose, np.stack([gx, gy], axis=-1))
    # what the first image showed of the road (odom x in 5.1..6, |y| < 1), now robot frame left of the robot
    road = (odom[..., 0] > 5.0 + RES) & (odom[..., 0] < 6.0) & (np.abs(odom[..., 1]) < 1.0)
    assert road.sum() > 100
    assert not mask.mask[road].any()
    assert gy[road].min() > 3.9  # odom x > 5 is robot y > 4 at this pose
    assert mask.mask[odom[..., 0] < 5.0 - RES].all()
    assert memory.labels_at(pose, np.array([[0.0, 4.6], [0.0, 3.0], [5.0, 0.0]])) == ["road", "floor", "floor"]
    assert memory.labels_at(pose, np.array([[0.0, -3.0]])) == [None]  # odom x = -2: never seen


def test_an_occluding_person_does_not_erase_the_remembered_road() -> None:
    cam = _camera()
    memory = TraversabilityMemory()
    memory.update(ORIGIN, _label_image(cam, ORIGIN, _road_beyond(5.0)), LABEL_NAMES, cam, 0.0)
    # a person covers the ground beyond 4 m straight ahead (|y| < 0.5) in a newer image
    occluded = _label_image(cam, ORIGIN, lambda xy: np.where((xy[:, 0] > 4.0) & (np.abs(xy[:, 1]) < 0.5), PERSON,
                                                             np.where(xy[:, 0] > 5.0, ROAD, FLOOR)))
    memory.update(ORIGIN, occluded, LABEL_NAMES, cam, 1.0)
    assert memory.labels_at(ORIGIN, np.array([[6.0, 0.0], [4.5, 0.0]])) == ["road", "floor"]


def test_the_newest_label_wins_and_an_older_image_does_not_overwrite_it() -> None:
    cam = _camera()
    memory = TraversabilityMemory()
    road, floor = _label_image(cam, ORIGIN, _road_beyond(5.0)), _label_image(cam, ORIGIN, _road_beyond(1e9))
    memory.update(ORIGIN, road, LABEL_NAMES, cam, 1.0)
    memory.update(ORIGIN, floor, LABEL_NAMES, cam, 2.0)
    assert memory.labels_at(ORIGIN, np.array([[6.0, 0.0]])) == ["floor"]
    memory.update(ORIGIN, road, LABEL_NAMES, cam, 1.5)  # late, older than what is known
    assert memory.labels_at(ORIGIN, np.array([[6.0, 0.0]])) == ["floor"]
    memory.update(ORIGIN, road, LABEL_NAMES, cam, 3.0)
    assert memory.labels_at(ORIGIN, np.array([[6.0, 0.0]])) == ["road"]


def test_ground_outside_the_rolling_window_is_forgotten() -> None:
    cam = _camera()
    memory = TraversabilityMemory(resolution_m=RES, window_m=20.0)
    memory.update(ORIGIN, _label_image(cam, ORIGIN, _road_beyond(5.0)), LABEL_NAMES, cam, 0.0)
    near = Pose2D(9.0, 0.0, math.pi, Frame.ODOM)  # the road cells at odom x 5..7 are still within 10 m
    sky = np.full((cam.height_px, cam.width_px), SKY, np.int16)
    memory.update(near, sky, LABEL_NAMES, cam, 1.0)
    assert memory.labels_at(near, np.array([[3.0, 0.0]])) == ["road"]  # odom x = 6
    far = Pose2D(30.0, 0.0, 0.0, Frame.ODOM)
    memory.update(far, sky, LABEL_NAMES, cam, 2.0)
    memory.update(ORIGIN, sky, LABEL_NAMES, cam, 3.0)  # back: the road was forgotten on the way
    assert memory.labels_at(ORIGIN, np.array([[6.0, 0.0]])) == [None]
    assert memory.mask(ORIGIN, 16.0, RES, ("floor",), ("road",)) is None


def test_mask_rejects_overlapping_label_lists_and_bad_sizes() -> None:
    memory = TraversabilityMemory()
    with pytest.raises(InputError) as err:
        memory.mask(ORIGIN, 16.0, RES, ("floor", "road"), ("road",))
    assert err.value.field == "non_traversable_labels"
    with pytest.raises(InputError) as err:
        memory.mask(ORIGIN, 16.0, 0.0, ("floor",), ("road",))
    assert err.value.field == "resolution_m"
    with pytest.raises(InputError) as err:
        TraversabilityMemory(window_m=-1.0)
    assert err.value.field == "window_m"


def test_memory_agrees_with_the_worlds_ground_truth_mask_on_seen_ground() -> None:
    from g2nav_safe.sim.world import Region, World

    world = World(regions=(Region(((4.0, -3.0), (9.0, -3.0), (9.0, 0.5), (4.0, 0.5)), "car-park"),
                           Region(((2.0, 1.5), (6.0, 1.5), (6.0, 4.0), (2.0, 4.0)), "grass")))
    ids = {name: label_id(name) for name in ("floor", "car-park", "grass")}

    def ground(xy: FloatArray) -> np.ndarray:
        return np.array([ids[k] for k in world.region_at(xy)])

    cam = _camera()
    settings = SocialSettings()
    memory = TraversabilityMemory()
    poses = [Pose2D(0.0, 0.0, 0.0, Frame.ODOM), Pose2D(0.5, 0.2, 0.4, Frame.ODOM)]
    for k, pose in enumerate(poses):
        memory.update(pose, _label_image(cam, pose, ground), LABEL_NAMES, cam, float(k))
    pose = Pose2D(1.0, 0.0, 0.1, Frame.ODOM)
    mask = memory.mask(pose, 16.0, RES, settings.traversable_labels, settings.non_traversable_labels)
    truth = world.traversable_mask(pose, 16.0, RES)
    assert mask is not None and mask.mask.shape == truth.mask.shape and mask.origin_xy == truth.origin_xy
    seen = _seen_cells(memory, pose, 16.0)
    assert (~truth.mask & seen).sum() > 500  # much of the off-limits ground was seen
    agree = (mask.mask == truth.mask)[seen].mean()
    assert agree > 0.98  # disagreement only along region edges (cell-centre sampling)
    assert mask.mask[~seen].all()


def test_palette_segmented_image_feeds_the_memory() -> None:
    cam = _camera()
    labels = _label_image(cam, ORIGIN, _road_beyond(5.0))
    palette = np.array(list(GROUND_PALETTE.values()), np.uint8)
    rng = np.random.default_rng(3)
    image = np.clip(palette[labels].astype(int) + rng.integers(-15, 16, labels.shape + (1,)), 0, 255).astype(np.uint8)
    seg_labels, names = PaletteSegmenter().segment(image)
    memory = TraversabilityMemory()
    memory.update(ORIGIN, seg_labels, names, cam, 0.0)
    assert memory.labels_at(ORIGIN, np.array([[6.0, 0.0], [3.0, 0.0], [-2.0, 0.0]])) == ["road", "floor", None]


def test_a_20m_grid_at_10cm_is_fast() -> None:
    cam = _camera(1280, 720)  # the simulator's camera; the cost does not depend on what the image shows
    labels = np.full((cam.height_px, cam.width_px), SKY, np.int16)
    labels[cam.height_px // 2:] = FLOOR
    labels[cam.height_px // 2: cam.height_px // 2 + 40] = ROAD
    memory = TraversabilityMemory(resolution_m=RES, window_m=20.0)
    memory.update(ORIGIN, labels, LABEL_NAMES, cam, 0.0)
    best_update, best_mask = math.inf, math.inf
    for k in range(5):
        t0 = time.perf_counter()
        memory.update(ORIGIN, labels, LABEL_NAMES, cam, float(k + 1))
        t1 = time.perf_counter()
        memory.mask(ORIGIN, 20.0, RES, ("floor",), ("road",))
        best_update, best_mask = min(best_update, t1 - t0), min(best_mask, time.perf_counter() - t1)
    assert best_update < 0.05 and best_mask < 0.05  # a few ms each on one core; loose for a shared CI box


def test_the_simulators_rendered_picture_through_the_palette_segmenter_gives_the_worlds_mask() -> None:
    """End to end: render (sim/camera_image.py), JPEG round trip, segment, remember, mask; compared
    with the world's own traversable mask on the cells the camera saw."""
    import cv2

    from g2nav_safe.sim.camera_image import EXAMPLE_SPEC, example_scene, render_camera

    world, pose, shapes = example_scene()
    pose = Pose2D(pose.x, pose.y, pose.theta, Frame.ODOM)
    picture = render_camera(world, pose, shapes, EXAMPLE_SPEC, scale=0.5)
    _, jpeg = cv2.imencode(".jpg", cv2.cvtColor(picture.rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
    rgb = cv2.cvtColor(cv2.imdecode(jpeg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    labels, names = PaletteSegmenter().segment(rgb)
    memory = TraversabilityMemory()
    memory.update(pose, labels, names, EXAMPLE_SPEC.model(), 0.0)
    settings = SocialSettings()
    mask = memory.mask(pose, 16.0, RES, settings.traversable_labels, settings.non_traversable_labels)
    truth = world.traversable_mask(pose, 16.0, RES)
    assert mask is not None
    seen = _seen_cells(memory, pose, 16.0)
    assert (~truth.mask & seen).sum() > 1000  # the grass, the road and the car park, seen
    assert (mask.mask == truth.mask)[seen].mean() > 0.97


def test_from_settings_remembers_the_whole_costmap_square_at_any_heading() -> None:
    from g2nav_safe.config import StackSettings, from_mapping

    settings = from_mapping(StackSettings, {"costmap": {"size_m": 12.0, "resolution_m": 0.1}})
    memory = TraversabilityMemory.from_settings(settings)
    assert memory.resolution_m == 0.1 and memory.window_m >= 12.0 * math.sqrt(2.0)
    just_the_square = TraversabilityMemory(resolution_m=0.1, window_m=12.0)
    cam = _camera()
    road = _label_image(cam, ORIGIN, lambda xy: np.full(len(xy), ROAD))
    sky = np.full_like(road, SKY)
    # the road seen at odom (5.5, 0) is the corner cell (5.8, 5.8) of the mask at B, 8.2 m along odom y
    b = Pose2D(5.5, -5.8 * math.sqrt(2.0), math.pi / 4, Frame.ODOM)
    for m in (memory, just_the_square):
        m.update(ORIGIN, road, LABEL_NAMES, cam, 0.0)
        m.update(b, sky, LABEL_NAMES, cam, 1.0)
    assert memory.labels_at(b, np.array([[5.8, 5.8]])) == ["road"]
    assert just_the_square.labels_at(b, np.array([[5.8, 5.8]])) == [None]  # forgotten: 8.2 m > 6 m along y
    mask = memory.mask(b, 12.0, 0.1, ("floor",), ("road",))
    assert mask is not None and not mask.mask[-3, -3]  # the row/column of (5.75, 5.75)
    with pytest.raises(InputError) as err:
        TraversabilityMemory.from_settings(SocialSettings())
    assert err.value.field == "settings"


_SMALL_CAM = _camera(96, 54)


@settings(max_examples=40)
@given(blocks=hnp.arrays(np.int16, (6, 8), elements=st.integers(-1, len(LABEL_NAMES) - 1)),
       x=st.floats(-20.0, 20.0), y=st.floats(-20.0, 20.0), theta=st.floats(-4.0, 4.0),
       dx=st.floats(-3.0, 3.0), dtheta=st.floats(-3.2, 3.2),
       banned=st.sets(st.sampled_from(("grass", "road", "car-park", "person")), max_size=3))
def test_only_cells_remembered_with_a_banned_label_are_ever_non_traversable(
        blocks: np.ndarray, x: float, y: float, theta: float, dx: float, dtheta: float, banned: set[str]) -> None:
    labels = np.kron(blocks, np.ones((9, 12), np.int16))  # 54 x 96
    memory = TraversabilityMemory(max_footprint_m=2.0)
    pose = Pose2D(x, y, theta, Frame.ODOM)
    memory.update(pose, labels, LABEL_NAMES, _SMALL_CAM, 0.0)
    later = Pose2D(x + dx, y, theta + dtheta, Frame.ODOM)
    mask = memory.mask(later, 8.0, 0.2, ("floor", "path"), tuple(banned))
    xs = -4.0 + (np.arange(40) + 0.5) * 0.2
    gx, gy = np.meshgrid(xs, xs)
    remembered = np.array(memory.labels_at(later, np.stack([gx, gy], -1).reshape(-1, 2)), dtype=object)
    is_banned = np.array([label in banned for label in remembered]).reshape(gx.shape)
    assert "person" not in set(remembered.tolist())  # an occluder is never remembered as ground
    if mask is None:
        assert not is_banned.any()
    else:
        assert np.array_equal(~mask.mask, is_banned)


@settings(max_examples=30)
@given(blocks=hnp.arrays(np.int16, (6, 8), elements=st.integers(0, len(LABEL_NAMES) - 1)),
       x=st.floats(-20.0, 20.0), y=st.floats(-20.0, 20.0), theta=st.floats(-4.0, 4.0),
       footprint_m=st.sampled_from([0.3, 1.0, 100.0]))
def test_one_update_remembers_exactly_what_the_camera_sees_of_each_cell(
        blocks: np.ndarray, x: float, y: float, theta: float, footprint_m: float) -> None:
    """No seen cell is skipped (the update evaluates only the block the camera can see) and none is made up."""
    labels = np.kron(blocks, np.ones((9, 12), np.int16))  # 54 x 96
    memory = TraversabilityMemory(resolution_m=0.2, window_m=16.0, max_footprint_m=footprint_m)
    pose = Pose2D(x, y, theta, Frame.ODOM)
    memory.update(pose, labels, LABEL_NAMES, _SMALL_CAM, 0.0)
    # every memory cell of the window around the robot, by its odom centre
    cx, cy = math.floor(x / 0.2), math.floor(y / 0.2)
    gx, gy = np.meshgrid(np.arange(cx - 40, cx + 40), np.arange(cy - 40, cy + 40))
    odom = (np.stack([gx, gy], -1).reshape(-1, 2) + 0.5) * 0.2
    local = to_robot_frame(pose, odom)
    direct = ground_labels_at(labels, LABEL_NAMES, _SMALL_CAM, local)
    footprint = ground_footprint_m(_SMALL_CAM, local[:, 0], local[:, 1])
    direct[footprint > footprint_m] = -1
    expected = np.array([LABEL_NAMES[i] if i >= 0 and LABEL_NAMES[i] in GROUND_KINDS else None
                         for i in direct.tolist()], dtype=object)
    # cells exactly on the image's edge or the footprint limit go either way with rounding
    uv, _ = _SMALL_CAM.project(np.column_stack([local, np.zeros(len(local))]))
    with np.errstate(invalid="ignore"):
        edge = ((np.abs(uv[:, 0]) < 1e-6) | (np.abs(uv[:, 0] - _SMALL_CAM.width_px) < 1e-6)
                | (np.abs(uv[:, 1]) < 1e-6) | (np.abs(uv[:, 1] - _SMALL_CAM.height_px) < 1e-6)
                | (np.abs(footprint - footprint_m) < 1e-9))
    remembered = np.array(memory.labels_at(pose, local), dtype=object)
    assert (remembered[~edge] == expected[~edge]).all()
    assert (direct[~edge] >= 0).sum() > 20  # the camera does see part of the window
