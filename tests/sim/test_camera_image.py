"""The simulator's rendered camera image and label image (g2nav_safe/sim/camera_image.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.errors import InputError
from g2nav_safe.geometry import to_odom_frame
from g2nav_safe.sim.camera import Camera, CameraSpec
from g2nav_safe.sim.camera_image import MAX_SHADE, CameraImage, example_scene, render_camera, save_example
from g2nav_safe.sim.lidar import HIT_GROUND, HIT_NONE, HIT_STATIC, cast_rays
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.world import Drop, Post, Region, Segment, World
from g2nav_safe.social.segment import GROUND_PALETTE, LABEL_NAMES
from g2nav_safe.types import Pose2D

#: a small camera (fast tests): 320 x 240, 90 degrees across, slightly nose down
SMALL = CameraSpec(width_px=320, height_px=240, fx=160.0, fy=160.0, cx=160.0, cy=120.0, pitch_rad=0.05,
                   pixel_noise_px=0.0)


def _shapes(xy, radius, z, kind) -> DynamicShapes:
    n = len(kind)
    return DynamicShapes(xy=np.array(xy, dtype=float).reshape(n, 2), radius_m=np.array(radius, dtype=float),
                         z_m=np.array(z, dtype=float).reshape(n, 2), velocity_xy=np.zeros((n, 2)),
                         kind=tuple(kind), label=tuple(kind), owner=np.arange(n, dtype=np.int64))


def _person(x: float, y: float = 0.0) -> DynamicShapes:
    return _shapes([[x, y]], [0.25], [[0.0, 1.75]], ["person"])


def _pixel_rays_odom(spec: CameraSpec, pose: Pose2D) -> tuple[np.ndarray, np.ndarray]:
    """The camera origin (odom, with height) and the (H, W, 3) odom-frame rays through every pixel centre."""
    jj, ii = np.meshgrid(np.arange(spec.width_px) + 0.5, np.arange(spec.height_px) + 0.5)
    d = spec.model().pixel_rays(np.column_stack([jj.ravel(), ii.ravel()]))
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    d_odom = np.column_stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1], d[:, 2]])
    cam_xy = to_odom_frame(pose, spec.position_robot[:2])
    return np.array([cam_xy[0], cam_xy[1], spec.mount_height_m]), d_odom.reshape(spec.height_px, spec.width_px, 3)


def _near_an_edge(expected: np.ndarray) -> np.ndarray:
    """Pixels with a neighbour (8-neighbourhood) whose expected label differs."""
    pad = np.pad(expected, 1, mode="edge")
    h, w = expected.shape
    out = np.zeros(expected.shape, dtype=bool)
    for di in (0, 1, 2):
        for dj in (0, 1, 2):
            out |= pad[di:di + h, dj:dj + w] != expected
    return out


def _box_iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union


def _mask_box(mask: np.ndarray) -> tuple[float, float, float, float]:
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    return (float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1))


ROAD_FROM_5M = World(regions=[Region(((5.0, -200.0), (300.0, -200.0), (300.0, 200.0), (5.0, 200.0)), "road")],
                     default_ground="floor")


@pytest.mark.parametrize(("scale", "pose"), [(1.0, Pose2D(0.0, 0.0, 0.0)), (1.0, Pose2D(1.0, -0.5, 0.25)),
                                             (0.5, Pose2D(0.0, 0.0, 0.0)), (0.5, Pose2D(-1.0, 0.3, -0.2))])
def test_ground_beyond_the_road_edge_is_labelled_road_and_nearer_ground_floor(scale: float, pose: Pose2D) -> None:
    img = render_camera(ROAD_FROM_5M, pose, DynamicShapes.empty(), SMALL, scale=scale)
    origin, d = _pixel_rays_odom(SMALL, pose)
    down = d[..., 2] < 0.0
    t = np.where(down, origin[2] / np.where(down, -d[..., 2], 1.0), np.nan)
    ground_x = origin[0] + t * d[..., 0]
    road, floor, sky = LABEL_NAMES.index("road"), LABEL_NAMES.index("floor"), LABEL_NAMES.index("sky")
    expected = np.where(down, np.where(ground_x >= 5.0, road, floor), sky)
    assert (expected == road).sum() > 1000 and (expected == floor).sum() > 1000
    wrong = img.labels != expected
    # only at the road's edge (or the horizon), within one pixel of where the expected label changes
    assert not (wrong & ~_near_an_edge(expected)).any()
    assert wrong.sum() <= 2 * SMALL.width_px


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_a_person_4m_ahead_covers_the_camera_box(scale: float) -> None:
    spec = CameraSpec(pixel_noise_px=0.0)  # the simulator's 1280 x 720 camera
    world, pose, shapes = World(), Pose2D(0.0, 0.0, 0.0), _person(4.2, 0.3)
    (box,) = Camera(spec, np.random.default_rng(0)).observe(world, pose, shapes)
    img = render_camera(world, pose, shapes, spec, scale=scale)
    person = img.mask("person")
    assert person.sum() > 1000
    assert _box_iou(_mask_box(person), box.box_xyxy) >= 0.7
    # and every person pixel lies inside the camera's box (one pixel of margin)
    rows, cols = np.nonzero(person)
    x0, y0, x1, y1 = box.box_xyxy
    assert cols.min() >= x0 - 1.0 and cols.max() + 1 <= x1 + 1.0
    assert rows.min() >= y0 - 1.0 and rows.max() + 1 <= y1 + 1.0


def test_a_wall_hides_a_person_behind_it_and_a_low_wall_only_their_legs() -> None:
    person = _person(6.0)
    pose = Pose2D(0.0, 0.0, 0.0)
    seen = render_camera(World(), pose, person, SMALL).mask("person")
    assert seen.sum() > 300
    wall = World([Segment((3.0, -5.0), (3.0, 5.0), 0.0, 2.5)])
    img = render_camera(wall, pose, person, SMALL)
    assert img.mask("person").sum() == 0
    assert img.mask("wall").sum() > 0.3 * SMALL.width_px * SMALL.height_px
    low = World([Segment((3.0, -5.0), (3.0, 5.0), 0.0, 0.3)])  # below the camera (0.4 m): the torso shows
    part = render_camera(low, pose, person, SMALL).mask("person")
    assert 0 < part.sum() < seen.sum()
    # the hidden part is the bottom of the person
    assert np.flatnonzero(part.any(axis=1)).max() < np.flatnonzero(seen.any(axis=1)).max()


def test_a_person_hides_the_person_behind_and_a_bag_is_an_object() -> None:
    front_only = render_camera(World(), Pose2D(0.0, 0.0, 0.0), _person(3.0), SMALL)
    both = _shapes([[3.0, 0.0], [6.0, 0.0], [2.0, -0.8]], [0.25, 0.25, 0.15], [[0, 1.75], [0, 1.75], [0.3, 0.7]],
                   ["person", "person", "bag"])
    img = render_camera(World(), Pose2D(0.0, 0.0, 0.0), both, SMALL)
    # the far person stands exactly behind the near one and is narrower in the image: fully hidden
    assert np.array_equal(img.mask("person"), front_only.mask("person"))
    assert img.mask("object").sum() > 50


def test_sky_above_the_horizon_and_ground_below() -> None:
    spec = CameraSpec(width_px=200, height_px=150, fx=100.0, fy=100.0, cx=100.0, cy=75.0, pitch_rad=0.1)
    img = render_camera(World(), Pose2D(2.0, 1.0, 0.7), DynamicShapes.empty(), spec)
    v_horizon = spec.cy - spec.fy * math.tan(spec.pitch_rad)  # image row of rays at elevation 0
    v = np.arange(spec.height_px) + 0.5
    sky, floor = img.mask("sky"), img.mask("floor")
    assert sky[v < v_horizon - 1.0].all()
    assert floor[v > v_horizon + 1.0].all()
    assert (sky | floor).all()


def test_the_labels_agree_with_the_lidar_ray_caster_on_a_cluttered_scene() -> None:
    """The exact reference: cast_rays through every 7th pixel centre of a corridor with posts,
    a pipe, people and bags must meet the class the label image shows."""
    walls = list(World.box(-2.0, -3.0, 30.0, 3.0)) + [Segment((2.0, 2.9), (12.0, 2.9), 0.35, 0.55, "pipe")]
    world = World(walls, [Post((5.0, -1.0), 0.15), Post((9.0, 1.5), 0.2, 0.0, 1.0)],
                  [Region(((8.0, -3.0), (30.0, -3.0), (30.0, 0.0), (8.0, 0.0)), "grass")],
                  drops=[Drop(((3.0, 0.5), (4.0, 0.5), (4.0, 1.5), (3.0, 1.5)), 0.3)])
    rng = np.random.default_rng(3)
    n = 12
    kinds = ["person"] * 8 + ["bag"] * 4
    z = np.column_stack([np.where(np.arange(n) < 8, 0.0, 0.3), np.where(np.arange(n) < 8, 1.7, 0.8)])
    shapes = _shapes(np.column_stack([rng.uniform(2.0, 20.0, n), rng.uniform(-2.5, 2.5, n)]),
                     rng.uniform(0.12, 0.3, n), z, kinds)
    pose = Pose2D(0.0, 0.2, 0.1)
    img = render_camera(world, pose, shapes, SMALL)
    origin, d = _pixel_rays_odom(SMALL, pose)
    sel = (slice(3, None, 7), slice(3, None, 7))
    rays = d[sel].reshape(-1, 3)
    _, hit = cast_rays(world, shapes, origin, rays, 1000.0)
    expected = np.full(hit.shape, -1)
    names = list(LABEL_NAMES)
    expected[hit == HIT_NONE] = names.index("sky")
    expected[hit == HIT_STATIC] = names.index("wall")
    for k, kind in enumerate(kinds):
        expected[hit == k] = names.index("person" if kind == "person" else "object")
    ground = hit == HIT_GROUND
    t = origin[2] / -rays[ground, 2]
    kinds_at = world.region_at(np.column_stack([origin[0] + t * rays[ground, 0], origin[1] + t * rays[ground, 1]]))
    expected[ground] = [names.index(k) for k in kinds_at]
    got = img.labels[sel].ravel()
    assert len(set(expected.tolist())) >= 5
    assert (got == expected).mean() >= 0.995


def test_colours_stay_within_the_shading_bound_of_the_palette_and_people_look_round() -> None:
    world, pose, shapes = example_scene()
    img = render_camera(world, pose, shapes, SMALL)
    palette = np.array([GROUND_PALETTE[n] for n in img.names], dtype=int)
    assert (img.labels >= 0).all()
    diff = img.rgb.astype(int) - palette[img.labels]
    assert np.abs(diff).max() <= MAX_SHADE
    # a person's middle column is brighter than its outer columns
    person = img.mask("person")
    row = int(np.flatnonzero(person.any(axis=1))[len(np.flatnonzero(person.any(axis=1))) // 2])
    cols = np.flatnonzero(person[row])
    first_run = cols[: int(np.flatnonzero(np.diff(cols) > 1)[0]) + 1] if (np.diff(cols) > 1).any() else cols
    mid = img.rgb[row, first_run[len(first_run) // 2]].astype(int).sum()
    assert mid > img.rgb[row, first_run[0]].astype(int).sum() + 30
    assert mid > img.rgb[row, first_run[-1]].astype(int).sum() + 30


def test_a_drop_is_its_ground_kind_drawn_darker() -> None:
    hole = Drop(((2.0, -0.5), (3.0, -0.5), (3.0, 0.5), (2.0, 0.5)), 0.5)
    plain = render_camera(World(), Pose2D(0.0, 0.0, 0.0), DynamicShapes.empty(), SMALL)
    holed = render_camera(World(drops=[hole]), Pose2D(0.0, 0.0, 0.0), DynamicShapes.empty(), SMALL)
    assert np.array_equal(plain.labels, holed.labels)
    darker = holed.rgb.astype(int).sum(axis=2) < plain.rgb.astype(int).sum(axis=2)
    assert darker.sum() > 100
    # the darker pixels are those whose ground point is in the hole
    origin, d = _pixel_rays_odom(SMALL, Pose2D(0.0, 0.0, 0.0))
    down = d[..., 2] < 0.0
    t = np.where(down, origin[2] / np.where(down, -d[..., 2], 1.0), np.nan)
    x, y = origin[0] + t * d[..., 0], origin[1] + t * d[..., 1]
    inside = down & (x > 2.0) & (x < 3.0) & (np.abs(y) < 0.5)
    assert not ((darker != inside) & ~_near_an_edge(inside)).any()


@pytest.mark.parametrize(("spec", "scale"), [(SMALL, 0.5), (CameraSpec(width_px=333, height_px=217, fx=150.0,
                                                                         fy=150.0, cx=160.0, cy=100.0), 0.37)])
def test_the_image_is_uint8_of_the_spec_size_and_deterministic(spec: CameraSpec, scale: float) -> None:
    world, pose, shapes = example_scene()
    a = render_camera(world, pose, shapes, spec, scale=scale, stamp_s=1.5)
    b = render_camera(world, pose, shapes, spec, scale=scale, stamp_s=1.5)
    assert isinstance(a, CameraImage)
    assert a.rgb.dtype == np.uint8 and a.rgb.shape == (spec.height_px, spec.width_px, 3)
    assert a.labels.dtype == np.int16 and a.labels.shape == (spec.height_px, spec.width_px)
    assert a.names == LABEL_NAMES and a.stamp_s == 1.5
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.labels, b.labels)


def test_a_coarse_render_is_the_full_render_up_to_edges() -> None:
    world, pose, shapes = example_scene()
    full = render_camera(world, pose, shapes, SMALL)
    half = render_camera(world, pose, shapes, SMALL, scale=0.5)
    differ = full.labels != half.labels
    assert 0 < differ.mean() < 0.03
    assert not (differ & ~_near_an_edge(full.labels)).any()


def test_the_camera_inside_a_shape_sees_nothing_of_it() -> None:
    # the camera sits 0.2 m ahead of the robot origin: inside a 0.3 m person centred there
    img = render_camera(World(), Pose2D(0.0, 0.0, 0.0), _shapes([[0.2, 0.0]], [0.3], [[0.0, 1.7]], ["person"]),
                        SMALL)
    assert img.mask("person").sum() == 0


@pytest.mark.parametrize("scale", [0.0, -0.5, 1.5, float("nan"), "half", True])
def test_a_bad_scale_is_refused_naming_the_field(scale) -> None:
    with pytest.raises(InputError, match="scale"):
        render_camera(World(), Pose2D(0.0, 0.0, 0.0), DynamicShapes.empty(), SMALL, scale=scale)


def test_bad_inputs_are_refused_naming_the_field() -> None:
    empty = DynamicShapes.empty()
    with pytest.raises(InputError, match="spec"):
        render_camera(World(), Pose2D(0.0, 0.0, 0.0), empty, "camera")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="pose"):
        render_camera(World(), Pose2D(float("nan"), 0.0, 0.0), empty, SMALL)
    with pytest.raises(InputError, match="world"):
        render_camera(None, Pose2D(0.0, 0.0, 0.0), empty, SMALL)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="stamp_s"):
        render_camera(World(), Pose2D(0.0, 0.0, 0.0), empty, SMALL, stamp_s=float("inf"))
    with pytest.raises(InputError, match="name"):
        render_camera(World(), Pose2D(0.0, 0.0, 0.0), empty, SMALL).mask("lava")


def test_save_example_writes_a_small_png_of_the_rendered_image(tmp_path) -> None:
    cv2 = pytest.importorskip("cv2")
    path = tmp_path / "camera.png"
    img = save_example(path, annotate=False)
    assert path.stat().st_size < 200_000
    back = cv2.imread(str(path))[..., ::-1]
    assert np.array_equal(back, img.rgb)
    # annotated: the same picture with the three boxes drawn on it (pixels change only near them)
    save_example(path)
    drawn = np.abs(cv2.imread(str(path))[..., ::-1].astype(int) - img.rgb).sum(axis=2) > 0
    shapes = img.mask("person") | img.mask("object")
    rows, cols = np.nonzero(drawn)
    assert rows.size > 100
    assert rows.max() <= np.flatnonzero(shapes.any(axis=1)).max() + 5
    assert cols.min() >= np.flatnonzero(shapes.any(axis=0)).min() - 5
    for name in ("floor", "path", "grass", "road", "car-park", "wall", "person", "object", "sky"):
        assert img.mask(name).any(), name


def test_the_palette_segmenter_reads_the_labels_back_from_the_colours() -> None:
    segment = pytest.importorskip("g2nav_safe.social.segment")
    world, pose, shapes = example_scene()
    img = render_camera(world, pose, shapes, SMALL)
    labels, names = segment.PaletteSegmenter().segment(img.rgb)
    assert names == img.names
    assert np.array_equal(labels, img.labels)
